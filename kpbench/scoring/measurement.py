"""A measurement: kpbench's own re-run of one policy file (by sha256) on one task, the number the
board ranks. Nobody can prepare a policy for it: its evaluation seeds are drawn from the operating
system's entropy (``secrets``) when the measurement is made, and published only afterwards, in
the record, with every episode's return, so that anyone can repeat it (exactly, on the same kind
of CPU: ``audit``).

How many episodes (``Plan``): ``first`` (30) on fresh seeds; while the standard error of their mean
is above ``target_se`` (10 return points, 1 normalized point), more fresh seeds, as many as the
spread seen so far asks for, in whole ``batch``es (each a worker start), up to ``most`` (100). On
the reference policies this gives 30 episodes to the steady ones (cheetah-joints seed 2: standard
error 3.3 over 30) and 100 to those that fall now and then (walker-joints seed 4: 34.6 over 100;
SUBMITTING.md lists what was measured, ``scripts/measurement_precision.py`` summarises it).

Seeds lie in [``SEED_LOW``, ``SEED_HIGH``) = [2^31, 2^32): above the seeds kpbench trains on
(< 10^9), evaluates on during training (10^9 + i) and once verified on in public (2 x 10^9 + i).

Records (``MEASUREMENTS_FILE``, ``leaderboard/measurements.json``) are keyed by the canonical task
id and the policy's sha256 (``key``): a stored measurement is reused while the policy file is
unchanged, whatever else its submission changes, and ``kpbench score`` never redraws one. The
board's tasks take no ``kpbench.make`` options (a submission names task ids only), so the key
needs none. A policy that cannot be run is recorded under ``failures`` with its reason; the
failure stands while the policy file is unchanged (``--retry-failures`` tries it again).
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kpbench import software, timing
from kpbench.errors import KpbenchError, WriteError
from kpbench.evaluation import MEASUREMENT_SEEDS, draw_seeds
from kpbench.fileio import exclusive_lock, write_json_atomic
from kpbench.scoring import reading, sandbox

if TYPE_CHECKING:
    from kpbench.scoring.board import Submission

MEASUREMENTS_FILE = "measurements.json"
FORMAT = 1
SEED_LOW, SEED_HIGH = MEASUREMENT_SEEDS.start, MEASUREMENT_SEEDS.stop
MAX_RETURN = 1000.0
MEASURE = "kpbench score --measure"


@dataclass(frozen=True)
class Plan:
    """How many episodes a measurement runs (see the module's docstring)."""

    first: int = 30
    batch: int = 10
    target_se: float = 10.0
    most: int = 100

    def more(self, returns: Sequence[float]) -> int:
        """How many more episodes a measurement with ``returns`` so far runs (0: it is done)."""
        done = len(returns)
        if done < self.first:
            return self.first - done
        if done >= self.most or standard_error(returns) <= self.target_se:
            return 0
        wanted = math.ceil((spread(returns) / self.target_se) ** 2)
        wanted = self.batch * math.ceil(wanted / self.batch)
        return min(self.most, max(wanted, done + self.batch)) - done

    def episodes(self, returns: Sequence[float]) -> int:
        """How many episodes this plan runs for a measurement whose episodes return ``returns``
        (it stops at the first prefix it finds precise enough): what a record must hold."""
        done = 0
        while extra := self.more(returns[:done]):
            done += extra
            if done > len(returns):
                return done
        return done


DEFAULT_PLAN = Plan()
Run = Callable[[Sequence[int]], np.ndarray]  # seeds -> one episode's return per seed, in order


def spread(returns: Sequence[float]) -> float:
    """The sample standard deviation of episode returns (0 for fewer than two)."""
    return float(np.std(np.asarray(returns, dtype=float), ddof=1)) if len(returns) > 1 else 0.0


def standard_error(returns: Sequence[float]) -> float:
    """The standard error of the mean of episode ``returns``."""
    return spread(returns) / math.sqrt(len(returns)) if len(returns) else math.inf


def key(task_id: str, policy_sha256: str) -> str:
    """The record key of a measurement: canonical task id and policy sha256."""
    return f"{task_id}/{policy_sha256}"


def now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()


def measure(task_id: str, policy_sha256: str, run: Run, plan: Plan = DEFAULT_PLAN) -> dict[str, Any]:
    """The record of a measurement of the policy with ``policy_sha256`` on canonical ``task_id``:
    ``run(seeds)`` gives the returns of one episode per seed (``sandbox.episode_returns``)."""
    seeds: list[int] = []
    returns: list[float] = []
    while extra := plan.more(returns):
        batch = draw_seeds(extra, seeds)
        got = np.asarray(run(batch), dtype=float)
        if got.shape != (len(batch),):
            raise sandbox.SandboxError(f"the run gave {got.shape} returns for {len(batch)} seeds")
        seeds += batch
        returns += [float(r) for r in got]
    return {
        "task": task_id,
        "policy_sha256": policy_sha256,
        "seeds": seeds,
        "returns": returns,
        "episodes": len(returns),
        "mean": float(np.mean(returns)),
        "standard_error": standard_error(returns),
        "plan": asdict(plan),
        "software": software.versions(),
        "machine": timing.machine(),
        "measured_at": now(),
    }


# Episodes one worker runs at most, all in one vector env: 50 learned-kp episodes with their
# renderers take about 5 GB of the worker's 8 GiB. An episode's return does not depend on the
# others in its vector env, so how a measurement is split into workers changes no return.
EPISODES_PER_WORKER = 50


def sandboxed(task_id: str, policy: bytes, limits: sandbox.Limits = sandbox.DEFAULT_LIMITS) -> Run:
    """``run(seeds)`` for ``measure``: the episodes in sandbox workers under ``limits``, at most
    ``EPISODES_PER_WORKER`` to a worker."""

    def run(seeds: Sequence[int]) -> np.ndarray:
        chunks = [list(seeds[i : i + EPISODES_PER_WORKER]) for i in range(0, len(seeds), EPISODES_PER_WORKER)]
        return np.concatenate([sandbox.episode_returns(task_id, policy, chunk, limits) for chunk in chunks])

    return run


# What a record holds, and the JSON types of each field.
FIELDS = {
    "task": str,
    "policy_sha256": str,
    "seeds": list,
    "returns": list,
    "episodes": int,
    "mean": float,
    "standard_error": float,
    "plan": dict,
    "software": dict,
    "machine": dict,
    "measured_at": str,
}


def problems(name: str, record: Any, plan: Plan | None = None) -> list[str]:
    """What is wrong with the record stored under ``name`` as a measurement could have made it
    (empty if nothing): the fields and their types, the key, seeds distinct and in range,
    returns in [0, 1000], its plan kpbench's (``plan``, default ``DEFAULT_PLAN``: a record that
    declares a plan of its own, say one episode, is not a measurement the board ranks), the
    episode count that plan gives for its returns, and its mean and standard error exactly as
    its returns give them. A record edited by hand passes these only if it is consistent;
    ``audit`` re-runs its episodes."""
    plan = plan or DEFAULT_PLAN
    from kpbench import registry
    from kpbench.scoring.schema import built_in_problem

    if not isinstance(record, dict):
        return ["not an object"]
    wrong = [
        f"{field}: missing or not {kind.__name__}"
        for field, kind in FIELDS.items()
        if not isinstance(record.get(field), kind) or isinstance(record.get(field), bool)
    ]
    if wrong:
        return wrong
    found = []
    if name != key(record["task"], record["policy_sha256"]):
        found.append(f"stored under {name!r}, not under its task and policy sha256")
    try:
        task = registry.spec(record["task"])
        if task.id != record["task"]:
            found.append(f"task: {record['task']!r} is not the canonical id {task.id!r}")
        elif problem := built_in_problem(task):
            found.append(f"task: {problem}")
    except KpbenchError as error:
        found.append(f"task: {error}")
    seeds, returns = record["seeds"], record["returns"]
    if not all(isinstance(s, int) and not isinstance(s, bool) and SEED_LOW <= s < SEED_HIGH for s in seeds):
        found.append(f"seeds: not all integers in [{SEED_LOW}, {SEED_HIGH})")
    elif len(set(seeds)) != len(seeds):
        found.append("seeds: drawn twice")
    if not returns or not all(isinstance(r, float) and 0.0 <= r <= MAX_RETURN for r in returns):
        return [*found, f"returns: none, or not all numbers in [0, {MAX_RETURN:.0f}]"]
    if not len(seeds) == len(returns) == record["episodes"]:
        found.append(f"{len(seeds)} seeds, {len(returns)} returns, episodes {record['episodes']}")
    if record["plan"] != asdict(plan):
        return [
            *found,
            f"plan: {str(record['plan'])[:80]} is not kpbench's plan {asdict(plan)}; re-measure with {MEASURE}",
        ]
    if plan.episodes(returns) != len(returns):
        found.append(f"{len(returns)} episodes, where its plan runs {plan.episodes(returns)} for these returns")
    if record["mean"] != float(np.mean(returns)):
        found.append(f"mean {record['mean']!r} is not its returns' mean {float(np.mean(returns))!r}")
    if record["standard_error"] != standard_error(returns):
        found.append(f"standard_error {record['standard_error']!r} is not its returns' {standard_error(returns)!r}")
    try:
        datetime.datetime.fromisoformat(record["measured_at"])
    except ValueError:
        found.append(f"measured_at: {record['measured_at'][:40]!r} is not an ISO 8601 time")
    return found


def path(folder: str | os.PathLike) -> Path:
    """The measurement file of the leaderboard folder ``folder``."""
    return Path(folder) / MEASUREMENTS_FILE


def lock_path(folder: str | os.PathLike) -> Path:
    """The lock file beside ``folder``'s measurement file, held while it is read and rewritten."""
    return Path(folder) / f".{MEASUREMENTS_FILE}.lock"


def _cannot_record(folder: str | os.PathLike, error: OSError) -> WriteError:
    return WriteError(f"cannot record measurements in {folder} ({error.strerror or error}); give another --out")


@contextlib.contextmanager
def _locked(folder: str | os.PathLike):
    """``folder``'s measurement lock held for the block; a folder that cannot hold the lock (a
    file in its place, no permission) is a ``WriteError`` naming it, not a traceback."""
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(exclusive_lock(lock_path(folder)))
        except OSError as error:
            raise _cannot_record(folder, error) from None
        yield


@dataclass
class Records:
    """The measurements (key -> record) and the policies that could not be measured (key ->
    task, sha256, reason, time)."""

    measurements: dict[str, dict]
    failures: dict[str, dict]

    def merged(self, other: Records) -> Records:
        """These records, with ``other``'s added where it has keys these lack."""
        return Records({**other.measurements, **self.measurements}, {**other.failures, **self.failures})

    def recorded(self, folder: str | os.PathLike, name: str) -> Records:
        """Writes this measurement ``name`` (or failure) into ``folder``'s measurement file as
        it is there now, under its lock: two ``kpbench score --measure --task`` runs on one board
        (one per core) add to each other's records rather than overwrite them. Returns the file's
        records with those held only here added (the file's win: another run may have measured
        a key again since these were loaded)."""
        with _locked(folder):
            current = load(folder)
            for mine, theirs in ((self.measurements, current.measurements), (self.failures, current.failures)):
                if name in mine:
                    theirs[name] = mine[name]
                else:
                    theirs.pop(name, None)
            current.save(folder)
        return current.merged(self)

    def save(self, folder: str | os.PathLike) -> None:
        """Writes the records to ``folder``'s measurement file, sorted by key."""
        data = {
            "format": FORMAT,
            "measurements": dict(sorted(self.measurements.items())),
            "failures": dict(sorted(self.failures.items())),
        }
        try:
            write_json_atomic(path(folder), data, end="\n")
        except OSError as error:
            raise WriteError(f"cannot write {path(folder)} ({error}); give another --out") from None


def load(folder: str | os.PathLike) -> Records:
    """The records in ``folder``'s measurement file (none if there is no file)."""
    file = path(folder)
    if not file.exists():
        return Records({}, {})
    try:
        data = reading.parse(file.read_bytes())  # numbers bounded, no key twice
    except (OSError, reading.UnreadableSubmission) as error:
        raise KpbenchError(f"{file}: {error}; restore it from git") from None
    if not (
        isinstance(data, dict)
        and data.get("format") == FORMAT
        and isinstance(data.get("measurements"), dict)
        and isinstance(data.get("failures", {}), dict)
    ):
        raise KpbenchError(f"{file}: not a measurement file of format {FORMAT}; restore it from git")
    return Records(data["measurements"], data.get("failures", {}))


def measure_submissions(
    submissions: Sequence[Submission],
    records: Records,
    out: str | os.PathLike,
    plan: Plan = DEFAULT_PLAN,
    limits: sandbox.Limits = sandbox.DEFAULT_LIMITS,
    log: Callable[[str], None] = print,
    prune: bool = False,
    tasks: Sequence[str] | None = None,
    retry_failures: bool = False,
    keep: frozenset[str] = frozenset(),
) -> Records:
    """Measures every (task, policy sha256) of ``submissions`` that ``records`` lacks a sound
    measurement of, each once however many results name it, in results whose every seed ships a
    readable policy (one that does not is listed, claimed, and ranked nowhere); returns the
    updated records, written to ``out`` after each measurement (an interrupted run keeps what it
    finished). A failure stands while the policy file is unchanged (a policy that raised on
    seeing a bad episode coming would otherwise be measured again on fresh seeds until it was
    lucky); ``retry_failures`` tries them again (after a fault of the machine's). With
    ``prune`` (the whole board), records no submission names any more are dropped, except
    those in ``keep`` (the policies of files refused only for sharing them). ``tasks``
    (canonical ids): measure only their results (a board's worth of measurements can be made in
    parts). ``board.load`` has refused beforehand any submission over the budget."""

    wanted: dict[str, tuple[Submission, str, str]] = {}  # key -> a submission shipping it, task, path
    named: set[str] = set(keep)  # every policy a submission names (what ``prune`` keeps)
    for submission in submissions:
        for task_id, result in submission.results.items():
            files = submission.policies.get(task_id, [])
            named |= {key(task_id, p.sha256) for p in files if p is not None and p.sha256 is not None}
            if len(files) != len(result["seeds"]) or any(p is None or p.sha256 is None for p in files):
                continue  # a seed without a readable policy: the result ranks nowhere, so none of it is run
            for entry, policy in zip(result["seeds"], files):
                wanted.setdefault(key(task_id, policy.sha256), (submission, task_id, entry["policy"]))
    kept = {k: r for k, r in records.measurements.items() if not prune or k in named}
    records = Records(kept, {k: r for k, r in records.failures.items() if k in named})
    to_do = [
        k
        for k in sorted(wanted)
        if (tasks is None or wanted[k][1] in tasks)
        and (k not in records.measurements or problems(k, records.measurements[k], plan))
        and (k not in records.failures or retry_failures)
    ]
    done = sum(k in records.measurements for k in wanted)
    with _locked(out):  # a folder that cannot take the records fails here, before any episode runs
        pass
    log(f"measure: {done} of {len(wanted)} policies measured already; {len(to_do)} to measure now")
    for name in to_do:
        with _claimed(out, name) as mine:
            if mine and not _measured_meanwhile(out, name, plan):
                records = _measure_one(records, wanted[name], name, plan, limits, log).recorded(out, name)
            else:
                log(f"measure {wanted[name][1]} {wanted[name][2]}: measured by another run; left to it")
    with _locked(out):
        final = load(out).merged(records)  # the file's records win: another run may have measured since
        if prune:
            final = Records(
                {k: r for k, r in final.measurements.items() if k in named},
                {k: r for k, r in final.failures.items() if k in named},
            )
        final.save(out)
    return final


@contextlib.contextmanager
def _claimed(folder: str | os.PathLike, name: str):
    """Whether this run may measure ``name`` now: a non-blocking ``flock`` on a file of its own
    beside the records, held while it is measured, so that two runs on one board share the work
    out rather than both measure it. The lock ends with the process however it ends."""
    import fcntl

    claims = Path(folder) / ".measuring"
    try:
        claims.mkdir(exist_ok=True)
        descriptor = os.open(
            claims / f"{hashlib.sha256(name.encode()).hexdigest()[:32]}.lock", os.O_RDWR | os.O_CREAT, 0o644
        )
    except OSError as error:
        raise _cannot_record(folder, error) from None
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        yield True
    finally:
        os.close(descriptor)


def _measured_meanwhile(folder: str | os.PathLike, name: str, plan: Plan) -> bool:
    """Whether another run recorded a sound measurement of ``name`` since this one loaded the records."""
    with _locked(folder):
        record = load(folder).measurements.get(name)
    return record is not None and not problems(name, record, plan)


def _measure_one(records: Records, wanted: tuple, name: str, plan: Plan, limits, log) -> Records:
    """``records`` with ``name`` measured (or its failure), logged."""
    from kpbench.scoring import policies

    submission, task_id, policy_path = wanted
    sha256 = name.rsplit("/", 1)[1]
    try:
        policy = policies.read_policy(submission.path, policy_path, submission.is_reference)
        if hashlib.sha256(policy).hexdigest() != sha256:
            raise policies.PolicyPathError(f"{policy_path}: changed while the board was built; run it again")
        record = measure(task_id, sha256, sandboxed(task_id, policy, limits), plan)
    except (policies.PolicyPathError, sandbox.SandboxError) as error:
        records.failures[name] = {"task": task_id, "policy_sha256": sha256, "error": str(error), "at": now()}
        records.measurements.pop(name, None)
        log(f"measure {submission.path.name} {task_id} {policy_path}: failed: {error}")
    else:
        records.measurements[name] = record
        records.failures.pop(name, None)
        log(
            f"measure {submission.path.name} {task_id} {policy_path}: {record['mean']:.1f} "
            f"± {record['standard_error']:.1f} over {record['episodes']} episodes"
        )
    return records
