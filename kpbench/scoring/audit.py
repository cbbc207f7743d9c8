"""``kpbench score --audit``: checks the recorded measurements, so that none can be made by hand.

Every record gets the static checks of ``measurement.problems`` (fields, key, seeds distinct and
in range, episode count as its plan gives it, mean and standard error exactly as its returns
give them) and must measure a policy some submission ships for that task, with that sha256
(``orphan``). Then a sample of recorded episodes, chosen with the OS's entropy (so no record can
count on being skipped), is run again in the sandbox on the recorded seeds:

- On the same kind of machine (``same_kind``: the record's CPU model and SIMD level, and its
  MuJoCo, dm_control and onnxruntime versions, are this machine's) every return must be equal to
  the bit: an episode is a deterministic function of its seed and the policy, and its return
  does not depend on which other episodes share its vector env (checked on the reference
  joints, pixels and learned-kp policies: one episode alone returns what it returned in a batch).
- Elsewhere returns can drift (other float kernels; a walker that stood may fall), so the sample
  is compared as a whole: the mean of its re-run returns must lie within ``TOLERANCE_SE``
  standard errors of the difference (the record's episode spread x sqrt(2 / k) for k re-run
  episodes, treating the re-runs as independent of the recorded ones, the worst case), and at
  least ``TOLERANCE_FLOOR`` return points, of the recorded returns of the same episodes.

  The spread is the re-run's own once ``STEADY_SPREAD`` or more episodes are re-run (a record
  cannot widen its tolerance with made-up returns of 0 and 1000), the record's below that.

A record edited by hand consistently (returns, mean and standard error together) passes the
static checks; the re-run catches it whenever one of its edited episodes is in the sample, and
``--audit`` without ``--sample`` re-runs every recorded episode. A record made of genuine
episodes on seeds picked afterwards (the best 30 of thousands) reproduces exactly; ``--fresh N``
catches it: N episodes on seeds drawn now, whose mean must lie within the same tolerance of the
record's mean (``compare_fresh``).
"""

from __future__ import annotations

import secrets
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from kpbench import software, timing
from kpbench.scoring import measurement, policies, sandbox
from kpbench.scoring.board import Submission

TOLERANCE_SE = 4.0
TOLERANCE_FLOOR = 10.0
STEADY_SPREAD = 10  # re-run episodes from which their own spread sets the tolerance
# Packages whose version can change a return beside the CPU: the physics and the policy runner.
SAME_SOFTWARE = ("mujoco", "dm_control", "onnxruntime")

Rerun = Callable[[str, bytes, Sequence[int]], np.ndarray]  # task, policy bytes, seeds -> returns


@dataclass(frozen=True)
class Finding:
    """One record that fails the audit, and why (one line)."""

    key: str
    problem: str

    def __str__(self) -> str:
        return f"{self.key}: {self.problem}"


def same_kind(record: dict, here: dict | None = None, installed: dict | None = None) -> bool:
    """Whether this machine (``here``: ``timing.machine()``; ``installed``: ``software.versions()``)
    must repeat ``record``'s episodes to the bit."""
    here = timing.machine() if here is None else here
    installed = software.versions() if installed is None else installed
    machine, recorded = record.get("machine", {}), record.get("software", {})
    return (
        machine.get("cpu") == here.get("cpu")
        and machine.get("simd") == here.get("simd")
        and all(recorded.get(name) == installed.get(name) for name in SAME_SOFTWARE)
    )


def shipped_policies(submissions: Sequence[Submission]) -> dict[str, tuple[Submission, str]]:
    """Record key -> a submission shipping that policy for that task, and its path there."""
    found: dict[str, tuple[Submission, str]] = {}
    for submission in submissions:
        for task_id, result in submission.results.items():
            for entry, policy in zip(result["seeds"], submission.policies.get(task_id, [])):
                if policy is not None and policy.sha256 is not None:
                    found.setdefault(measurement.key(task_id, policy.sha256), (submission, entry["policy"]))
    return found


def sample_episodes(records: dict[str, dict], count: int | None) -> dict[str, list[int]]:
    """Record key -> indices of the episodes to re-run: ``count`` episodes in all (every one if
    None), each drawn by first drawing a record, then one of its episodes not drawn yet."""
    if count is None:
        return {k: list(range(len(r["returns"]))) for k, r in records.items()}
    chosen: dict[str, set[int]] = {}
    left = {k: len(r["returns"]) for k, r in records.items() if r["returns"]}
    draw = secrets.SystemRandom()
    for _ in range(count):
        if not left:
            break
        name = draw.choice(sorted(left))
        taken = chosen.setdefault(name, set())
        taken.add(draw.choice([i for i in range(len(records[name]["returns"])) if i not in taken]))
        if len(taken) == left[name]:
            del left[name]
    return {k: sorted(v) for k, v in sorted(chosen.items())}


