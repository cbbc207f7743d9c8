"""``kpbench score --audit``: a record that was not made by a measurement fails."""

import hashlib

import numpy as np
import pytest

from kpbench import timing
from kpbench.cli import main
from kpbench.scoring import audit, measurement, sandbox
from kpbench.scoring import cli as scoring_cli

from . import onnx_models
from .conftest import PLAN, load, submission
from .onnx_models import ship
from .test_measurement import QUICK, TASK


def test_an_audit_repeats_real_records_and_fails_hand_edited_and_hand_made_ones(write, tmp_path, capsys, small_plan):
    data = submission("A", {TASK: [1.0, 2.0, 3.0]})
    for entry in data["results"][TASK]["seeds"]:
        entry["policy"] = f"p{entry['seed']}.onnx"
        ship(tmp_path, entry["policy"], onnx_models.linear(0.1 * (entry["seed"] + 1)))
    write("a.json", data)
    folder = str(tmp_path / "submissions")
    scoring_cli.run([], measure=True, reps=20, submissions=folder, plan=PLAN, limits=QUICK)
    arguments = ["score", "--submissions", folder, "--audit"]
    assert main([*arguments, "--sample", "2"]) == 0
    assert "3 measurement record(s) pass the checks; a sample of 2 episode(s)" in capsys.readouterr().out
    records = measurement.load(tmp_path)
    name = measurement.key(TASK, hashlib.sha256(onnx_models.linear(0.2)).hexdigest())  # seed 1's
    record = records.measurements[name]
    # edited consistently: returns, mean and standard error together pass the static checks
    record["returns"][0] += 100.0
    record["mean"] = float(np.mean(record["returns"]))
    record["standard_error"] = measurement.standard_error(record["returns"])
    assert measurement.problems(name, record) == []
    # hand-made for a policy anyone can hash: the claim of 900 in every episode
    made = onnx_models.linear(0.9)
    ship(tmp_path, "made.onnx", made)
    sha256 = hashlib.sha256(made).hexdigest()
    records.measurements[measurement.key(TASK, sha256)] = measurement.measure(
        TASK, sha256, lambda seeds: np.full(len(seeds), 900.0), PLAN
    )
    data["results"][TASK]["seeds"][0]["policy"] = "made.onnx"
    write("a.json", data)
    ship(tmp_path, "p0.onnx", b"replaced")  # p0's record is no one's now
    records.save(tmp_path)
    assert main(arguments) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("audit: ")]
    assert len(lines) == 3 and "fail the audit" in err, err
    assert any(measurement.key(TASK, sha256) in line and "differ on the same kind of machine" in line for line in lines)
    assert any(name in line and "differ on the same kind of machine" in line for line in lines)
    assert any("no submission ships this policy" in line for line in lines)


def test_static_checks_catch_an_inconsistent_or_impossible_record():
    sha256 = "0" * 64
    record = measurement.measure(TASK, sha256, lambda seeds: np.arange(len(seeds), dtype=float), PLAN)
    name = measurement.key(TASK, sha256)
    assert measurement.problems(name, record, PLAN) == []
    cases = {
        "mean": ({"mean": 5.0}, "mean 5.0 is not its returns' mean"),
        "seeds": ({"seeds": [1, 2]}, "seeds: not all integers in [2147483648, 4294967296)"),
        "twice": ({"seeds": [record["seeds"][0]] * 2}, "seeds: drawn twice"),
        "cut": ({"returns": [0.0]}, "2 seeds, 1 returns, episodes 2"),
        "type": ({"returns": [0, 1]}, "returns: none, or not all numbers"),
        "empty": ({"returns": [], "seeds": [], "episodes": 0}, "returns: none"),
        "key": ({"task": "walker-joints-v0"}, "stored under"),
        "spelling": ({"task": "cheetah-joints-black-v0"}, "is not the canonical id"),
    }
    for change, expected in cases.values():
        found = measurement.problems(name, {**record, **change}, PLAN)
        assert any(expected in p for p in found), (change, found)
    longer = {**record, "returns": record["returns"] + [1.0], "seeds": record["seeds"] + [2**31 + 7], "episodes": 3}
    longer["mean"], longer["standard_error"] = (
        float(np.mean(longer["returns"])),
        measurement.standard_error(longer["returns"]),
    )
    assert any("where its plan runs 2" in p for p in measurement.problems(name, longer, PLAN))


