"""Where the frames of a dataset come from: ``random`` actions, ``held`` random actions (each kept
for 5 to 20 steps: the falls and unusual poses that neither fresh random actions nor a policy
reach), random ``pose``s (``pose:full-pitch``: upside down too), or a ``policy:PATH`` (an ONNX
policy, with action noise). Each source yields episodes of frames.

The policies the standard datasets are collected with ship with kpbench (``shipped_policy``): the
catalogue names them by their repository path (``baselines/policies/NAME.onnx``, recorded in each
file's attributes, so it stays) and by their sha256, and a collection anywhere opens the shipped
file with that sha256."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np

from kpbench.env import KeypointEnv
from kpbench.errors import InvalidArgumentError
from kpbench.evaluation import OnnxPolicy


@dataclasses.dataclass
class Frame:
    frame: np.ndarray
    info: dict
    camera_matrix: np.ndarray
    action: np.ndarray  # applied after this frame; zeros where none
    reward: float  # of the step that led here; 0 at an episode's start


def _frame(env: KeypointEnv, info: dict, action: np.ndarray, reward: float) -> Frame:
    return Frame(env.render(), info, env.robot.camera_matrix(), action.astype(np.float32), reward)


class Source:
    """One kind of frames; ``episodes`` yields lists of ``Frame``, ``steps`` frames each."""

    name: str

    def episodes(self, env: KeypointEnv, rng: np.random.Generator, count: int, steps: int) -> Iterator[list[Frame]]:
        """``count`` episodes of ``steps`` frames each, drawn with ``rng`` in ``env``."""
        raise NotImplementedError

    def check(self) -> None:
        """Raises ValueError where the source cannot run here (a missing file)."""


class RandomActions(Source):
    """Uniform random actions from dm_control's random initial states."""

    name = "random"

    def episodes(self, env, rng, count, steps):
        for _ in range(count):
            _, info = env.reset(seed=int(rng.integers(2**31)))
            yield list(_rollout(env, info, steps, lambda observation: rng.uniform(-1, 1, env.action_space.shape)))


class HeldActions(Source):
    """Uniform random actions, each held for a random 5 to 20 control steps. Actions drawn afresh
    every step average out, and the robot only jitters; held ones drive a limb to its limit and
    the walker over, so the frames show falls, splits and the robot lying on its back: the poses
    on which a detector trained on policies' frames is least tried."""

    name = "held"
    HOLD = (5, 20)  # control steps an action is held for, inclusive

    def episodes(self, env, rng, count, steps):
        for _ in range(count):
            _, info = env.reset(seed=int(rng.integers(2**31)))
            yield list(_rollout(env, info, steps, self._actor(rng, env.action_space.shape)))

    def _actor(self, rng: np.random.Generator, shape: tuple[int, ...]):
        """A fresh actor for one episode: the observation is ignored; an action is drawn, then
        repeated until its hold runs out."""
        state = {"action": np.zeros(shape), "left": 0}

        def act(observation):
            if state["left"] == 0:
                state["action"] = rng.uniform(-1, 1, shape)
                state["left"] = int(rng.integers(self.HOLD[0], self.HOLD[1] + 1))
            state["left"] -= 1
            return state["action"]

        return act


class RandomPoses(Source):
    """Independent random joint configurations within the joint limits, with random root pitch,
    height and position (ranges in the domain's ``pose_root_ranges``), at rest. Each "episode"
    shares one background texture. ``pose:full-pitch``: any pitch, upside down included (a
    running cheetah flips over)."""

    def __init__(self, full_pitch: bool = False) -> None:
        self.name = "pose:full-pitch" if full_pitch else "pose"
        self.full_pitch = full_pitch

    def episodes(self, env, rng, count, steps):
        model = env.physics.model
        limited = np.flatnonzero(model.jnt_limited == 1)
        low, high = model.jnt_range[limited].T
        ranges = dict(env.robot.domain.pose_root_ranges)
        if self.full_pitch:
            ranges["rooty"] = (-np.pi, np.pi)
        roots = {model.jnt_qposadr[model.name2id(j, "joint")]: r for j, r in ranges.items()}
        zero = np.zeros(env.action_space.shape, np.float32)
        for _ in range(count):
            _, info = env.reset(seed=int(rng.integers(2**31)))
            episode = []
            for _ in range(steps):
                state = np.zeros_like(info["state"])
                state[model.jnt_qposadr[limited]] = rng.uniform(low, high)
                for address, (lo, hi) in roots.items():
                    state[address] = rng.uniform(lo, hi)
                env.restore(state)
                episode.append(_frame(env, env.keypoint_info(), zero, 0.0))
            yield episode


