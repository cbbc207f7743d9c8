"""Regenerates the README's figures: docs/overview.png (tasks and backgrounds) and
docs/detectors.png (the shipped detectors' keypoints on test frames and on held-out textures).

.venv/bin/python docs/make_figures.py [--only overview|detectors]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np

import kpbench
from kpbench import datasets, media

SCALE = 2
COLUMNS = [
    ("pixels (black)", "pixels", False),
    ("true-kp overlay", "pixels", True),
    ("textured", "pixels-textured", False),
    ("textured-heldout", "pixels-textured-heldout", False),
    ("default", "pixels-default", False),
]


def frame(domain: str, suffix: str, overlay: bool, steps: int = 40) -> np.ndarray:
    env = kpbench.make(f"{domain}-{suffix}")
    observation, info = env.reset(seed=1)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 6))
    for action in actions:
        observation, _, _, _, info = env.step(action)
    env.close()
    if overlay:
        return media.overlay_keypoints(observation, info["keypoints_2d"], scale=SCALE)
    return media.upscale(observation, SCALE)


def label(image: np.ndarray, text: str) -> np.ndarray:
    image = image.copy()
    cv2.putText(image, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return image


def overview() -> None:
    tiles = [
        label(frame(domain, suffix, overlay), f"{domain} {name}")
        for domain in ("cheetah", "walker")
        for name, suffix, overlay in COLUMNS
    ]
    out = Path(__file__).with_name("overview.png")
    media.save_png(out, media.grid(tiles, columns=len(COLUMNS)))
    print(f"wrote {out}")


DETECTOR_FRAMES = 6


def detectors() -> None:
    """One row per shipped detector on its standard dataset's test frames (colour = keypoint,
    size = confidence), and the textured ones again on textures they never saw."""
    from kpbench.detector import evaluate, pictures, provider, weights

    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for domain in ("cheetah", "walker"):
            for background in ("black", "textured", "textured-heldout"):
                detector, _ = weights.load(provider.shipped_detector(domain, background))
                if background == "textured-heldout":
                    plan = datasets.Plan(f"{domain}-joints-{background}", 500, ("random", "pose"), seed=1)
                    path = datasets.collect(plan, Path(scratch) / f"{domain}.h5", progress=False)
                    split = evaluate.Split.load(path, "all")
                else:
                    split = evaluate.Split.load(datasets.get(f"{domain}-{background}-10k-v0", generate=True), "test")
                chosen = split.frames[np.linspace(0, len(split.frames) - 1, DETECTOR_FRAMES).astype(int)]
                row = pictures.overlay_grid(detector, chosen, columns=DETECTOR_FRAMES)
                name = "textured detector on held-out textures" if background == "textured-heldout" else background
                rows.append(label(row, f"{domain}: {name}"))
    out = Path(__file__).with_name("detectors.png")
    media.save_png(out, np.concatenate(rows))
    print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=["overview", "detectors"])
    args = parser.parse_args()
    if args.only != "detectors":
        overview()
    if args.only != "overview":
        detectors()


if __name__ == "__main__":
    main()
