"""Running a submitted ONNX policy where it cannot take the verifier down with it: each run is a
worker process (``python -m kpbench.scoring.sandbox``) with a cap on its address space and a
wall-clock limit, working on a private copy of the policy's bytes in a folder of its own. A policy
that raises inside onnxruntime, aborts it, allocates past the cap or loops past the limit ends its
worker only, and the verifier gets the reason as one line (``SandboxError``)."""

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

POLICY_FILE, REQUEST_FILE, RESULT_FILE = "policy.onnx", "request.json", "result.json"


class SandboxError(KpbenchError):
    """A policy run that failed, crashed or ran past its limits; the message says which."""


@dataclass(frozen=True)
class Limits:
    """What one policy run may use. A worker's own imports (MuJoCo, onnxruntime, torch for the
    learned-kp detector) take about 5 s and 3 GB of address space; 50 learned-kp episodes with
    their rendering about 5 GB and up to 6 s an episode on a busy 2-core machine."""

    startup_seconds: float = 120.0
    seconds_per_episode: float = 30.0
    memory_bytes: int = 8 << 30

    def seconds(self, episodes: int) -> float:
        """The wall-clock limit of a run of ``episodes`` episodes."""
        return self.startup_seconds + self.seconds_per_episode * episodes


DEFAULT_LIMITS = Limits()


def episode_returns(task_id: str, policy: bytes, seeds: Sequence[int], limits: Limits = DEFAULT_LIMITS) -> np.ndarray:
    """The returns of one episode per seed (episode i reset with ``seeds[i]``), in that order, of
    the ONNX model ``policy`` on ``task_id``, run in a worker under ``limits``; raises
    ``SandboxError`` with the reason when the run fails."""
    seeds = [int(s) for s in seeds]
    episodes = len(seeds)
    with tempfile.TemporaryDirectory(prefix="kpbench-sandbox-") as folder:
        # the worker sees only this copy: the file it was given cannot be swapped under it, and
        # onnxruntime refuses external data outside the model's folder, so nothing else is read
        Path(folder, POLICY_FILE).write_bytes(policy)
        request = {"task": task_id, "seeds": seeds, "memory_bytes": limits.memory_bytes}
        Path(folder, REQUEST_FILE).write_text(json.dumps(request))
        seconds = limits.seconds(episodes)
        worker = subprocess.Popen(
            [sys.executable, "-m", "kpbench.scoring.sandbox"],
            cwd=folder,
            env=_worker_environment(),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,  # its own process group, so a kill on expiry takes all of it
        )
        try:
            _, stderr = worker.communicate(timeout=seconds)
        except subprocess.TimeoutExpired:
            _kill(worker)
            raise SandboxError(f"the policy ran past the {seconds:.0f} s limit for {episodes} episodes") from None
        except BaseException:  # in its own session, the worker never sees this process's Ctrl-C
            _kill(worker)
            raise
        result = Path(folder, RESULT_FILE)
        if not result.is_file():
            raise SandboxError(_crash(worker.returncode, stderr, limits))
        outcome = json.loads(result.read_text())
    if "error" in outcome:
        raise SandboxError(outcome["error"])
    return np.asarray(outcome["returns"], dtype=float)


def _kill(worker: subprocess.Popen) -> None:
    """Ends ``worker`` and anything it started, and reaps it."""
    try:
        os.killpg(worker.pid, signal.SIGKILL)
    except ProcessLookupError:  # it ended on its own just as the limit passed
        pass
    worker.communicate()


def _worker_environment() -> dict[str, str]:
    """This environment, with kpbench importable in the worker however this process found it."""
    root = str(Path(kpbench.__file__).resolve().parent.parent)
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": root if not path else f"{root}{os.pathsep}{path}"}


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


def _returns(task_id: str, seeds: list[int]) -> list[float]:
    """One episode per seed of the policy in this folder, returns at full precision."""
    from kpbench.rl.evaluate import run_episodes
    from kpbench.rl.policy import OnnxPolicy
    from kpbench.vector import make_vec

    policy = OnnxPolicy(POLICY_FILE)
    envs = make_vec(task_id, len(seeds), "sync")
    try:
        policy.check_task(task_id, int(np.prod(envs.single_observation_space.shape)))
        return [float(r) for r in run_episodes(envs, policy, seeds)]
    finally:
        envs.close()


def _work(folder: Path) -> None:
    """The worker: caps its own address space, runs the episodes, writes the returns or the reason."""
    request = json.loads((folder / REQUEST_FILE).read_text())
    memory = int(request["memory_bytes"])
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    try:
        outcome = {"returns": _returns(request["task"], [int(s) for s in request["seeds"]])}
    except MemoryError:
        outcome = {"error": f"the policy needed more than the {memory / 2**30:g} GiB memory limit"}
    except Exception as error:  # whatever a policy makes onnxruntime or the env raise is its reason
        outcome = {"error": _one_line(error)}
    temporary = folder / f"{RESULT_FILE}.tmp"
    temporary.write_text(json.dumps(outcome))
    os.replace(temporary, folder / RESULT_FILE)  # a worker killed mid-write leaves no result


if __name__ == "__main__":
    _work(Path.cwd())
