"""Drop the landmark model's outputs the daemon does not read, and the layers only they need.

pose_landmark_full has five outputs: landmarks (1x195), presence flag (1x1), heatmap (1x64x64x39),
world landmarks (1x117) and a 256x256 segmentation mask. The daemon reads the first three; ONNX
Runtime runs the whole graph whatever outputs are asked for, and the segmentation decoder is about
half of the model's time (measured: 17-19.5 ms -> 8-9 ms a run, one thread, this project's 2-core
x86-64 machine). The kept outputs are found by shape (tf2onnx's names are not stable), and must come
out of the pruned model identical to the full one's on the same inputs, or this script fails.

Usage: prune_outputs.py FULL.onnx PRUNED.onnx
"""
import sys

import numpy as np
import onnx
import onnxruntime
from onnx.utils import Extractor

KEEP_SHAPES = ([1, 195], [1, 1], [1, 64, 64, 39])


def main(src: str, dst: str) -> int:
    model = onnx.load(src)
    shapes = {o.name: [d.dim_value for d in o.type.tensor_type.shape.dim] for o in model.graph.output}
    keep = [name for shape in KEEP_SHAPES for name, s in shapes.items() if s == shape]
    if len(keep) != len(KEEP_SHAPES):
        print(f"prune: outputs {shapes} lack one of the shapes {KEEP_SHAPES}", file=sys.stderr)
        return 1
    inputs = [i.name for i in model.graph.input]
    pruned = Extractor(model).extract_model(inputs, keep)
    onnx.checker.check_model(pruned)
    onnx.save(pruned, dst)
    full = onnxruntime.InferenceSession(src, providers=["CPUExecutionProvider"])
    small = onnxruntime.InferenceSession(dst, providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(7)
    for _ in range(2):
        x = rng.uniform(0, 1, (1, 256, 256, 3)).astype(np.float32)
        a = full.run(keep, {inputs[0]: x})
        b = small.run(keep, {inputs[0]: x})
        worst = max(float(np.abs(p - q).max()) for p, q in zip(a, b))
        if worst > 1e-6:
            print(f"prune: the pruned model differs by {worst:.2e}", file=sys.stderr)
            return 1
    print(f"prune: {len(model.graph.node)} -> {len(pruned.graph.node)} nodes, outputs {keep} unchanged", file=sys.stderr)
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
