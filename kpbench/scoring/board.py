"""From submission files to scored tracks: load and validate every file (a broken one is listed
as rejected and never stops the others), group results by track, score each method in each track
by kpbench's own measurements (``measurement``) of its seeds' policies. A claim (a seed's
``return``) is shown beside them and used for nothing else; a result lacking measurements goes
to ``Board.unmeasured`` and is compared with nothing. ``load`` also refuses, before any run, the
work no measurer should take on: one policy file (one sha256) for several seeds of a result, and
more than ``BUDGET_EPISODES`` measured episodes per submission (references exempt).

Which submissions are references (the PPO that P(> PPO joints) compares with, and whose simulator
versions the others are checked against) is kpbench's decision, not a submission's: the listing
``references.json`` beside the submissions folder (``leaderboard/references.json``) maps each
reference file's name to the sha256 of its bytes, and ``kpbench reference-submission`` records
there what it writes. A file saying ``"reference": true`` that the listing does not name with
that content is rejected: it claims what it is not, and scoring it as a normal entry would hide
a stale reference (then no entry would get a P(> PPO joints)).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kpbench import registry, software
from kpbench.errors import KpbenchError, WriteError
from kpbench.evaluation import modelcheck
from kpbench.fileio import file_sha256, write_json_atomic
from kpbench.scoring import measurement, metrics, policies, reading
from kpbench.scoring.schema import Track, canonical_results, track_of, validate

REFERENCES_FILE = "references.json"
# The work one submission may ask for: 30 policies measured to the plan's most episodes. A joints
# episode takes about 0.3 s on a busy 2-core machine, a learned-kp one up to 6 s.
BUDGET_EPISODES = 3_000


@dataclass(frozen=True)
class PolicyFile:
    """What one seed's ``policy`` names: the sha256 of the file, or why it cannot be measured."""

    sha256: str | None
    problem: str | None = None
    network: str | None = None  # ``modelcheck.network``: the same for files that differ only in names or metadata

    def marks(self) -> list[str]:
        """What two policy files share when one is a copy of the other: their bytes, or their network."""
        return [f"sha256 {self.sha256}"] + ([f"network {self.network}"] if self.network else [])


@dataclass
class Submission:
    path: Path
    data: dict[str, Any]
    sha256: str
    is_reference: bool = False  # listed in references.json with this sha256 (see the module's docstring)
    # canonical task id -> one PolicyFile per seed (None where the seed names no policy); set by load
    policies: dict[str, list[PolicyFile | None]] = field(default_factory=dict)

    @property
    def method(self) -> str:
        """The submission's method name."""
        return self.data["method"]

    @property
    def software(self) -> dict[str, str | None]:
        """The software versions the submission recorded (empty if none)."""
        return self.data.get("software") or {}

    @property
    def results(self) -> dict[str, dict[str, Any]]:
        """Canonical task id -> result: every lookup goes through the canonical id."""
        return canonical_results(self.data)

    def measurements_needed(self) -> set[tuple[str, str]]:
        """The distinct (task id, policy sha256) pairs a measurement of this file runs."""
        return {(task, p.sha256) for task, files in self.policies.items() for p in files if p and p.sha256}


@dataclass
class Rejected:
    path: Path
    problems: list[str]
    # measurement keys of the policies a file refused only for sharing them names: their records
    # are kept (``measurement.measure_submissions(keep=)``), so a copy of someone's file cannot delete them
    policies: frozenset[str] = frozenset()


@dataclass
class Entry:
    """One method's measured results in one track."""

    submission: Submission
    scores: dict[str, np.ndarray]  # task id -> measured normalized score per seed
    env_steps: dict[str, int]
    claims: dict[str, list[float | None]] = field(default_factory=dict)  # normalized; shown only
    metrics: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    improvement: tuple[float, float, float] | None = None  # P(this > reference PPO on joints)

    @property
    def claimed_mean(self) -> float | None:
        """The mean normalized claim over the entry's seeds that state one (None if none do):
        shown beside the measurement, never ranked."""
        claims = [c for task in sorted(self.claims) for c in self.claims[task] if c is not None]
        return float(np.mean(claims)) if claims else None


