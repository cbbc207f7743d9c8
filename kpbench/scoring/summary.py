"""The README's results table, made from the leaderboard's measurements so that it cannot drift.

The README shows one table: the reference PPO at 1M env steps on the black background, one row a
robot, one column an observation (learned-kp once per detector version: v2's results stay beside
v3's), each cell the mean ± std over training seeds of kpbench's own
measurement of each seed's policy (``measurement``: 30 to 100 episodes on fresh seeds). A test
(``tests/scoring/test_summary.py``) checks that the README holds exactly the table this module
prints from the committed board; after ``kpbench score --measure``, paste the output of
``python -m kpbench.scoring.summary`` into the README.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from kpbench import registry
from kpbench.errors import KpbenchError
from kpbench.scoring import board, measurement

LEADERBOARD = Path("leaderboard")  # of a clone, run from its root, as ``kpbench score`` reads it
ROBOTS = ("cheetah", "walker")
# column: the task's name after the robot (a version pins one) -> its heading
COLUMNS = {
    "joints": "joints",
    "true-kp": "true-kp",
    "learned-kp-v2": "learned-kp (v2 detectors)",
    "learned-kp-v3": "learned-kp (v3 detectors)",
}
ENV_STEPS = 1_000_000


def reference_means(folder: str | os.PathLike = LEADERBOARD) -> dict[tuple[str, str], np.ndarray]:
    """(robot, column) -> the measured mean return of each seed of the reference PPO's 1M-step
    result on the black task of that column (``COLUMNS``; only results measured whole)."""
    folder = Path(folder)
    submissions = folder / "submissions"
    paths = sorted(submissions.glob("*.json"))
    if not paths:
        raise KpbenchError(f"no submissions in {submissions}: run this from the root of a kpbench clone")
    accepted, _ = board.load(paths, board.read_references(board.references_path(submissions)))
    records = measurement.load(folder)
    found: dict[tuple[str, str], np.ndarray] = {}
    for submission in accepted:
        if not submission.is_reference:
            continue
        for robot in ROBOTS:
            for column in COLUMNS:
                task_id = registry.spec(f"{robot}-{column}").id
                result = submission.results.get(task_id)
                if result is None or result["env_steps"] != ENV_STEPS:
                    continue
                means = board.measured(submission, task_id, records)
                if not isinstance(means, str):
                    found[(robot, column)] = means
    return found


def table(folder: str | os.PathLike = LEADERBOARD) -> str:
    """The README's Markdown table (see the module's docstring)."""
    means = reference_means(folder)
    lines = ["| robot | " + " | ".join(COLUMNS.values()) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    for robot in ROBOTS:
        cells = []
        for column in COLUMNS:
            values = means.get((robot, column))
            cells.append("-" if values is None else f"{values.mean():.1f} ± {values.std():.1f} ({len(values)})")
        lines.append(f"| {robot} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(table(), end="")
