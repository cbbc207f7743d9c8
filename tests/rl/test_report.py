import json
import shutil

from kpbench.rl.report import collect, report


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
    assert table in (baselines / "RESULTS.md").read_text()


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