@dataclass
class Unmeasured:
    """A result the board lists without ranking it: it lacks policies or measurements."""

    submission: Submission
    task: str
    track: Track
    seeds: int
    claimed_mean: float | None
    reason: str


@dataclass
class Board:
    """The scored tracks (entries sorted by IQM, best first) and the results claimed, not measured."""

    tracks: dict[Track, list[Entry]]
    unmeasured: list[Unmeasured]


def references_path(submissions: str | os.PathLike) -> Path:
    """The reference listing of the submissions folder ``submissions``: ``references.json`` in
    the folder above it, beside ``measurements.json``."""
    return Path(submissions).parent / REFERENCES_FILE


def read_references(listing: str | os.PathLike) -> dict[str, str]:
    """File name -> sha256 of each reference submission in ``listing`` (empty if there is none)."""
    listing = Path(listing)
    if not listing.exists():
        return {}
    try:
        data, _ = reading.read(listing)
    except reading.UnreadableSubmission as error:
        raise KpbenchError(f"{listing}: {error}; regenerate it with kpbench reference-submission") from None
    if not (isinstance(data, dict) and all(isinstance(v, str) for v in data.values())):
        raise KpbenchError(
            f"{listing}: must map file names to sha256s; regenerate it with kpbench reference-submission"
        )
    return data


def record_reference(path: str | os.PathLike, listing: str | os.PathLike) -> dict[str, str]:
    """Records the submission at ``path`` (its file name and the sha256 of its bytes) as a
    reference in ``listing``; returns the updated listing."""
    references = {**read_references(listing), Path(path).name: file_sha256(path)}
    try:
        write_json_atomic(listing, dict(sorted(references.items())), end="\n")
    except OSError as error:
        raise WriteError(
            f"cannot record the reference in {listing} ({error}); name another with --references"
        ) from None
    return references


def _reference_problem(path: Path, data: dict, sha256: str, references: Mapping[str, str]) -> str | None:
    if data.get("reference") is not True or references.get(path.name) == sha256:
        return None
    if path.name in references:
        return (
            f"{path.name}: reference: not the content {REFERENCES_FILE} records for it (sha256 differs); "
            "maintainers: regenerate it with kpbench reference-submission, which records it"
        )
    return (
        f'{path.name}: reference: "reference": true is kept for kpbench\'s own reference submissions '
        f"(listed in {REFERENCES_FILE}); remove the field"
    )


def load(
    paths: list[Path], references: Mapping[str, str] | None = None, beside: Sequence[Submission] = ()
) -> tuple[list[Submission], list[Rejected]]:
    """The valid submissions among ``paths``, and the rejected ones with their problems.
    ``references``: file name -> sha256 of the reference submissions (``read_references``).
    ``beside``: submissions already loaded that these are scored with (the shipped references),
    whose policy files count as taken (``_copied_policies``)."""
    references = references or {}
    accepted, rejected = [], []
    for path in sorted(paths):
        try:
            data, raw = reading.read(path)
        except reading.UnreadableSubmission as error:
            rejected.append(Rejected(path, [f"{path.name}: {error}"]))
            continue
        sha256 = hashlib.sha256(raw).hexdigest()
        try:
            problems = validate(data, path.name)
            claim = None if problems else _reference_problem(path, data, sha256, references)
        except Exception as error:  # a check that fails on one file must not stop the board
            problems, claim = (
                [f"{path.name}: kpbench could not check it ({type(error).__name__}); please report it"],
                None,
            )
        if problems or claim:
            rejected.append(Rejected(path, problems or [claim]))
            continue
        submission = Submission(path, data, sha256, references.get(path.name) == sha256)
        submission.policies = _policy_files(submission)
        if problems := _work_problems(submission):
            rejected.append(Rejected(path, problems))
        else:
            accepted.append(submission)
    copies = _copied_policies(accepted, beside)
    for path, problem in _borrowed_names(accepted, beside).items():
        copies.setdefault(path, []).append(problem)
    rejected += [Rejected(s.path, copies[s.path], _keys(s)) for s in accepted if s.path in copies]
    return [s for s in accepted if s.path not in copies], sorted(rejected, key=lambda r: r.path)


def _keys(submission: Submission) -> frozenset[str]:
    """The measurement keys of the readable policies ``submission`` ships."""
    return frozenset(
        measurement.key(task_id, p.sha256)
        for task_id, files in submission.policies.items()
        for p in files
        if p is not None and p.sha256 is not None
    )


