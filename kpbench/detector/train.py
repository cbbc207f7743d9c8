"""``kpbench detector train``: L2 reconstruction through the keypoint bottleneck, Adam.

Writes, in ``out``: ``checkpoint.pt`` (model, optimizer, step, RNG: resumable, read back with
``weights_only=True``), TensorBoard logs in ``tensorboard/`` (train and held-out reconstruction
loss, the keypoint metric, overlay images), and at the end ``detector.safetensors`` with its
``detector.json`` card (config, training command, dataset and its sha256, quality report),
``overlays.png`` (learned keypoints: colour = index, size = confidence) and ``reconstructions.png``
(held-out frames beside their reconstructions).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from kpbench import software
from kpbench.datasets import rerender, resolve
from kpbench.detector import evaluate, silhouette
from kpbench.detector.config import LR_SCHEDULES, Recipe, TrainConfig
from kpbench.detector.pictures import overlay_grid, reconstruction_grid
from kpbench.errors import InvalidArgumentError
from kpbench.fileio import atomic_path, file_sha256, portable_path
from kpbench.media import save_png
from kpbench.observations import weights
from kpbench.observations.network import KeypointDetector


def _partners(episode: np.ndarray) -> list[np.ndarray]:
    """For each frame, the frames of its episode (appearance sources of a conditional model)."""
    by_episode: dict[int, list[int]] = {}
    for i, e in enumerate(episode):
        by_episode.setdefault(int(e), []).append(i)
    groups = {e: np.array(rows) for e, rows in by_episode.items()}
    return [groups[int(e)] for e in episode]


def train(config: TrainConfig, progress: bool = True) -> dict[str, Any]:
    """Trains (or resumes) the detector ``config`` describes, in ``config.out``, on
    ``config.threads`` torch threads (restored after); returns its card."""
    threads = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        return _train(config, progress)
    finally:
        torch.set_num_threads(threads)


def _train(run: TrainConfig, progress: bool) -> dict[str, Any]:
    from torch.utils.tensorboard import SummaryWriter

    recipe, config = run.recipe(), run.detector_config()
    steps = run.steps
    start_from = weights.load(recipe.init)[0] if recipe.init else None
    config = start_from.config if start_from is not None else config
    out, path = Path(run.out), resolve(run.dataset)
    out.mkdir(parents=True, exist_ok=True)
    train_split, test_split = evaluate.Split.load(path, "train"), evaluate.Split.load(path, "test")
    torch.manual_seed(run.seed)
    detector = KeypointDetector(config)
    if start_from is not None:
        detector.load_state_dict(start_from.state_dict())
    black, teacher_keypoints = _black_signals(recipe, path, train_split, progress)
    masks = _silhouettes(recipe, path, train_split, black)
    optimizer = torch.optim.Adam(detector.parameters(), lr=run.lr)
    rng = np.random.default_rng(run.seed)
    start = 0
    checkpoint_path = out / "checkpoint.pt"
    if checkpoint_path.exists():
        checkpoint = weights.load_checkpoint(checkpoint_path)
        if checkpoint["config"] != dataclasses.asdict(config):
            raise weights.WeightsError(f"{checkpoint_path}: a checkpoint of another config; use another --out")
        detector.load_state_dict(checkpoint["model"])
        optimizer.load_state_dict(checkpoint["optimizer"])
        start = int(checkpoint["step"])
        rng.bit_generator.state = _rng_state(checkpoint)
        torch.set_rng_state(checkpoint["torch_rng"])
    frames = torch.from_numpy(train_split.frames)
    partners = _partners(train_split.episode)
    writer = SummaryWriter(str(out / "tensorboard"))
    sample = test_split.frames[np.linspace(0, len(test_split.frames) - 1, 8).astype(int)]
    bar = tqdm(total=steps, initial=start, desc="detector train", unit="step", disable=not progress)
    began = time.perf_counter()
    for step in range(start, steps):
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(run.lr, run.lr_schedule, step, steps)
        detector.train()
        rows = rng.integers(len(frames), size=run.batch_size)
        batch = frames[rows]
        appearance = None
        if config.conditional:
            appearance = frames[[int(rng.choice(partners[r])) for r in rows]]
        keypoints, _, probabilities = detector.locate(batch)
        target = detector.target(black[rows] if recipe.target == "black" else batch)
        loss = ((detector.decode(keypoints, appearance) - target) ** 2).mean()
        if teacher_keypoints is not None:
            loss = loss + recipe.distill * ((keypoints - teacher_keypoints[rows]) ** 2).sum(dim=-1).mean()
        if recipe.concentration > 0:
            loss = loss + recipe.concentration * spread(probabilities, keypoints).mean()
        if recipe.separation > 0:
            loss = loss + recipe.separation * overlap(keypoints, config.sigma).mean()
        if masks is not None:
            if recipe.coverage > 0:
                covered = silhouette.coverage_loss(keypoints, masks[rows], recipe.coverage_radius)
                loss = loss + recipe.coverage * covered.mean()
            if recipe.on_body > 0:
                off = silhouette.off_body_loss(keypoints, masks[rows], recipe.coverage_radius / 2)
                loss = loss + recipe.on_body * off.mean()
        if recipe.equivariance > 0:  # rotated, a frame's keypoints are the teacher's (or its own) rotated
            anchor = keypoints if teacher_keypoints is None else teacher_keypoints[rows]
            loss = loss + recipe.equivariance * equivariance_loss(detector, batch, anchor)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        bar.update()
        if step % 50 == 0:
            writer.add_scalar("train/reconstruction_loss", loss.item(), step)
            bar.set_postfix(loss=f"{loss.item():.5f}")
        if (step + 1) % run.eval_every == 0 or step + 1 == steps:
            _log_evaluation(detector, train_split, test_split, writer, step + 1, sample)
            _save_checkpoint(checkpoint_path, detector, optimizer, step + 1, rng)
    bar.close()
    writer.close()
    report = evaluate.evaluate(detector, train_split, test_split, seed=run.seed)
    card = {
        "training": {
            "command": run.command(),
            "steps": steps,
            "batch_size": run.batch_size,
            "lr": run.lr,
            "lr_schedule": run.lr_schedule,
            **recipe.describe(),
            "seed": run.seed,
            "seconds": round(time.perf_counter() - began, 1),
            "frames_per_second": round((steps - start) * run.batch_size / max(time.perf_counter() - began, 1e-9), 1),
            "config": run.describe(),
        },
        "dataset": {"path": portable_path(path), "name": path.stem, "sha256": file_sha256(path)},
        "quality": report,
        "software": software.versions(),
    }
    weights.save(detector, out, card)
    save_png(out / "overlays.png", overlay_grid(detector, sample))
    save_png(out / "reconstructions.png", reconstruction_grid(detector, sample))
    return card


def _black_signals(recipe: Recipe, path: Path, split: evaluate.Split, progress: bool):
    """The black re-renders of ``split``'s frames (as a tensor) and the teacher's keypoints on
    them, where the recipe uses them; else None."""
    if not recipe.uses_black_renders:
        return None, None
    from kpbench.datasets.reader import KeypointFrames

    info = KeypointFrames(path, "train").info()
    black = rerender.on_background(info, split.qpos, split.qvel, "black", progress=progress)
    teacher_keypoints = None
    if recipe.teacher is not None:
        teacher, _ = weights.load(recipe.teacher)
        teacher_keypoints = torch.from_numpy(evaluate.detect(teacher, black)[0])
    return torch.from_numpy(black), teacher_keypoints


def _silhouettes(recipe: Recipe, path: Path, split: evaluate.Split, black: torch.Tensor | None):
    """The (N, cells) body masks of ``split``'s frames where the recipe has a silhouette prior:
    from the frames themselves on a black dataset, else from their black re-renders."""
    if not recipe.uses_silhouette:
        return None
    from kpbench.datasets.reader import KeypointFrames

    if black is None:
        background = KeypointFrames(path, "train").info().get("background")
        if background != "black":
            raise InvalidArgumentError(
                f"{path.name}: the silhouette priors read the body from black frames, and its frames are on "
                f"{background!r}; add --target black (the black re-render) or train on a black dataset"
            )
        black = torch.from_numpy(split.frames)
    chunks = [silhouette.silhouettes(black[i : i + 1024]) for i in range(0, len(black), 1024)]
    return torch.cat(chunks)


def rotate(images: torch.Tensor, angles: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Float images (B, 3, H, W) rotated about their centres by ``angles`` (B,) radians, and the
    (B, 2, 2) matrices that map a keypoint of an image to where it lands in the rotated one."""
    cos, sin, zero = torch.cos(angles), torch.sin(angles), torch.zeros_like(angles)
    # affine_grid samples the source at A p for each output location p: a point q goes to A^-1 q
    sample = torch.stack([torch.stack([cos, -sin, zero], -1), torch.stack([sin, cos, zero], -1)], 1)
    grid = torch.nn.functional.affine_grid(sample, list(images.shape), align_corners=True)
    rotated = torch.nn.functional.grid_sample(images, grid, align_corners=True)
    return rotated, torch.linalg.inv(sample[:, :, :2])


