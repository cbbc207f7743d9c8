import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from kpbench.cli import main
from kpbench.errors import KpbenchError
from kpbench.scoring import board, metrics
from kpbench.scoring import cli as scoring_cli

from .conftest import load, submission


def _digests(folder):
    return {
        p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_scores_tracks_sorted_by_iqm_with_the_probability_of_improvement(write, reference):
    ppo = reference("ppo.json", submission("PPO"))
    better = write(
        "better.json",
        submission("Better", {"cheetah-joints-v0": [800.0, 850, 900], "walker-joints-v0": [900.0, 950, 920]}),
    )
    learned = write("kp.json", submission("KP", {"cheetah-learned-kp-v2": [300.0, 400, 500]}))
    accepted, rejected = load(ppo, better, learned)
    assert not rejected
    scored = board.score(accepted, {}, reps=200)
    tracks = {track.name: entries for track, entries in scored.items()}
    assert list(tracks) == ["joints · black · 1M", "learned-kp · black · 1M"]
    joints = tracks["joints · black · 1M"]
    assert [e.submission.method for e in joints] == ["Better", "PPO"]
    expected = metrics.iqm([metrics.normalize([800, 850, 900]), metrics.normalize([900, 950, 920])])
    assert joints[0].metrics["IQM"][0] == pytest.approx(expected)
    assert joints[0].improvement[0] == 1.0 and joints[1].improvement[0] == 0.5  # vs itself: a coin flip
    kp = tracks["learned-kp · black · 1M"][0]
    # against the reference's cheetah-joints runs (50, 52, 48): of 9 pairs, 50 > 48 wins, 50 = 50 ties
    assert kp.improvement[0] == pytest.approx(1.5 / 9) and np.allclose(kp.scores["cheetah-learned-kp-v2"], [30, 40, 50])


def test_a_broken_submission_is_listed_and_never_stops_the_others(write, tmp_path, capsys):
    write("good.json", submission("Good"))
    write("broken.json", "{not json")
    write("invalid.json", submission("Invalid", {"walker-joints-v0": [1.0, 2.0]}))
    assert main(["score", "--reps", "200", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "rejected: broken.json: not readable JSON" in err
    assert "rejected: invalid.json: results.walker-joints-v0.seeds: 2 seed(s)" in err
    assert "2 submission(s) rejected" in err
    readme = (tmp_path / "README.md").read_text()
    assert "| 1 | Good |" in readme and "`broken.json`" in readme and "`invalid.json`" in readme


def test_the_same_submissions_give_byte_identical_outputs(write, reference, tmp_path):
    reference("a.json", submission("A"))
    write("b.json", submission("B", {"cheetah-true-kp-v0": [100.0, 200, 300, 400, 500]}))
    assert main(["score", "--reps", "200", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]) == 0
    first = _digests(tmp_path)
    assert main(["score", "--reps", "200", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]) == 0
    assert _digests(tmp_path) == first
    names = {str(p) for p in first}
    assert {
        "README.md",
        "index.html",
        "plots/joints-black-1M-intervals.png",
        "plots/joints-black-1M-intervals.svg",
    } <= names
    assert "plots/true-kp-black-1M-tasks.svg" in names


def test_the_joints_twin_is_the_current_joints_task_whatever_the_version(write, reference):
    assert board._joints_twin("walker-learned-kp-v2") == "walker-joints-v0"
    assert board._joints_twin("cheetah-true-kp-textured-v0") == "cheetah-joints-textured-v0"
    ppo = reference("ppo.json", submission("PPO"))
    walker = write("kpw.json", submission("KPW", {"walker-learned-kp-v2": [700.0, 800, 900]}))
    accepted, _ = load(ppo, walker)
    (kp,) = {t.name: e for t, e in board.score(accepted, {}, reps=50).items()}["learned-kp · black · 1M"]
    # against the reference's walker-joints runs (70, 65, 80): 70 ties 70, beats 65; 80 ties 80, ...
    assert kp.improvement[0] == pytest.approx(7 / 9)


def test_each_entry_shows_its_simulator_and_a_different_one_is_warned_about(write, reference, tmp_path, capsys):
    versions = {"mujoco": "4.0.1", "dm_control": "1.0.52", "torch": "2.13.0"}
    reference("ppo.json", submission("PPO", software=versions))
    write("same.json", submission("Same", software={**versions, "torch": "2.14.0"}))
    write("older.json", submission("Older", software={**versions, "mujoco": "3.3.0"}))
    write("silent.json", submission("Silent"))
    assert (
        main(
            ["score", "--reps", "200", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path / "board")]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "warning: older.json (Older): mujoco 3.3.0 (reference 4.0.1);" in err
    assert "warning: silent.json (Silent): mujoco not stated (reference 4.0.1), dm_control not stated" in err
    assert "same.json" not in err and "ppo.json" not in err
    readme = (tmp_path / "board" / "README.md").read_text()
    assert "| mujoco 3.3.0, dm_control 1.0.52 | - |" in readme and "| not stated | - |" in readme
    assert "- ⚠ older.json (Older): mujoco 3.3.0" in readme
    assert "mujoco 3.3.0 (reference 4.0.1)" in (tmp_path / "board" / "index.html").read_text()


def test_a_board_written_elsewhere_reads_the_leaderboard_s_submissions_and_keeps_their_marks(
    reference, write, tmp_path, monkeypatch
):
    data = submission("PPO")
    for result in data["results"].values():
        for entry in result["seeds"]:
            entry["policy"] = "policy.onnx"
    policy = write("policy.onnx", "a policy")  # marks hold while the policies re-run are unchanged
    (accepted,), _ = load(reference("ppo.json", data))
    details = [{"seed": i, "policy_sha256": hashlib.sha256(policy.read_bytes()).hexdigest()} for i in range(3)]
    record = {"status": "verified", "details": details}
    marks = {accepted.sha256: {"file": "ppo.json", "results": dict.fromkeys(data["results"], record)}}
    (tmp_path / "verification.json").write_text(json.dumps(marks))
    monkeypatch.chdir(tmp_path.parent)
    monkeypatch.setattr(scoring_cli, "SUBMISSIONS", Path(tmp_path.name, "submissions"))
    elsewhere = tmp_path.parent / "preview"
    assert main(["score", "--reps", "200", "--out", str(elsewhere)]) == 0  # a new folder, no submissions of its own
    assert "| 1 | PPO |" in (elsewhere / "README.md").read_text()
    assert "| ✓ |" in (elsewhere / "README.md").read_text()


def test_score_uses_rliable_s_replicates_unless_told_and_refuses_a_non_positive_count(
    reference, tmp_path, capsys, monkeypatch
):
    reference("a.json", submission("A"))
    asked, real = [], board.score

    def recording(*args, **kwargs):  # scores with few replicates whatever was asked, to stay quick
        asked.append(kwargs["reps"])
        return real(*args, **{**kwargs, "reps": 20})

    monkeypatch.setattr(board, "score", recording)
    arguments = ["score", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]
    assert main(arguments) == 0 and main([*arguments, "--reps", "30"]) == 0
    assert asked == [metrics.BOOTSTRAP_REPS, 30]
    assert main([*arguments, "--reps", "0"]) == 2 and "--reps must be positive, got 0" in capsys.readouterr().err
    assert asked == [metrics.BOOTSTRAP_REPS, 30]


def test_a_file_claiming_to_be_a_reference_is_rejected_and_changes_no_one_s_comparison(write, reference, tmp_path):
    ppo = reference("ppo.json", submission("PPO"))
    kp = write("kp.json", submission("KP", {"cheetah-learned-kp-v2": [300.0, 500, 510]}))
    weak = {"cheetah-joints-v0": [1.0, 2, 3], "walker-joints-v0": [1.0, 2, 3]}
    claim = write("claim.json", submission("Weak PPO", weak, reference=True))
    accepted, rejected = load(ppo, kp, claim)
    assert [r.path for r in rejected] == [claim]
    assert rejected[0].problems == [
        'claim.json: reference: "reference": true is kept for kpbench\'s own reference submissions '
        "(listed in references.json); remove the field"
    ]
    assert {s.path.name: s.is_reference for s in accepted} == {"kp.json": False, "ppo.json": True}
    (entry,) = {t.name: e for t, e in board.score(accepted, {}, reps=50).items()}["learned-kp · black · 1M"]
    # (30, 50, 51) against the real reference's cheetah-joints runs (50, 52, 48): 0 + 1.5 + 2 of 9
    # pairs; against the claimed (0.1, 0.2, 0.3) it would be 1
    assert entry.improvement[0] == pytest.approx(3.5 / 9)


def test_an_edited_reference_is_rejected_until_it_is_recorded_again(reference, tmp_path):
    path = reference("ppo.json", submission("PPO"))
    data = json.loads(path.read_text())
    data["results"]["walker-joints-v0"]["seeds"][0]["return"] = 999.0
    path.write_text(json.dumps(data))
    accepted, rejected = load(path)
    assert not accepted and "reference: not the content references.json records for it" in rejected[0].problems[0]
    board.record_reference(path, board.references_path(path.parent))
    (accepted,), _ = load(path)
    assert accepted.is_reference


def test_the_committed_references_are_the_listed_files_and_only_they(tmp_path):
    folder = Path(__file__).resolve().parents[2] / "leaderboard"
    listing = board.read_references(folder / "references.json")
    claiming = {p.name for p in (folder / "submissions").glob("*.json") if json.loads(p.read_text()).get("reference")}
    assert listing and set(listing) == claiming
    accepted, rejected = board.load(sorted((folder / "submissions").glob("*.json")), listing)
    assert not rejected and {s.path.name for s in accepted if s.is_reference} == claiming


def test_a_malformed_reference_listing_stops_with_what_to_do(tmp_path):
    listing = tmp_path / "references.json"
    listing.write_text('["ppo.json"]')
    with pytest.raises(KpbenchError, match=r"references\.json: must map file names to sha256s; regenerate it"):
        board.read_references(listing)