def test_another_kind_of_machine_compares_the_sample_within_the_stated_tolerance():
    record = {"returns": [400.0, 600.0] * 15, "seeds": list(range(30))}
    assert audit.compare(record, [0, 1], np.array([400.0, 600.0]), exact=True) is None
    assert "differ on the same kind of machine" in audit.compare(record, [0], np.array([400.0 + 1e-9]), exact=True)
    # spread 101.7 over 2 episodes: 4 x 101.7 x 1 = 406.8 allowed
    assert audit.compare(record, [0, 1], np.array([200.0, 400.0]), exact=False) is None
    assert "allowed 406.8" in audit.compare(record, [0, 1], np.array([0.0, 0.0]), exact=False)
    here = timing.machine()
    ours = {"machine": here, "software": {"mujoco": "1", "dm_control": "2", "onnxruntime": "3"}}
    installed = {"mujoco": "1", "dm_control": "2", "onnxruntime": "3"}
    assert audit.same_kind(ours, here, installed)
    assert not audit.same_kind({**ours, "machine": {**here, "cpu": "another"}}, here, installed)
    assert not audit.same_kind(ours, here, {**installed, "mujoco": "9"})


def test_a_sample_draws_distinct_episodes_across_records():
    records = {"a": {"returns": [1.0] * 3}, "b": {"returns": [1.0] * 2}}
    chosen = audit.sample_episodes(records, 4)
    assert sum(map(len, chosen.values())) == 4 and all(len(set(v)) == len(v) for v in chosen.values())
    assert audit.sample_episodes(records, 99) == {"a": [0, 1, 2], "b": [0, 1]}


def test_sample_needs_audit():
    with pytest.raises(scoring_cli.KpbenchError, match="--sample needs --audit"):
        scoring_cli.run([], sample=3)
    assert sandbox.DEFAULT_LIMITS  # the audit re-runs under the sandbox's limits


def _episode(seed: int) -> float:
    """A policy worth about 485 whose every episode is a fixed function of its seed, as in the sandbox."""
    return float(np.clip(485.0 + 100.0 * np.random.default_rng(seed).normal(), 0.0, 1000.0))


def test_genuine_episodes_on_seeds_picked_afterwards_pass_the_re_run_and_fail_on_fresh_seeds(measured, tmp_path):
    accepted, _ = load(measured("m.json", submission("M", {TASK: [500.0] * 3})))
    records = measurement.load(tmp_path)
    name = sorted(records.measurements)[0]
    sha256 = records.measurements[name]["policy_sha256"]
    candidates = measurement.draw_seeds(3000)
    best = sorted(candidates, key=_episode)[-30:]  # the best 30 of 3,000 draws, all genuine
    picked_record = measurement.measure(TASK, sha256, lambda seeds: np.array([_episode(s) for s in best]))
    records.measurements[name] = {**picked_record, "seeds": best}  # consistent: the returns are those seeds'
    honest = sorted(records.measurements)[1]
    records.measurements[honest] = measurement.measure(
        TASK, records.measurements[honest]["policy_sha256"], lambda seeds: np.array([_episode(s) for s in seeds])
    )
    rerun = lambda task, policy, seeds: np.array([_episode(s) for s in seeds])  # noqa: E731
    picked = {k: records.measurements[k] for k in (name, honest)}
    assert records.measurements[name]["mean"] > 700 and not audit.audit(
        accepted, measurement.Records(picked, {}), rerun=rerun, log=lambda _: None
    )  # every episode reproduces exactly
    findings = audit.audit(accepted, measurement.Records(picked, {}), rerun=rerun, log=lambda _: None, fresh=20)
    assert [f.key for f in findings] == [name] and "its seeds were not a fair draw" in findings[0].problem


def test_made_up_returns_cannot_widen_the_tolerance_of_a_full_re_run_elsewhere():
    # recorded "on another machine": 0 and 1000 in turn (mean 500, spread 508) for a policy worth ~520
    record = {"returns": [0.0, 1000.0] * 15, "seeds": list(range(30))}
    rerun = np.random.default_rng(1).normal(520.0, 40.0, size=30)
    assert "allowed" in audit.compare(record, list(range(30)), rerun + 230.0, exact=False)
    assert audit.compare(record, list(range(30)), rerun - 20.0, exact=False) is None
