"""From submission files to scored tracks: load and validate every file (a broken one is listed
as rejected and never stops the others), group results by track, score each method in each track.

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
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kpbench import registry, software
from kpbench.errors import KpbenchError, WriteError
from kpbench.fileio import file_sha256, write_json_atomic
from kpbench.scoring import metrics, reading
from kpbench.scoring.schema import Track, track_of, validate

REFERENCES_FILE = "references.json"


@dataclass
class Submission:
    path: Path
    data: dict[str, Any]
    sha256: str
    is_reference: bool = False  # listed in references.json with this sha256 (see the module's docstring)

    @property
    def method(self) -> str:
        """The submission's method name."""
        return self.data["method"]

    @property
    def software(self) -> dict[str, str | None]:
        """The software versions the submission recorded (empty if none)."""
        return self.data.get("software") or {}


@dataclass
class Rejected:
    path: Path
    problems: list[str]


@dataclass
class Entry:
    """One method's results in one track."""

    submission: Submission
    scores: dict[str, np.ndarray]  # task id -> normalized score per seed
    env_steps: dict[str, int]
    verified: dict[str, str] = field(default_factory=dict)  # task id -> verification status
    metrics: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    improvement: tuple[float, float, float] | None = None  # P(this > reference PPO on joints)

    @property
    def all_verified(self) -> bool:
        """Whether every result of this entry was re-run and agreed with its claim."""
        return bool(self.verified) and all(v == "verified" for v in self.verified.values())


def references_path(submissions: str | os.PathLike) -> Path:
    """The reference listing of the submissions folder ``submissions``: ``references.json`` in
    the folder above it, beside ``verification.json``."""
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


def load(paths: list[Path], references: Mapping[str, str] | None = None) -> tuple[list[Submission], list[Rejected]]:
    """The valid submissions among ``paths``, and the rejected ones with their problems.
    ``references``: file name -> sha256 of the reference submissions (``read_references``)."""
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
        else:
            accepted.append(Submission(path, data, sha256, references.get(path.name) == sha256))
    return accepted, rejected


def _joints_twin(task_id: str) -> str:
    """The current joints task of the same robot and background (tasks are versioned one by one,
    so walker-learned-kp-v2's twin is walker-joints-v0)."""
    task = registry.spec(task_id)
    return registry.spec(f"{task.domain}-joints-{task.background}").id


def score(
    submissions: list[Submission], verification: dict[str, dict[str, str]], reps: int = metrics.BOOTSTRAP_REPS
) -> dict[Track, list[Entry]]:
    """Tracks -> entries sorted by IQM (best first). ``verification``: submission sha256 -> task
    id -> status. The probability of improvement compares each entry with the reference PPO
    (the submissions ``load`` found listed as references) on the joints twins of its tasks, same
    budget track."""
    tracks: dict[Track, dict[str, Entry]] = {}
    for submission in submissions:
        for task_id, result in submission.data["results"].items():
            task = registry.spec(task_id)
            track = track_of(task, result["env_steps"])
            entry = tracks.setdefault(track, {}).setdefault(submission.sha256, Entry(submission, {}, {}))
            entry.scores[task.id] = metrics.normalize([s["return"] for s in result["seeds"]])
            entry.env_steps[task.id] = result["env_steps"]
            entry.verified[task.id] = verification.get(submission.sha256, {}).get(task.id, "not verified")
    references = [s for s in submissions if s.is_reference]
    board: dict[Track, list[Entry]] = {}
    for track in sorted(tracks, key=lambda t: (t.family != "black", t.observation, t.family, t.budget)):
        entries = list(tracks[track].values())
        for entry in entries:
            tasks = sorted(entry.scores)
            entry.metrics = metrics.aggregate([entry.scores[t] for t in tasks], reps=reps)
            entry.improvement = _improvement(entry, tasks, references, track, reps)
        board[track] = sorted(entries, key=lambda e: (-e.metrics["IQM"][0], e.submission.method))
    return board


def _improvement(entry: Entry, tasks: list[str], references: list[Submission], track: Track, reps: int):
    """P(entry > reference PPO on joints), over the tasks whose joints twin a reference submission
    has in the same budget track."""
    pairs = []
    for task_id in tasks:
        twin_id = _joints_twin(task_id)
        twins = [r.data["results"][twin_id] for r in references if twin_id in r.data["results"]]
        same_budget = [t for t in twins if track_of(registry.spec(twin_id), t["env_steps"]).budget == track.budget]
        if same_budget:
            twin = same_budget[0]
            pairs.append((entry.scores[task_id], metrics.normalize([s["return"] for s in twin["seeds"]])))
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
