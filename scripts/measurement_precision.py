"""How precise the board's measurements are: each recorded measurement's episodes, mean, spread and
standard error, and per task how many reached the plan's target standard error, read from
``leaderboard/measurements.json`` (no policy is run). Writes ``leaderboard/measurement-precision.json``;
SUBMITTING.md quotes it.

    python scripts/measurement_precision.py [--leaderboard leaderboard]
"""

from __future__ import annotations

import argparse
import statistics
from collections import defaultdict
from dataclasses import asdict
from pathlib import Path

from kpbench.fileio import write_json_atomic
from kpbench.scoring import board, measurement

OUTPUT = "measurement-precision.json"


def precision(folder: Path) -> dict:
    """Per record and per task: the precision of ``folder``'s measurements."""
    records = measurement.load(folder)
    submissions = sorted((folder / "submissions").glob("*.json"))
    accepted, _ = board.load(submissions, board.read_references(board.references_path(folder / "submissions")))
    named = {}  # record key -> (submission file, training seed), the first that ships it
    for submission in accepted:
        for task_id, result in submission.results.items():
            for entry, policy in zip(result["seeds"], submission.policies.get(task_id, [])):
                if policy is not None and policy.sha256 is not None:
                    named.setdefault(measurement.key(task_id, policy.sha256), (submission.path.name, entry["seed"]))
    rows, by_task = [], defaultdict(list)
    for name, record in sorted(records.measurements.items()):
        file, seed = named.get(name, (None, None))
        row = {
            "task": record["task"],
            "submission": file,
            "seed": seed,
            "episodes": record["episodes"],
            "mean": round(record["mean"], 1),
            "spread": round(measurement.spread(record["returns"]), 1),
            "standard_error": round(record["standard_error"], 1),
        }
        rows.append(row)
        by_task[record["task"]].append(row)
    plan = measurement.DEFAULT_PLAN
    tasks = {
        task: {
            "measurements": len(found),
            "median_standard_error": round(statistics.median(r["standard_error"] for r in found), 1),
            "largest_standard_error": max(r["standard_error"] for r in found),
            "reached_target": sum(r["standard_error"] <= plan.target_se for r in found),
            "mean_episodes": round(statistics.mean(r["episodes"] for r in found), 1),
        }
        for task, found in sorted(by_task.items())
    }
    return {"plan": asdict(plan), "tasks": tasks, "measurements": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leaderboard", default=str(Path(__file__).resolve().parent.parent / "leaderboard"))
    folder = Path(parser.parse_args().leaderboard)
    report = precision(folder)
    write_json_atomic(folder / OUTPUT, report, end="\n")
    for task, summary in report["tasks"].items():
        print(f"{task}: {summary}")
    print(f"wrote {folder / OUTPUT}")


if __name__ == "__main__":
    main()
