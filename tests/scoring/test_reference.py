import json

import pytest

from kpbench.cli import main
from kpbench.errors import KpbenchError
from kpbench.fileio import file_sha256
from kpbench.scoring import board
from kpbench.scoring.reference import submission
from kpbench.scoring.schema import validate

SOFTWARE = {"kpbench": "0.1.0", "mujoco": "4.0.1", "dm_control": "1.0.52", "gymnasium": "1.4.0", "torch": "2.13.0"}


def _results(folder, task, steps, means, software=None, kept=()):
    folder.mkdir(parents=True, exist_ok=True)
    for seed, (early, final) in enumerate(means):
        evaluations = [{"env_steps": 300_000, "mean": early}, {"env_steps": steps, "mean": final}]
        data = {"task": {"id": task}, "seed": seed, "env_steps": steps, "evaluations": evaluations}
        if seed in kept:  # the run kept its policy at 300k
            data["policies_at"] = [{"env_steps": 300_000, "policy": f"../policies/{task}-{seed}-300k.onnx"}]
        data["software"] = {**SOFTWARE, "rsl-rl-lib": "6.1.0", "onnxruntime": "1.32.0", **(software or {})}
        (folder / f"{task}-seed{seed}.json").write_text(
            json.dumps({**data, "policy": f"../policies/{task}-{seed}.onnx"})
        )


def test_the_reference_submission_at_final_and_at_a_shorter_budget(tmp_path):
    results = tmp_path / "baselines" / "results"
    _results(results, "cheetah-joints-v0", 1_000_000, [(100, 500), (120, 520), (90, 480)], kept=(1,))
    _results(results, "cheetah-learned-kp-v2", 300_000, [(200, 200), (210, 210), (190, 190)], {"rsl-rl-lib": "5.5.1"})
    # an older task version: its results stay, but the leaderboard takes current versions only
    _results(results, "walker-learned-kp-v1", 300_000, [(1, 1)] * 3, {"rsl-rl-lib": "5.0.1"})
    _results(results, "walker-joints-v0", 1_000_000, [(100, 700), (100, 800)])  # 2 seeds: not yet
    out = tmp_path / "leaderboard" / "submissions" / "ppo.json"
    final = submission(results, out)
    assert validate(final, "ppo.json") == [] and final["reference"]
    assert final["software"] == {**SOFTWARE, "rsl-rl-lib": "5.5.1 / 6.1.0", "onnxruntime": "1.32.0"}  # not 5.0.1
    assert sorted(final["results"]) == ["cheetah-joints-v0", "cheetah-learned-kp-v2"]
    joints = final["results"]["cheetah-joints-v0"]
    assert joints["env_steps"] == 1_000_000 and [s["return"] for s in joints["seeds"]] == [500, 520, 480]
    assert joints["seeds"][0]["policy"] == "../../baselines/policies/cheetah-joints-v0-0.onnx"
    assert (out.parent / joints["seeds"][0]["policy"]).resolve() == (
        results.parent / "policies" / "cheetah-joints-v0-0.onnx"
    )
    early = submission(results, tmp_path / "early.json", budget=300_000)
    assert list(early["results"]) == ["cheetah-joints-v0"]  # learned-kp is in the final one already
    assert [s["return"] for s in early["results"]["cheetah-joints-v0"]["seeds"]] == [100, 120, 90]
    early_seeds = early["results"]["cheetah-joints-v0"]["seeds"]
    assert [s.get("policy") for s in early_seeds] == [None, "baselines/policies/cheetah-joints-v0-1-300k.onnx", None]
    assert validate(early, "early.json") == []


def test_runs_on_a_textured_task_evaluated_on_its_held_out_twin_make_a_generalization_entry(tmp_path):
    results = tmp_path / "baselines" / "results"
    _results(results, "walker-pixels-textured-v0", 1_000_000, [(50, 100), (60, 120), (70, 140)])
    for seed, mean in enumerate([40.0, 45.5, 80.0]):
        path = results / f"walker-pixels-textured-v0-seed{seed}.json"
        data = json.loads(path.read_text())
        path.write_text(json.dumps({**data, "heldout": {"task": "walker-pixels-textured-heldout-v0", "mean": mean}}))
    _results(results, "cheetah-pixels-textured-v0", 1_000_000, [(1, 2)] * 3)  # no held-out evaluation: no entry
    final = submission(results, tmp_path / "leaderboard" / "submissions" / "ppo.json")
    assert validate(final, "ppo.json") == []
    assert sorted(final["results"]) == [
        "cheetah-pixels-textured-v0",
        "walker-pixels-textured-heldout-v0",
        "walker-pixels-textured-v0",
    ]
    held, trained = final["results"]["walker-pixels-textured-heldout-v0"], final["results"]["walker-pixels-textured-v0"]
    assert held["trained_on"] == "walker-pixels-textured-v0" and held["env_steps"] == 1_000_000
    assert [s["return"] for s in held["seeds"]] == [40.0, 45.5, 80.0]
    assert [s["policy"] for s in held["seeds"]] == [s["policy"] for s in trained["seeds"]]  # the same policies
    assert "trained_on" not in trained and [s["return"] for s in trained["seeds"]] == [100, 120, 140]


def test_results_made_on_two_simulators_cannot_be_one_reference_entry(tmp_path):
    results = tmp_path / "results"
    _results(results, "cheetah-joints-v0", 1_000_000, [(100, 500), (120, 520), (90, 480)], kept=(1,))
    _results(results, "walker-joints-v0", 1_000_000, [(100, 700), (100, 800), (1, 2)], {"mujoco": "3.3.0"})
    with pytest.raises(KpbenchError, match=r"made with mujoco 3\.3\.0, 4\.0\.1: re-run them on one"):
        submission(results, tmp_path / "ppo.json")
    assert not (tmp_path / "ppo.json").exists()


def test_reference_submission_records_what_it_writes_and_the_board_takes_it_as_the_reference(tmp_path, capsys):
    results = tmp_path / "baselines" / "results"
    _results(results, "cheetah-joints-v0", 1_000_000, [(100, 500), (120, 520), (90, 480)], kept=(1,))
    out = tmp_path / "leaderboard" / "submissions" / "ppo.json"
    assert main(["reference-submission", "--results", str(results), "--out", str(out)]) == 0
    listing = tmp_path / "leaderboard" / "references.json"
    assert f"recorded it as a reference in {listing}" in capsys.readouterr().out
    assert board.read_references(listing) == {"ppo.json": file_sha256(out)}
    _results(results, "cheetah-joints-v0", 1_000_000, [(100, 600), (120, 620), (90, 580)])  # new runs
    assert main(["reference-submission", "--results", str(results), "--out", str(out)]) == 0
    (ppo,), rejected = board.load([out], board.read_references(listing))
    assert not rejected and ppo.is_reference and ppo.data["results"]["cheetah-joints-v0"]["seeds"][0]["return"] == 600
