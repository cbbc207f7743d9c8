import json
import shutil

import pytest

from kpbench.cli import main
from kpbench.fileio import file_sha256
from kpbench.rl.report import PolicyMismatchError, collect, figure_of, load_results, plot, report


def test_collect_copies_finished_runs_and_report_plots_and_tabulates_them(tiny_run, tmp_path):
    out, result = tiny_run
    runs = tmp_path / "sweep"
    for seed in (1, 2):
        folder = runs / "cheetah-joints-v0" / f"seed{seed}"
        shutil.copytree(out, folder, ignore=shutil.ignore_patterns("rsl_rl", "checkpoint.pt"))
        data = json.loads((folder / "result.json").read_text())
        (folder / "result.json").write_text(json.dumps({**data, "seed": seed}))
    (runs / "walker-joints-v0" / "seed0").mkdir(parents=True)  # unfinished: no result.json
    baselines = tmp_path / "baselines"
    copied = collect(runs, baselines)
    assert [p.name for p in copied] == ["cheetah-joints-v0-seed1.json", "cheetah-joints-v0-seed2.json"]
    assert (baselines / "policies" / "cheetah-joints-v0-seed2.onnx").read_bytes() == (out / "policy.onnx").read_bytes()
    table = report(baselines / "results", baselines)
    mean = result["final"]["mean"]
    assert f"| cheetah-joints-v0 | 2 | 64 | {mean:.1f} ± 0.0 |" in table and "432.6 ± 82.5" in table
    assert (baselines / "learning_curves.png").stat().st_size > 10_000
    written = (baselines / "RESULTS.md").read_text()
    assert table in written and "Generalization" not in written  # no textured runs, no such table


def test_collect_copies_the_policies_a_run_kept_at_shorter_budgets(tiny_run, tmp_path):
    out, _ = tiny_run
    folder = tmp_path / "sweep" / "cheetah-joints-v0" / "seed1"
    shutil.copytree(out, folder, ignore=shutil.ignore_patterns("rsl_rl", "checkpoint.pt"))
    (folder / "policy-32.onnx").write_bytes(b"the policy at 32 steps")
    data = json.loads((folder / "result.json").read_text())
    kept = {"env_steps": 32, "policy": "policy-32.onnx", "policy_sha256": file_sha256(folder / "policy-32.onnx")}
    (folder / "result.json").write_text(json.dumps({**data, "policies_at": [kept]}))
    [copied] = collect(tmp_path / "sweep", tmp_path / "baselines")
    assert json.loads(copied.read_text())["policies_at"] == [
        {**kept, "policy": "../policies/cheetah-joints-v0-seed1-32.onnx"}
    ]
    assert (
        tmp_path / "baselines" / "policies" / "cheetah-joints-v0-seed1-32.onnx"
    ).read_bytes() == b"the policy at 32 steps"


def _sweep_of_one(tiny_run, tmp_path):
    out, _ = tiny_run
    folder = tmp_path / "sweep" / "cheetah-joints-v0" / "seed1"
    shutil.copytree(out, folder, ignore=shutil.ignore_patterns("rsl_rl", "checkpoint.pt"))
    return folder


def test_collect_refuses_a_policy_that_is_not_the_one_its_result_records(tiny_run, tmp_path, capsys):
    folder = _sweep_of_one(tiny_run, tmp_path)
    newer = tmp_path / "sweep" / "cheetah-joints-v0" / "seed2"
    shutil.copytree(folder, newer)
    (newer / "policy.onnx").write_bytes((newer / "policy.onnx").read_bytes() + b"\0")  # a newer run's policy
    assert main(["baselines", "collect", str(tmp_path / "sweep"), "--baselines", str(tmp_path / "baselines")]) == 2
    [line] = capsys.readouterr().err.splitlines()
    assert f"{newer / 'policy.onnx'} (sha256 " in line and f"is not the policy {newer / 'result.json'} records" in line
    assert not (tmp_path / "baselines").exists()  # nothing copied, not even the good run


