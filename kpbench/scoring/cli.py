"""``kpbench score`` (also ``python leaderboard/score.py``): validate, optionally measure, score
and render the leaderboard; or audit its measurements (``--audit``)."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from kpbench.errors import KpbenchError


class RejectedSubmissions(KpbenchError):
    """Some submissions were rejected (the rest were scored)."""


class AuditFailed(KpbenchError):
    """Some measurement records do not reproduce or fail a check."""


SUBMISSIONS = Path("leaderboard", "submissions")
# The leaderboard folder of the repository this kpbench runs from (a clone): its board's
# reference results are what the package ships (reference.REFERENCE_BOARD).
REPOSITORY_LEADERBOARD = Path(__file__).resolve().parents[2] / "leaderboard"


def run(
    files: list[str],
    out: str | None = None,
    measure: bool = False,
    reps: int | None = None,
    submissions: str | None = None,
    audit: bool = False,
    sample: int | None = None,
    plan=None,
    limits=None,
    tasks: list[str] | None = None,
    references: bool = True,
    retry_failures: bool = False,
    fresh: int = 0,
) -> None:
    """Scores ``files`` (default: every JSON in ``submissions``, default ``leaderboard/submissions``)
    into the board at ``out`` (default: the folder above ``submissions``). Given ``files`` and no
    ``out``, only checks them: prints their tables and writes nothing, so checking a file never
    replaces the published board. References are the files ``references.json`` above
    ``submissions`` lists; measurements are read from ``measurements.json`` in that folder and
    in ``out``. ``measure`` measures the policies that lack a measurement (``plan``, ``limits``:
    ``measurement.DEFAULT_PLAN``, ``sandbox.DEFAULT_LIMITS``) and records them in ``out`` (in a
    temporary folder when only checking), only those of ``tasks`` if given; the board itself
    never runs a policy. ``audit``
    checks the records instead (``sample`` episodes re-run; every one if None) and writes nothing.
    Given ``files``, they are scored beside the reference results shipped with kpbench
    (``reference.shipped``; not with ``references=False``), so that a check outside a clone
    compares them with the reference PPO too. Writing the repository's own board also rewrites
    the shipped reference board."""
    from kpbench.scoring import board, measurement, reference, render
    from kpbench.scoring.metrics import BOOTSTRAP_REPS

    if reps is not None and reps <= 0:
        raise KpbenchError(f"--reps must be positive, got {reps}")
    if sample is not None and (sample <= 0 or not audit):
        raise KpbenchError(f"--sample needs --audit and a positive count, got {sample}")
    if fresh and (fresh < 0 or fresh > 1000 or not audit):
        raise KpbenchError(f"--fresh needs --audit and a count of 1 to 1000 episodes, got {fresh}")
    if not references and not files:
        raise KpbenchError("--no-references leaves the shipped references out of a check of FILES; give files")
    if tasks and not measure:
        raise KpbenchError("--task picks what --measure measures; add --measure")
    if retry_failures and not measure:
        raise KpbenchError("--retry-failures measures again the policies that failed; add --measure")
    if tasks:
        from kpbench import registry

        tasks = [registry.spec(t).id for t in tasks]
    folder = Path(submissions) if submissions else SUBMISSIONS
    check_only = bool(files) and out is None
    out_dir = folder.parent if out is None else Path(out)
    paths = [Path(f) for f in files] or sorted(folder.glob("*.json"))
    if not paths:
        raise KpbenchError(f"no submissions given and none in {folder} (pass files or --submissions DIR)")
    shipped = reference.shipped() if files and references else None
    accepted, rejected = board.load(
        paths, board.read_references(board.references_path(folder)), shipped.submissions if shipped else ()
    )
    for r in rejected:
        for problem in r.problems:
            print(f"rejected: {problem}", file=sys.stderr)
    records = measurement.load(folder.parent)
    if audit:
        _audit(accepted, records, sample, folder.parent, fresh)
        return
    if not check_only:
        records = measurement.load(out_dir).merged(records)
    if shipped is not None:  # their records too: a policy they measured is not measured again
        records = records.merged(shipped.records)
    if measure:
        with tempfile.TemporaryDirectory() as temporary:
            records = measurement.measure_submissions(
                accepted,
                records,
                temporary if check_only else out_dir,
                plan or measurement.DEFAULT_PLAN,
                limits or _default_limits(),
                prune=not files,
                tasks=tasks,
                retry_failures=retry_failures,
                keep=frozenset().union(*(r.policies for r in rejected)),
            )
    scoring = list(accepted)
    if shipped is not None:  # a reference file given itself is scored once, as given
        given = {s.sha256 for s in accepted}
        scoring += [s for s in shipped.submissions if s.sha256 not in given]
    scored = board.score(scoring, records, reps=BOOTSTRAP_REPS if reps is None else reps)
    warnings = board.simulator_warnings(scoring)
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if check_only:
        names = [s.path.name for s in shipped.submissions] if shipped else []
        print(render.tables(scored, render.preview_note(names, shipped.not_measured if shipped else 0)), end="")
        print(
            f"checked {len(accepted)} submission(s) in {len(scored.tracks)} track(s); wrote nothing "
            "(--out DIR writes a board)"
        )
        where = "above"
    else:
        written = render.write(scored, rejected, out_dir, warnings)
        if not files and out_dir.resolve() == REPOSITORY_LEADERBOARD.resolve():  # the repository's own board
            written.append(reference.write_board(folder))
        print(
            f"scored {len(accepted)} submission(s) in {len(scored.tracks)} track(s); "
            f"wrote {', '.join(map(str, written))}"
        )
        where = f"above and in {out_dir}/README.md"
    if rejected:
        raise RejectedSubmissions(f"{len(rejected)} submission(s) rejected (reasons {where})")


def _default_limits():
    from kpbench.scoring import sandbox

    return sandbox.DEFAULT_LIMITS


def _audit(accepted, records, sample: int | None, folder: Path, fresh: int = 0) -> None:
    from kpbench.scoring import audit

    findings = audit.audit(accepted, records, sample, fresh=fresh)
    for finding in findings:
        print(f"audit: {finding}", file=sys.stderr)
    checked = len(records.measurements)
    if findings:
        bad = len({f.key for f in findings})
        raise AuditFailed(f"{bad} of {checked} measurement record(s) in {folder} fail the audit (reasons above)")
    what = "every recorded episode" if sample is None else f"a sample of {sample} episode(s)"
    also = f"; {fresh} episode(s) on fresh seeds agree with each audited record" if fresh else ""
    print(f"audit: {checked} measurement record(s) pass the checks; {what} re-run and reproduced{also}")


def _score(args: argparse.Namespace) -> None:
    run(
        args.files,
        args.out,
        args.measure,
        args.reps,
        args.submissions,
        args.audit,
        args.sample,
        tasks=args.task,
        references=not args.no_references,
        retry_failures=args.retry_failures,
        fresh=args.fresh,
    )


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
        description="Validate every submission (all problems at once), optionally measure their ONNX "
        "policies, score tracks by kpbench's own measurements with rliable's metrics, and write README.md, "
        "index.html and plots/; or audit the recorded measurements.",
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
        "references (references.json) and measurements (measurements.json) are read from the folder above it",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="where to write the board (default: the folder above --submissions, leaderboard; "
        "with FILES, nothing is written unless --out is given)",
    )
    p.add_argument(
        "--measure",
        action="store_true",
        help="measure the ONNX policies that lack a measurement (fresh OS-entropy seeds, 30 to 100 episodes "
        "each) and record them in measurements.json; stored measurements are kept while the policy file "
        "is unchanged",
    )
    p.add_argument(
        "--retry-failures",
        action="store_true",
        help="with --measure, measure again the policies whose measurement failed (by default a failure stands "
        "while the policy file is unchanged: a policy that fails on purpose gets no second draw of seeds)",
    )
    p.add_argument(
        "--task",
        action="append",
        metavar="ID",
        help="with --measure, measure only the results on this task (repeatable): a board's measurements in parts",
    )
    p.add_argument(
        "--no-references",
        action="store_true",
        help="with FILES, leave out the reference entries shipped with kpbench (by default the files are "
        "scored beside them: the reference PPO's measured results, for P(> PPO joints))",
    )
    p.add_argument(
        "--audit",
        action="store_true",
        help="check every measurement record and re-run its recorded episodes (exactly equal on the same kind "
        "of CPU, within a stated tolerance elsewhere); exit 2 with one line per bad record; writes nothing",
    )
    p.add_argument(
        "--sample",
        type=int,
        metavar="N",
        help="with --audit, re-run only N recorded episodes drawn at random (default: all of them)",
    )
    p.add_argument(
        "--fresh",
        type=int,
        default=0,
        metavar="N",
        help="with --audit, also run each audited record's policy for N episodes on seeds drawn now, whose "
        "mean must agree with the record's (catches genuine episodes on seeds picked after the fact)",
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
