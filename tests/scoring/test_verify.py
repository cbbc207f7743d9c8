import json
from pathlib import Path

import pytest

from kpbench.rl.evaluate import evaluate_onnx
from kpbench.scoring import board, sandbox, verify

from . import onnx_models
from .conftest import submission
from .onnx_models import ship

REPOSITORY = Path(__file__).resolve().parents[2]
EPISODES = 2
TASK = "cheetah-joints-v0"
# generous on time (a worker starts in about 5 s on a busy machine), tight on memory
QUICK = sandbox.Limits(startup_seconds=90, seconds_per_episode=10, memory_bytes=4 << 30)


def _quiet(line):
    pass


def _with_policies(method, returns, policy="policy.onnx", **extra):
    data = submission(method, {TASK: returns}, **extra)
    for entry in data["results"][TASK]["seeds"]:
        entry["policy"] = policy
    return data


@pytest.fixture(scope="module")
def reached(tmp_path_factory):
    """The mean return of ``onnx_models.linear(0.1)`` on the held-out seeds (run in-process)."""
    path = tmp_path_factory.mktemp("reached") / "policy.onnx"
    path.write_bytes(onnx_models.linear(0.1))
    return evaluate_onnx(TASK, str(path), EPISODES, verify.VERIFY_SEED)["mean"]


def test_each_result_is_verified_on_its_own_and_only_an_honest_one_is_marked(write, tmp_path, reached):
    ship(tmp_path, "policy.onnx", onnx_models.linear(0.1))
    ship(tmp_path, "raising.onnx", onnx_models.raising())
    broken = write("broken.json", _with_policies("B", [1.0, 2.0, 3.0], "raising.onnx"))
    honest = write("honest.json", _with_policies("X", [reached] * 3))
    tampered = write("tampered.json", _with_policies("X", [reached, reached + 400, reached]))
    without = write("without.json", submission("Y", {TASK: [1.0, 2.0, 3.0]}))
    accepted, _ = board.load([broken, honest, tampered, without])
    cache = verify.verify(accepted, tmp_path, EPISODES, log=_quiet, limits=QUICK)
    status = {s.path.name: verify.statuses(cache, accepted)[s.sha256][TASK] for s in accepted}
    # a policy that breaks onnxruntime costs only its own result
    assert (
        status["broken.json"].startswith("failed: seed 0: Fail: [ONNXRuntimeError]")
        and "Reshape" in status["broken.json"]
    )
    assert status["honest.json"] == "verified"
    assert status["tampered.json"].startswith("failed: seed 1 claims") and "re-evaluated" in status["tampered.json"]
    assert status["without.json"] == "no policies"
    scored = board.score(accepted, verify.statuses(cache, accepted), reps=50)
    marks = {e.submission.path.name: e.all_verified for entries in scored.values() for e in entries}
    assert marks == {"broken.json": False, "honest.json": True, "tampered.json": False, "without.json": False}
    # the cache keeps the marks of unchanged files, and forgets an edited one
    saved = json.loads((tmp_path / verify.VERIFICATION_FILE).read_text())
    assert set(saved) == {s.sha256 for s in accepted}
    without.write_text(without.read_text().replace('"Y"', '"Y2"'))
    (edited,), _ = board.load([without])
    assert edited.sha256 not in verify.statuses(verify.load_cache(tmp_path), [edited])
    verify.verify([edited], tmp_path, EPISODES, log=_quiet, limits=QUICK)
    files = [entry["file"] for entry in verify.load_cache(tmp_path).values()]
    assert sorted(files) == ["broken.json", "honest.json", "tampered.json", "without.json"]  # stale marks gone


@pytest.mark.slow
def test_a_claim_of_880_on_walker_joints_seed_4_s_policy_is_refused(write, tmp_path):
    # the reference policy falls in about half its episodes: 10 re-run episodes averaged 442, and
    # the old tolerance (3 x 329 x sqrt(2 / 10) = 441) took the claim
    ship(tmp_path, "policy.onnx", (REPOSITORY / "baselines/policies/walker-joints-v0-seed4.onnx").read_bytes())
    data = submission("W", {"walker-joints-v0": [880.0] * 3})
    for entry in data["results"]["walker-joints-v0"]["seeds"]:
        entry["policy"] = "policy.onnx"
    (loaded,), _ = board.load([write("w.json", data)])
    status, details = verify.verify_result(loaded, "walker-joints-v0", 10, QUICK)
    assert status.startswith("failed: seed 0 claims 880.0"), status
    assert details[0]["episodes"] == 50 and details[0]["tolerance"] <= 300 < 880 - details[0]["reevaluated"]


def test_a_missing_policy_file_fails_verification_with_its_reason(write):
    (loaded,), _ = board.load([write("z.json", _with_policies("Z", [1.0, 2.0, 3.0], "nowhere.onnx"))])
    status, _ = verify.verify_result(loaded, TASK, EPISODES)
    assert status.startswith("failed: seed 0: ") and "no such policy file" in status


