"""``kpbench score --verify``: re-run submitted ONNX policies (onnxruntime; nothing unpickled) on
held-out evaluation seeds, and mark a result verified only when every seed has a policy whose
re-evaluated mean return lies within the tolerance of the claimed return: ``TOLERANCE`` (50 return
points), or three standard errors of the difference of two ``episodes``-episode means where the
policy's returns spread wider (a walker that falls in some episodes: 3 x std x sqrt(2 / n)).

Held-out seeds start at ``VERIFY_SEED``, above the seeds kpbench trains on (< 10^9) and
evaluates on during training (10^9 + i), so a policy is never checked on an episode it was
selected on. Outcomes are kept in ``verification.json`` beside the leaderboard, keyed by the
submission file's sha256: a later ``kpbench score`` without ``--verify`` keeps the marks of
unchanged files, and an edited file loses them.
"""

from __future__ import annotations

import json
from pathlib import Path

from kpbench.errors import KpbenchError
from kpbench.fileio import write_json_atomic
from kpbench.scoring.board import Submission

VERIFY_SEED = 2_000_000_000
TOLERANCE = 50.0  # return points (5 normalized points): the least a claim may be off by


def tolerance(episode_std: float, episodes: int) -> float:
    """Allowed |claim - re-evaluation| for a policy whose episode returns spread ``episode_std``."""
    return max(TOLERANCE, 3.0 * episode_std * (2.0 / episodes) ** 0.5)


VERIFICATION_FILE = "verification.json"


def verify_result(submission: Submission, task_id: str, episodes: int) -> tuple[str, list[dict]]:
    """("verified" | "failed: <why>" | "no policies", per-seed details)."""
    from kpbench.rl.evaluate import evaluate_onnx

    seeds = submission.data["results"][task_id]["seeds"]
    if not all("policy" in s for s in seeds):
        return "no policies", []
    details, failures = [], []
    for entry in seeds:
        path = (submission.path.parent / entry["policy"]).resolve()
        try:
            report = evaluate_onnx(task_id, str(path), episodes, VERIFY_SEED)
        except (KpbenchError, ValueError, OSError) as error:
            failures.append(f"seed {entry['seed']}: {error}")
            details.append({"seed": entry["seed"], "claimed": entry["return"], "error": str(error)})
            continue
        gap, allowed = abs(report["mean"] - entry["return"]), tolerance(report["std"], episodes)
        details.append(
            {
                "seed": entry["seed"],
                "claimed": entry["return"],
                "reevaluated": round(report["mean"], 2),
                "episode_std": round(report["std"], 2),
                "tolerance": round(allowed, 2),
            }
        )
        if gap > allowed:
            failures.append(
                f"seed {entry['seed']} claims {entry['return']:.1f}, re-evaluated {report['mean']:.1f} "
                f"(tolerance {allowed:.0f})"
            )
    status = "verified" if not failures else "failed: " + "; ".join(failures)
    return status, details


def load_cache(out: Path) -> dict:
    """The verification results recorded in ``out`` (empty if none yet)."""
    path = out / VERIFICATION_FILE
    return json.loads(path.read_text()) if path.is_file() else {}


def load_marks(folders: list[Path]) -> dict:
    """The marks kept in each folder's ``verification.json``, later folders' over earlier ones:
    a board written outside ``leaderboard/`` shows the marks kept there."""
    marks: dict = {}
    for folder in dict.fromkeys(Path(f).resolve() for f in folders):
        marks.update(load_cache(folder))
    return marks


def verify(submissions: list[Submission], out: Path, episodes: int = 10, log=print, marks: dict | None = None) -> dict:
    """Re-evaluates every result with policies; returns the updated marks (``marks``, default
    ``out``'s) and writes them to ``out``."""
    cache = dict(load_cache(out) if marks is None else marks)
    for submission in submissions:
        record = {}
        for task_id in submission.data["results"]:
            status, details = verify_result(submission, task_id, episodes)
            log(f"verify {submission.path.name} {task_id}: {status}")
            record[task_id] = {
                "status": status,
                "details": details,
                "episodes": episodes,
                "seed": VERIFY_SEED,
                "min_tolerance": TOLERANCE,
            }
        # an edited file's old marks can never apply again: drop them
        cache = {sha: entry for sha, entry in cache.items() if entry["file"] != submission.path.name}
        cache[submission.sha256] = {"file": submission.path.name, "results": record}
    write_json_atomic(out / VERIFICATION_FILE, cache, sort_keys=True)
    return cache


def statuses(cache: dict) -> dict[str, dict[str, str]]:
    """sha256 -> task id -> status (what ``board.score`` reads)."""
    return {sha: {t: r["status"] for t, r in entry["results"].items()} for sha, entry in cache.items()}
