"""``kpbench bench detector``: detector inference and training frames/s by encoder and batch, and
learned-kp env steps/s beside the pixels env it is built on, measured in the same run."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import torch
from tqdm import tqdm

from kpbench import loops, timing
from kpbench.observations.network import ARCHS, DetectorConfig, KeypointDetector
from kpbench.observations.onnx_detector import OnnxDetector

INFERENCE_BATCHES = (1, 8, 64)


@dataclasses.dataclass
class Row:
    """One measure: a detector's frames/s or an env's steps/s."""

    measure: str
    config: str
    value: float
    unit: str
    vs_pixels: float = float("nan")  # learned-kp rows: the rate over the pixels env's, same mode


def _frames_per_second(work: Callable[[], object], frames_per_call: int, seconds: float) -> float:
    # One call at a time, warm-up included (first calls allocate): a training step takes long.
    (rate,) = timing.rates([(lambda _: work(), frames_per_call)], seconds, chunk=1)
    return rate


def _arch_rows(arch: str, frames: torch.Tensor, seconds: float) -> list[Row]:
    detector = KeypointDetector(DetectorConfig(arch=arch)).eval()
    rows = []
    for batch in INFERENCE_BATCHES:

        def infer(batch=batch):
            with torch.inference_mode():
                detector(frames[:batch])

        rows.append(Row("inference", f"{arch}, batch {batch}", _frames_per_second(infer, batch, seconds), "frames/s"))
    if arch == "lean":  # what learned-kp envs run: onnxruntime, one thread per vector-env group
        runtime = OnnxDetector(detector)
        for batch in INFERENCE_BATCHES:
            work = lambda batch=batch: runtime(frames[:batch].numpy())  # noqa: E731
            rate = _frames_per_second(work, batch, seconds)
            rows.append(Row("inference", f"{arch}, onnxruntime 1 thread, batch {batch}", rate, "frames/s"))
    detector.train()
    optimizer = torch.optim.Adam(detector.parameters(), lr=1e-4)

    def train_step():
        batch = frames[:32]
        loss = ((detector.reconstruct(batch) - detector.target(batch)) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    rows.append(Row("training", f"{arch}, batch 32", _frames_per_second(train_step, 32, seconds), "frames/s"))
    return rows


def detector_rows(seconds: float) -> list[Row]:
    """Inference frames/s per encoder and batch size; training frames/s at batch 32."""
    frames = torch.randint(0, 255, (max(INFERENCE_BATCHES), *DetectorConfig().frame_shape), dtype=torch.uint8)
    return [row for arch in ARCHS for row in _arch_rows(arch, frames, seconds)]


def env_rows(domains: list[str], seconds: float, num_envs: int) -> list[Row]:
    """learned-kp and pixels, single env and async vector envs (2 and ``num_envs``), taking turns."""
    rows = []
    for domain in domains:
        for mode, envs in (("single", 1), ("async x2", 2), (f"async x{num_envs}", num_envs)):
            made = []
            for observation in ("pixels", "learned-kp"):
                task = f"{domain}-{observation}"
                made.append(loops.single_loop(task) if envs == 1 else loops.async_loop(task, envs))
            pixels, learned = timing.rates([loop for _, loop in made], seconds)
            for env, _ in made:
                env.close()
            rows.append(Row("env", f"{domain}-pixels, {mode}", pixels, "steps/s"))
            rows.append(Row("env", f"{domain}-learned-kp, {mode}", learned, "steps/s", learned / pixels))
    return rows


def run(domains: list[str], seconds: float, num_envs: int = 8) -> list[Row]:
    """The detector rows, then the env rows of ``domains``."""
    with tqdm(total=2, desc="detector bench", unit="part") as progress:
        rows = detector_rows(seconds)
        progress.update()
        rows += env_rows(domains, seconds, num_envs)
        progress.update()
    return rows


def table(rows: list[Row]) -> str:
    """The rows as a fixed-width text table."""
    lines = [f"{'measure':10} {'config':40} {'value':>10} {'unit':9} {'vs pixels':>9}", "-" * 82]
    for r in rows:
        ratio = f" {r.vs_pixels:9.2f}" if np.isfinite(r.vs_pixels) else ""
        lines.append(f"{r.measure:10} {r.config:40} {r.value:10.0f} {r.unit:9}{ratio}")
    return "\n".join(lines)


def write_json(rows: list[Row], path: str, seconds: float) -> None:
    """Writes the rows of ``run`` as the bench's JSON report (``timing.write_report``)."""
    timing.write_report(
        path,
        [dataclasses.asdict(r) for r in rows],
        torch_threads=torch.get_num_threads(),
        seconds_per_config=seconds,
        repeats=timing.REPEATS,
    )