def test_collect_refuses_a_kept_policy_that_differs_and_a_result_without_sha256s(tiny_run, tmp_path):
    folder = _sweep_of_one(tiny_run, tmp_path)
    (folder / "policy-32.onnx").write_bytes(b"another policy")
    data = json.loads((folder / "result.json").read_text())
    kept = {"env_steps": 32, "policy": "policy-32.onnx", "policy_sha256": data["policy_sha256"]}
    (folder / "result.json").write_text(json.dumps({**data, "policies_at": [kept]}))
    with pytest.raises(PolicyMismatchError, match=r"policy-32\.onnx \(sha256 [0-9a-f]{12}\.\.\.\) is not the policy"):
        collect(tmp_path / "sweep", tmp_path / "baselines")
    (folder / "result.json").write_text(json.dumps({k: v for k, v in data.items() if k != "policy_sha256"}))
    with pytest.raises(PolicyMismatchError, match=r"records no policy_sha256 for policy\.onnx"):
        collect(tmp_path / "sweep", tmp_path / "baselines")


def test_report_counts_only_the_newest_version_of_a_task(tiny_run, tmp_path):
    _, result = tiny_run
    results = tmp_path / "results"
    results.mkdir()
    for version, seeds in ((0, (0, 1)), (1, (0,))):
        task = {**result["task"], "id": f"cheetah-joints-v{version}", "version": version}
        for seed in seeds:
            (results / f"{task['id']}-seed{seed}.json").write_text(json.dumps({**result, "task": task, "seed": seed}))
    table = report(results, tmp_path)
    assert "| cheetah-joints-v1 | 1 |" in table and "cheetah-joints-v0" not in table


def test_a_confidence_run_sees_the_confidences_and_is_its_own_row(tiny_run, tmp_path, capsys):
    from kpbench.rl.config import config_dir
    from kpbench.rl.train import train
    from kpbench.scoring.reference import submission

    from .conftest import TINY

    folder = tmp_path / "sweep" / "cheetah-learned-kp" / "seed0"
    # one evaluation episode: each learned-kp episode renders and detects 1,000 frames
    tiny = {**TINY, "env": {"num_envs": 2, "vectorization": "sync"}, "evaluation": {"every_steps": 32, "episodes": 1}}
    result = train(
        "cheetah-learned-kp", 32, 0, folder, config_dir() / "learned-kp-confidence.toml", tiny, progress=False
    )
    assert result["task"]["include_confidence"] and result["config"]["env"]["include_confidence"]
    with open(folder / "policy.onnx", "rb") as onnx_file:
        import onnx

        graph = onnx.load(onnx_file).graph
    width = graph.input[0].type.tensor_type.shape.dim[1].dim_value
    assert width == 3 * 10 + 9  # 10 keypoints (x, y) and the velocities, then the 10 confidences
    evaluate = ["evaluate", "cheetah-learned-kp", "--policy", str(folder / "policy.onnx"), "--episodes", "1"]
    assert main(evaluate) == 2 and "evaluate with --include-confidence" in capsys.readouterr().err
    assert main([*evaluate, "--seed", "1000000000", "--include-confidence", "--json", str(tmp_path / "e.json")]) == 0
    replay = json.loads((tmp_path / "e.json").read_text())
    assert replay["task"]["include_confidence"] and replay["returns"] == result["final"]["returns"][:1]
    _, plain = tiny_run
    results = tmp_path / "baselines" / "results"
    collect(tmp_path / "sweep", tmp_path / "baselines")
    assert [p.name for p in results.iterdir()] == [f"{result['task']['id']}-confidence-seed0.json"]
    table = report(results, tmp_path)
    assert f"| {result['task']['id']}-confidence | 1 | 32 |" in table
    # not a benchmark task: the leaderboard's reference submission leaves it out
    confidence = json.loads((results / f"{result['task']['id']}-confidence-seed0.json").read_text())
    for seed in (1, 2, 3):
        (results / f"confidence-seed{seed}.json").write_text(json.dumps({**confidence, "seed": seed}))
        (results / f"cheetah-joints-v0-seed{seed}.json").write_text(json.dumps({**plain, "seed": seed}))
    made = submission(results, tmp_path / "ref.json")
    assert list(made["results"]) == ["cheetah-joints-v0"]


