import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from kpbench.cli import main
from kpbench.errors import KpbenchError
from kpbench.fileio import file_sha256
from kpbench.scoring import board, measurement, reference
from kpbench.scoring import cli as cli_module
from kpbench.scoring.reference import submission
from kpbench.scoring.schema import validate
from kpbench.version import __version__

from . import onnx_models
from .conftest import constant_record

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
    _results(results, "cheetah-learned-kp-v3", 300_000, [(200, 200), (210, 210), (190, 190)], {"rsl-rl-lib": "5.5.1"})
    # an older task version: its results stay, but the leaderboard takes current versions only
    _results(results, "walker-learned-kp-v1", 300_000, [(1, 1)] * 3, {"rsl-rl-lib": "5.0.1"})
    _results(results, "walker-joints-v0", 1_000_000, [(100, 700), (100, 800)])  # 2 seeds: not yet
    out = tmp_path / "leaderboard" / "submissions" / "ppo.json"
    final = submission(results, out)
    assert validate(final, "ppo.json") == [] and final["reference"]
    assert final["software"] == {**SOFTWARE, "rsl-rl-lib": "5.5.1 / 6.1.0", "onnxruntime": "1.32.0"}  # not 5.0.1
    assert sorted(final["results"]) == ["cheetah-joints-v0", "cheetah-learned-kp-v3"]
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


# The reference board shipped with the package (issue 32 item 1).

REPOSITORY = Path(__file__).resolve().parents[2]
COPIED_SEEDS = 3  # a submission of three of the reference's own cheetah-joints policies


def test_the_shipped_reference_board_is_what_the_committed_leaderboard_gives():
    shipped = json.loads(reference.REFERENCE_BOARD.read_text())
    assert shipped == reference.board_data(REPOSITORY / "leaderboard" / "submissions"), (
        "kpbench/scoring/reference_board.json is stale: regenerate it with `kpbench score` (which writes the board)"
    )
    records = measurement.load(REPOSITORY / "leaderboard")
    for name, record in shipped["measurements"].items():
        assert record == records.measurements[name] and measurement.problems(name, record) == []
    assert shipped["measurements"], "no measured reference result ships"


def test_only_measured_reference_results_ship_and_the_rest_are_named():
    loaded = reference.shipped()
    assert loaded.submissions
    for ppo in loaded.submissions:  # each reference file with a measured result (1M; 300k too once measured)
        assert ppo.is_reference and ppo.path.name in ("kpbench-ppo.json", "kpbench-ppo-300k.json")
        for task_id, files in ppo.policies.items():
            assert isinstance(board.measured(ppo, task_id, loaded.records), np.ndarray), task_id
            assert all(measurement.key(task_id, f.sha256) in loaded.records.measurements for f in files)
    data = json.loads(reference.REFERENCE_BOARD.read_text())
    assert loaded.not_measured == sum(len(r["not_measured"]) for r in data["references"]) > 0


def _copycat(folder: Path) -> Path:
    """A submission outside any leaderboard folder whose seeds ship copies of three reference
    policies: its measurements are the shipped reference records (same task, same sha256)."""
    folder.mkdir(parents=True, exist_ok=True)
    seeds = []
    for seed in range(COPIED_SEEDS):
        name = f"mine-{seed}.onnx"
        shutil.copy(REPOSITORY / "baselines" / "policies" / f"cheetah-joints-v0-seed{seed}.onnx", folder / name)
        seeds.append({"seed": seed, "return": 450.0, "policy": name})
    path = folder / "mine.json"
    data = {
        "schema_version": 2,
        "method": "Copycat",
        "authors": ["A. Author"],
        "code_url": "https://example.org/code",
        "description": "the reference policies again",
        "software": {"mujoco": "4.0.1", "dm_control": "1.0.52"},
        "results": {"cheetah-joints-v0": {"env_steps": 1_000_000, "seeds": seeds}},
    }
    path.write_text(json.dumps(data))
    return path


def _tracks(out: str) -> dict[str, str]:
    """The printed tables by track heading (``## joints · black · 1M``)."""
    tracks, heading = {}, None
    for line in out.splitlines():
        if line.startswith("## "):
            heading = line.removeprefix("## ")
            tracks[heading] = ""
        elif heading is not None:
            tracks[heading] += line + "\n"
    return tracks


def _row(out: str, method: str, track: str = "joints · black · 1M") -> list[str]:
    """The cells of ``method``'s row in ``track``'s table."""
    table = _tracks(out)[track]
    (line,) = [line for line in table.splitlines() if f"| {method} |" in line]
    return [cell.strip() for cell in line.strip("|").split("|")]


def _own(folder: Path) -> Path:
    """A submission outside any leaderboard folder whose three seeds ship policies of its own."""
    path = _copycat(folder)
    data = json.loads(path.read_text())
    data["method"] = "Mine"
    for entry in data["results"]["cheetah-joints-v0"]["seeds"]:
        (folder / entry["policy"]).write_bytes(onnx_models.linear(0.05 * (entry["seed"] + 1)))
    path.write_text(json.dumps(data))
    return path


