"""``kpbench bench data``: collection speed beside the pixels env it is bound by, random-access
minibatch reading (numpy and a 2-worker DataLoader), and the size of a black dataset."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from kpbench.datasets import Plan, collect, load
from kpbench.fileio import write_json_atomic

TASK = "walker-joints"
BATCH = 256


def _env_rate(seconds: float = 2.0) -> float:
    """The async x2 pixels env that collection is bound by, on the same task."""
    from kpbench import loops, timing

    made = loops.async_loop("walker-pixels")
    (rate,) = timing.rates([made[1]], seconds)
    made[0].close()
    return rate


def _read_rate(frames, batches: int, rng: np.random.Generator) -> float:
    start = time.perf_counter()
    for _ in range(batches):
        frames.batch(np.sort(rng.choice(len(frames), BATCH, replace=False)))
    return batches * BATCH / (time.perf_counter() - start)


def _loader_rate(path: Path, batches: int) -> float:
    import torch.utils.data

    dataset = load(path, split="all")
    generator = torch.Generator().manual_seed(0)
    loader = torch.utils.data.DataLoader(dataset, batch_size=BATCH, shuffle=True, num_workers=2, generator=generator)
    iterator = iter(loader)
    next(iterator)  # workers started
    start, count = time.perf_counter(), 0
    for _, batch in zip(range(batches), iterator):
        count += len(batch["frame"])
    return count / (time.perf_counter() - start)


def run(frames: int = 10000) -> list[tuple[str, float, str]]:
    """Collects a ``frames``-frame dataset in a temporary folder and times it; returns (measure,
    value, unit) rows: collection frames/s beside the env it is bound by, reading frames/s, size."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="kpbench-data-bench-") as directory:
        path = Path(directory) / "bench.h5"
        plan = Plan(TASK, frames, ("random", "pose"), seed=0)
        start = time.perf_counter()
        collect(plan, path)
        collection = frames / (time.perf_counter() - start)
        env = _env_rate()
        rows += [
            ("collection (2 shards, 2 processes)", collection, "frames/s"),
            ("walker-pixels env, async x2 (the bound)", env, "steps/s"),
            ("collection / env", collection / env, "ratio"),
        ]
        rng = np.random.default_rng(0)
        numpy_frames = load(path, split="all", kind="numpy")
        _read_rate(numpy_frames, 2, rng)  # warm the page cache
        rows.append((f"random minibatches of {BATCH}, numpy, 1 process", _read_rate(numpy_frames, 20, rng), "frames/s"))
        rows.append((f"random minibatches of {BATCH}, DataLoader, 2 workers", _loader_rate(path, 20), "frames/s"))
        size = path.stat().st_size
        rows += [(f"file size, {frames} black frames", size / 1e6, "MB"), ("per frame", size / frames / 1e3, "kB")]
    return rows


def table(rows: list[tuple[str, float, str]]) -> str:
    """The rows of ``run`` as a text table."""
    lines = [f"{'measure':52} {'value':>10}  unit"]
    lines += [f"{name:52} {value:10.1f}  {unit}" for name, value, unit in rows]
    return "\n".join(lines)


def write_json(rows: list[tuple[str, float, str]], path: str) -> None:
    """Writes the rows of ``run`` to ``path`` as a JSON list of {measure, value, unit}."""
    write_json_atomic(path, [{"measure": n, "value": v, "unit": u} for n, v, u in rows])
