"""``kpbench score`` (also ``python leaderboard/score.py``): validate, optionally verify, score
and render the leaderboard."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from kpbench.errors import KpbenchError


class RejectedSubmissions(KpbenchError):
    """Some submissions were rejected (the rest were scored)."""


SUBMISSIONS = Path("leaderboard", "submissions")


def run(
    files: list[str],
    out: str,
    verify: bool = False,
    episodes: int = 10,
    reps: int | None = None,
    submissions: str | None = None,
) -> None:
    """Scores ``files`` (default: every JSON in ``submissions``, default ``leaderboard/submissions``)
    into the board at ``out``. Verification marks are read from the folder above ``submissions``
    and from ``out``; ``verify`` re-runs the policies and writes the marks to ``out``."""
    from kpbench.scoring import board, render
    from kpbench.scoring import verify as verification
    from kpbench.scoring.metrics import BOOTSTRAP_REPS

    if reps is not None and reps <= 0:
        raise KpbenchError(f"--reps must be positive, got {reps}")
    out_dir, folder = Path(out), Path(submissions) if submissions else SUBMISSIONS
    paths = [Path(f) for f in files] or sorted(folder.glob("*.json"))
    if not paths:
        raise KpbenchError(f"no submissions given and none in {folder} (pass files or --submissions DIR)")
    accepted, rejected = board.load(paths)
    for r in rejected:
        for problem in r.problems:
            print(f"rejected: {problem}", file=sys.stderr)
    marks = verification.load_marks([folder.parent, out_dir])
    cache = verification.verify(accepted, out_dir, episodes, marks=marks) if verify else marks
    scored = board.score(
        accepted, verification.statuses(cache, accepted), reps=BOOTSTRAP_REPS if reps is None else reps
    )
    warnings = board.simulator_warnings(accepted)
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    written = render.write(scored, rejected, out_dir, warnings)
    print(f"scored {len(accepted)} submission(s) in {len(scored)} track(s); wrote {', '.join(map(str, written))}")
    if rejected:
        raise RejectedSubmissions(f"{len(rejected)} submission(s) rejected (reasons above and in {out_dir}/README.md)")


def _score(args: argparse.Namespace) -> None:
    run(args.files, args.out, args.verify, args.episodes, args.reps, args.submissions)


def _reference(args: argparse.Namespace) -> None:
    from kpbench.scoring.reference import submission

    data = submission(args.results, args.out, args.budget)
    print(f"wrote {args.out}: {len(data['results'])} task(s)")


def add_commands(commands) -> None:
    """Adds ``score``, ``reference-submission`` and their options to the ``kpbench`` parser."""
    p = commands.add_parser(
        "score",
        help="validate and score submissions into the leaderboard",
        description="Validate every submission (all problems at once), optionally re-evaluate their ONNX "
        "policies, score tracks with rliable's metrics, and write README.md, index.html and plots/.",
    )
    p.add_argument("files", nargs="*", help="submission files (default: every JSON in --submissions)")
    p.add_argument(
        "--submissions",
        metavar="DIR",
        help=f"folder of submissions to score when no files are given (default {SUBMISSIONS}); "
        "verification marks are read from the folder above it",
    )
    p.add_argument("--out", default="leaderboard", help="where to write the board (default leaderboard)")
    p.add_argument("--verify", action="store_true", help="re-run submitted ONNX policies on held-out seeds")
    p.add_argument("--episodes", type=int, default=10, help="episodes per policy when verifying (default 10)")
    p.add_argument(
        "--reps",
        type=int,
        metavar="N",
        help="bootstrap replicates per interval (default 50,000, rliable's; fewer only for a quick look)",
    )
    p.set_defaults(run=_score)
    p = commands.add_parser(
        "reference-submission",
        help="the reference baselines as a leaderboard submission",
        description="Write baselines/results/*.json as a submission (policies relative to the output file).",
    )
    p.add_argument("--results", default="baselines/results")
    p.add_argument("--out", default="leaderboard/submissions/kpbench-ppo.json")
    p.add_argument("--budget", type=int, help="env steps to take each seed's evaluation at (default: the final one)")
    p.set_defaults(run=_reference)
