import json
import pickle

import numpy as np
import pytest
import torch
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from kpbench import software
from kpbench.cli import main
from kpbench.errors import KpbenchError
from kpbench.fileio import file_sha256, load_torch_state
from kpbench.rl import config
from kpbench.rl.policy import OnnxPolicy, exportable_actor
from kpbench.rl.train import train

from .conftest import TINY


def test_a_two_update_run_writes_config_curve_checkpoint_policy_and_result(tiny_run):
    out, result = tiny_run
    assert result["env_steps"] == 64 and result["task"]["id"] == "cheetah-joints-v0" and result["seed"] == 1
    assert [e["env_steps"] for e in result["evaluations"]] == [32, 64]
    assert len(result["final"]["returns"]) == 2 and 0 <= result["final"]["mean"] <= 1000
    assert json.loads((out / "result.json").read_text()) == json.loads(json.dumps(result))
    resolved = json.loads((out / "config.json").read_text())
    assert resolved["algorithm"]["learning_rate"] == 3e-4 and resolved["env"]["num_envs"] == 2
    header = (out / "returns.csv").read_text().splitlines()[0]
    assert header == "env_steps,train_return,eval_return_mean,eval_return_std"
    assert list((out / "rsl_rl").glob("events.out.tfevents.*")) and list((out / "rsl_rl").glob("model_*.pt"))
    assert load_torch_state(out / "checkpoint.pt", KpbenchError)["iterations"] == 2
    timing = result["timing"]
    assert timing["update_seconds"] > 0 and timing["env_steps_per_second"] > 0
    assert result["software"] == software.versions() and result["config"]["threads"] == {"update": 1, "rollout": 1}
    assert result["config"]["source"] == "baselines/cheetah-joints.toml"
    assert OnnxPolicy(out / "policy.onnx").metadata["software"]["mujoco"] == software.versions()["mujoco"]


class _Actor5:  # rsl-rl-lib 5.0.1-5.5.1
    def as_onnx(self, verbose):
        return ("5.x", verbose)


class _Actor6:  # rsl-rl-lib 5.5.2 and 6.x
    def as_onnx(self):
        return "6.x"


def test_the_export_takes_either_as_onnx_signature():
    assert exportable_actor(_Actor5()) == ("5.x", False) and exportable_actor(_Actor6()) == "6.x"


def test_the_onnx_policy_acts_as_the_torch_actor_does(tiny_run):
    out, _ = tiny_run
    policy = OnnxPolicy(out / "policy.onnx")
    assert policy.metadata["task"]["id"] == "cheetah-joints-v0" and policy.observation_dims == 17
    resolved = config.resolve("cheetah-joints")
    actor_cfg = {k: v for k, v in resolved["actor"].items() if k != "class_name"}
    observations = torch.from_numpy(np.random.default_rng(0).normal(0, 3, (32, 17)).astype(np.float32))
    obs = TensorDict({"policy": observations}, batch_size=[32])
    actor = MLPModel(obs, {"actor": ["policy"]}, "actor", 6, **actor_cfg)
    actor.load_state_dict(load_torch_state(out / "checkpoint.pt", KpbenchError)["actor_state_dict"])
    actor.eval()
    with torch.no_grad():
        expected = actor(obs).numpy()
    np.testing.assert_allclose(policy(observations.numpy()), expected, atol=1e-5)
    assert not np.allclose(expected, expected[0])  # the normalizer and MLP did something


def test_evaluate_is_deterministic_for_a_seed_and_writes_json(tiny_run, tmp_path, capsys):
    out, _ = tiny_run
    reports = []
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        path = tmp_path / f"{name}.json"
        args = ["evaluate", "cheetah-joints", "--policy", str(out / "policy.onnx"), "--episodes", "2"]
        assert main([*args, "--seed", str(seed), "--json", str(path)]) == 0
        reports.append(json.loads(path.read_text()))
    assert reports[0]["returns"] == reports[1]["returns"] != reports[2]["returns"]
    assert reports[0]["trained_on"] == "cheetah-joints-v0" and len(reports[0]["policy_sha256"]) == 64


def test_evaluate_refuses_a_policy_of_another_task_and_a_non_onnx_file(tiny_run, tmp_path, capsys):
    out, _ = tiny_run
    assert main(["evaluate", "cheetah-true-kp", "--policy", str(out / "policy.onnx"), "--episodes", "1"]) == 2
    message = "trained on cheetah-joints-v0 (cheetah, joints), not on cheetah's true-kp; evaluate it on cheetah-joints"
    assert message in capsys.readouterr().err
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    assert main(["evaluate", "cheetah-joints", "--policy", str(junk)]) == 2
    assert "not a readable ONNX policy" in capsys.readouterr().err