def compare(record: dict, episodes: list[int], returns: np.ndarray, exact: bool) -> str | None:
    """Why the re-run ``returns`` of ``record``'s ``episodes`` do not reproduce it (None if they do)."""
    recorded = np.asarray([record["returns"][i] for i in episodes], dtype=float)
    if exact:
        differ = [i for i, a, b in zip(episodes, recorded, returns) if a != float(b)]
        if differ:
            i = differ[0]
            found = float(returns[episodes.index(i)])
            return (
                f"{len(differ)} of {len(episodes)} re-run episode(s) differ on the same kind of machine: "
                f"seed {record['seeds'][i]} recorded {record['returns'][i]!r}, re-run {found!r}"
            )
        return None
    allowed = max(TOLERANCE_FLOOR, TOLERANCE_SE * _spread(record, returns) * np.sqrt(2 / len(episodes)))
    gap = abs(float(np.mean(returns)) - float(np.mean(recorded)))
    if gap > allowed:
        return (
            f"re-run mean {float(np.mean(returns)):.1f} of {len(episodes)} episode(s) lies {gap:.1f} from the "
            f"recorded {float(np.mean(recorded)):.1f} (allowed {allowed:.1f} on another kind of machine)"
        )
    return None


def _spread(record: dict, returns: np.ndarray) -> float:
    """The episode spread a tolerance is made of: the re-run's, or the record's for few re-runs."""
    return float(np.std(returns, ddof=1)) if len(returns) >= STEADY_SPREAD else measurement.spread(record["returns"])


def compare_fresh(record: dict, returns: np.ndarray) -> str | None:
    """Why the returns of episodes on fresh seeds say ``record`` is not a measurement of its
    policy (None if they agree): their mean must lie within ``TOLERANCE_SE`` standard errors of
    the difference of two means (spread x sqrt(1/k + 1/n), k fresh, n recorded episodes, the
    wider of their two spreads), and at least ``TOLERANCE_FLOOR``, of the record's mean."""
    # the wider of the two spreads: a policy that falls now and then may show no fall in a few
    # fresh episodes; seeds picked for their returns show a narrow spread, the fresh ones the true one
    fresh_spread = float(np.std(returns, ddof=1)) if len(returns) > 1 else 0.0
    spread = max(fresh_spread, measurement.spread(record["returns"]))
    allowed = max(TOLERANCE_FLOOR, TOLERANCE_SE * spread * np.sqrt(1 / len(returns) + 1 / len(record["returns"])))
    gap = abs(float(np.mean(returns)) - record["mean"])
    if gap > allowed:
        return (
            f"{len(returns)} episode(s) on fresh seeds average {float(np.mean(returns)):.1f}, {gap:.1f} from the "
            f"recorded mean {record['mean']:.1f} (allowed {allowed:.1f}): its seeds were not a fair draw"
        )
    return None


def audit(
    submissions: Sequence[Submission],
    records: measurement.Records,
    sample: int | None = None,
    rerun: Rerun | None = None,
    log: Callable[[str], None] = print,
    fresh: int = 0,
) -> list[Finding]:
    """Every record that fails the static checks, measures no shipped policy, or whose sampled
    episodes (``sample`` in all; every one if None) do not reproduce; with ``fresh``, also each
    sampled record whose policy's returns on ``fresh`` seeds drawn now disagree with it
    (``compare_fresh``); empty if all pass."""
    if rerun is None:
        rerun = lambda task, policy, seeds: measurement.sandboxed(task, policy)(seeds)  # noqa: E731
    shipped = shipped_policies(submissions)
    findings, sound = [], {}
    for name, record in sorted(records.measurements.items()):
        problems = measurement.problems(name, record)
        if not problems and name not in shipped:
            problems = [f"no submission ships this policy for this task; drop it with {measurement.MEASURE}"]
        if problems:
            findings += [Finding(name, p) for p in problems]
        else:
            sound[name] = record
    here, installed = timing.machine(), software.versions()
    for name, episodes in sample_episodes(sound, sample).items():
        record = sound[name]
        submission, path = shipped[name]
        try:
            policy = policies.read_policy(submission.path, path, submission.is_reference)
            returns = np.asarray(rerun(record["task"], policy, [record["seeds"][i] for i in episodes]), dtype=float)
        except (policies.PolicyPathError, sandbox.SandboxError) as error:
            findings.append(Finding(name, f"could not be re-run: {error}"))
            continue
        exact = same_kind(record, here, installed)
        problem = compare(record, episodes, returns, exact)
        log(
            f"audit {name}: {len(episodes)} episode(s) {'exactly' if exact else 'within tolerance'}: "
            + ("fails" if problem else "reproduced")
        )
        if problem:
            findings.append(Finding(name, problem))
        if fresh and not problem:
            seeds = measurement.draw_seeds(fresh, taken=record["seeds"])
            try:
                problem = compare_fresh(record, np.asarray(rerun(record["task"], policy, seeds), dtype=float))
            except sandbox.SandboxError as error:
                problem = f"could not be run on fresh seeds: {error}"
            log(f"audit {name}: {fresh} episode(s) on fresh seeds: " + ("fails" if problem else "agree"))
            if problem:
                findings.append(Finding(name, problem))
    return findings
