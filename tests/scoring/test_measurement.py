"""Measurements: fresh seeds nobody knew before, recorded so that they can be repeated."""

import hashlib
import json

import numpy as np
import pytest

from kpbench.errors import WriteError
from kpbench.scoring import board, measurement, sandbox
from kpbench.scoring import cli as scoring_cli

from . import onnx_models
from .conftest import PLAN, load, submission
from .onnx_models import ship

TASK = "cheetah-joints-v0"
OLD_PUBLIC_SEED = 2_000_000_000  # the seeds the old verifier re-ran on, 2e9 + i: known to all
# generous on time (a worker starts in about 5 s on a busy machine), tight on memory
QUICK = sandbox.Limits(startup_seconds=90, seconds_per_episode=10, memory_bytes=4 << 30)


def test_the_plan_runs_30_episodes_then_more_while_the_standard_error_is_above_10_up_to_100():
    plan = measurement.DEFAULT_PLAN
    assert plan.more([]) == 30
    assert plan.more([500.0, 510.0] * 15) == 0  # steady: done at 30
    spread = [100.0, 900.0] * 15  # spread 407: asks for 1,656, gets the most
    assert plan.more(spread) == 70 and plan.more(spread * 3 + [500.0] * 10) == 0
    assert plan.more([440.0, 560.0] * 15) == 10  # standard error 11.1; spread 61: (61 / 10) ** 2 = 38 -> 40
    assert plan.episodes([440.0, 560.0] * 20) == 40 and plan.episodes([500.0] * 29) == 30  # 30: it was cut short


def test_seeds_are_drawn_fresh_distinct_and_above_every_seed_used_before():
    first, second = measurement.draw_seeds(1000), measurement.draw_seeds(1000)
    assert len(set(first)) == 1000 and set(first) != set(second)
    assert all(measurement.SEED_LOW <= s < measurement.SEED_HIGH for s in first + second)
    assert measurement.SEED_LOW > OLD_PUBLIC_SEED + 1000  # none of the public held-out seeds
    assert not set(measurement.draw_seeds(10, taken=first)) & set(first)


def test_two_measurements_draw_their_own_seeds_and_each_repeats_exactly(monkeypatch):
    policy = onnx_models.linear(0.1)
    sha256 = hashlib.sha256(policy).hexdigest()
    run = measurement.sandboxed(TASK, policy, QUICK)
    two = measurement.measure(TASK, sha256, run, PLAN)
    monkeypatch.setattr(measurement, "EPISODES_PER_WORKER", 1)  # one episode to a worker
    one = measurement.measure(TASK, sha256, run, PLAN)
    # a policy that memorised any published seeds meets seeds nobody knew when it was submitted
    assert not set(one["seeds"]) & set(two["seeds"]) and min(one["seeds"] + two["seeds"]) >= 2**31
    assert measurement.problems(measurement.key(TASK, sha256), one, PLAN) == []
    assert one["software"]["mujoco"] and one["machine"]["cpu"] and one["measured_at"].endswith("+00:00")
    # the record holds every return at full precision: a re-run on its seeds repeats each to the
    # bit, however the episodes are shared out between workers and in whatever order
    again = sandbox.episode_returns(TASK, policy, list(reversed(one["seeds"])), QUICK)
    assert list(reversed(again.tolist())) == one["returns"]
    assert json.loads(json.dumps(one)) == one


def test_score_measure_records_each_policy_and_the_board_never_redraws(write, tmp_path, small_plan):
    for seed in range(3):
        ship(tmp_path, f"p{seed}.onnx", onnx_models.linear(0.1 + seed / 10))
    data = submission("M", {TASK: [999.0] * 3})
    for entry in data["results"][TASK]["seeds"]:
        entry["policy"] = f"p{entry['seed']}.onnx"
    write("a.json", data)
    folder = str(tmp_path / "submissions")
    scoring_cli.run([], measure=True, reps=20, submissions=folder, plan=PLAN, limits=QUICK)
    records = measurement.load(tmp_path)
    assert len(records.measurements) == 3 and not records.failures
    before = (tmp_path / measurement.MEASUREMENTS_FILE).read_bytes()
    none = sandbox.Limits(startup_seconds=0, seconds_per_episode=0, memory_bytes=4 << 30)
    scoring_cli.run([], measure=True, reps=20, submissions=folder, plan=PLAN, limits=none)  # nothing to run
    scoring_cli.run([], reps=20, submissions=folder)
    assert (tmp_path / measurement.MEASUREMENTS_FILE).read_bytes() == before
    accepted, _ = load(tmp_path / "submissions" / "a.json")
    scored = board.score(accepted, records, reps=20)
    ((entry,),) = scored.tracks.values()
    means = [records.measurements[measurement.key(TASK, p.sha256)]["mean"] for p in accepted[0].policies[TASK]]
    assert np.allclose(entry.scores[TASK], np.asarray(means) / 10) and entry.claimed_mean == pytest.approx(99.9)


