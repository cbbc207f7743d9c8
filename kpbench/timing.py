"""What every kpbench benchmark shares: best-of-N rates of loops that take turns, the CPU time the
hypervisor stole meanwhile, and the JSON report naming the machine and software it ran on.

Only the standard library is imported at module level: ``kpbench.bench`` also loads this file by
path into a fresh interpreter that must never import kpbench (its raw dm_control loops).
"""

from __future__ import annotations

import contextlib
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

REPEATS = 5  # each rate is the best of this many timings: the VM's neighbours come and go
CHUNK = 10  # calls between two readings of the clock

Loop = tuple[Callable[[int], Any], int]  # (call i, units of work per call)
LOADS = ("idle", "busy")  # busy: another process spins on one core throughout, as a user's second job would


@contextlib.contextmanager
def load(name: str) -> Iterator[None]:
    """Runs the body under one of ``LOADS``."""
    if name not in LOADS:
        from kpbench.errors import InvalidArgumentError  # here: this file is also loaded without kpbench

        raise InvalidArgumentError(f"load {name!r} is not one of {LOADS}")
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if name != "idle" else None
    try:
        yield
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()


def rates(loops: Sequence[Loop], seconds: float, repeats: int = REPEATS, chunk: int = CHUNK) -> list[float]:
    """Units of work per second of each ``(step, units_per_call)`` loop: the best of ``repeats``
    timings of ``seconds / repeats`` each, the loops taking turns so that all of them see the
    same moments of a noisy machine. ``step(i)`` gets a running call index. Each loop first makes
    ``chunk`` warm-up calls; the clock is read every ``chunk`` calls (1 suits slow calls)."""
    done = [chunk] * len(loops)
    for step, _ in loops:
        for i in range(chunk):
            step(i)
    best = [0.0] * len(loops)
    for _ in range(repeats):
        for n, (step, units_per_call) in enumerate(loops):
            count, start = 0, time.perf_counter()
            while (elapsed := time.perf_counter() - start) < seconds / repeats:
                for i in range(chunk):
                    step(done[n] + i)
                count += chunk
                done[n] += chunk
            best[n] = max(best[n], count * units_per_call / elapsed)
    return best


def cpu_times() -> list[int]:
    """The machine's cumulative CPU times (the ``cpu`` line of /proc/stat, in ticks); zeros
    where /proc/stat cannot be read."""
    try:
        with open("/proc/stat") as stat:
            return [int(x) for x in stat.readline().split()[1:]]
    except (OSError, ValueError, IndexError):
        return [0] * 10


def steal_fraction(before: list[int], after: list[int]) -> float:
    """Share of CPU time the hypervisor gave to other guests between two ``cpu_times`` readings
    (0.0 when no time passed or none could be read)."""
    total = sum(after) - sum(before)
    return (after[7] - before[7]) / total if total > 0 else 0.0


# Widest first. torch picks its float kernels by the CPU's SIMD level at run time, and with them
# the rounding that makes a seed's training run diverge on another kind of CPU.
SIMD_LEVELS = ("avx512f", "avx2", "avx", "sse4_2", "neon", "asimd")


def machine() -> dict[str, Any]:
    """What a timing or a training run was made on: platform, CPU model and its widest SIMD
    level, CPU count, Python."""
    model, flags = _cpu_info()
    simd = next((level for level in SIMD_LEVELS if level in flags), None)
    return {
        "platform": platform.platform(),
        "cpu": model,
        "simd": simd,
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }


def _cpu_info() -> tuple[str | None, set[str]]:
    """The CPU's model name and feature flags from /proc/cpuinfo (Linux); else the platform's
    processor string and no flags."""
    model, flags = None, set()
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                key, _, value = line.partition(":")
                key = key.strip()
                if key in ("model name", "Model") and model is None:
                    model = value.strip()
                elif key in ("flags", "Features") and not flags:
                    flags = set(value.split())
                if model and flags:
                    break
    except OSError:
        pass
    return model or platform.processor() or None, flags


def write_report(path: str | os.PathLike, rows: list[dict], **settings: Any) -> Path:
    """Writes a benchmark's JSON file (the machine and software, the settings it ran with, then
    its rows) atomically; returns its path."""
    # Imported here, not above: see the module's docstring.
    from kpbench import software
    from kpbench.fileio import write_json_atomic

    return write_json_atomic(path, {"machine": machine(), "software": software.versions(), **settings, "rows": rows})