def equivariance_loss(detector: KeypointDetector, frames: torch.Tensor, keypoints: torch.Tensor) -> torch.Tensor:
    """Mean squared distance between the keypoints of randomly rotated frames and the rotated
    ``keypoints`` of the frames: the detector's own (already detected on ``frames``), or a
    teacher's, so that a distilled detector learns the teacher's keypoints in every orientation
    (a cheetah flips, a walker tumbles) from frames mostly upright."""
    angles = (torch.rand(len(frames)) * 2 - 1) * math.pi
    rotated, moves = rotate(detector.prepare(frames), angles)
    found, _ = detector(rotated)
    return ((found - torch.einsum("bij,bkj->bki", moves, keypoints)) ** 2).sum(dim=-1).mean()


def spread(probabilities: torch.Tensor, keypoints: torch.Tensor) -> torch.Tensor:
    """(B, K, H, W) heatmap distributions and their (B, K, 2) means -> (B, K) spatial variances."""
    _, _, h, w = probabilities.shape
    xs = torch.linspace(-1, 1, w, dtype=probabilities.dtype)
    ys = torch.linspace(-1, 1, h, dtype=probabilities.dtype)
    x2 = (probabilities.sum(dim=2) * xs**2).sum(dim=-1)
    y2 = (probabilities.sum(dim=3) * ys**2).sum(dim=-1)
    return x2 + y2 - (keypoints**2).sum(dim=-1)