@pytest.mark.slow
@pytest.mark.parametrize(
    ("model", "reason"),
    [
        ("list_metadata", "kpbench metadata is not a JSON object"),
        ("scalar_output", "gave actions of shape ()"),
        ("huge_allocation", "allocate"),
    ],
)
def test_a_hostile_policy_fails_its_result_with_the_reason(write, tmp_path, model, reason):
    ship(tmp_path, "policy.onnx", onnx_models.HOSTILE[model]())
    (loaded,), _ = board.load([write("h.json", _with_policies("H", [1.0, 2.0, 3.0]))])
    status, details = verify.verify_result(loaded, TASK, EPISODES, QUICK)
    assert status.startswith("failed: seed 0: ") and reason in status, status
    assert "\n" not in status and len(details) == 1  # one line; the other seeds were not run


@pytest.mark.slow
def test_a_policy_that_never_finishes_is_stopped_at_the_time_limit(write, tmp_path):
    ship(tmp_path, "policy.onnx", onnx_models.endless_loop())
    (loaded,), _ = board.load([write("h.json", _with_policies("H", [1.0, 2.0, 3.0]))])
    limits = sandbox.Limits(startup_seconds=10, seconds_per_episode=1, memory_bytes=4 << 30)
    status, _ = verify.verify_result(loaded, TASK, EPISODES, limits)
    assert status == f"failed: seed 0: the policy ran past the 12 s limit for {EPISODES} episodes"


def test_each_finished_result_is_kept_when_verification_is_interrupted(write, tmp_path):
    ship(tmp_path, "policy.onnx", onnx_models.raising())
    first = write("a.json", _with_policies("A", [1.0, 2.0, 3.0]))
    second = write("b.json", _with_policies("B", [1.0, 2.0, 3.0]))
    accepted, _ = board.load([first, second])

    def interrupt(line):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        verify.verify(accepted, tmp_path, EPISODES, log=interrupt, limits=QUICK)
    saved = verify.load_cache(tmp_path)
    assert list(saved) == [accepted[0].sha256] and saved[accepted[0].sha256]["results"][TASK]["status"].startswith(
        "failed: seed 0: "
    )


def test_an_unchanged_result_keeps_its_mark_when_its_file_changes_and_a_changed_one_is_re_run(write, tmp_path, reached):
    ship(tmp_path, "policy.onnx", onnx_models.linear(0.1))
    data = _with_policies("X", [reached] * 3)
    path = write("x.json", data)
    (first,), _ = board.load([path])
    assert verify.statuses(verify.verify([first], tmp_path, EPISODES, log=_quiet, limits=QUICK), [first])[
        first.sha256
    ] == {TASK: "verified"}
    # the file gains a result; no re-run can finish in 0 s, so only a result that kept its mark
    # without a re-run can still be verified
    data["results"]["walker-joints-v0"] = json.loads(json.dumps(data["results"][TASK]))
    path.write_text(json.dumps(data))
    (edited,), _ = board.load([path])
    none = sandbox.Limits(startup_seconds=0, seconds_per_episode=0, memory_bytes=4 << 30)
    lines = []
    cache = verify.verify([edited], tmp_path, EPISODES, log=lines.append, limits=none)
    status = verify.statuses(cache, [edited])[edited.sha256]
    assert status[TASK] == "verified" and cache[edited.sha256]["results"][TASK]["reused_from"] == first.sha256
    assert status["walker-joints-v0"].startswith("failed: seed 0: the policy ran past the 0 s limit")
    assert lines == [
        f"verify x.json {TASK}: verified (unchanged since it was re-run)",
        f"verify x.json walker-joints-v0: {status['walker-joints-v0']}",
    ]
    assert [entry["file"] for entry in verify.load_cache(tmp_path).values()] == ["x.json"]
    # a changed claim, policy file or rule, or reuse=False, re-runs the result
    data["results"][TASK]["seeds"][1]["return"] += 1.0
    path.write_text(json.dumps(data))
    (claimed,), _ = board.load([path])
    assert verify.reusable(cache, claimed, TASK, verify.rule_constants(EPISODES)) is None
    ship(tmp_path, "policy.onnx", onnx_models.linear(0.2))
    assert verify.reusable(cache, edited, TASK, verify.rule_constants(EPISODES)) is None
    ship(tmp_path, "policy.onnx", onnx_models.linear(0.1))
    assert verify.reusable(cache, edited, TASK, verify.rule_constants(EPISODES))[0] == edited.sha256
    assert verify.reusable(cache, edited, TASK, verify.rule_constants(EPISODES + 1)) is None
    again = verify.verify([edited], tmp_path, EPISODES, log=_quiet, limits=none, reuse=False)
    assert verify.statuses(again, [edited])[edited.sha256][TASK].startswith("failed: seed 0: the policy ran past")
