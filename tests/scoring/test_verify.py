import json

import numpy as np
import torch
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from kpbench.rl.evaluate import evaluate_onnx
from kpbench.rl.policy import export_onnx
from kpbench.scoring import board, verify

from .conftest import submission

EPISODES = 2


def _policy(path):
    torch.manual_seed(0)
    obs = TensorDict({"policy": torch.zeros(1, 17)}, batch_size=[1])
    actor = MLPModel(obs, {"actor": ["policy"]}, "actor", 6, hidden_dims=[32], activation="relu")
    return export_onnx(actor, path, {"task": {"id": "cheetah-joints-v0"}})


def test_a_tampered_claim_is_not_verified_and_an_honest_one_is(write, tmp_path):
    policy = _policy(tmp_path / "submissions" / "policy.onnx")
    reached = evaluate_onnx("cheetah-joints", str(policy), EPISODES, verify.VERIFY_SEED)["mean"]

    def claims(returns):
        data = submission("X", {"cheetah-joints-v0": returns})
        for entry in data["results"]["cheetah-joints-v0"]["seeds"]:
            entry["policy"] = "policy.onnx"
        return data

    honest = write("honest.json", claims([reached] * 3))
    tampered = write("tampered.json", claims([reached, reached + 400, reached]))
    without = write("without.json", submission("Y", {"cheetah-joints-v0": [1.0, 2.0, 3.0]}))
    accepted, _ = board.load([honest, tampered, without])
    cache = verify.verify(accepted, tmp_path, EPISODES, log=lambda line: None)
    status = {s.path.name: verify.statuses(cache)[s.sha256]["cheetah-joints-v0"] for s in accepted}
    assert status["honest.json"] == "verified"
    assert status["tampered.json"].startswith("failed: seed 1 claims") and "re-evaluated" in status["tampered.json"]
    assert status["without.json"] == "no policies"
    scored = board.score(accepted, verify.statuses(cache), reps=50)
    marks = {e.submission.path.name: e.all_verified for entries in scored.values() for e in entries}
    assert marks == {"honest.json": True, "tampered.json": False, "without.json": False}
    # the cache keeps the marks of unchanged files, and forgets an edited one
    saved = json.loads((tmp_path / verify.VERIFICATION_FILE).read_text())
    assert set(saved) == {s.sha256 for s in accepted}
    honest.write_text(honest.read_text().replace('"X"', '"X2"'))
    (edited,), _ = board.load([honest])
    assert edited.sha256 not in verify.statuses(verify.load_cache(tmp_path))
    verify.verify([edited], tmp_path, EPISODES, log=lambda line: None)
    files = [entry["file"] for entry in verify.load_cache(tmp_path).values()]
    assert sorted(files) == ["honest.json", "tampered.json", "without.json"]  # the stale marks are gone
    assert np.isfinite(reached)


def test_a_missing_policy_file_fails_verification_with_its_reason(write, tmp_path):
    data = submission("Z", {"cheetah-joints-v0": [1.0, 2.0, 3.0]})
    for entry in data["results"]["cheetah-joints-v0"]["seeds"]:
        entry["policy"] = "nowhere.onnx"
    (loaded,), _ = board.load([write("z.json", data)])
    status, _ = verify.verify_result(loaded, "cheetah-joints-v0", EPISODES)
    assert status.startswith("failed: seed 0: ") and "no such policy file" in status


def test_the_tolerance_is_50_or_three_standard_errors_of_the_difference():
    assert verify.tolerance(10.0, 10) == 50.0
    assert abs(verify.tolerance(300.0, 10) - 3 * 300 * (2 / 10) ** 0.5) < 1e-9