def test_an_interrupted_run_resumes_from_its_checkpoint(tiny_run, tmp_path):
    out, _ = tiny_run
    folder = tmp_path / "resumed"
    folder.mkdir()
    (folder / "checkpoint.pt").write_bytes((out / "checkpoint.pt").read_bytes())
    result = train("cheetah-joints", 96, 1, folder, overrides=TINY, progress=False)
    assert [e["env_steps"] for e in result["evaluations"]] == [32, 64, 96]  # two from before, one new
    first, timing = load_torch_state(out / "checkpoint.pt", KpbenchError), result["timing"]
    assert timing["parts"] == 2 and timing["seconds"] > first["seconds"] > 0  # both sittings timed
    assert timing["update_seconds"] > first["update_seconds"] > 0
    assert timing["env_steps_per_second"] == pytest.approx(96 / timing["seconds"], rel=0.01)


def test_a_longer_run_keeps_its_policy_at_each_shorter_budget_as_a_run_of_that_length_makes_it(tmp_path, monkeypatch):
    from kpbench.rl import train as training

    monkeypatch.setattr(training, "KEPT_POLICIES", {steps: f"policy-{steps}.onnx" for steps in (32, 64, 96)})
    long = train("cheetah-joints", 64, 1, tmp_path / "long", overrides=TINY, progress=False)
    short = train("cheetah-joints", 32, 1, tmp_path / "short", overrides=TINY, progress=False)
    assert [at["env_steps"] for at in long["policies_at"]] == [32] and "policies_at" not in short  # none at the end
    kept = tmp_path / "long" / long["policies_at"][0]["policy"]
    assert kept.name == "policy-32.onnx" and long["policies_at"][0]["policy_sha256"] == file_sha256(kept)
    observations = np.random.default_rng(0).normal(0, 3, (16, 17)).astype(np.float32)
    at_32, final = OnnxPolicy(kept), OnnxPolicy(tmp_path / "long" / "policy.onnx")
    assert at_32.metadata["env_steps"] == 32 and final.metadata["env_steps"] == 64
    np.testing.assert_array_equal(at_32(observations), OnnxPolicy(tmp_path / "short" / "policy.onnx")(observations))
    assert not np.array_equal(at_32(observations), final(observations))


class _Payload:
    def __reduce__(self):
        return (print, ("this ran",))


def test_a_checkpoint_holding_code_is_refused(tmp_path):
    (tmp_path / "checkpoint.pt").write_bytes(pickle.dumps({"iterations": _Payload()}))
    with pytest.raises(KpbenchError, match="refused or unreadable checkpoint"):
        train("cheetah-joints", 32, 0, tmp_path, overrides=TINY, progress=False)


def test_bad_arguments_fail_before_any_work(tmp_path):
    with pytest.raises(KpbenchError, match=r"outside 0\.\.999999"):
        train("cheetah-joints", 32, 10**6, tmp_path)
    assert main(["train", "cheetah-jionts", "--steps", "10", "--out", str(tmp_path)]) == 2


def test_a_run_on_a_textured_task_is_also_evaluated_on_its_held_out_twin(tmp_path):
    result = train("cheetah-joints-textured", 32, 0, tmp_path, overrides=TINY, progress=False)
    heldout = result["heldout"]
    assert heldout["task"] == "cheetah-joints-textured-heldout-v0" and len(heldout["returns"]) == 2
    # joints do not see the background: on held-out textures the policy acts exactly as on textured
    assert heldout["returns"] == result["final"]["returns"]
    assert "heldout" not in train("cheetah-joints", 32, 0, tmp_path / "black", overrides=TINY, progress=False)


def test_a_file_size_limit_during_training_is_one_line_naming_the_folder(tmp_path):
    """A full disk or ``ulimit -f`` hit anywhere in a run (rsl-rl's own logs included) ends with
    one line naming the run folder and the space needed, and exit status 2."""
    import subprocess
    import sys

    overrides = " ".join(f"--set {group}.{k}={v}" for group, values in TINY.items() for k, v in values.items())
    run = tmp_path / "run"
    command = f"ulimit -f 100; {sys.executable} -m kpbench.cli train cheetah-joints --steps 64 --out {run} {overrides}"
    done = subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=600)
    lines = [line for line in done.stderr.splitlines() if "error" in line.lower()]
    assert done.returncode == 2, done.stderr[-2000:]
    assert len(lines) == 1 and str(run) in lines[0] and "file size limit" in lines[0]
    assert "Traceback" not in done.stderr
