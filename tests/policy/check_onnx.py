"""Checks exported ONNX graphs with python3-onnx, independently of libonnx's C++
checker the exporter ran: the checker, then strict shape inference, whose
inferred output shapes must equal the declared ones; opset <= 17, IR <= 8.

  /usr/bin/python3 tests/policy/check_onnx.py slow.onnx fast.onnx
"""
import sys

import onnx
from onnx import shape_inference


def dims(value_info):
    return [d.dim_value if d.HasField("dim_value") else d.dim_param for d in value_info.type.tensor_type.shape.dim]


def check(path):
    model = onnx.load(path)
    onnx.checker.check_model(model)
    opsets = {o.domain: o.version for o in model.opset_import}
    if model.ir_version > 8 or opsets.get("", 0) > 17 or opsets.get("", 0) < 1:
        raise ValueError(f"IR {model.ir_version}, opset {opsets}: outside IR <= 8, opset <= 17")
    # Declared outputs removed, then inferred: inference alone must find them.
    bare = onnx.ModelProto()
    bare.CopyFrom(model)
    declared = {o.name: dims(o) for o in model.graph.output}
    for o in bare.graph.output:
        o.type.tensor_type.ClearField("shape")
    inferred = shape_inference.infer_shapes(bare, check_type=True, strict_mode=True)
    known = {v.name: dims(v) for v in list(inferred.graph.value_info) + list(inferred.graph.output)}
    for name, shape in declared.items():
        if known.get(name) != shape:
            raise ValueError(f"output {name}: declared {shape}, inferred {known.get(name)}")
    print(f"{path}: ok (IR {model.ir_version}, opset {opsets['']}, {len(model.graph.node)} nodes, "
          f"outputs {declared})")


def main():
    failed = False
    for path in sys.argv[1:]:
        try:
            check(path)
        except Exception as e:  # report every file, then fail
            print(f"{path}: {type(e).__name__}: {e}")
            failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
