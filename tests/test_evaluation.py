"""The torch-free evaluation layer: the ONNX policy runner and what it refuses, the episode loop
on a list of seeds, and the seed plan."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

import kpbench
from kpbench import evaluation
from kpbench.evaluation import OnnxPolicy, PolicyError
from tests.scoring import onnx_models
from tests.scoring.onnx_models import loop_body

REPOSITORY = Path(__file__).resolve().parents[1]
OBSERVATIONS, ACTIONS = 17, 6  # cheetah-joints


def _model(nodes, initializers=(), opsets=(("", 18),), functions=()) -> onnx.ModelProto:
    graph = helper.make_graph(
        nodes,
        "policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", OBSERVATIONS])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["batch", ACTIONS])],
        list(initializers),
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid(d, v) for d, v in opsets])
    model.ir_version = 8
    model.functions.extend(functions)
    return model


def _weights(name="weights"):
    return numpy_helper.from_array(np.full((OBSERVATIONS, ACTIONS), 0.1, dtype=np.float32), name)


def _external(tensor: TensorProto, location="request.json") -> TensorProto:
    """``tensor`` with its data moved to a file named ``location`` (as onnx's external data writes it)."""
    tensor.ClearField("raw_data")
    tensor.ClearField("float_data")
    tensor.data_location = TensorProto.EXTERNAL
    entry = tensor.external_data.add()
    entry.key, entry.value = "location", location
    return tensor


def linear() -> onnx.ModelProto:
    return _model([helper.make_node("MatMul", ["obs", "weights"], ["actions"])], [_weights()])


def test_importing_the_evaluation_layer_needs_no_torch():
    code = (
        "import sys, kpbench.evaluation\n"
        "heavy = sorted(m for m in ('torch', 'onnx', 'rsl_rl', 'kpbench.rl') if m in sys.modules)\n"
        "print(heavy)\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.strip() == "[]", run.stdout + run.stderr[-2000:]


def test_a_policy_runs_from_bytes_and_checks_its_task():
    policy = OnnxPolicy(linear().SerializeToString())
    assert policy.path is None and policy.observation_dims == OBSERVATIONS
    np.testing.assert_allclose(policy(np.ones((2, OBSERVATIONS))), np.full((2, ACTIONS), 1.7), rtol=1e-6)
    with pytest.raises(PolicyError, match=r"policy: takes 17-dim observations .* walker-joints-v0 gives 18"):
        policy.check_task("walker-joints-v0", 18)


@pytest.mark.parametrize(
    ("task", "refused"),
    [
        ("walker-joints-v0", True),  # another robot, though its 17 joint values fit
        ("cheetah-true-kp-v0", True),  # another observation
        ("cheetah-joints-textured-heldout-v0", False),  # another background: the generalization track
        ("cheetah-joints-v0", False),
    ],
)
def test_a_policy_trained_on_another_robot_or_observation_is_refused_however_well_it_fits(task, refused):
    model = linear()
    helper.set_model_props(model, {"kpbench": '{"task": {"id": "cheetah-joints-v0"}}'})
    policy = OnnxPolicy(model.SerializeToString(), name="p.onnx")
    if refused:
        with pytest.raises(PolicyError, match=r"p.onnx: trained on cheetah-joints-v0 .*evaluate it on cheetah-joints"):
            policy.check_task(task, OBSERVATIONS)
    else:
        policy.check_task(task, OBSERVATIONS)


def _loop_with(body_nodes, initializers=()) -> onnx.ModelProto:
    """A model whose actions pass through a Loop whose body holds ``body_nodes`` (a subgraph)."""
    body = loop_body(body_nodes)
    trips = numpy_helper.from_array(np.array(1, dtype=np.int64), "trips")
    keep = numpy_helper.from_array(np.array(True), "keep")
    nodes = [
        helper.make_node("MatMul", ["obs", "weights"], ["product"]),
        helper.make_node("Loop", ["trips", "keep", "product"], ["actions"], body=body),
    ]
    return _model(nodes, [_weights(), trips, keep, *initializers])


def _constant(name: str, tensor: TensorProto):
    return helper.make_node("Constant", [], [name], value=tensor)


REFUSED = {
    "an external initializer": (
        lambda: _model([helper.make_node("MatMul", ["obs", "weights"], ["actions"])], [_external(_weights())]),
        "initializer tensor 'weights' keeps its data in an external file",
    ),
    "an external constant in a subgraph": (
        lambda: _loop_with(
            [
                _constant("zero", _external(numpy_helper.from_array(np.zeros(1, np.float32), "c"))),
                helper.make_node("Add", ["x_in", "zero"], ["x_out"]),
            ]
        ),
        "attribute tensor 'c' keeps its data in an external file",
    ),
    "a node of another domain in a subgraph": (
        lambda: _loop_with([helper.make_node("FusedGemm", ["x_in"], ["x_out"], domain="com.microsoft")]),
        "node FusedGemm uses operator domain 'com.microsoft'",
    ),
    "the ai.onnx.ml opset": (
        lambda: _model(
            [helper.make_node("MatMul", ["obs", "weights"], ["actions"])], [_weights()], (("", 18), ("ai.onnx.ml", 3))
        ),
        "its opset_import uses operator domain 'ai.onnx.ml'",
    ),
    "a model-local function": (
        lambda: _model(
            [helper.make_node("MatMul", ["obs", "weights"], ["actions"])],
            [_weights()],
            functions=[helper.make_function("mine", "f", ["x"], ["y"], [helper.make_node("Relu", ["x"], ["y"])], [])],
        ),
        "model-local functions are refused",
    ),
}


@pytest.mark.parametrize("case", REFUSED)
def test_a_model_onnxruntime_could_be_made_to_read_files_with_is_refused_in_one_line(case, tmp_path, monkeypatch):
    build, message = REFUSED[case]
    model = build().SerializeToString()
    # beside a file it names: today onnxruntime would read request.json into the weights
    (tmp_path / "request.json").write_bytes(np.zeros(OBSERVATIONS * ACTIONS, np.float32).tobytes())
    (tmp_path / "policy.onnx").write_bytes(model)
    monkeypatch.chdir(tmp_path)
    for source in (model, tmp_path / "policy.onnx"):
        with pytest.raises(PolicyError) as refused:
            OnnxPolicy(source)
        assert message in str(refused.value) and "\n" not in str(refused.value)


def test_bytes_that_are_not_onnx_are_refused_in_one_line():
    for data in (b"", b"\xff\xff\xff", b"not a model at all"):
        with pytest.raises(PolicyError, match=r"^policy: ") as refused:
            OnnxPolicy(data)
        assert "\n" not in str(refused.value)


def test_every_reference_policy_passes_the_checks():
    found = sorted((REPOSITORY / "baselines" / "policies").glob("*.onnx"))
    assert found
    for path in found:
        evaluation.check_model(path.read_bytes())


def test_episodes_follow_the_seeds_given_in_order():
    policy = OnnxPolicy(linear().SerializeToString())
    envs = kpbench.make_vec("cheetah-joints", 3)
    try:
        returns = evaluation.run_episodes(envs, policy, [7, 2, 7])
        again = evaluation.run_episodes(envs, policy, 2)  # an int: 2, 3, 4 as Gymnasium's reset
    finally:
        envs.close()
    assert returns[0] == returns[2] != returns[1] and again[0] == returns[1]
    measured, task = evaluation.measure("cheetah-joints", policy, [2, 7])
    np.testing.assert_array_equal(measured, returns[[1, 0]])
    assert task.id == "cheetah-joints-v0"


def test_measurement_seeds_are_drawn_fresh_from_the_os_above_every_other_seed():
    drawn = evaluation.draw_seeds(200)
    assert len(set(drawn)) == 200 and all(2**31 <= s < 2**32 for s in drawn)
    assert set(drawn).isdisjoint(evaluation.draw_seeds(200))  # 2^-24 odds of a shared one
    training_or_evaluation = evaluation.EVALUATION_SEED + 10**9  # what kpbench trains and evaluates on
    assert evaluation.MEASUREMENT_SEEDS.start > training_or_evaluation
    for bad in (0, -1, 2.5, True):
        with pytest.raises(kpbench.errors.InvalidArgumentError, match="draw_seeds needs a whole number"):
            evaluation.draw_seeds(bad)


@pytest.mark.parametrize("model", ["batch_aware", "row_mixing"])
def test_a_policy_sees_one_observation_at_a_time_whatever_the_batch(model):
    # by its batch a policy could tell a measurement (30 episodes at once) from kpbench evaluate
    # (10) or an audit (1), and make one episode's actions depend on the others'
    policy = OnnxPolicy(getattr(onnx_models, model)())
    observations = np.random.default_rng(0).normal(size=(30, 17)).astype(np.float32)
    alone = np.concatenate([policy(observations[i : i + 1]) for i in range(30)])
    assert np.array_equal(policy(observations), alone) and np.array_equal(policy(observations[:10]), alone[:10])


def test_a_policy_with_a_fixed_batch_is_refused_as_it_loads():
    model = onnx.load_from_string(onnx_models.linear(0.1))
    model.graph.input[0].type.tensor_type.shape.dim[0].dim_value = 10  # exported for exactly 10 episodes
    with pytest.raises(PolicyError, match=r"its input has a fixed batch of 10; .* dynamic batch axis"):
        OnnxPolicy(model.SerializeToString())
    assert OnnxPolicy(onnx_models.linear(0.1))(np.zeros((0, 17), np.float32)).shape == (0, 6)
