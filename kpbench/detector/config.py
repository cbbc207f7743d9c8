"""How a detector is trained, as plain data (no torch): ``Recipe`` (the loss) and ``TrainConfig``
(every option of ``kpbench detector train``, declared once for argparse, ``train`` and the card).
The architecture, ``DetectorConfig``, is plain data in ``kpbench.architecture``, read by the network."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from kpbench import options
from kpbench.architecture import ARCHS as ARCHS  # the options name them
from kpbench.architecture import DetectorConfig
from kpbench.errors import InvalidArgumentError
from kpbench.fileio import portable_path
from kpbench.options import option

TARGETS = ("frame", "black")


@dataclasses.dataclass(frozen=True)
class Recipe:
    """What the loss is made of, beside reconstructing the target through the keypoints.

    ``equivariance`` > 0 adds that weight times the squared distance between the keypoints of each
    frame rotated by a random angle and the rotated keypoints of the frame (Thewlis et al. 2017).
    Reconstruction alone lets a keypoint mean "the lowest limb end in the image": on a walker that
    falls and tumbles, its keypoints then swap body parts whenever the body turns over.

    ``separation`` and ``concentration`` are the priors of Zhang et al. 2018. Without them the
    heatmaps may stay diffuse and the keypoints huddle in one place, carrying the pose in small
    joint shifts that only a nonlinear decoder reads: ``concentration`` weighs each heatmap's
    spatial variance, ``separation`` the overlap exp(-d^2 / 2 sigma^2) of each pair of keypoints.

    ``target="black"`` (cross-background reconstruction): the decoder redraws the black render of
    the frame's physics state instead of the frame, so that keypoints need not explain a textured
    background. ``teacher`` with ``distill`` > 0: the squared distance to a black-trained
    detector's keypoints on that black render, so a textured detector's keypoints mean what the
    black one's do. Both use the re-render (``kpbench.datasets.rerender``), never keypoint labels.
    With a teacher, the equivariance term rotates the teacher's keypoints rather than the
    detector's own. ``init``: start from a trained detector's weights (its config).

    ``coverage`` and ``on_body`` are silhouette priors (kpbench.detector.silhouette): on a black
    frame the robot is every non-black pixel, so the body's own outline says where keypoints
    belong without any keypoint label. Reconstruction alone leaves limbs that the decoder can
    draw from other keypoints' positions without a keypoint of their own (the v2 walker's right
    leg, the v2 cheetah's toes and head), and parks keypoints off the body where they move
    rigidly with it. ``coverage`` weighs, over the body's pixels, the squared distance beyond
    ``coverage_radius`` (in [-1, 1] image units) to the nearest keypoint: every limb gets a
    keypoint. ``on_body`` weighs, per keypoint, the squared distance beyond half that radius to
    the nearest body pixel: no keypoint stays off the body. On a textured frame the silhouette
    comes from the black re-render of its physics state.
    """

    equivariance: float = 0.0
    separation: float = 0.0
    concentration: float = 0.0
    target: str = "frame"
    teacher: str | None = None
    distill: float = 0.0
    init: str | None = None
    coverage: float = 0.0
    on_body: float = 0.0
    coverage_radius: float = 0.08

    def __post_init__(self) -> None:
        if not all(math.isfinite(w) and w >= 0 for w in (self.coverage, self.on_body, self.coverage_radius)):
            raise InvalidArgumentError("--coverage, --on-body and --coverage-radius must be finite and >= 0")
        if self.target not in TARGETS:
            raise InvalidArgumentError(f"target {self.target!r} is not one of {TARGETS}")
        if (self.teacher is None) != (self.distill == 0):
            raise InvalidArgumentError("distillation needs both a teacher and a weight > 0 (--teacher DIR --distill W)")

    @property
    def uses_black_renders(self) -> bool:
        """Whether training needs the black re-render of each frame."""
        return self.target == "black" or self.teacher is not None

    @property
    def uses_silhouette(self) -> bool:
        """Whether the loss has a silhouette prior."""
        return self.coverage > 0 or self.on_body > 0

    def describe(self) -> dict[str, Any]:
        """For the card: the recipe, with the teacher and start weights by sha256, and the
        privileged signal it trained on, if any."""
        from kpbench.observations.weights import weights_sha256

        described = dataclasses.asdict(self)
        for name in ("teacher", "init"):
            if described[name] is not None:
                described[name] = {"path": portable_path(described[name]), "sha256": weights_sha256(described[name])}
        described["privileged_signal"] = (
            "the black re-render of each frame's physics state (kpbench's renderer); no keypoint labels"
            if self.uses_black_renders
            else None
        )
        return described


LR_SCHEDULES = ("constant", "cosine")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One detector training run: the options of ``kpbench detector train``, field by field."""

    dataset: str = option(help="catalogue name or .h5 file", path=True)
    out: str = option(help="output folder (resumes from its checkpoint.pt)", path=True)
    arch: str = option("lean", help="encoder (default %(default)s)", choices=ARCHS)
    conditional: bool = option(False, help="decoder also sees another frame of the episode")
    keypoints: int = option(10, help="K (default %(default)s)")
    steps: int = option(5000, help="Adam steps (default %(default)s)")
    batch_size: int = option(32, help="frames per Adam step (default %(default)s)")
    lr: float = option(1e-4, help="Adam learning rate (default %(default)s, the study's)")
    lr_schedule: str = option(
        "constant", help="cosine: lr down to lr/10 at the end (default %(default)s)", choices=LR_SCHEDULES
    )
    sigma: float | None = option(None, help=f"Gaussian width, in [-1, 1] image units (default {DetectorConfig.sigma})")
    equivariance: float = option(
        0.0,
        help="weight of the rotation-equivariance loss (default 0: reconstruction alone; with --teacher, "
        "rotated frames must give the teacher's keypoints rotated)",
    )
    separation: float = option(0.0, help="weight of the keypoint-overlap prior (default %(default)s)")
    concentration: float = option(0.0, help="weight of the heatmap-variance prior (default %(default)s)")
    target: str = option(
        "frame",
        help="what the decoder redraws: the frame, or the black re-render of its state (cross-background)",
        choices=TARGETS,
    )
    teacher: str | None = option(
        None, help="distil this detector's keypoints on the black re-render", metavar="DIR", path=True
    )
    distill: float = option(0.0, help="weight of the distillation loss (with --teacher)")
    init: str | None = option(
        None, help="start from this detector's weights and config (fine-tuning)", metavar="DIR", path=True
    )
    coverage: float = option(
        0.0, help="weight of the silhouette coverage prior: every body pixel near a keypoint (default %(default)s)"
    )
    on_body: float = option(0.0, help="weight of the prior that keeps keypoints on the body (default %(default)s)")
    coverage_radius: float = option(
        0.08, help="distance in [-1, 1] image units within which a body pixel counts as covered (default %(default)s)"
    )
    seed: int = option(0, help="seed of the weights and the minibatches (default %(default)s)")
    eval_every: int = option(1000, help="steps between evaluations and checkpoints (default %(default)s)")
    threads: int = option(2, help="torch threads (default %(default)s)")

    def __post_init__(self) -> None:
        if self.steps < 0 or self.batch_size < 1 or self.eval_every < 1 or self.threads < 1:
            raise InvalidArgumentError("--steps must be >= 0, --batch-size, --eval-every and --threads >= 1")
        if self.lr_schedule not in LR_SCHEDULES:
            raise InvalidArgumentError(f"lr schedule {self.lr_schedule!r} is not one of {LR_SCHEDULES}")
        self.recipe()  # refuses a bad recipe or model before any work starts
        self.detector_config()

    def recipe(self) -> Recipe:
        """The loss these options make."""
        fields = {field.name for field in dataclasses.fields(Recipe)}
        return Recipe(**{name: value for name, value in dataclasses.asdict(self).items() if name in fields})

    def detector_config(self) -> DetectorConfig | None:
        """The model to train, or None for a fine-tuning (``init``), which keeps its start's."""
        if self.init is not None:
            return None
        sigma = {} if self.sigma is None else {"sigma": self.sigma}
        return DetectorConfig(keypoints=self.keypoints, arch=self.arch, conditional=self.conditional, **sigma)

    def command(self) -> str:
        """The ``kpbench detector train`` command that reproduces this run, paths made portable."""
        return options.command_line(["kpbench", "detector", "train"], self)

    def describe(self) -> dict[str, Any]:
        """For the card: every option, paths made portable."""
        return options.recorded(self)