def test_a_file_checked_outside_a_clone_is_scored_beside_the_shipped_references(tmp_path, monkeypatch, capsys):
    """Outside the clone the entry was shown alone, ranked #1, with P(> PPO joints) "-"."""
    monkeypatch.chdir(tmp_path)  # no leaderboard/ here but the measurements of the file's own policies
    mine = _own(tmp_path / "mine")
    records = measurement.Records({}, {})
    for seed in range(COPIED_SEEDS):
        sha256 = file_sha256(tmp_path / "mine" / f"mine-{seed}.onnx")
        records.measurements[measurement.key("cheetah-joints-v0", sha256)] = constant_record(
            "cheetah-joints-v0", sha256, 80.0 + seed
        )
    records.save(tmp_path / "leaderboard")
    assert main(["score", "--reps", "200", str(mine)]) == 0
    out = capsys.readouterr().out
    ppo = _row(out, "PPO (rsl-rl, the study's Table 1) (reference)")
    own = _row(out, "Mine")
    assert ppo[0] == "1" and own[0] == "2" and own[6] != "-" and ppo[6] != "-"
    assert "cheetah-joints (5), walker-joints (5)" in ppo and "cheetah-joints (3)" in own
    assert f"kpbench score: a preview (kpbench {__version__})" in out
    for path in (
        "leaderboard/submissions/kpbench-ppo.json",
        "leaderboard/measurements.json",
        "leaderboard/SUBMITTING.md",
    ):
        assert f"{reference.REPOSITORY}/blob/main/{path}" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["leaderboard", "mine"]  # wrote nothing


def test_copies_of_the_shipped_reference_policies_are_refused_anywhere(tmp_path, monkeypatch, capsys):
    """A file of byte copies of reference policies ranked on the references' own measurements."""
    monkeypatch.chdir(tmp_path)
    assert main(["score", "--reps", "200", str(_copycat(tmp_path / "mine"))]) == 2
    err = capsys.readouterr().err
    assert err.count("a copy of a kpbench reference policy") == COPIED_SEEDS and "kpbench-ppo.json" in err


def test_no_references_leaves_them_out(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    mine = _copycat(tmp_path / "mine")
    assert main(["score", "--reps", "200", "--no-references", str(mine)]) == 0
    out = capsys.readouterr().out
    assert "(reference)" not in out and "no reference entries (--no-references)" in out
    # nor their records: the copied policies are not measured here
    assert "| Copycat | cheetah-joints-v0 | 1M | 3 | 45.0 | seed 0: not measured yet" in out
    assert main(["score", "--no-references"]) == 2
    assert "give files" in capsys.readouterr().err


def test_a_reference_file_checked_itself_is_scored_once(capsys):
    path = REPOSITORY / "leaderboard" / "submissions" / "kpbench-ppo.json"
    assert main(["score", "--reps", "200", "--submissions", str(path.parent), str(path)]) == 0
    out = capsys.readouterr().out
    tracks = {name: table for name, table in _tracks(out).items() if name != "Claimed, not measured"}
    rows = {name: table.count("PPO (rsl-rl, the study's Table 1) (reference)") for name, table in tracks.items()}
    assert rows["joints · black · 1M"] == 1 and all(count <= 1 for count in rows.values()), rows


def test_a_broken_shipped_board_is_one_line(tmp_path, monkeypatch, capsys):
    broken = tmp_path / "reference_board.json"
    broken.write_text('{"format": 1, "references": [{"file": "x.json"}]}')
    monkeypatch.setattr(reference, "REFERENCE_BOARD", broken)
    mine = _copycat(tmp_path / "mine")
    assert main(["score", str(mine)]) == 2
    err = capsys.readouterr().err
    assert "the reference board shipped with kpbench cannot be read" in err and "Traceback" not in err


def test_writing_the_repository_s_board_rewrites_the_shipped_reference_board(tmp_path, monkeypatch, capsys):
    out = tmp_path / "leaderboard"  # stands for the repository's leaderboard folder, written here
    monkeypatch.setattr(cli_module, "REPOSITORY_LEADERBOARD", out)
    monkeypatch.setattr(reference, "REFERENCE_BOARD", tmp_path / "reference_board.json")
    submissions = REPOSITORY / "leaderboard" / "submissions"
    assert main(["score", "--reps", "20", "--submissions", str(submissions), "--out", str(out)]) == 0
    assert str(tmp_path / "reference_board.json") in capsys.readouterr().out
    assert json.loads((tmp_path / "reference_board.json").read_text()) == json.loads(
        (REPOSITORY / "kpbench" / "scoring" / "reference_board.json").read_text()
    )
    assert main(["score", "--reps", "20", "--submissions", str(submissions), "--out", str(tmp_path / "x")]) == 0
    assert str(tmp_path / "reference_board.json") not in capsys.readouterr().out  # another folder's board