def test_textured_runs_get_a_generalization_table_and_the_kept_verdicts_are_appended(tiny_run, tmp_path):
    _, result = tiny_run
    results = tmp_path / "results"
    results.mkdir()
    task = {**result["task"], "id": "cheetah-joints-textured-v0", "background": "textured"}
    for seed, (final, held) in enumerate([(400.0, 300.0), (500.0, 350.0)]):
        run = {**result, "task": task, "seed": seed, "final": {**result["final"], "mean": final}}
        run["heldout"] = {"task": "cheetah-joints-textured-heldout-v0", "mean": held}
        (results / f"cheetah-joints-textured-v0-seed{seed}.json").write_text(json.dumps(run))
    (tmp_path / "VERDICTS.md").write_text("## Verdicts\n\nheld-out textures cost 125 points.\n")
    text = report(results, tmp_path)
    row = "| cheetah-joints-textured-v0 | cheetah-joints-textured-heldout-v0 | 2 | 64 "
    row += "| 450.0 ± 50.0 | 325.0 ± 25.0 | -125.0 |"
    assert row in text
    written = (tmp_path / "RESULTS.md").read_text()
    assert row in written and written.rstrip().endswith("held-out textures cost 125 points.")


def test_textured_runs_are_drawn_beside_black_ones_with_their_held_out_return(tiny_run, tmp_path):
    _, result = tiny_run
    results = tmp_path / "results"
    results.mkdir()
    textured = {**result["task"], "id": "cheetah-joints-textured-v0", "background": "textured"}
    (results / "cheetah-joints-v0-seed0.json").write_text(json.dumps(result))
    for seed in (0, 1):
        run = {**result, "task": textured, "seed": seed}
        if seed == 0:  # a family whose seeds are not all evaluated held out gets no marker
            run["heldout"] = {"task": "cheetah-joints-textured-heldout-v0", "mean": 1.0}
        (results / f"cheetah-joints-textured-v0-seed{seed}.json").write_text(json.dumps(run))
        legends = plot(load_results(results), tmp_path / f"curves{seed}.png")
        labels = legends["cheetah (run): joints"]
        assert labels[:2] == ["cheetah-joints-v0 (1 seeds)", f"cheetah-joints-textured-v0 ({seed + 1} seeds)"]
        assert ("held-out textures" in labels[-1]) == (seed == 0)
        assert legends["walker (walk): joints"] == []


def test_no_legend_covers_a_panel_s_curves(tiny_run, tmp_path):
    import matplotlib.pyplot as plt

    _, result = tiny_run
    results = tmp_path / "results"
    results.mkdir()
    (results / "cheetah-joints-v0-seed0.json").write_text(json.dumps(result))
    true_kp = {**result["task"], "id": "cheetah-true-kp-v0", "observation": "true-kp"}
    (results / "cheetah-true-kp-v0-seed0.json").write_text(json.dumps({**result, "task": true_kp}))
    figure, _ = figure_of(load_results(results))
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    drawn = [axis for axis in figure.axes if axis.get_legend() is not None]
    assert len(drawn) == 2  # cheetah's joints and true-kp panels; walker's stay empty
    for axis in drawn:
        legend = axis.get_legend().get_window_extent(renderer)
        assert not any(legend.overlaps(other.get_window_extent(renderer)) for other in figure.axes)
    plt.close(figure)
