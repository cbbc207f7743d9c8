"""Running a submitted ONNX policy where it can neither take the verifier down with it nor tell
that it is being measured: each run is a worker process (``python -m kpbench.scoring.sandbox``)
with a cap on its address space and a wall-clock limit. A policy that raises inside onnxruntime,
aborts it, allocates past the cap or loops past the limit ends its worker only, and the caller
gets the reason as one line (``SandboxError``).

The worker sees nothing of its request but what comes over its stdin: a JSON header line (task,
seeds, memory cap, the policy's size), then the policy's bytes. Its working folder is an empty
private temporary folder, it writes nothing there, and it answers with one JSON line on a pipe of
its own (its stdout; anything else printing to stdout goes to stderr). The model reaches
onnxruntime as bytes after ``kpbench.evaluation`` has refused external data and non-standard
operators, so there is no file a model could read. It loads no observation plug-ins
(``kpbench.observations.NO_PLUGINS``): a plug-in can patch anything in the process it runs in.
It imports neither torch nor the training code: the learned-kp detectors run from their shipped
ONNX graphs.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import kpbench
from kpbench.errors import KpbenchError
from kpbench.evaluation.modelcheck import ModelError, check_model
from kpbench.observations import NO_PLUGINS


class SandboxError(KpbenchError):
    """A policy run that failed, crashed or ran past its limits; the message says which."""


@dataclass(frozen=True)
class Limits:
    """What one policy run may use. A worker starts (imports MuJoCo, dm_control and onnxruntime,
    builds an env) in about 1.2 s of CPU and under 1 GB of address space; 50 learned-kp episodes
    with their rendering take about 5 GB and up to 6 s an episode on a busy 2-core machine."""

    startup_seconds: float = 120.0
    seconds_per_episode: float = 30.0
    memory_bytes: int = 8 << 30

    def seconds(self, episodes: int) -> float:
        """The wall-clock limit of a run of ``episodes`` episodes."""
        return self.startup_seconds + self.seconds_per_episode * episodes


DEFAULT_LIMITS = Limits()


def episode_returns(task_id: str, policy: bytes, seeds: Sequence[int], limits: Limits = DEFAULT_LIMITS) -> np.ndarray:
    """The returns of the ONNX model ``policy`` on ``task_id``, one episode per seed (episode i
    reset with ``seeds[i]``), in that order, run in a worker under ``limits``; raises
    ``SandboxError`` with the reason when the run fails."""
    seeds = [int(seed) for seed in seeds]
    if not seeds:
        raise SandboxError("no seeds to run: give at least one")
    try:
        check_model(policy)  # the worker checks it again; a refused file costs no worker here
    except ModelError as error:
        raise SandboxError(f"the policy: {error}") from None
    header = {"task": task_id, "seeds": seeds, "memory_bytes": limits.memory_bytes, "policy_bytes": len(policy)}
    request = json.dumps(header).encode() + b"\n" + policy
    seconds = limits.seconds(len(seeds))
    # empty and private (mode 0700): the worker's working folder holds nothing it could read
    with tempfile.TemporaryDirectory(prefix="kpbench-sandbox-") as folder:
        worker = subprocess.Popen(
            [sys.executable, "-m", "kpbench.scoring.sandbox"],
            cwd=folder,
            env=_worker_environment(),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            start_new_session=True,  # its own process group, so a kill on expiry takes all of it
        )
        try:
            stdout, stderr = worker.communicate(request, timeout=seconds)
        except subprocess.TimeoutExpired:
            _kill(worker)
            raise SandboxError(f"the policy ran past the {seconds:.0f} s limit for {len(seeds)} episodes") from None
        except BaseException:  # in its own session, the worker never sees this process's Ctrl-C
            _kill(worker)
            raise
    outcome = _outcome(stdout)
    if outcome is None:
        raise SandboxError(_crash(worker.returncode, stderr, limits))
    if "error" in outcome:
        raise SandboxError(str(outcome["error"]))
    returns = np.asarray(outcome["returns"], dtype=float)
    if returns.shape != (len(seeds),):
        raise SandboxError(f"the worker gave {returns.size} returns for {len(seeds)} seeds")
    return returns


def _outcome(stdout: bytes) -> dict | None:
    """The worker's answer (its one JSON line), or None where it gave none."""
    try:
        outcome = json.loads(stdout.decode())
    except (UnicodeDecodeError, ValueError):
        return None
    return outcome if isinstance(outcome, dict) and ("returns" in outcome or "error" in outcome) else None


def _kill(worker: subprocess.Popen) -> None:
    """Ends ``worker`` and anything it started, and reaps it."""
    try:
        os.killpg(worker.pid, signal.SIGKILL)
    except ProcessLookupError:  # it ended on its own just as the limit passed
        pass
    worker.communicate()


def _worker_environment() -> dict[str, str]:
    """This environment, with kpbench importable in the worker however this process found it,
    and observation plug-ins off."""
    root = str(Path(kpbench.__file__).resolve().parent.parent)
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": root if not path else f"{root}{os.pathsep}{path}", NO_PLUGINS: "1"}


def _crash(returncode: int, stderr: bytes, limits: Limits) -> str:
    """The reason a worker ended without a result, in one line."""
    lines = [line.strip() for line in stderr.decode(errors="replace").splitlines() if line.strip()]
    last = f": {lines[-1][:200]}" if lines else ""
    if returncode < 0:
        name = signal.Signals(-returncode).name
        hint = f" (perhaps past the {limits.memory_bytes / 2**30:g} GiB memory limit)" if name == "SIGABRT" else ""
        return f"the policy run crashed with {name}{hint}{last}"
    return f"the policy run ended with exit status {returncode} and no result{last}"


def _one_line(error: BaseException) -> str:
    """An exception as one line: kpbench's own message, or the type and first line of another's."""
    text = str(error).strip().splitlines()
    if isinstance(error, KpbenchError) and text:
        return text[0][:300]
    return f"{type(error).__name__}: {text[0][:300]}" if text else type(error).__name__


def _read_request(stream) -> tuple[dict, bytes]:
    """The header and the policy's bytes, from the worker's stdin."""
    header = json.loads(stream.readline())
    policy = stream.read(int(header["policy_bytes"]))
    if len(policy) != int(header["policy_bytes"]):
        raise SandboxError(f"the request ended after {len(policy)} of the policy's {header['policy_bytes']} bytes")
    return header, policy


def _work() -> None:
    """The worker: reads its request from stdin, caps its own address space, runs the episodes,
    and answers with the returns or the reason on the pipe that was its stdout."""
    answer = os.fdopen(os.dup(sys.stdout.fileno()), "w")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # whatever else prints, prints to stderr
    header, policy = _read_request(sys.stdin.buffer)
    sys.stdin.close()
    memory = int(header["memory_bytes"])
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    try:
        from kpbench.evaluation import OnnxPolicy, measure

        returns, _ = measure(str(header["task"]), OnnxPolicy(policy, name="the policy"), header["seeds"])
        outcome = {"returns": [float(r) for r in returns]}
    except MemoryError:
        outcome = {"error": f"the policy needed more than the {memory / 2**30:g} GiB memory limit"}
    except Exception as error:  # whatever a policy makes onnxruntime or the env raise is its reason
        outcome = {"error": _one_line(error)}
    answer.write(json.dumps(outcome))
    answer.close()


if __name__ == "__main__":
    _work()
