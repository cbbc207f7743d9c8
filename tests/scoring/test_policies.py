import hashlib
import json
import os
from pathlib import Path

import pytest

from kpbench.cli import main
from kpbench.scoring import board, measurement, policies

from . import onnx_models
from .conftest import constant_record, submission
from .onnx_models import ship

TASK = "cheetah-joints-v0"
REPOSITORY = Path(__file__).resolve().parents[2]


def _naming(policy: str, method="M", returns=(1.0, 2.0, 3.0)) -> dict:
    """Seed 0 names ``policy``; the others files of their own (each seed ships its own)."""
    data = submission(method, {TASK: list(returns)})
    for entry in data["results"][TASK]["seeds"]:
        entry["policy"] = policy if entry["seed"] == 0 else f"seed-{entry['seed']}.onnx"
    return data


@pytest.fixture
def elsewhere(tmp_path):
    """A valid policy outside the submissions' folder."""
    path = tmp_path / "elsewhere" / "policy.onnx"
    path.parent.mkdir()
    path.write_bytes(onnx_models.linear())
    return path


@pytest.mark.parametrize("how", ["absolute", "parent", "symlinked file", "symlinked folder"])
def test_a_policy_outside_the_submission_s_folder_is_refused_before_it_runs(write, tmp_path, elsewhere, how):
    folder = tmp_path / "submissions"
    folder.mkdir()
    if how == "symlinked file":
        os.symlink(elsewhere, folder / "policy.onnx")
    elif how == "symlinked folder":
        os.symlink(elsewhere.parent, folder / "policies")
    policy = {
        "absolute": str(elsewhere),
        "parent": "../elsewhere/policy.onnx",
        "symlinked file": "policy.onnx",
        "symlinked folder": "policies/policy.onnx",
    }[how]
    # the claims are what the policy reaches (it stands still): only the path is wrong
    (loaded,), _ = board.load([write("m.json", _naming(policy, returns=[0.0] * 3))])
    reason = board.measured(loaded, TASK, measurement.Records({}, {}))
    expected = "absolute policy path" if how == "absolute" else "symlink" if "symlinked" in how else "outside"
    assert reason.startswith("seed 0: ") and expected in reason, reason
    assert not loaded.measurements_needed()  # nothing of it is ever run


def test_a_policy_must_be_a_regular_file_of_at_most_the_size_limit(write, tmp_path, monkeypatch):
    ship(tmp_path, "policy.onnx", onnx_models.linear())
    (tmp_path / "submissions" / "folder.onnx").mkdir()
    path = write("m.json", _naming("policy.onnx"))
    assert policies.read_policy(path, "policy.onnx", False) == onnx_models.linear()
    with pytest.raises(policies.PolicyPathError, match="not a regular file"):
        policies.read_policy(path, "folder.onnx", False)
    monkeypatch.setattr(policies, "MAX_POLICY_BYTES", 100)
    with pytest.raises(policies.PolicyPathError, match="larger than the 100-byte limit"):
        policies.read_policy(path, "policy.onnx", False)


def test_only_a_reference_submission_may_name_kpbench_s_reference_policies(write, tmp_path, monkeypatch):
    references = tmp_path / "baselines" / "policies"
    references.mkdir(parents=True)
    (references / "ppo.onnx").write_bytes(onnx_models.linear())
    monkeypatch.setattr(policies, "REFERENCE_POLICIES", references)
    path = write("m.json", _naming("../baselines/policies/ppo.onnx"))
    assert policies.allowed_policy_roots(path, True) == [path.parent.resolve(), references.resolve()]
    assert policies.read_policy(path, "../baselines/policies/ppo.onnx", True) == onnx_models.linear()
    with pytest.raises(policies.PolicyPathError, match="outside the submission's folder; put the policy beside"):
        policies.read_policy(path, "../baselines/policies/ppo.onnx", False)


def test_the_committed_reference_submission_s_policies_resolve_inside_baselines_policies():
    path = REPOSITORY / "leaderboard" / "submissions" / "kpbench-ppo.json"
    results = json.loads(path.read_text())["results"]
    for result in results.values():
        for entry in result["seeds"]:
            resolved = policies.resolve_policy(path, entry["policy"], True)
            assert resolved.is_relative_to(policies.REFERENCE_POLICIES) and resolved.is_file()


def _ranked(tmp_path) -> list[str]:
    """Scores ``tmp_path``/submissions with the measurements in ``tmp_path``; the ranked methods."""
    arguments = ["score", "--reps", "20", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]
    assert main(arguments) == 0
    readme = (tmp_path / "README.md").read_text()
    return [line.split("|")[2].strip() for line in readme.splitlines() if line.startswith(("| 1 |", "| 2 |"))]


def test_a_hand_written_record_ranks_no_result_without_policies(write, tmp_path):
    write("bare.json", submission("Bare", {TASK: [1.0, 2.0, 3.0]}))
    digest = hashlib.sha256(b"anything").hexdigest()
    records = measurement.Records({measurement.key(TASK, digest): constant_record(TASK, digest, 900.0)}, {})
    records.save(tmp_path)
    assert _ranked(tmp_path) == []


def test_a_measurement_holds_only_while_the_policy_is_the_one_measured(measured, tmp_path):
    measured("shipped.json", submission("Shipped", {TASK: [1.0, 2.0, 3.0]}))
    assert _ranked(tmp_path) == ["Shipped"]
    policy = tmp_path / "submissions" / f"shipped-{TASK}-1.onnx"
    policy.write_bytes(onnx_models.linear(0.5))  # swapped after it was measured
    assert _ranked(tmp_path) == []
    assert "seed 1: not measured yet" in (tmp_path / "README.md").read_text()
    policy.unlink()
    assert _ranked(tmp_path) == []
    assert "seed 1: shipped-cheetah-joints-v0-1.onnx: no such policy file" in (tmp_path / "README.md").read_text()
