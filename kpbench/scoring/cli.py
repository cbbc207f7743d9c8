"""``kpbench score`` (also ``python leaderboard/score.py``): validate, optionally verify, score
and render the leaderboard."""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
from pathlib import Path

from kpbench.errors import KpbenchError


class RejectedSubmissions(KpbenchError):
    """Some submissions were rejected (the rest were scored)."""


SUBMISSIONS = Path("leaderboard", "submissions")


def run(
    files: list[str],
    out: str | None = None,
    verify: bool = False,
    episodes: int = 10,
    reps: int | None = None,
    submissions: str | None = None,
    reuse: bool = True,
) -> None:
    """Scores ``files`` (default: every JSON in ``submissions``, default ``leaderboard/submissions``)
    into the board at ``out`` (default: the folder above ``submissions``). Given ``files`` and no
    ``out``, only checks them: prints their tables and writes nothing, so checking a file never
    replaces the published board. References are the files ``references.json`` above
    ``submissions`` lists; verification marks are read from that folder and from ``out``;
    ``verify`` re-runs the policies (those of results verified already, unchanged, only without
    ``reuse``) and writes the marks to ``out`` (to a temporary folder when only checking)."""
    from kpbench.scoring import board, render
    from kpbench.scoring import verify as verification
    from kpbench.scoring.metrics import BOOTSTRAP_REPS

    if reps is not None and reps <= 0:
        raise KpbenchError(f"--reps must be positive, got {reps}")
    folder = Path(submissions) if submissions else SUBMISSIONS
    check_only = bool(files) and out is None
    out_dir = folder.parent if out is None else Path(out)
    paths = [Path(f) for f in files] or sorted(folder.glob("*.json"))
    if not paths:
        raise KpbenchError(f"no submissions given and none in {folder} (pass files or --submissions DIR)")
    accepted, rejected = board.load(paths, board.read_references(board.references_path(folder)))
    for r in rejected:
        for problem in r.problems:
            print(f"rejected: {problem}", file=sys.stderr)
    marks = verification.load_marks([folder.parent] if check_only else [folder.parent, out_dir])
    marks_dir = tempfile.TemporaryDirectory() if verify and check_only else contextlib.nullcontext(out_dir)
    with marks_dir as where_marks_go:
        cache = (
            verification.verify(accepted, Path(where_marks_go), episodes, marks=marks, reuse=reuse) if verify else marks
        )
    scored = board.score(
        accepted, verification.statuses(cache, accepted), reps=BOOTSTRAP_REPS if reps is None else reps
    )
    warnings = board.simulator_warnings(accepted)
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if check_only:
        print(render.tables(scored), end="")
        print(
            f"checked {len(accepted)} submission(s) in {len(scored)} track(s); wrote nothing (--out DIR writes a board)"
        )
        where = "above"
    else:
        written = render.write(scored, rejected, out_dir, warnings)
        print(f"scored {len(accepted)} submission(s) in {len(scored)} track(s); wrote {', '.join(map(str, written))}")
        where = f"above and in {out_dir}/README.md"
    if rejected:
        raise RejectedSubmissions(f"{len(rejected)} submission(s) rejected (reasons {where})")


def _score(args: argparse.Namespace) -> None:
    run(args.files, args.out, args.verify, args.episodes, args.reps, args.submissions, not args.rerun_all)


def _reference(args: argparse.Namespace) -> None:
    from kpbench.scoring.board import references_path
    from kpbench.scoring.reference import submission

    listing = args.references or references_path(Path(args.out).parent)
    data = submission(args.results, args.out, args.budget, listing)
    print(f"wrote {args.out}: {len(data['results'])} task(s); recorded it as a reference in {listing}")


def add_commands(commands) -> None:
    """Adds ``score``, ``reference-submission`` and their options to the ``kpbench`` parser."""
    p = commands.add_parser(
        "score",
        help="validate and score submissions into the leaderboard",
        description="Validate every submission (all problems at once), optionally re-evaluate their ONNX "
        "policies, score tracks with rliable's metrics, and write README.md, index.html and plots/.",
    )
    p.add_argument(
        "files",
        nargs="*",
        help="submission files to check: their tables are printed, nothing is written unless --out is "
        "given (default: every JSON in --submissions, scored into the board)",
    )
    p.add_argument(
        "--submissions",
        metavar="DIR",
        help=f"folder of submissions to score when no files are given (default {SUBMISSIONS}); "
        "references (references.json) and verification marks are read from the folder above it",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="where to write the board (default: the folder above --submissions, leaderboard; "
        "with FILES, nothing is written unless --out is given)",
    )
    p.add_argument("--verify", action="store_true", help="re-run submitted ONNX policies on held-out seeds")
    p.add_argument(
        "--rerun-all",
        action="store_true",
        help="with --verify, re-run every result, also those verified before with the same seeds, claims "
        "and policy files (by default they keep their marks: the re-run is deterministic)",
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=10,
        help="first batch of episodes per policy when verifying (default 10; more, up to 50, while the mean is noisy)",
    )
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
    p.add_argument(
        "--references",
        metavar="FILE",
        help="the reference listing to record the written file in (default: references.json in the "
        "folder above --out's, leaderboard/references.json): the board takes as references only "
        "the files listed there",
    )
    p.add_argument("--budget", type=int, help="env steps to take each seed's evaluation at (default: the final one)")
    p.set_defaults(run=_reference)