def overlap(keypoints: torch.Tensor, sigma: float) -> torch.Tensor:
    """(B, K, 2) keypoints -> (B,) mean over distinct pairs of exp(-d^2 / 2 sigma^2)."""
    k = keypoints.shape[1]
    if k < 2:
        return keypoints.new_zeros(len(keypoints))
    d2 = ((keypoints[:, :, None] - keypoints[:, None]) ** 2).sum(dim=-1)
    pairs = torch.exp(-d2 / (2 * sigma**2)) * (1 - torch.eye(k, dtype=keypoints.dtype))
    return pairs.sum(dim=(1, 2)) / (k * (k - 1))


def learning_rate(lr: float, schedule: str, step: int, steps: int) -> float:
    """``constant``, or ``cosine``: from ``lr`` down to ``lr / 10`` at the last step. A function of
    the step alone, so a resumed run continues the same schedule."""
    if schedule == "constant":
        return lr
    if schedule == "cosine":
        return lr / 10 + (lr - lr / 10) * 0.5 * (1 + math.cos(math.pi * step / max(steps - 1, 1)))
    raise InvalidArgumentError(f"lr schedule {schedule!r} is not one of {LR_SCHEDULES}")


def _rng_state(checkpoint: dict) -> dict:
    state = checkpoint["numpy_rng"]
    return {
        "bit_generator": "PCG64",
        "state": {"state": int(state[0]), "inc": int(state[1])},
        "has_uint32": int(state[2]),
        "uinteger": int(state[3]),
    }


def _save_checkpoint(path: Path, detector, optimizer, step: int, rng: np.random.Generator) -> None:
    state = rng.bit_generator.state
    numpy_rng = [state["state"]["state"], state["state"]["inc"], state["has_uint32"], state["uinteger"]]
    checkpoint = {
        "model": detector.state_dict(),
        "optimizer": optimizer.state_dict(),
        "step": step,
        "config": dataclasses.asdict(detector.config),
        "torch_rng": torch.get_rng_state(),
        "numpy_rng": [int(v) for v in numpy_rng],
    }
    with atomic_path(path) as temporary:
        torch.save(checkpoint, temporary)


def _log_evaluation(detector, train_split, test_split, writer, step: int, sample: np.ndarray) -> None:
    subset = np.linspace(0, len(train_split.frames) - 1, min(2000, len(train_split.frames))).astype(int)
    learned_train, _ = evaluate.detect(detector, train_split.frames[subset])
    learned_test, _ = evaluate.detect(detector, test_split.frames)
    width = test_split.frames.shape[2]
    error = evaluate.regression_error(learned_train, train_split.true[subset], learned_test, test_split.true, width)
    writer.add_scalar("test/keypoint_error_pct_of_width", float(error.mean()), step)
    writer.add_scalar("test/reconstruction_loss", evaluate.reconstruction_loss(detector, test_split), step)
    writer.add_image("test/keypoints", overlay_grid(detector, sample), step, dataformats="HWC")
    writer.add_image("test/reconstructions", reconstruction_grid(detector, sample), step, dataformats="HWC")