def test_a_policy_that_cannot_run_is_recorded_with_its_reason_and_ranks_nowhere(write, tmp_path):
    data = submission("B", {TASK: [1.0, 2.0, 3.0]})
    for entry in data["results"][TASK]["seeds"]:
        entry["policy"] = f"p{entry['seed']}.onnx"
        ship(
            tmp_path,
            entry["policy"],
            onnx_models.raising() if entry["seed"] == 0 else onnx_models.linear(entry["seed"]),
        )
    accepted, _ = load(write("b.json", data))
    lines = []
    records = measurement.measure_submissions(
        accepted, measurement.Records({}, {}), tmp_path, PLAN, QUICK, log=lines.append
    )
    failure = records.failures[measurement.key(TASK, accepted[0].policies[TASK][0].sha256)]
    assert "Reshape" in failure["error"] and len(records.measurements) == 2
    assert lines[0] == "measure: 0 of 3 policies measured already; 3 to measure now"
    assert sum("failed: " in line for line in lines) == 1  # one line, and the others still measured
    scored = board.score(accepted, measurement.load(tmp_path), reps=20)
    assert not scored.tracks and scored.unmeasured[0].reason.startswith("seed 0: its policy could not be measured")
    # the failure stands: a policy that raised on purpose when an episode went badly gets no fresh draw
    again = []
    measurement.measure_submissions(accepted, measurement.load(tmp_path), tmp_path, PLAN, QUICK, log=again.append)
    assert again == ["measure: 2 of 3 policies measured already; 0 to measure now"]
    retried = []
    measurement.measure_submissions(
        accepted, measurement.load(tmp_path), tmp_path, PLAN, QUICK, log=retried.append, retry_failures=True
    )
    assert retried[0].endswith("1 to measure now") and "failed: " in retried[1]


@pytest.mark.slow  # real workers crashing; tests/scoring/test_sandbox.py proves the one-line reason by default
@pytest.mark.parametrize(
    ("model", "reason"),
    [
        ("list_metadata", "kpbench metadata is not a JSON object"),
        ("scalar_output", "gave actions of shape ()"),
        ("huge_allocation", "allocate"),
    ],
)
def test_a_hostile_policy_fails_its_measurement_with_the_reason(model, reason):
    run = measurement.sandboxed(TASK, onnx_models.HOSTILE[model](), QUICK)
    with pytest.raises(sandbox.SandboxError, match=reason) as error:
        measurement.measure(TASK, "0" * 64, run, PLAN)
    assert "\n" not in str(error.value)


@pytest.mark.slow  # waits out a real time limit
def test_a_policy_that_never_finishes_is_stopped_at_the_time_limit():
    limits = sandbox.Limits(startup_seconds=10, seconds_per_episode=1, memory_bytes=4 << 30)
    run = measurement.sandboxed(TASK, onnx_models.endless_loop(), limits)
    with pytest.raises(sandbox.SandboxError, match="the policy ran past the 12 s limit for 2 episodes"):
        measurement.measure(TASK, "0" * 64, run, PLAN)


