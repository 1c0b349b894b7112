"""Check a converted ONNX model against its .tflite original on the same inputs.

ONNX files from tf2onnx are not byte-reproducible, so we compare outputs, not hashes: three inputs
(uniform noise in [-1, 1] and [0, 1], and a smooth ramp), every output, max absolute difference
relative to the output's range. Exit 1 if any output differs by more than the tolerance (1 %: the
presence flag, one sigmoid, moves by up to 0.6 % on noise inputs far from any image; coordinates and
heatmaps agree to 1e-5).

Usage: check_onnx.py MODEL.tflite MODEL.onnx [relative-tolerance, default 1e-2]
"""
import sys

import numpy as np
import onnxruntime
import tensorflow as tf


def main(tflite_path: str, onnx_path: str, tolerance: float) -> int:
    interpreter = tf.lite.Interpreter(model_path=tflite_path)
    interpreter.allocate_tensors()
    inp = interpreter.get_input_details()[0]
    outputs = interpreter.get_output_details()
    session = onnxruntime.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
    onnx_in = session.get_inputs()[0].name
    onnx_out = [o.name for o in session.get_outputs()]
    if sorted(onnx_out) != sorted(o["name"] for o in outputs):
        print(f"check: output names differ: tflite {[o['name'] for o in outputs]} onnx {onnx_out}", file=sys.stderr)
        return 1
    rng = np.random.default_rng(4)
    shape = inp["shape"]
    ramp = np.broadcast_to(np.linspace(0, 1, shape[2], dtype=np.float32)[None, None, :, None], shape)
    worst = 0.0
    for name, x in [
        ("noise[-1,1]", rng.uniform(-1, 1, shape).astype(np.float32)),
        ("noise[0,1]", rng.uniform(0, 1, shape).astype(np.float32)),
        ("ramp", np.ascontiguousarray(ramp)),
    ]:
        interpreter.set_tensor(inp["index"], x)
        interpreter.invoke()
        got = dict(zip(onnx_out, session.run(None, {onnx_in: x})))
        for o in outputs:
            ref = interpreter.get_tensor(o["index"])
            scale = max(float(np.abs(ref).max()), 1e-6)
            rel = float(np.abs(ref - got[o["name"]].reshape(ref.shape)).max()) / scale
            worst = max(worst, rel)
            print(f"check: {onnx_path} input {name} output {o['name']}: max |diff| / max |ref| = {rel:.2e}", file=sys.stderr)
    if worst > tolerance:
        print(f"check: FAILED, worst relative difference {worst:.2e} > {tolerance:.0e}", file=sys.stderr)
        return 1
    print(f"check: ok ({onnx_path}, worst relative difference {worst:.2e})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2], float(sys.argv[3]) if len(sys.argv) == 4 else 1e-2))
