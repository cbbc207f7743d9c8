"""Regenerates the README's figure: docs/overview.png.

.venv/bin/python docs/make_figures.py
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

import kpbench
from kpbench import media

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


def main() -> None:
    tiles = [
        label(frame(domain, suffix, overlay), f"{domain} {name}")
        for domain in ("cheetah", "walker")
        for name, suffix, overlay in COLUMNS
    ]
    out = Path(__file__).with_name("overview.png")
    media.save_png(out, media.grid(tiles, columns=len(COLUMNS)))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
