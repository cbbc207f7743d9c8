"""``kpbench score``'s outputs: checking files never touches the published board."""

import json
import runpy
from pathlib import Path

from kpbench import cli
from kpbench.cli import main

from .conftest import submission

REPO = Path(__file__).resolve().parents[2]


def _files(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_checking_a_file_prints_its_tables_and_leaves_the_published_board_alone(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # a checkout: leaderboard/submissions/ and the board in leaderboard/
    published_submission = tmp_path / "leaderboard" / "submissions" / "ppo.json"
    published_submission.parent.mkdir(parents=True)
    published_submission.write_text(json.dumps(submission("PPO")))
    assert main(["score", "--reps", "20"]) == 0
    published = _files(tmp_path / "leaderboard")
    assert Path("README.md") in published and Path("index.html") in published
    mine = tmp_path / "mine.json"
    mine.write_text(json.dumps(submission("Mine", {"cheetah-joints-v0": [900.0, 910, 920]})))
    capsys.readouterr()
    assert main(["score", "--reps", "20", str(mine)]) == 0
    assert main(["score", "--reps", "20", "--measure", str(mine)]) == 0  # measurements go to a temporary folder
    assert _files(tmp_path / "leaderboard") == published
    out = capsys.readouterr().out
    assert "## Claimed, not measured" in out and "wrote nothing" in out
    assert "| Mine | cheetah-joints-v0 | 1M | 3 | 91.0 | no policies: claims only |" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["leaderboard", "mine.json"]


def test_a_board_of_another_folder_is_written_above_it_not_over_the_published_one(write, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "leaderboard").mkdir()
    write("a.json", submission("A"))
    assert main(["score", "--reps", "20", "--submissions", str(tmp_path / "submissions")]) == 0
    assert (tmp_path / "README.md").is_file() and not list((tmp_path / "leaderboard").iterdir())


def test_the_scoring_script_checks_given_files_and_writes_the_board_beside_its_submissions(monkeypatch):
    calls = []
    monkeypatch.setattr(cli, "main", lambda argv: calls.append(argv) or 0)
    for argv in (["score.py"], ["score.py", "mine.json"]):
        monkeypatch.setattr("sys.argv", argv)
        try:
            runpy.run_path(str(REPO / "leaderboard" / "score.py"), run_name="__main__")
        except SystemExit as exit:
            assert exit.code == 0
    submissions = str(REPO / "leaderboard" / "submissions")
    assert calls == [["score", "--submissions", submissions], ["score", "mine.json", "--submissions", submissions]]


def test_task_picks_what_measure_measures_and_needs_it(tmp_path, capsys):
    mine = tmp_path / "mine.json"
    mine.write_text(json.dumps(submission("Mine")))
    assert main(["score", "--task", "walker-joints", str(mine)]) == 2
    assert "--task picks what --measure measures; add --measure" in capsys.readouterr().err
    assert main(["score", "--sample", "3", str(mine)]) == 2
    assert "--sample needs --audit" in capsys.readouterr().err


def test_the_committed_measurements_pass_the_static_checks_and_name_shipped_policies():
    from kpbench.scoring import audit, board, measurement

    folder = REPO / "leaderboard"
    accepted, rejected = board.load(
        sorted((folder / "submissions").glob("*.json")), board.read_references(folder / "references.json")
    )
    records = measurement.load(folder)
    shipped = audit.shipped_policies(accepted)
    assert not rejected and records.measurements
    for name, record in records.measurements.items():
        assert measurement.problems(name, record) == [] and name in shipped, name
