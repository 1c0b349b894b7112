"""Static int8 (QDQ) quantization of the BlazePose landmark model, calibrated on the demo videos.

Experimental, NOT used: measured on the 2-core x86-64 machine (AVX512-VNNI) with ONNX Runtime 1.32,
one intra-op thread, the QDQ int8 model took 19.3 ms a run against the float model's 19.2 ms (no
gain: the model is mostly depthwise convolutions), so the project keeps the float model. To try
it: copy pose_detection.onnx and this script's output (named pose_landmark_full.onnx) into a
folder and point the config's [pose2d] models_dir (or $HRC_GUARD_MODELS_DIR) at it. Calibration inputs are crops around the person
(from MediaPipe's reference joints in data/pose2sim-demo/mediapipe-0.10.14/), every 4th frame of
the four demo videos, decoded by the system ffmpeg, 256x256 RGB in [0, 1] as the daemon feeds them.

usage: quantize_landmark.py <float pose_landmark_full.onnx> <out.onnx> <repo root>
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static

SIDE = 256


def frames(video: Path, width: int, height: int):
    """Yields the video's frames as HxWx3 uint8 arrays."""
    proc = subprocess.Popen(
        ["ffmpeg", "-v", "error", "-i", str(video), "-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"],
        stdout=subprocess.PIPE,
    )
    n = width * height * 3
    while True:
        buf = proc.stdout.read(n)
        if len(buf) < n:
            break
        yield np.frombuffer(buf, np.uint8).reshape(height, width, 3)
    proc.wait()


def crop(frame: np.ndarray, joints) -> np.ndarray:
    """A square crop around the joints (1.5x their extent), bilinear, replicate border."""
    pts = np.array([[j[0], j[1]] for j in joints])
    lo, hi = pts.min(0), pts.max(0)
    centre, side = (lo + hi) / 2, 1.5 * (hi - lo).max()
    t = (np.arange(SIDE) + 0.5) / SIDE - 0.5
    xs = np.clip(centre[0] + t * side, 0, frame.shape[1] - 1.001)
    ys = np.clip(centre[1] + t * side, 0, frame.shape[0] - 1.001)
    x0, y0 = xs.astype(int), ys.astype(int)
    ax, ay = (xs - x0)[None, :, None], (ys - y0)[:, None, None]
    f = frame.astype(np.float32)
    top = f[y0][:, x0] * (1 - ax) + f[y0][:, x0 + 1] * ax
    bottom = f[y0 + 1][:, x0] * (1 - ax) + f[y0 + 1][:, x0 + 1] * ax
    return ((top * (1 - ay) + bottom * ay) / 255.0).astype(np.float32)


class Crops(CalibrationDataReader):
    def __init__(self, root: Path, input_name: str):
        self.items = []
        for cam in ["cam01", "cam02", "cam03", "cam04"]:
            ref = json.loads((root / f"data/pose2sim-demo/mediapipe-0.10.14/{cam}.json").read_text())
            video = root / f"data/pose2sim-demo/videos/{cam}.mp4"
            for i, frame in enumerate(frames(video, ref["width"], ref["height"])):
                joints = ref["frames"][i]["joints"] if i < len(ref["frames"]) else None
                if i % 4 == 0 and joints:
                    self.items.append({input_name: crop(frame, joints)[None]})
        print(f"{len(self.items)} calibration crops", file=sys.stderr)
        self.it = iter(self.items)

    def get_next(self):
        return next(self.it, None)


def main():
    src, out, root = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    import onnx

    name = onnx.load(str(src)).graph.input[0].name
    quantize_static(
        str(src),
        str(out),
        Crops(root, name),
        quant_format=QuantFormat.QDQ,
        activation_type=QuantType.QUInt8,
        weight_type=QuantType.QInt8,
        per_channel=True,
    )
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
