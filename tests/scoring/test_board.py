import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from kpbench import registry
from kpbench.cli import main
from kpbench.errors import KpbenchError
from kpbench.scoring import board, measurement, metrics, sandbox
from kpbench.scoring import cli as scoring_cli

from .conftest import load, submission


def _digests(folder):
    return {
        p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_scores_tracks_sorted_by_iqm_with_the_probability_of_improvement(measured, tmp_path):
    ppo = measured("ppo.json", submission("PPO"), is_reference=True)
    better = measured(
        "better.json",
        submission("Better", {"cheetah-joints-v0": [800.0, 850, 900], "walker-joints-v0": [900.0, 950, 920]}),
    )
    learned = measured("kp.json", submission("KP", {"cheetah-learned-kp-v3": [300.0, 400, 500]}))
    accepted, rejected = load(ppo, better, learned)
    assert not rejected
    scored = board.score(accepted, measurement.load(tmp_path), reps=200)
    tracks = {track.name: entries for track, entries in scored.tracks.items()}
    assert list(tracks) == ["joints · black · 1M", "learned-kp · black · 1M"]
    joints = tracks["joints · black · 1M"]
    assert [e.submission.method for e in joints] == ["Better", "PPO"]
    expected = metrics.iqm([metrics.normalize([800, 850, 900]), metrics.normalize([900, 950, 920])])
    assert joints[0].metrics["IQM"][0] == pytest.approx(expected)
    assert joints[0].improvement[0] == 1.0 and joints[1].improvement[0] == 0.5  # vs itself: a coin flip
    kp = tracks["learned-kp · black · 1M"][0]
    # against the reference's cheetah-joints runs (50, 52, 48): of 9 pairs, 50 > 48 wins, 50 = 50 ties
    assert kp.improvement[0] == pytest.approx(1.5 / 9) and np.allclose(kp.scores["cheetah-learned-kp-v3"], [30, 40, 50])


def test_a_broken_submission_is_listed_and_never_stops_the_others(write, measured, tmp_path, capsys):
    measured("good.json", submission("Good"))
    write("broken.json", "{not json")
    write("invalid.json", submission("Invalid", {"walker-joints-v0": [1.0, 2.0]}))
    assert main(["score", "--reps", "200", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "rejected: broken.json: not readable JSON" in err
    assert "rejected: invalid.json: results.walker-joints-v0.seeds: 2 seed(s)" in err
    assert "2 submission(s) rejected" in err
    readme = (tmp_path / "README.md").read_text()
    assert "| 1 | Good |" in readme and "`broken.json`" in readme and "`invalid.json`" in readme


def test_the_same_submissions_give_byte_identical_outputs(measured, tmp_path):
    measured("a.json", submission("A"), is_reference=True)
    measured("b.json", submission("B", {"cheetah-true-kp-v0": [100.0, 200, 300, 400, 500]}))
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


def test_charts_of_a_track_the_board_no_longer_has_are_removed_and_nothing_else(measured, tmp_path):
    measured("a.json", submission("A"), is_reference=True)
    plots = tmp_path / "plots"
    plots.mkdir()
    for name in ("learned-kp-black-1M-intervals.png", "learned-kp-black-1M-tasks.svg", "mine.png", "my-tasks.svg"):
        (plots / name).write_text("old")
    assert main(["score", "--reps", "50", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]) == 0
    left = {p.name for p in plots.iterdir()}
    assert "learned-kp-black-1M-intervals.png" not in left and "learned-kp-black-1M-tasks.svg" not in left
    assert {"mine.png", "my-tasks.svg", "joints-black-1M-intervals.png"} <= left


def test_the_joints_twin_is_the_current_joints_task_whatever_the_version(measured, tmp_path):
    assert board._joints_twin("walker-learned-kp-v2") == "walker-joints-v0"
    assert board._joints_twin("cheetah-true-kp-textured-v0") == "cheetah-joints-textured-v0"
    ppo = measured("ppo.json", submission("PPO"), is_reference=True)
    walker = measured("kpw.json", submission("KPW", {"walker-learned-kp-v3": [700.0, 800, 900]}))
    accepted, _ = load(ppo, walker)
    scored = board.score(accepted, measurement.load(tmp_path), reps=50)
    (kp,) = {t.name: e for t, e in scored.tracks.items()}["learned-kp · black · 1M"]
    # against the reference's walker-joints runs (70, 65, 80): 70 ties 70, beats 65; 80 ties 80, ...
    assert kp.improvement[0] == pytest.approx(7 / 9)


def test_each_entry_shows_its_simulator_and_a_different_one_is_warned_about(measured, tmp_path, capsys):
    versions = {"mujoco": "4.0.1", "dm_control": "1.0.52", "torch": "2.13.0"}
    measured("ppo.json", submission("PPO", software=versions), is_reference=True)
    measured("same.json", submission("Same", software={**versions, "torch": "2.14.0"}))
    measured("older.json", submission("Older", software={**versions, "mujoco": "3.3.0"}))
    measured("silent.json", submission("Silent"))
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
    assert "| mujoco 3.3.0, dm_control 1.0.52 |" in readme and "| not stated |" in readme
    assert "- ⚠ older.json (Older): mujoco 3.3.0" in readme
    assert "mujoco 3.3.0 (reference 4.0.1)" in (tmp_path / "board" / "index.html").read_text()


def test_a_board_written_elsewhere_reads_the_leaderboard_s_submissions_and_measurements(
    measured, tmp_path, monkeypatch
):
    measured("ppo.json", submission("PPO"), is_reference=True)
    monkeypatch.chdir(tmp_path.parent)
    monkeypatch.setattr(scoring_cli, "SUBMISSIONS", Path(tmp_path.name, "submissions"))
    elsewhere = tmp_path.parent / "preview"
    assert main(["score", "--reps", "200", "--out", str(elsewhere)]) == 0  # a new folder, no submissions of its own
    readme = (elsewhere / "README.md").read_text()
    assert "| 1 | PPO |" in readme and "| 59.2 [" in readme  # the IQM of the measured 50, 52, 65, 70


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


def test_a_file_claiming_to_be_a_reference_is_rejected_and_changes_no_one_s_comparison(measured, tmp_path):
    ppo = measured("ppo.json", submission("PPO"), is_reference=True)
    kp = measured("kp.json", submission("KP", {"cheetah-learned-kp-v3": [300.0, 500, 510]}))
    weak = {"cheetah-joints-v0": [1.0, 2, 3], "walker-joints-v0": [1.0, 2, 3]}
    claim = measured("claim.json", submission("Weak PPO", weak, reference=True))
    accepted, rejected = load(ppo, kp, claim)
    assert [r.path for r in rejected] == [claim]
    assert rejected[0].problems == [
        'claim.json: reference: "reference": true is kept for kpbench\'s own reference submissions '
        "(listed in references.json); remove the field"
    ]
    assert {s.path.name: s.is_reference for s in accepted} == {"kp.json": False, "ppo.json": True}
    scored = board.score(accepted, measurement.load(tmp_path), reps=50)
    (entry,) = {t.name: e for t, e in scored.tracks.items()}["learned-kp · black · 1M"]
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


def test_an_inflated_claim_is_shown_beside_the_measurement_and_ranks_by_the_measurement(measured, tmp_path):
    # the walker-joints policy: claims 640, re-runs at 445.6; the board ranked the claim
    ppo = measured("ppo.json", submission("PPO"), is_reference=True)
    inflated = submission("Inflated", {"walker-joints-v0": [640.0] * 3})
    path = measured("inflated.json", inflated, means={"walker-joints-v0": [445.6, 450.0, 440.0]})
    honest = measured("honest.json", submission("Honest", {"walker-joints-v0": [500.0] * 3}))
    accepted, _ = load(ppo, path, honest)
    scored = board.score(accepted, measurement.load(tmp_path), reps=50)
    entries = {e.submission.method: e for e in scored.tracks[next(iter(scored.tracks))]}
    assert [e.submission.method for e in scored.tracks[next(iter(scored.tracks))]] == ["PPO", "Honest", "Inflated"]
    assert entries["Inflated"].metrics["IQM"][0] == pytest.approx(44.52)  # the mean of 44.56, 45.0, 44.0
    assert entries["Inflated"].claimed_mean == pytest.approx(64.0)
    # P(> PPO joints) compares measurements: 44.5 against the reference's measured 65, 70, 80
    assert entries["Inflated"].improvement[0] == 0.0


def test_a_result_without_policies_is_listed_as_claimed_and_compared_with_nothing(measured, write, tmp_path):
    ppo = measured("ppo.json", submission("PPO"), is_reference=True)
    claims = write("claims.json", submission("Claims", {"walker-joints-v0": [1000.0] * 3}))
    accepted, _ = load(ppo, claims)
    scored = board.score(accepted, measurement.load(tmp_path), reps=50)
    assert [e.submission.method for entries in scored.tracks.values() for e in entries] == ["PPO"]
    (unmeasured,) = scored.unmeasured
    assert (unmeasured.submission.method, unmeasured.task, unmeasured.reason) == (
        "Claims",
        "walker-joints-v0",
        "no policies: claims only",
    )
    assert unmeasured.claimed_mean == 100.0


def test_a_reference_without_measurements_gives_no_one_a_probability_of_improvement(measured, reference, tmp_path):
    ppo = reference("ppo.json", submission("PPO"))  # claims only: its claims never stand in for a measurement
    kp = measured("kp.json", submission("KP", {"walker-learned-kp-v3": [700.0, 800, 900]}))
    accepted, _ = load(ppo, kp)
    scored = board.score(accepted, measurement.load(tmp_path), reps=50)
    ((entry,),) = scored.tracks.values()
    assert entry.improvement is None and len(scored.unmeasured) == 2


def test_a_record_that_fails_its_checks_measures_nothing(measured, tmp_path):
    path = measured("x.json", submission("X", {"walker-joints-v0": [500.0] * 3}))
    records = measurement.load(tmp_path)
    name = sorted(records.measurements)[0]
    records.measurements[name]["mean"] = 999.0  # edited by hand, without its returns
    records.save(tmp_path)
    accepted, _ = load(path)
    scored = board.score(accepted, measurement.load(tmp_path), reps=50)
    assert not scored.tracks and "its measurement record fails a check (mean 999.0" in scored.unmeasured[0].reason


def test_one_task_under_two_spellings_is_rejected_naming_both(write):
    data = submission("Two", {"walker-joints-v0": [500.0] * 3})
    data["results"]["walker-joints-black-v0"] = {"env_steps": 1_000_000, "seeds": [{"seed": i} for i in range(3)]}
    accepted, rejected = load(write("two.json", data))
    assert not accepted
    assert rejected[0].problems == [
        "two.json: results.walker-joints-black-v0: walker-joints-black-v0 and walker-joints-v0 are one task, "
        "walker-joints-v0; give each task once, under its id"
    ]


def test_one_policy_file_for_several_seeds_is_refused(write):
    data = submission("One", {"walker-joints-v0": [500.0] * 3})
    for i, entry in enumerate(data["results"]["walker-joints-v0"]["seeds"]):
        entry["policy"] = f"copy-{i}.onnx"
        write(entry["policy"], b"the same bytes")  # three names, one file
    accepted, rejected = load(write("one.json", data))
    assert not accepted and rejected[0].problems[0] == (
        "one.json: results.walker-joints-v0: seeds 0 and 1 ship the same policy file (one sha256); "
        "a seed is an independent training run: ship each seed's own"
    )
    for entry in data["results"]["walker-joints-v0"]["seeds"]:
        entry["policy"] = "copy-0.onnx"  # one name for all
    _, rejected = load(write("one.json", data))
    assert "seeds[1].policy: the file seeds[0] names; a seed is an independent training run" in rejected[0].problems[0]


def test_the_work_a_submission_asks_for_is_bounded_before_any_run(write, reference):
    # the format allows 100 tasks x 100 seeds; the budget bounds what a file may ask of the measurer
    tasks = [t for t in registry.list_tasks() if "learned-kp" not in t and "heldout" not in t][:11]
    data = submission("Big", {t: [1.0] * 3 for t in tasks})
    for task_id, result in data["results"].items():
        for entry in result["seeds"]:
            entry["policy"] = f"{task_id}-{entry['seed']}.onnx"
            write(entry["policy"], entry["policy"].encode())
    policies = len(tasks) * 3
    assert policies * measurement.DEFAULT_PLAN.most > board.BUDGET_EPISODES
    accepted, rejected = load(write("big.json", data))
    assert not accepted and rejected[0].problems == [
        f"big.json: asks for up to {policies * 100:,} measured episodes ({policies} policies x 100); a submission "
        f"gets at most {board.BUDGET_EPISODES:,}: split it into several files"
    ]
    (ppo,), rejected = load(reference("ppo.json", data))  # kpbench's references are exempt
    assert not rejected and len(ppo.measurements_needed()) == policies


def test_a_plug_in_s_task_is_no_track(write, monkeypatch):
    heights = dataclasses.replace(registry.spec("walker-joints-v0"), observation="heights")
    monkeypatch.setattr(registry, "REGISTRY", registry.Registry([*registry.REGISTRY.specs.values(), heights]))
    _, rejected = load(write("plugin.json", submission("P", {"walker-heights-v0": [900.0] * 3})))
    assert rejected[0].problems == [
        "plugin.json: results.walker-heights-v0.task: walker-heights-v0 is a plug-in's task (observation 'heights'); "
        "the board ranks kpbench's built-in tasks only (`kpbench list`)"
    ]


def test_a_byte_copy_of_another_submission_s_policy_is_refused_naming_whose_it_is(measured, write, tmp_path):
    ppo = measured("ppo.json", submission("PPO"), is_reference=True)
    copy = submission("Copy", {"walker-joints-v0": [999.0, 999.0, 999.0]})
    for entry in copy["results"]["walker-joints-v0"]["seeds"]:  # the reference's own files, renamed
        entry["policy"] = f"copied-{entry['seed']}.onnx"
        write(entry["policy"], (tmp_path / "submissions" / f"ppo-walker-joints-v0-{entry['seed']}.onnx").read_bytes())
    theirs = submission("T", {"cheetah-joints-v0": [1.0] * 3}, authors=["T. Theirs"])
    mine = submission("M", {"cheetah-joints-v0": [2.0] * 3}, authors=["M. Mine"])
    for name, data in (("theirs", theirs), ("mine", mine)):  # two others sharing one file (seed 1's)
        for entry in data["results"]["cheetah-joints-v0"]["seeds"]:
            entry["policy"] = f"{name}-{entry['seed']}.onnx"
            write(entry["policy"], f"{name} {entry['seed']}".encode() if entry["seed"] != 1 else b"one policy")
    paths = [ppo, write("copy.json", copy), write("theirs.json", theirs), write("mine.json", mine)]
    accepted, rejected = load(*paths)
    assert [s.path.name for s in accepted] == ["ppo.json"]
    problems = {r.path.name: r.problems for r in rejected}
    assert len(problems["copy.json"]) == 3 and all(
        "is also shipped by ppo.json (results.walker-joints-v0 seed" in p
        and "a copy of a kpbench reference policy" in p
        for p in problems["copy.json"]
    )
    assert "also shipped by theirs.json" in problems["mine.json"][0]
    assert "also shipped by mine.json" in problems["theirs.json"][0]
    # scored beside the shipped references, a copy of a shipped reference policy is refused as well
    _, (refused,) = board.load([paths[1]], beside=accepted)
    assert "a copy of a kpbench reference policy" in refused.problems[0]


def test_a_record_measured_under_a_plan_of_its_own_ranks_nowhere(measured, tmp_path):
    accepted, _ = load(measured("m.json", submission("M", {"walker-joints-v0": [500.0] * 3})))
    records = measurement.load(tmp_path)
    name = sorted(records.measurements)[0]
    task_id, sha256 = records.measurements[name]["task"], records.measurements[name]["policy_sha256"]
    # one episode of 999, consistent in every field, under the one-episode plan it declares
    one = measurement.measure(
        task_id, sha256, lambda seeds: np.full(len(seeds), 999.0), measurement.Plan(1, 1, 10.0, 1)
    )
    assert measurement.problems(name, one, measurement.Plan(1, 1, 10.0, 1)) == []
    records.measurements[name] = one
    scored = board.score(accepted, records, reps=20)
    assert not scored.tracks and "is not kpbench's plan" in scored.unmeasured[0].reason


def test_a_copy_of_someone_s_policy_cannot_delete_their_measurements(measured, write, tmp_path):
    measured("victim.json", submission("Victim", {"walker-joints-v0": [500.0] * 3}))
    before = measurement.load(tmp_path).measurements
    griefer = submission("Griefer", {"walker-joints-v0": [1.0] * 3}, authors=["G. Griefer"])
    for entry in griefer["results"]["walker-joints-v0"]["seeds"]:
        entry["policy"] = f"g{entry['seed']}.onnx"
        stolen = tmp_path / "submissions" / "victim-walker-joints-v0-0.onnx"  # one of the victim's files
        write(entry["policy"], stolen.read_bytes() if entry["seed"] == 0 else f"own {entry['seed']}".encode())
    write("griefer.json", griefer)
    folder = str(tmp_path / "submissions")
    nothing = sandbox.Limits(startup_seconds=0, seconds_per_episode=0, memory_bytes=1 << 30)
    with pytest.raises(scoring_cli.RejectedSubmissions, match="2 submission"):  # both refused, nothing run
        scoring_cli.run([], measure=True, reps=20, submissions=folder, limits=nothing)
    assert measurement.load(tmp_path).measurements == before  # kept for when the copy is gone


def _renamed(model: bytes, note: str) -> bytes:
    """``model`` with a new doc string, producer and initializer name: other bytes, the same network."""
    import onnx

    proto = onnx.load_from_string(model)
    proto.doc_string, proto.producer_name = note, note
    old = proto.graph.initializer[0].name
    proto.graph.initializer[0].name = f"{old}_{note}"
    for node in proto.graph.node:
        node.input[:] = [f"{old}_{note}" if i == old else i for i in node.input]
    return proto.SerializeToString()


def test_one_network_under_new_names_is_one_policy_for_the_seeds_and_the_copy_checks(write, tmp_path):
    from . import onnx_models

    model = onnx_models.linear(0.3)
    one = submission("One", {"cheetah-joints-v0": [1.0] * 3})
    for entry in one["results"]["cheetah-joints-v0"]["seeds"]:  # one trained policy as three "seeds"
        entry["policy"] = f"one-{entry['seed']}.onnx"
        write(entry["policy"], _renamed(model, f"seed{entry['seed']}"))
    assert (
        len({hashlib.sha256((tmp_path / "submissions" / f"one-{i}.onnx").read_bytes()).digest() for i in range(3)}) == 3
    )
    _, (refused,) = load(write("one.json", one))
    assert "seeds 0 and 1 ship the same network (files that differ only in names or metadata)" in refused.problems[0]
    theirs = submission("T", {"cheetah-joints-v0": [1.0] * 3}, authors=["T. Theirs"])
    mine = submission("M", {"cheetah-joints-v0": [1.0] * 3}, authors=["M. Mine"])
    for name, data in (("theirs", theirs), ("mine", mine)):
        for entry in data["results"]["cheetah-joints-v0"]["seeds"]:
            entry["policy"] = f"{name}-{entry['seed']}.onnx"
            scale = 0.1 * entry["seed"] + (0.05 if name == "theirs" else 0.07)
            shipped = onnx_models.linear(0.9) if entry["seed"] == 2 else onnx_models.linear(scale)
            write(entry["policy"], _renamed(shipped, name) if name == "mine" else shipped)  # seed 2: theirs, renamed
    accepted, rejected = load(write("theirs.json", theirs), write("mine.json", mine))
    problems = {r.path.name: r.problems for r in rejected}
    assert not accepted and "its policy's network (the same but for names or metadata)" in problems["mine.json"][0]
    assert "is also shipped by theirs.json (results.cheetah-joints-v0 seed 2)" in problems["mine.json"][0]


def test_a_submission_named_as_the_reference_is_refused(measured):
    ppo = measured("ppo.json", submission("PPO (rsl-rl)"), is_reference=True)
    twin = measured("twin.json", submission("  ppo  (RSL-RL) ", {"walker-joints-v0": [999.0] * 3}))
    accepted, (refused,) = load(ppo, twin)
    assert [s.path.name for s in accepted] == ["ppo.json"]
    assert refused.problems == [
        "twin.json: method: '  ppo  (RSL-RL) ' is the name of kpbench's reference entry (ppo.json); name your "
        "method so that readers can tell them apart"
    ]


def test_one_team_may_split_its_results_over_files_that_share_policies(write, tmp_path):
    # textured-trained policies, evaluated on held-out textures in a second file to stay in budget
    first = submission("Team", {"walker-learned-kp-textured-v2": [300.0] * 3})
    second = submission("Team", {"walker-learned-kp-textured-heldout-v2": [280.0] * 3})
    for data in (first, second):
        for entry in next(iter(data["results"].values()))["seeds"]:
            entry["policy"] = f"t{entry['seed']}.onnx"
            write(entry["policy"], f"textured {entry['seed']}".encode())
    second["results"]["walker-learned-kp-textured-heldout-v2"]["trained_on"] = "walker-learned-kp-textured-v2"
    other = {**second, "authors": ["Someone Else"]}
    accepted, rejected = load(write("one.json", first), write("two.json", second))
    assert [s.path.name for s in accepted] == ["one.json", "two.json"] and not rejected
    _, rejected = load(write("one.json", first), write("other.json", other))
    assert {r.path.name for r in rejected} == {"one.json", "other.json"}


def test_a_reference_s_name_dressed_in_invisible_or_compatibility_characters_is_still_its_name(measured):
    ppo = measured("ppo.json", submission("PPO (rsl-rl)"), is_reference=True)
    for i, name in enumerate(["\uff30\uff30\uff2f (rsl-rl)", "PPO\u0301 (rsl-rl)", "P\u034fPO (RSL-RL)"]):
        twin = measured(f"twin{i}.json", submission(name, {"walker-joints-v0": [999.0] * 3}))
        _, (refused,) = load(ppo, twin)
        assert "is the name of kpbench's reference entry" in refused.problems[0], name


def test_claiming_the_same_authors_does_not_share_a_policy_for_the_same_task(write, tmp_path):
    victim = submission("Victim", {"cheetah-joints-v0": [1.0] * 3})
    for entry in victim["results"]["cheetah-joints-v0"]["seeds"]:
        entry["policy"] = f"v{entry['seed']}.onnx"
        write(entry["policy"], f"victim {entry['seed']}".encode())
    copier = {**victim, "method": "Copier"}  # the same authors, the same files, the same task
    blank = submission("\u0301\u0302", {"walker-joints-v0": [1.0] * 3})
    _, rejected = load(write("victim.json", victim), write("copier.json", copier), write("blank.json", blank))
    problems = {r.path.name: r.problems for r in rejected}
    assert {"victim.json", "copier.json"} <= set(problems) and "also shipped by" in problems["copier.json"][0]
    assert problems["blank.json"] == ["blank.json: method: shows no visible character; name your method"]
