import hashlib
import json
import os
from pathlib import Path

import pytest

from kpbench.cli import main
from kpbench.scoring import board, policies, verify

from . import onnx_models
from .conftest import submission
from .onnx_models import ship

TASK = "cheetah-joints-v0"
REPOSITORY = Path(__file__).resolve().parents[2]


def _naming(policy: str, method="M", returns=(1.0, 2.0, 3.0)) -> dict:
    data = submission(method, {TASK: list(returns)})
    for entry in data["results"][TASK]["seeds"]:
        entry["policy"] = policy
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
    status, details = verify.verify_result(loaded, TASK, 2)
    expected = "absolute policy path" if how == "absolute" else "symlink" if "symlinked" in how else "outside"
    assert status.startswith("failed: seed 0: ") and expected in status, status
    assert "reevaluated" not in details[0]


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


def _marks(readme: str) -> dict[str, str]:
    """method -> the verified column of its row in a board's README."""
    rows = [line.split("|") for line in readme.splitlines() if line.startswith("| 1 |") or line.startswith("| 2 |")]
    return {cells[2].strip(): cells[-2].strip() for cells in rows}


def _score(tmp_path) -> dict[str, str]:
    """Scores ``tmp_path``/submissions with the marks in ``tmp_path``; method -> its mark."""
    arguments = ["score", "--reps", "20", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]
    assert main(arguments) == 0
    return _marks((tmp_path / "README.md").read_text())


def _mark(path, details=None) -> dict:
    """A "verified" entry of verification.json for the submission at ``path``, as if written by hand."""
    (loaded,), _ = board.load([path])
    record = {"status": "verified"} | ({"details": details} if details is not None else {})
    return {loaded.sha256: {"file": path.name, "results": {TASK: record}}}


def test_a_hand_written_mark_gives_no_check_to_a_result_without_policies(write, tmp_path):
    bare = write("bare.json", submission("Bare", {TASK: [1.0, 2.0, 3.0]}))
    (tmp_path / verify.VERIFICATION_FILE).write_text(json.dumps(_mark(bare)))
    assert _score(tmp_path) == {"Bare": "-"}


def test_a_mark_holds_only_while_every_policy_is_the_one_re_run(write, tmp_path):
    policy = ship(tmp_path, "policy.onnx", onnx_models.linear())
    shipped = write("shipped.json", _naming("policy.onnx", "Shipped"))
    digest = hashlib.sha256(policy.read_bytes()).hexdigest()
    details = [{"seed": seed, "policy_sha256": digest} for seed in range(3)]
    (tmp_path / verify.VERIFICATION_FILE).write_text(json.dumps(_mark(shipped, details)))
    assert _score(tmp_path) == {"Shipped": "✓"}
    policy.write_bytes(onnx_models.linear(0.5))  # swapped after verification
    assert _score(tmp_path) == {"Shipped": "-"}
    policy.unlink()
    assert _score(tmp_path) == {"Shipped": "-"}
    # a mark recorded without the policies' digests (before they were bound) is not shown either
    (tmp_path / verify.VERIFICATION_FILE).write_text(json.dumps(_mark(shipped)))
    ship(tmp_path, "policy.onnx", onnx_models.linear())
    assert _score(tmp_path) == {"Shipped": "-"}
