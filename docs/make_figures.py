"""Regenerates the README's figures: docs/overview.png (tasks and backgrounds),
docs/detectors.png (the shipped detectors' keypoints on frames they never trained on) and
docs/{cheetah,walker}-heldout-keypoints.mp4 (a policy's episode on a held-out texture).

.venv/bin/python docs/make_figures.py [--only overview|detectors|videos]   (from the repository's folder)
"""

from __future__ import annotations

import argparse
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


DETECTOR_FRAMES = 8
# (row label, detector background, dataset): every row on frames the detector never trained on.
DETECTOR_ROWS = [
    ("black, test split", "black", "{d}-black-30k-v1", "test"),
    ("black, policy split", "black", "{d}-black-policy-8k-v1", "all"),
    ("textured, policy split", "textured", "{d}-textured-policy-8k-v1", "all"),
    ("held-out textures, policy split", "textured-heldout", "{d}-textured-heldout-policy-8k-v1", "all"),
    ("default, policy split", "default", "{d}-default-policy-8k-v1", "all"),
]


def shipped_weights(domain: str, background: str) -> Path:
    """The folder of the weights that the newest learned-kp task of ``domain`` on ``background`` pins."""
    from kpbench.observations import weights

    return weights.shipped(kpbench.spec(f"{domain}-learned-kp-{background}").weights_sha256)


# Text that reads at 100% zoom beside 256-pixel tiles: a label column and a legend band.
LABEL_WIDTH, TEXT_PX, SMALL_PX = 300, 30, 24
WHITE, GREY = (255, 255, 255), (190, 190, 190)


def _font(size: int, bold: bool = False):
    from matplotlib.font_manager import findfont
    from PIL import ImageFont

    return ImageFont.truetype(findfont("DejaVu Sans:bold" if bold else "DejaVu Sans"), size)


def _write(image: np.ndarray, lines: list[tuple[str, int, bool, tuple[int, int, int]]], x: int, y: int) -> np.ndarray:
    """``image`` with ``lines`` (text, size, bold, colour) drawn one below the other from (x, y)."""
    from PIL import Image, ImageDraw

    canvas = Image.fromarray(image)
    draw = ImageDraw.Draw(canvas)
    for text, size, bold, colour in lines:
        draw.text((x, y), text, font=_font(size, bold), fill=colour)
        y += round(size * 1.3)
    return np.array(canvas)


def _row_label(domain: str, name: str, height: int) -> np.ndarray:
    """The left column beside one row: the robot, then which frames the row shows."""
    column = np.full((height, LABEL_WIDTH, 3), 24, np.uint8)
    lines = [(domain, TEXT_PX, True, WHITE), *((part, SMALL_PX, False, GREY) for part in name.split(", "))]
    return _write(column, lines, 20, height // 2 - round(TEXT_PX * 1.3 * len(lines) / 2))


def _legend(width: int, scale: int) -> np.ndarray:
    """The band above the rows: what the dots mean, with dots of confidence 0, 0.5 and 1 drawn
    exactly as the rows draw them (kpbench.media.overlay_keypoints at the same scale)."""
    size_text = "dot size: the detector's confidence in it, from"
    band = _write(
        np.full((140, width, 3), 24, np.uint8),
        [
            ("Shipped detectors' keypoints on frames they never trained on", TEXT_PX, True, WHITE),
            (
                "colour: one keypoint of the detector (a colour is the same keypoint in every frame)",
                SMALL_PX,
                False,
                GREY,
            ),
            (size_text, SMALL_PX, False, GREY),
        ],
        20,
        16,
    )
    x, y = 20 + round(_font(SMALL_PX).getlength(size_text)) + 16, 16 + round(TEXT_PX * 1.3) + round(SMALL_PX * 1.3)
    for confidence, text in ((0.0, "0"), (0.5, "0.5"), (1.0, "1")):
        patch = media.overlay_keypoints(np.full((16, 16, 3), 24, np.uint8), [[7.5, 7.5]], scale, np.array([confidence]))
        top = y + SMALL_PX // 2 + 3 - patch.shape[0] // 2
        band[top : top + patch.shape[0], x : x + patch.shape[1]] = patch
        band = _write(band, [(text, SMALL_PX, False, GREY)], x + patch.shape[1] - 4, y)
        x += patch.shape[1] + 50
    return band


def detectors() -> None:
    """Per robot, the shipped detectors' keypoints (colour = keypoint, size = confidence) on
    frames they never trained on: black test frames, and the policy split on every background;
    a label column names each row and a legend says what the dots mean."""
    from kpbench.detector import evaluate, pictures
    from kpbench.observations import weights

    rows = []
    for domain in ("cheetah", "walker"):
        for name, background, dataset, split in DETECTOR_ROWS:
            detector, _ = weights.load(shipped_weights(domain, background))
            frames = evaluate.Split.load(datasets.get(dataset.format(d=domain), generate=True), split).frames
            chosen = frames[np.linspace(0, len(frames) - 1, DETECTOR_FRAMES).astype(int)]
            tiles = pictures.overlay_grid(detector, chosen, columns=DETECTOR_FRAMES)
            rows.append(np.concatenate([_row_label(domain, name, tiles.shape[0]), tiles], axis=1))
    body = np.concatenate(rows)
    out = Path(__file__).with_name("detectors.png")
    media.save_png(out, np.concatenate([_legend(body.shape[1], SCALE), body]))
    print(f"wrote {out}")


VIDEO_FRAMES = 300


def videos() -> None:
    """Per robot, docs/{domain}-heldout-keypoints.mp4: one episode of the held-out-texture policy
    split (a reference policy not trained on, acting deterministically) with the textured
    detector's keypoints drawn on it."""
    from kpbench.camera import normalized_to_pixels
    from kpbench.detector import evaluate
    from kpbench.observations import weights

    for domain in ("cheetah", "walker"):
        detector, _ = weights.load(shipped_weights(domain, "textured-heldout"))
        split = evaluate.Split.load(datasets.get(f"{domain}-textured-heldout-policy-8k-v1", generate=True), "all")
        frames = split.frames[split.episode == split.episode[0]][:VIDEO_FRAMES]
        keypoints, confidence = evaluate.detect(detector, frames)
        pixels = normalized_to_pixels(keypoints, frames.shape[2])
        tiles = [media.overlay_keypoints(f, k, SCALE, c) for f, k, c in zip(frames, pixels, confidence)]
        out = Path(__file__).with_name(f"{domain}-heldout-keypoints.mp4")
        media.save_mp4(out, tiles, fps=30)
        print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=["overview", "detectors", "videos"])
    args = parser.parse_args()
    if args.only in (None, "overview"):
        overview()
    if args.only in (None, "detectors"):
        detectors()
    if args.only in (None, "videos"):
        videos()


if __name__ == "__main__":
    main()