def shipped_policies() -> Path:
    """The folder of the policies shipped with kpbench: the repository's ``baselines/policies``,
    installed as ``kpbench.baselines``' ``policies/`` with only the files the catalogue collects
    with (setup.py)."""
    from importlib.resources import files

    return Path(str(files("kpbench.baselines"))) / "policies"


@functools.cache
def _shipped_by_sha256(folder: Path) -> dict[str, Path]:
    return {hashlib.sha256(path.read_bytes()).hexdigest(): path for path in sorted(folder.glob("*.onnx"))}


def shipped_policy(sha256: str) -> Path | None:
    """The shipped policy file whose bytes have ``sha256``, or None where kpbench ships none."""
    return _shipped_by_sha256(shipped_policies()).get(sha256)


class Policy(Source):
    """An exported ONNX policy (observation -> action, as the baselines export them) acting on
    the task's own observation, with Gaussian action noise of std ``noise``; run by
    ``kpbench.evaluation.OnnxPolicy``, with its checks. ``file``: where the policy named ``path``
    is read from, where that is elsewhere (a shipped policy)."""

    def __init__(self, path: str, noise: float = 0.3, file: str | os.PathLike | None = None) -> None:
        self.name = f"policy:{path}"
        self.path, self.noise = Path(path), noise
        self.file = Path(file) if file is not None else self.path
        if self.path.suffix != ".onnx":
            raise InvalidArgumentError(
                f"policy {path}: only exported .onnx policies can be collected with, not checkpoints"
            )
        self._policy: OnnxPolicy | None = None

    def check(self) -> None:
        # Checked when a collection starts, not when a plan is read: the catalogue's policy paths
        # are relative to the repository, and reading the catalogue elsewhere must still work.
        if not self.file.is_file():
            raise InvalidArgumentError(
                f"policy {self.file}: no such file (a standard dataset's policies ship with kpbench: "
                "`kpbench data get NAME --generate` collects it anywhere)"
            )

    def _act(self, observation: np.ndarray) -> np.ndarray:
        if self._policy is None:
            self._policy = OnnxPolicy(self.file, threads=0)  # 0: onnxruntime's default, as collected before
        return np.asarray(self._policy(observation)[0], dtype=np.float64)

    def episodes(self, env, rng, count, steps):
        for _ in range(count):
            observation, info = env.reset(seed=int(rng.integers(2**31)))

            def act(observation):
                return np.clip(self._act(observation) + rng.normal(0, self.noise, env.action_space.shape), -1, 1)

            yield list(_rollout(env, info, steps, act, observation))


def _rollout(env, info, steps, act, observation=None) -> Iterator[Frame]:
    reward = 0.0
    for t in range(steps):
        action = act(observation) if t < steps - 1 else np.zeros(env.action_space.shape)
        yield _frame(env, info, np.asarray(action), reward)
        if t < steps - 1:
            observation, reward, terminated, truncated, info = env.step(action)
            # A whole episode (the task's episode_steps + 1 frames) ends truncated by its time
            # limit on its last step; the Plan refuses longer ones, and these tasks never terminate.
            if terminated or (truncated and t < steps - 2):
                raise RuntimeError(f"{env.task_spec.id}: episode ended inside a dataset episode")


def parse(spec: str, noise: float = 0.3, files: Mapping[str, str | os.PathLike] | None = None) -> Source:
    """``random``, ``held``, ``pose``, ``pose:full-pitch``, ``policy:PATH`` (action noise ``noise``) or
    ``policy:PATH@NOISE`` (its own noise: 0 is the deterministic policy, as evaluated). ``files``:
    PATH -> the file to read that policy from (``catalogue.Entry.policy_files``), where not PATH."""
    files = files or {}
    if spec == "random":
        return RandomActions()
    if spec == "held":
        return HeldActions()
    if spec in ("pose", "pose:full-pitch"):
        return RandomPoses(full_pitch=spec == "pose:full-pitch")
    if spec.startswith("policy:"):
        path, at, own = spec.removeprefix("policy:").rpartition("@")
        if not at:
            path = spec.removeprefix("policy:")
            return Policy(path, noise, files.get(path))
        try:
            own_noise = float(own)
        except ValueError:
            own_noise = -1.0
        if not own_noise >= 0:
            raise InvalidArgumentError(
                f"source {spec!r}: the noise after @ must be a number >= 0, e.g. policy:p.onnx@0.3"
            )
        return Policy(path, own_noise, files.get(path))
    raise InvalidArgumentError(
        f"unknown source {spec!r}: use random, held, pose, pose:full-pitch, policy:PATH.onnx or policy:PATH.onnx@NOISE"
    )
