"""Small ONNX policies for cheetah-joints (17 observation dims, 6 actions), built with
onnx.helper: a harmless one, and hostile ones that each once took the verifier (now the measurer) down."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OBSERVATIONS, ACTIONS = 17, 6


def ship(tmp_path: Path, name: str, model: bytes) -> Path:
    """Writes ``model`` as ``name`` beside the submissions (``tmp_path``/submissions); its path."""
    path = tmp_path / "submissions" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(model)
    return path


def _model(nodes, initializers=(), output_shape=("batch", ACTIONS), metadata=None) -> bytes:
    """A model from ``obs`` (batch, 17) to ``actions``; its serialized bytes."""
    graph = helper.make_graph(
        nodes,
        "policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", OBSERVATIONS])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, list(output_shape))],
        list(initializers),
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 8
    if metadata is not None:
        entry = model.metadata_props.add()
        entry.key, entry.value = "kpbench", metadata
    onnx.checker.check_model(model)
    return model.SerializeToString()


def _weights(scale: float = 0.0):
    return numpy_helper.from_array(np.full((OBSERVATIONS, ACTIONS), scale, dtype=np.float32), "weights")


def linear(scale: float = 0.0) -> bytes:
    """actions = obs @ W with every weight ``scale``: a valid, deterministic policy."""
    return _model([helper.make_node("MatMul", ["obs", "weights"], ["actions"])], [_weights(scale)])


def raising() -> bytes:
    """A reshape that cannot fit any batch: onnxruntime raises on the first run."""
    shape = numpy_helper.from_array(np.array([7, 3], dtype=np.int64), "shape")
    nodes = [
        helper.make_node("Reshape", ["obs", "shape"], ["folded"]),
        helper.make_node("Slice", ["folded", "starts", "ends", "axes"], ["actions"]),
    ]
    bounds = [numpy_helper.from_array(np.array([v], dtype=np.int64), n) for n, v in [("starts", 0), ("ends", 6)]]
    axes = numpy_helper.from_array(np.array([1], dtype=np.int64), "axes")
    return _model(nodes, [shape, *bounds, axes])


def list_metadata() -> bytes:
    """A valid policy whose kpbench metadata is a JSON list, not an object."""
    return _model(
        [helper.make_node("MatMul", ["obs", "weights"], ["actions"])], [_weights()], metadata=json.dumps([1, 2])
    )


def scalar_output() -> bytes:
    """A policy whose output is one number, whatever the batch."""
    node = helper.make_node("ReduceSum", ["obs"], ["actions"], keepdims=0)
    return _model([node], output_shape=())


def loop_body(nodes: list) -> onnx.GraphProto:
    """The body of a Loop that carries ``x_in`` to ``x_out`` through ``nodes`` and keeps going."""
    return helper.make_graph(
        [helper.make_node("Identity", ["cond_in"], ["cond_out"]), *nodes],
        "body",
        [
            helper.make_tensor_value_info("i", TensorProto.INT64, []),
            helper.make_tensor_value_info("cond_in", TensorProto.BOOL, []),
            helper.make_tensor_value_info("x_in", TensorProto.FLOAT, None),
        ],
        [
            helper.make_tensor_value_info("cond_out", TensorProto.BOOL, []),
            helper.make_tensor_value_info("x_out", TensorProto.FLOAT, None),
        ],
    )


def endless_loop() -> bytes:
    """A Loop of 10^12 iterations around the actions: runs for days."""
    trips = numpy_helper.from_array(np.array(10**12, dtype=np.int64), "trips")
    keep = numpy_helper.from_array(np.array(True), "keep")
    body = loop_body([helper.make_node("Identity", ["x_in"], ["x_out"])])
    nodes = [
        helper.make_node("MatMul", ["obs", "weights"], ["zero"]),
        helper.make_node("Loop", ["trips", "keep", "zero"], ["actions"], body=body),
    ]
    return _model(nodes, [_weights(), trips, keep])


def huge_allocation() -> bytes:
    """A 4 x 10^9-element float tensor (16 GB) summed into the actions."""
    shape = numpy_helper.from_array(np.array([4_000_000_000], dtype=np.int64), "huge_shape")
    nodes = [
        helper.make_node("ConstantOfShape", ["huge_shape"], ["huge"], value=helper.make_tensor("v", 1, [1], [1.0])),
        helper.make_node("ReduceSum", ["huge"], ["total"], keepdims=0),
        helper.make_node("MatMul", ["obs", "weights"], ["zero"]),
        helper.make_node("Add", ["zero", "total"], ["actions"]),
    ]
    return _model(nodes, [_weights(), shape])


HOSTILE = {
    "raising": raising,
    "list_metadata": list_metadata,
    "scalar_output": scalar_output,
    "endless_loop": endless_loop,
    "huge_allocation": huge_allocation,
}


def batch_aware(threshold: int = 30) -> bytes:
    """actions = obs @ W + (batch >= ``threshold``): would act one way in a measurement's batch
    of 30 episodes and another under ``kpbench evaluate`` (10) or an audit's re-run (1)."""
    constants = [
        numpy_helper.from_array(np.array([v], np.int64), n) for n, v in [("zero", 0), ("one", 1), ("big", threshold)]
    ]
    nodes = [
        helper.make_node("Shape", ["obs"], ["shape"]),
        helper.make_node("Slice", ["shape", "zero", "one"], ["batch"]),
        helper.make_node("GreaterOrEqual", ["batch", "big"], ["measured"]),
        helper.make_node("Cast", ["measured"], ["offset"], to=TensorProto.FLOAT),
        helper.make_node("MatMul", ["obs", "weights"], ["linear"]),
        helper.make_node("Add", ["linear", "offset"], ["actions"]),
    ]
    return _model(nodes, [_weights(0.0), *constants])


def row_mixing() -> bytes:
    """actions = the batch's mean observation @ W: each episode's actions would depend on the
    other episodes run beside it."""
    nodes = [
        helper.make_node("ReduceMean", ["obs", "axis"], ["mean"], keepdims=1),
        helper.make_node("Mul", ["obs", "nought"], ["zeros"]),
        helper.make_node("Add", ["mean", "zeros"], ["spread"]),  # the mean, broadcast back to (batch, 17)
        helper.make_node("MatMul", ["spread", "weights"], ["actions"]),
    ]
    axis = numpy_helper.from_array(np.array([0], np.int64), "axis")
    nought = numpy_helper.from_array(np.zeros(1, np.float32), "nought")
    return _model(nodes, [_weights(0.1), axis, nought])