def _team(submission: Submission) -> tuple[str, ...]:
    """The authors of a submission as compared between files (``comparable`` names, sorted)."""
    return tuple(sorted(comparable(a) for a in submission.data.get("authors", []) if isinstance(a, str)))


def comparable(text: str) -> str:
    """``text`` as two names are compared: NFKD-decomposed, format and combining characters
    (accents too) dropped, casefolded, spaces collapsed (so "PPO\u00ad (rsl-rl)" is "ppo (rsl-rl)"). Letters
    of other scripts that look alike (a Cyrillic ER for a P) stay different."""
    import unicodedata

    kept = "".join(c for c in unicodedata.normalize("NFKD", text) if unicodedata.category(c) not in ("Cf", "Mn", "Me"))
    return " ".join(kept.casefold().split())


def _borrowed_names(accepted: Sequence[Submission], beside: Sequence[Submission]) -> dict[Path, str]:
    """Why a submission is refused for the method name of a kpbench reference entry (compared
    as ``comparable`` names): the published board marks no row as the reference, so a
    reader would take it for kpbench's own."""
    ours = {comparable(s.data.get("method", "")): s for s in [*beside, *accepted] if s.is_reference}
    found = {}
    for submission in accepted:
        if not comparable(submission.data.get("method", "")):
            found[submission.path] = f"{submission.path.name}: method: shows no visible character; name your method"
            continue
        reference = ours.get(comparable(submission.data.get("method", "")))
        if reference is not None and not submission.is_reference:
            found[submission.path] = (
                f"{submission.path.name}: method: {submission.data['method']!r} is the name of kpbench's reference "
                f"entry ({reference.path.name}); name your method so that readers can tell them apart"
            )
    return found


def _copied_policies(accepted: Sequence[Submission], beside: Sequence[Submission]) -> dict[Path, list[str]]:
    """Why a submission is refused for shipping a policy file (by sha256) that another submission
    ships too: a measurement is keyed by the policy's sha256, so a byte copy of someone else's
    policy would rank on their measurement. A reference submission keeps its files; anyone
    else's copy of them is refused, and two other submissions sharing a file are both refused,
    each naming the other. One file's identical copies (same content sha256) are one submission."""
    owners: dict[str, dict[str, Submission]] = {}  # mark (sha256 or network) -> file sha256 -> submission
    where: dict[tuple[Path, str], str] = {}  # (submission path, mark) -> "results.TASK seed N"
    tasks: dict[tuple[Path, str], set[str]] = {}  # (submission path, mark) -> the tasks it is shipped for
    for submission in [*beside, *accepted]:
        for task_id, files in submission.policies.items():
            for entry, policy in zip(submission.results[task_id]["seeds"], files):
                if policy is not None and policy.sha256 is not None:
                    for mark in policy.marks():
                        owners.setdefault(mark, {}).setdefault(submission.sha256, submission)
                        where.setdefault((submission.path, mark), f"results.{task_id} seed {entry['seed']}")
                        tasks.setdefault((submission.path, mark), set()).add(task_id)
    found: dict[Path, list[str]] = {}
    given = {id(s) for s in accepted}
    told: set[tuple[Path, str]] = set()  # (submission path, "results.TASK seed N") already refused
    for mark, sharing in owners.items():
        for submission in sharing.values():
            # one team's files may share policies for other tasks (textured-trained policies
            # evaluated on held-out textures in a file split off to stay within the budget), never
            # for the same task (that would rank on the other file's measurement, whoever the
            # authors claim to be); a reference's may not be shared by anyone else
            others = [
                o
                for o in sharing.values()
                if o is not submission
                and (
                    o.is_reference
                    or _team(o) != _team(submission)
                    or tasks[(o.path, mark)] & tasks[(submission.path, mark)]
                )
            ]
            if not others or submission.is_reference or id(submission) not in given:
                continue
            other = next((o for o in others if o.is_reference), others[0])
            why = (
                "a copy of a kpbench reference policy; a submission ranks its own training runs"
                if other.is_reference
                else "one policy belongs to one submission: remove it from one of them"
            )
            kind, digest = mark.split(" ")
            what = "its policy" if kind == "sha256" else "its policy's network (the same but for names or metadata)"
            problem = (
                f"{submission.path.name}: {where[(submission.path, mark)]}: {what} ({kind} {digest[:12]}...) "
                f"is also shipped by {other.path.name} ({where[(other.path, mark)]}): {why}"
            )
            if (submission.path, where[(submission.path, mark)]) not in told:  # one problem per seed
                told.add((submission.path, where[(submission.path, mark)]))
                found.setdefault(submission.path, []).append(problem)
    return found


