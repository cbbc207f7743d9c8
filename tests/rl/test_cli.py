import json

from kpbench.cli import main
from kpbench.rl import bench


def test_bench_train(monkeypatch, tmp_path, capsys):
    def run(tasks, iterations, threads, loads):
        return [bench.Row(tasks[0], "sync", 8, loads[0], threads[0], 2000.0, 0.7, 0.7, 10000.0)]

    monkeypatch.setattr(bench, "run", run)
    out = tmp_path / "bench.json"
    args = ["--tasks", "cheetah-joints", "--threads", "1", "--load", "idle", "--iterations", "1", "--json", str(out)]
    assert main(["bench", "train", *args]) == 0
    captured = capsys.readouterr()
    assert "cheetah-joints" in captured.out and "threads" in captured.out and f"wrote {out}" in captured.out
    (row,) = json.loads(out.read_text())["rows"]
    assert row["vs_env_only"] == 0.2 and json.loads(out.read_text())["iterations"] == 1
    assert captured.err == ""
