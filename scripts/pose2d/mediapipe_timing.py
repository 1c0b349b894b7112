"""Time MediaPipe 0.10.14's own Python pose pipeline per frame on a video (frames decoded up front),
for comparison with `hrc-guard detect` measured at the same time on the same machine.

Usage: mediapipe_timing.py VIDEO [static|tracking]
"""
import subprocess
import sys
import time

import mediapipe as mp
import numpy as np

video, mode = sys.argv[1], (sys.argv[2] if len(sys.argv) > 2 else "tracking")
w, h = map(int, subprocess.run(["ffprobe", "-v", "error", "-select_streams", "v:0", "-show_entries",
                                "stream=width,height", "-of", "csv=p=0", video],
                               check=True, capture_output=True, text=True).stdout.strip().split(",")[:2])
raw = subprocess.run(["ffmpeg", "-v", "error", "-i", video, "-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"],
                     check=True, capture_output=True).stdout
frames = [np.frombuffer(raw[i:i + w * h * 3], np.uint8).reshape(h, w, 3) for i in range(0, len(raw), w * h * 3)]
with mp.solutions.pose.Pose(static_image_mode=(mode == "static"), model_complexity=1) as pose:
    pose.process(frames[0])
    wall, cpu = [], []
    for f in frames[1:]:
        t, c = time.perf_counter(), time.process_time()
        pose.process(f)
        wall.append((time.perf_counter() - t) * 1e3)
        cpu.append((time.process_time() - c) * 1e3)
print(f"mediapipe {mp.__version__} {mode}: wall median {np.median(wall):.1f} ms, mean {np.mean(wall):.1f} ms; "
      f"process CPU median {np.median(cpu):.1f} ms per frame over {len(wall)} frames")