def _policy_files(submission: Submission) -> dict[str, list[PolicyFile | None]]:
    """Each result's seeds' policy files (read once here, for their sha256)."""
    found: dict[str, list[PolicyFile | None]] = {}
    seen: dict[str, PolicyFile] = {}  # path -> its file: a path named by many seeds is read once
    for task_id, result in submission.results.items():
        files: list[PolicyFile | None] = []
        for entry in result["seeds"]:
            if "policy" not in entry:
                files.append(None)
                continue
            if entry["policy"] in seen:
                files.append(seen[entry["policy"]])
                continue
            try:
                data = policies.read_policy(submission.path, entry["policy"], submission.is_reference)
            except policies.PolicyPathError as error:
                files.append(seen.setdefault(entry["policy"], PolicyFile(None, str(error))))
                continue
            try:
                fingerprint = modelcheck.network(data)
            except modelcheck.ModelError:  # its measurement says why it cannot run
                fingerprint = None
            files.append(
                seen.setdefault(entry["policy"], PolicyFile(hashlib.sha256(data).hexdigest(), network=fingerprint))
            )
        found[task_id] = files
    return found


def _work_problems(submission: Submission) -> list[str]:
    """Why measuring ``submission`` would be refused before any run: one policy file standing
    for several training seeds of one result, or more work than ``BUDGET_EPISODES``
    (kpbench's reference submissions are exempt: they are measured once, by the maintainers)."""
    name = submission.path.name
    found = []
    for task_id, files in submission.policies.items():
        seeds = submission.results[task_id]["seeds"]
        first: dict[str, int] = {}
        for entry, policy in zip(seeds, files):
            if policy is None or policy.sha256 is None:
                continue
            shared = next((mark for mark in policy.marks() if mark in first), None)
            if shared is not None:
                what = (
                    "policy file (one sha256)"
                    if shared.startswith("sha256")
                    else "network (files that differ only in names or metadata)"
                )
                found.append(
                    f"{name}: results.{task_id}: seeds {first[shared]} and {entry['seed']} ship the "
                    f"same {what}; a seed is an independent training run: ship each seed's own"
                )
            for mark in policy.marks():
                first.setdefault(mark, entry["seed"])
    episodes = len(submission.measurements_needed()) * measurement.DEFAULT_PLAN.most
    if episodes > BUDGET_EPISODES and not submission.is_reference:
        found.append(
            f"{name}: asks for up to {episodes:,} measured episodes ({len(submission.measurements_needed())} "
            f"policies x {measurement.DEFAULT_PLAN.most}); a submission gets at most {BUDGET_EPISODES:,}: "
            "split it into several files"
        )
    return found


def _joints_twin(task_id: str) -> str:
    """The current joints task of the same robot and background (tasks are versioned one by one,
    so walker-learned-kp-v2's twin is walker-joints-v0)."""
    task = registry.spec(task_id)
    return registry.spec(f"{task.domain}-joints-{task.background}").id


def measured(submission: Submission, task_id: str, records: measurement.Records) -> np.ndarray | str:
    """The measured mean return of each seed of a result, or why the result is not measured (a
    seed without a policy, a policy that cannot be read or run, a record that fails
    ``measurement.problems``, or no measurement yet)."""
    seeds = [entry["seed"] for entry in submission.results[task_id]["seeds"]]
    files = submission.policies.get(task_id) or [None] * len(seeds)  # none known: as if none shipped
    if all(f is None for f in files):
        return "no policies: claims only"
    means = []
    for seed, policy in zip(seeds, files):
        if policy is None:
            return f"seed {seed} ships no policy"
        if policy.sha256 is None:
            return f"seed {seed}: {policy.problem}"
        name = measurement.key(task_id, policy.sha256)
        record = records.measurements.get(name)
        if record is None:
            failure = records.failures.get(name)
            if failure is not None:
                return f"seed {seed}: its policy could not be measured: {failure.get('error')}"
            return f"seed {seed}: not measured yet (maintainers: {measurement.MEASURE})"
        if problems := measurement.problems(name, record):
            return f"seed {seed}: its measurement record fails a check ({problems[0]}); re-measure it"
        means.append(record["mean"])
    return np.asarray(means, dtype=float)


