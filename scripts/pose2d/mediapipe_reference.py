"""MediaPipe 0.10.14's own pose pipeline on a video, as the reference our pose2d is compared with.

Runs `mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1)` on every frame (decoded by
the system ffmpeg to RGB24, as hrc-guard decodes it) and writes the 15 joints per frame in
`hrc-guard detect --json`'s shape: {"width", "height", "frames": [{"index", "joints": [[x_px, y_px,
visibility] x 15] | null}]}, plus the tool's version.

Usage: mediapipe_reference.py VIDEO OUT.json
"""
import json
import subprocess
import sys

import mediapipe as mp
import numpy as np

# BlazePose landmark of each hrc-guard joint (DESIGN.md order).
BLAZEPOSE_INDEX = [0, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28, 31, 32]


def probe(video):
    out = subprocess.run(
        ["ffprobe", "-v", "error", "-select_streams", "v:0", "-show_entries", "stream=width,height",
         "-of", "csv=p=0", video], check=True, capture_output=True, text=True).stdout
    w, h = out.strip().split(",")[:2]
    return int(w), int(h)


def main(video, out_path):
    width, height = probe(video)
    ff = subprocess.Popen(["ffmpeg", "-nostdin", "-v", "error", "-i", video, "-f", "rawvideo", "-pix_fmt", "rgb24",
                           "pipe:1"], stdout=subprocess.PIPE)
    frames = []
    size = width * height * 3
    with mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1, enable_segmentation=False) as pose:
        index = 0
        while True:
            buf = ff.stdout.read(size)
            if len(buf) < size:
                break
            img = np.frombuffer(buf, np.uint8).reshape(height, width, 3)
            res = pose.process(img)
            joints = None
            if res.pose_landmarks is not None:
                lm = res.pose_landmarks.landmark
                joints = [[lm[i].x * width, lm[i].y * height, lm[i].visibility] for i in BLAZEPOSE_INDEX]
            frames.append({"index": index, "joints": joints})
            index += 1
    if ff.wait() != 0:
        sys.exit(f"ffmpeg failed on {video}")
    doc = {"tool": f"mediapipe {mp.__version__} mp.solutions.pose static_image_mode=True model_complexity=1",
           "video": video.split("/")[-1], "width": width, "height": height, "frames": frames}
    with open(out_path, "w") as f:
        json.dump(doc, f, separators=(",", ":"))
    print(f"{out_path}: {len(frames)} frames, {sum(fr['joints'] is not None for fr in frames)} with a person",
          file=sys.stderr)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