def test_two_measuring_runs_on_one_board_add_to_each_other_s_records(tmp_path):
    # one `kpbench score --measure --task` per core: each records into the file as it is then
    records = {name: measurement.measure(TASK, name[-64:], lambda s: np.full(len(s), 10.0)) for name in ("a", "b")}
    first, second = measurement.Records({}, {}), measurement.Records({}, {})  # both loaded before either wrote
    first.measurements["x/" + "a" * 64] = records["a"]
    first.recorded(tmp_path, "x/" + "a" * 64)
    second.failures["y/" + "b" * 64] = {"error": "no"}
    both = second.recorded(tmp_path, "y/" + "b" * 64)
    assert set(both.measurements) == {"x/" + "a" * 64} and set(both.failures) == {"y/" + "b" * 64}
    assert measurement.load(tmp_path) == both
    # records held in memory only (the shipped references' beside a checked file) are kept in what it returns
    third = measurement.Records({"kept/" + "c" * 64: records["a"]}, {})
    third.measurements["z/" + "d" * 64] = records["b"]
    after = third.recorded(tmp_path, "z/" + "d" * 64)
    assert set(after.measurements) == {"kept/" + "c" * 64, "z/" + "d" * 64, "x/" + "a" * 64}
    assert set(measurement.load(tmp_path).measurements) == {"z/" + "d" * 64, "x/" + "a" * 64}


def test_a_result_with_a_seed_that_ships_no_policy_is_not_measured_at_all(write, tmp_path):
    data = submission("C", {TASK: [1.0, 2.0, 3.0]})
    ship(tmp_path, "p1.onnx", onnx_models.linear(0.1))
    data["results"][TASK]["seeds"][1]["policy"] = "p1.onnx"  # seeds 0 and 2: claims only
    accepted, _ = load(write("c.json", data))
    lines = []
    records = measurement.measure_submissions(accepted, measurement.Records({}, {}), tmp_path, log=lines.append)
    assert lines == ["measure: 0 of 0 policies measured already; 0 to measure now"] and not records.measurements
    assert board.score(accepted, records, reps=20).unmeasured[0].reason == "seed 0 ships no policy"


def test_a_run_never_writes_back_a_record_another_run_has_measured_again(tmp_path):
    stale = measurement.measure(TASK, "e" * 64, lambda s: np.full(len(s), 1.0), PLAN)  # an old plan's
    fresh = measurement.measure(TASK, "e" * 64, lambda s: np.full(len(s), 500.0))
    name = measurement.key(TASK, "e" * 64)
    slow = measurement.Records({name: stale}, {})  # run B loaded the stale record, then measures another
    quick = measurement.Records({name: fresh}, {})  # run A measured it again
    quick.recorded(tmp_path, name)
    other = measurement.key(TASK, "f" * 64)
    slow.measurements[other] = fresh
    after = slow.recorded(tmp_path, other)
    assert after.measurements[name] == fresh and measurement.load(tmp_path).measurements[name] == fresh


def test_a_folder_that_cannot_take_the_records_fails_in_one_line_before_any_episode(write, tmp_path):
    accepted, _ = load(write("a.json", _one_policy_submission(tmp_path)))
    blocked = tmp_path / "afile"
    blocked.write_text("not a folder")
    ran = []
    with pytest.raises(WriteError, match=r"cannot record measurements in .*afile"):
        measurement.measure_submissions(accepted, measurement.Records({}, {}), blocked, PLAN, QUICK, log=ran.append)
    assert ran == []  # refused before the first measurement


def _one_policy_submission(tmp_path) -> dict:
    data = submission("W", {TASK: [1.0, 2.0, 3.0]})
    for entry in data["results"][TASK]["seeds"]:
        entry["policy"] = f"w{entry['seed']}.onnx"
        ship(tmp_path, entry["policy"], onnx_models.linear(0.1 * (entry["seed"] + 1)))
    return data


def test_two_runs_on_one_board_share_the_policies_out(write, tmp_path):
    accepted, _ = load(write("a.json", _one_policy_submission(tmp_path)))
    names = sorted(measurement.key(TASK, p.sha256) for p in accepted[0].policies[TASK])
    lines = []
    with measurement._claimed(tmp_path, names[0]) as mine:  # another run is measuring the first
        assert mine
        records = measurement.measure_submissions(
            accepted, measurement.Records({}, {}), tmp_path, PLAN, QUICK, log=lines.append
        )
    assert "measured by another run; left to it" in lines[1] and set(records.measurements) == set(names[1:])
    assert measurement._measured_meanwhile(tmp_path, names[1], PLAN)  # a third run would leave it alone