def score(submissions: list[Submission], records: measurement.Records, reps: int = metrics.BOOTSTRAP_REPS) -> Board:
    """The board: per track, the entries sorted by IQM (best first), scored by ``records``'
    measurements only; results lacking them go to ``Board.unmeasured``. The probability of
    improvement compares each entry with the reference PPO's measurements (the submissions
    ``load`` found listed as references) on the joints twins of its tasks, same budget track."""
    tracks: dict[Track, dict[str, Entry]] = {}
    unmeasured = []
    for submission in submissions:
        for task_id, result in submission.results.items():
            task = registry.spec(task_id)
            track = track_of(task, result["env_steps"])
            claims = [s["return"] for s in result["seeds"] if "return" in s]
            claimed_mean = float(np.mean(metrics.normalize(claims))) if claims else None
            found = measured(submission, task_id, records)
            if isinstance(found, str):
                unmeasured.append(Unmeasured(submission, task_id, track, len(result["seeds"]), claimed_mean, found))
                continue
            entry = tracks.setdefault(track, {}).setdefault(submission.sha256, Entry(submission, {}, {}))
            entry.scores[task_id] = metrics.normalize(found)
            entry.claims[task_id] = [
                None if "return" not in s else float(metrics.normalize([s["return"]])[0]) for s in result["seeds"]
            ]
            entry.env_steps[task_id] = result["env_steps"]
    references = [s for s in submissions if s.is_reference]
    board: dict[Track, list[Entry]] = {}
    for track in sorted(tracks, key=_track_order):
        entries = list(tracks[track].values())
        for entry in entries:
            tasks = sorted(entry.scores)
            entry.metrics = metrics.aggregate([entry.scores[t] for t in tasks], reps=reps)
            entry.improvement = _improvement(entry, tasks, references, records, track, reps)
        board[track] = sorted(entries, key=lambda e: (-e.metrics["IQM"][0], e.submission.method))
    unmeasured.sort(key=lambda u: (_track_order(u.track), u.submission.method, u.submission.path.name, u.task))
    return Board(board, unmeasured)


def _track_order(track: Track) -> tuple:
    return (track.superseded is not None, track.family != "black", track.observation, track.family, track.budget)


def _improvement(
    entry: Entry, tasks: list[str], references: list[Submission], records: measurement.Records, track: Track, reps: int
):
    """P(entry > reference PPO on joints), over the tasks whose joints twin a reference submission
    has measured in the same budget track."""
    pairs = []
    for task_id in tasks:
        twin_id = _joints_twin(task_id)
        for reference in references:
            twin = reference.results.get(twin_id)
            if twin is None or track_of(registry.spec(twin_id), twin["env_steps"]).budget != track.budget:
                continue
            found = measured(reference, twin_id, records)
            if not isinstance(found, str):
                pairs.append((entry.scores[task_id], metrics.normalize(found)))
                break
    if not pairs:
        return None
    x, y = [p[0] for p in pairs], [p[1] for p in pairs]
    return metrics.bootstrap_interval(metrics.probability_of_improvement, x, y, reps=reps)


def simulator_warnings(submissions: list[Submission]) -> list[str]:
    """One line per submission whose MuJoCo or dm_control version differs from the reference
    entries' (or is not stated): its returns may come from other dynamics."""
    references = [s for s in submissions if s.is_reference]
    if not references:
        return []
    reference = references[0].software
    warnings = []
    for submission in submissions:
        differences = software.simulator_differences(submission.software, reference)
        if differences:
            warnings.append(
                f"{submission.path.name} ({submission.method}): {', '.join(differences)}; "
                "MuJoCo releases can change the dynamics, so its returns may not compare with the reference's"
            )
    return warnings
