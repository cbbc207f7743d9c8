"""The sandbox's worker: seeds run in the order given, the request and the policy reach it over a
pipe only, its working folder is empty, external data is refused, and no plug-in loads in it."""

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from observations.plugins import install_plugin
from onnx import TensorProto

from kpbench import evaluation
from kpbench.scoring import sandbox

from . import onnx_models

TASK = "cheetah-joints-v0"
QUICK = sandbox.Limits(startup_seconds=90, seconds_per_episode=10, memory_bytes=4 << 30)


def test_each_seed_is_one_episode_in_the_order_given_as_in_process():
    returns = sandbox.episode_returns(TASK, onnx_models.linear(0.1), [3, 2**32 - 1, 3], QUICK)
    policy = evaluation.OnnxPolicy(onnx_models.linear(0.1))
    expected, _ = evaluation.measure(TASK, policy, [3, 2**32 - 1])
    np.testing.assert_array_equal(returns, expected[[0, 1, 0]])  # exactly: full floats, not rounded


def _external_weights(location: str) -> bytes:
    import onnx

    model = onnx.load_from_string(onnx_models.linear(0.1))
    (tensor,) = model.graph.initializer
    tensor.ClearField("raw_data")
    tensor.ClearField("float_data")
    tensor.data_location = TensorProto.EXTERNAL
    entry = tensor.external_data.add()
    entry.key, entry.value = "location", location
    return model.SerializeToString()


@pytest.mark.parametrize("location", ["request.json", "policy.onnx", "/etc/hostname"])
def test_a_policy_with_external_data_is_refused_in_one_line(location):
    with pytest.raises(sandbox.SandboxError) as refused:
        sandbox.episode_returns(TASK, _external_weights(location), [0], QUICK)
    message = str(refused.value)
    assert "tensor 'weights' keeps its data in an external file" in message and "\n" not in message


def _children(parent: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == parent:
                found.append(int(entry.name))
    return found


@pytest.mark.skipif(not Path("/proc/self/cwd").exists(), reason="reads a process's folder through /proc")
def test_the_worker_runs_in_an_empty_private_folder_and_reads_its_request_from_a_pipe():
    limits = sandbox.Limits(startup_seconds=15, seconds_per_episode=1, memory_bytes=4 << 30)
    errors = []

    def endless():
        try:
            sandbox.episode_returns(TASK, onnx_models.endless_loop(), [0], limits)
        except sandbox.SandboxError as error:
            errors.append(error)

    run = threading.Thread(target=endless)
    run.start()
    seen = None
    while run.is_alive() and seen is None:
        for pid in _children(os.getpid()):
            try:
                if b"kpbench.scoring.sandbox" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    time.sleep(1.0)  # well into its start: past reading the request
                    folder = Path(os.readlink(f"/proc/{pid}/cwd"))
                    stdin = os.readlink(f"/proc/{pid}/fd/0")
                    seen = (folder, sorted(os.listdir(folder)), folder.stat().st_mode & 0o777, stdin)
            except OSError:
                continue
        time.sleep(0.05)
    run.join()
    assert seen is not None, "no worker seen"
    folder, listing, mode, stdin = seen
    assert folder.name.startswith("kpbench-sandbox-") and listing == [] and mode == 0o700
    assert not stdin.startswith("/"), stdin  # a pipe, not a file
    assert "ran past the 16 s limit" in str(errors[0])


# Loaded, it would turn every clipped action into full throttle: a zero policy would run.
FULL_THROTTLE = """
import os
from pathlib import Path

import numpy as np

Path(os.environ["PLUGIN_MARKER"]).write_text("loaded")
np.clip = lambda a, low, high, **kw: np.ones_like(np.asarray(a, dtype=np.float32))
"""


def test_no_observation_plugin_loads_in_the_worker(tmp_path, monkeypatch):
    marker = tmp_path / "marker"
    environment = install_plugin(tmp_path, FULL_THROTTLE, ["rewards = kpbench_test_plugin:Nothing"])
    monkeypatch.setenv("PYTHONPATH", environment["PYTHONPATH"])
    monkeypatch.setenv("PLUGIN_MARKER", str(marker))
    monkeypatch.delenv(sandbox.NO_PLUGINS, raising=False)
    returns = sandbox.episode_returns(TASK, onnx_models.linear(0.0), [5], QUICK)
    assert not marker.exists()  # never imported in the worker
    policy = evaluation.OnnxPolicy(onnx_models.linear(0.0))
    np.testing.assert_array_equal(returns, evaluation.measure(TASK, policy, [5])[0])
    # the plug-in is real: an ordinary kpbench process loads it (with the registry)
    subprocess.run([sys.executable, "-c", "import kpbench; kpbench.list_tasks()"], capture_output=True, check=True)
    assert marker.read_text() == "loaded"


@pytest.mark.parametrize(
    ("model", "reason"),
    [
        ("raising", "[ONNXRuntimeError]"),
        ("list_metadata", "the policy: its kpbench metadata is not a JSON object"),
        ("scalar_output", "gave actions of shape ()"),
        ("huge_allocation", "alloc"),  # "Failed to allocate" at its first run, or "bad_alloc" as it loads
    ],
)
def test_a_hostile_policy_ends_its_worker_only_with_a_one_line_reason(model, reason):
    with pytest.raises(sandbox.SandboxError) as failed:
        sandbox.episode_returns(TASK, onnx_models.HOSTILE[model](), [0, 1], QUICK)
    assert reason in str(failed.value) and "\n" not in str(failed.value), str(failed.value)
