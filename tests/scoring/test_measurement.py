"""Measurements: fresh seeds nobody knew before, recorded so that they can be repeated."""

import hashlib
import json

import numpy as np
import pytest

from kpbench.scoring import board, measurement, sandbox
from kpbench.scoring import cli as scoring_cli

from . import onnx_models
from .conftest import load, submission
from .onnx_models import ship

TASK = "cheetah-joints-v0"
OLD_PUBLIC_SEED = 2_000_000_000  # the seeds the old verifier re-ran on, 2e9 + i: known to all
PLAN = measurement.Plan(first=2, batch=1, target_se=1e9, most=2)  # two episodes: one worker start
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
    assert measurement.problems(measurement.key(TASK, sha256), one) == []
    assert one["software"]["mujoco"] and one["machine"]["cpu"] and one["measured_at"].endswith("+00:00")
    # the record holds every return at full precision: a re-run on its seeds repeats each to the
    # bit, however the episodes are shared out between workers and in whatever order
    again = sandbox.episode_returns(TASK, policy, list(reversed(one["seeds"])), QUICK)
    assert list(reversed(again.tolist())) == one["returns"]
    assert json.loads(json.dumps(one)) == one


def test_score_measure_records_each_policy_once_and_the_board_never_redraws(write, tmp_path):
    for seed in range(3):
        ship(tmp_path, f"p{seed}.onnx", onnx_models.linear(0.1 + seed / 10))
    data = submission("M", {TASK: [999.0] * 3})
    for entry in data["results"][TASK]["seeds"]:
        entry["policy"] = f"p{entry['seed']}.onnx"
    write("a.json", data)
    again = {**data, "results": {"cheetah-joints-black-v0": data["results"][TASK]}}  # the same policies
    write("b.json", {**again, "method": "N"})
    folder = str(tmp_path / "submissions")
    scoring_cli.run([], measure=True, reps=20, submissions=folder, plan=PLAN, limits=QUICK)
    records = measurement.load(tmp_path)
    assert len(records.measurements) == 3 and not records.failures  # two files, three policies, run once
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
