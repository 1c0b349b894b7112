"""Rewrite a .tflite model without DENSIFY operators, so that tf2onnx can read it.

pose_detection.tflite stores some fp16 weights as sparse tensors decoded at run time by DENSIFY ops,
which tf2onnx does not support. The TFLite interpreter computes each dense value once (the weights do
not depend on the input); we store it in a new buffer on the sparse tensor, drop the sparsity, and
point every consumer of the DENSIFY output at that tensor.

Usage: densify_tflite.py IN.tflite OUT.tflite
"""
import sys

import numpy as np
import tensorflow as tf
from tensorflow.lite.python import schema_py_generated as schema
from tensorflow.lite.tools import flatbuffer_utils


def main(src: str, dst: str) -> None:
    model = flatbuffer_utils.read_model(src)
    graph = model.subgraphs[0]
    densify = {
        index
        for index, code in enumerate(model.operatorCodes)
        if max(code.builtinCode, code.deprecatedBuiltinCode) == schema.BuiltinOperator.DENSIFY
    }
    interpreter = tf.lite.Interpreter(
        model_path=src,
        experimental_preserve_all_tensors=True,
        experimental_op_resolver_type=tf.lite.experimental.OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES,
    )
    interpreter.allocate_tensors()
    inp = interpreter.get_input_details()[0]
    interpreter.set_tensor(inp["index"], np.zeros(inp["shape"], inp["dtype"]))
    interpreter.invoke()

    replaced = {}
    kept = []
    for op in graph.operators:
        if op.opcodeIndex not in densify:
            kept.append(op)
            continue
        sparse_in, dense_out = int(op.inputs[0]), int(op.outputs[0])
        value = interpreter.get_tensor(dense_out)
        tensor = graph.tensors[sparse_in]
        if list(tensor.shape) != list(value.shape):
            sys.exit(f"densify: tensor {sparse_in} has shape {list(tensor.shape)} but its dense value {list(value.shape)}")
        buffer = schema.BufferT()
        buffer.data = np.frombuffer(value.tobytes(), np.uint8)
        model.buffers.append(buffer)
        tensor.buffer = len(model.buffers) - 1
        tensor.sparsity = None
        replaced[dense_out] = sparse_in
    for op in kept:
        op.inputs = np.array([replaced.get(int(i), int(i)) for i in op.inputs], dtype=np.int32)
    graph.operators = kept
    flatbuffer_utils.write_model(model, dst)
    print(f"densify: replaced {len(replaced)} DENSIFY ops -> {dst}", file=sys.stderr)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
