"""The Gymnasium env: dm_control physics and reward, one observation provider, true keypoints in
``info``, and a fast offscreen renderer."""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from kpbench import backgrounds, registry
from kpbench.actions import check_action
from kpbench.errors import InvalidArgumentError, UnknownArgumentError
from kpbench.lazy import lazy_module
from kpbench.observations import PROVIDERS, StepView
from kpbench.rendering import Renderer
from kpbench.robot import Robot, model_xml, quiet_model_warnings
from kpbench.spec import TaskSpec
from kpbench.tasks import DOMAINS

# MuJoCo and dm_control load when an env is made, not when kpbench's commands build their parsers
mujoco = lazy_module("mujoco")
if TYPE_CHECKING:
    from dm_control.mujoco import engine

ENV_KWARGS = ("render_mode", "weights", "include_confidence")
RESET_OPTIONS = ("texture",)
_PENDING = object()  # an info value not computed yet


class StepInfo(dict):
    """The ``info`` of a reset or step: a dict whose ``keypoints_2d`` and ``keypoints_3d`` are
    made from the step's camera-frame keypoints when first read, so that a loop that never reads
    them does not pay for the projection (about 5% of a cheetah joints step).

    Every key is there from the start; any read of a value (``[]``, ``get``, ``items``,
    ``values``, ``copy``, ``{**info}``, ``==``, ``repr``, pickling) computes them first, from the
    arrays of that step, so the values are exactly those an eager dict would hold. A copy or a
    pickle is a plain dict.
    """

    __slots__ = ("_camera", "_robot")

    def _resolved(self) -> StepInfo:
        camera_frame = getattr(self, "_camera", None)  # unset on a StepInfo made elsewhere
        if camera_frame is not None:
            self._camera = None
            if isinstance(camera_frame, tuple):  # a Robot.keypoints_snapshot
                camera_frame = self._robot.keypoints_camera_of(camera_frame)
            if dict.get(self, "keypoints_2d") is _PENDING:  # get: the key may have been deleted
                dict.__setitem__(self, "keypoints_2d", self._robot.project(camera_frame))
            if dict.get(self, "keypoints_3d") is _PENDING:
                dict.__setitem__(self, "keypoints_3d", camera_frame.astype(np.float32))
        return self

    def __getitem__(self, key: Any) -> Any:
        value = dict.__getitem__(self, key)
        return dict.__getitem__(self._resolved(), key) if value is _PENDING else value

    def __iter__(self):  # overridden, so that dict(info) and {**info} read values through __getitem__
        return dict.__iter__(self)

    def __reduce__(self):
        return dict, (dict(self.items()),)

    def __eq__(self, other: object) -> bool:
        return dict.__eq__(self._resolved(), other)

    def __ne__(self, other: object) -> bool:
        return dict.__ne__(self._resolved(), other)

    __hash__ = None  # as dict's

    def __or__(self, other):
        return dict(self.items()) | other

    def __ror__(self, other):
        return other | dict(self.items())


def _resolving(name: str):
    method = getattr(dict, name)

    def resolving(self, *args, **kwargs):
        return method(self._resolved(), *args, **kwargs)

    resolving.__name__ = resolving.__qualname__ = name
    resolving.__doc__ = method.__doc__
    return resolving


class PhysicsStepper:
    """dm_control's ``Physics.step(n)`` without its Python wrapper: the same MuJoCo calls in the
    same order (legacy stepping: ``mj_step2``, ``n - 1`` more ``mj_step``, then ``mj_step1``, so
    positions and velocities stay up to date), and the same ``PhysicsError`` on a new MuJoCo
    warning. The wrapper cost 20 us of a 52 us cheetah physics step (one substep) here.
    A ``Physics`` that steps otherwise (not legacy, RK4, its own ``step``) keeps dm_control's."""

    def __init__(self, physics: engine.Physics, substeps: int) -> None:
        from dm_control.mujoco import engine

        self.physics = physics
        self.substeps = substeps
        self._model, self._data = physics.model.ptr, physics.data.ptr
        self._warnings = self._data.warning.number
        self.direct = (
            type(physics).step is engine.Physics.step
            and physics.legacy_step
            and self._model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4.value
        )

    def step(self) -> None:
        """Advances the physics by one env step (``substeps`` MuJoCo steps)."""
        if not self.direct:
            self.physics.step(self.substeps)
            return
        before = self._warnings.tobytes()
        mujoco.mj_step2(self._model, self._data)
        if self.substeps > 1:
            mujoco.mj_step(self._model, self._data, self.substeps - 1)
        mujoco.mj_step1(self._model, self._data)
        if self._warnings.tobytes() != before:  # rare: then dm_control's own test of the counts
            self._check(np.frombuffer(before, dtype=self._warnings.dtype))

    def _check(self, before: np.ndarray) -> None:
        new = np.greater(self._warnings, before)
        if not new.any():
            return
        from dm_control.mujoco import engine
        from dm_control.rl import control

        names = ", ".join(np.compress(new, list(mujoco.mjtWarning.__members__)))
        message = engine._INVALID_PHYSICS_STATE.format(warning_names=names)
        if getattr(self.physics, "_warnings_cause_exception", True):  # False in suppress_physics_errors()
            raise control.PhysicsError(message)
        engine.logging.warning(message)


for _name in ("get", "items", "values", "copy", "pop", "popitem", "setdefault", "__repr__"):
    setattr(StepInfo, _name, _resolving(_name))


class KeypointEnv(gym.Env):
    """One kpbench task. Create it with ``kpbench.make(task_id)``.

    ``info`` after every reset and step holds ``keypoints_2d`` (K, 2) pixel coordinates of the true
    keypoints in the rendered frame, ``keypoints_3d`` (K, 3) the same points in the camera frame,
    ``state`` (dm_control's physics state) and ``texture`` (the background texture id), which
    together restore the frame with ``restore``.

    ``weights``: for learned-kp tasks, a trained detector's folder to use instead of the shipped
    weights; ``task_spec.weights_sha256`` then holds its sha256, so results name what they used.
    ``include_confidence``: for learned-kp tasks, append the K keypoint confidences in [0, 1].
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        task_id: str | TaskSpec,
        render_mode: str | None = "rgb_array",
        weights: str | None = None,
        include_confidence: bool = False,
        **unknown: Any,
    ) -> None:
        _refuse_unknown(task_id.id if isinstance(task_id, TaskSpec) else task_id, unknown)  # gymnasium.make
        self.task_spec = task_id if isinstance(task_id, TaskSpec) else registry.spec(task_id)
        if not isinstance(include_confidence, (bool, np.bool_)):  # "no" or 0.5 would count as true
            raise InvalidArgumentError(f"include_confidence must be True or False, got {include_confidence!r}")
        provider = PROVIDERS[self.task_spec.observation]
        if weights is not None:
            self.task_spec = provider.with_weights(self.task_spec, str(weights))
        if include_confidence:
            self.task_spec = provider.with_confidence(self.task_spec)
        if render_mode not in (None, "rgb_array"):
            raise InvalidArgumentError(f"render_mode {render_mode!r} is not supported: use 'rgb_array' (or None)")
        self.render_mode = render_mode
        task = self.task_spec
        registered = gym.registry.get(task.gym_id)
        if registered is not None:  # as gymnasium.make would set it
            self.spec = dataclasses.replace(registered, kwargs={**registered.kwargs, "render_mode": render_mode})
        domain = DOMAINS[task.domain]
        self._background = backgrounds.BACKGROUNDS[task.background]
        xml, assets = model_xml(domain)
        with quiet_model_warnings():
            self.physics = domain.physics_from_xml(xml, backgrounds.edit_assets(self._background, assets))
        self._model, self._data = self.physics.model.ptr, self.physics.data.ptr
        if not self._background.floor:
            backgrounds.hide_floor(self._model, domain.floor_geom)
        self._random = np.random.RandomState(0)  # reseeded from np_random at every reset
        self._task = domain.make_task(self._random)
        self._substeps = round(domain.control_timestep / self._model.opt.timestep)
        self._stepper = PhysicsStepper(self.physics, self._substeps)
        self.metadata = {**self.metadata, "render_fps": round(1 / domain.control_timestep)}

        self.robot = Robot(domain, self._model, self._data, task.render)
        self._provider = provider(self.robot, self.task_spec, weights)
        self.observation_space = self._provider.space
        self._reads_keypoints = self._provider.reads_keypoints
        self._task_id = self.task_spec.id  # a property that builds the string: once, not per step
        self.action_space = spaces.Box(-1.0, 1.0, (self._model.nu,), np.float32)
        self._action_shape = self.action_space.shape
        self._renderer = Renderer(self._model, task.render, skybox=self._background.skybox)
        pool = self._background.pool
        self._painter = backgrounds.TexturePainter(self._model, pool) if pool else None
        self._texture = self._background.name
        self._unpainted: int | None = None  # pool texture chosen but not yet written to the model
        self._steps: int | None = None
        self._episode_steps = task.episode_steps
        self._frame: np.ndarray | None = None

    # -- Gymnasium API -------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        view, info = self.reset_view(seed=seed, options=options)
        return self._provider.observe(view), info

    def step(self, action):
        view, reward, terminated, truncated, info = self.step_view(action)
        return self._provider.observe(view), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self._frame is None:
            self._frame = self._render_frame()
        return self._frame

    def close(self) -> None:
        self._renderer.close()

    # -- kpbench API ---------------------------------------------------------------------------

    def reset_view(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[StepView, dict]:
        """``reset`` without the observation: the ``StepView`` it would be made from. Vector envs
        gather these from several envs and make all observations in one ``observe_batch`` call."""
        if options is not None and not isinstance(options, Mapping):
            raise InvalidArgumentError(f"reset options must be a dict such as {{'texture': 3}}, got {options!r}")
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise InvalidArgumentError(f"unknown reset option(s) {unknown}; accepted: {list(RESET_OPTIONS)}")
        index = options.get("texture")
        if index is not None and (isinstance(index, (bool, np.bool_)) or not isinstance(index, numbers.Integral)):
            raise InvalidArgumentError(f"reset option texture must be an integer index into the pool, got {index!r}")
        super().reset(seed=seed)
        self._random.seed(int(self.np_random.integers(2**31)))
        if self._painter is not None:
            self._paint(int(self.np_random.integers(self._painter.pool.size)) if index is None else int(index))
        with self.physics.reset_context():
            self._task.initialize_episode(self.physics)
        self._steps = 0
        return self._view()

    def step_view(self, action) -> tuple[StepView, float, bool, bool, dict]:
        """``step`` without the observation (see ``reset_view``)."""
        if self._steps is None or self._steps >= self._episode_steps:
            raise RuntimeError(f"{self.task_spec.id}: call reset() before step() (the episode is over or not begun)")
        action = check_action(action, self._action_shape, self._task_id)
        self._task.before_step(action, self.physics)
        self._stepper.step()
        self._task.after_step(self.physics)
        reward = float(self._task.get_reward(self.physics))
        self._steps += 1
        terminated = self._task.get_termination(self.physics) is not None
        truncated = not terminated and self._steps >= self._episode_steps
        if terminated:
            self._steps = self._episode_steps
        view, info = self._view()
        return view, reward, terminated, truncated, info

    def observe_batch(self, views: list[StepView]) -> np.ndarray:
        """Observations of views from this env or its copies, in one call (one detector batch)."""
        return self._provider.observe_batch(views)

    def observed_keypoints_2d(self, observation: np.ndarray) -> np.ndarray | None:
        """The (K, 2) pixel keypoints an observation of this task holds (learned-kp), else None."""
        return self._provider.keypoints_2d(observation)

    def restore(self, state: np.ndarray, texture: str | None = None) -> np.ndarray:
        """Puts the physics back into ``info["state"]`` (and its background texture) and returns
        the frame the camera sees there."""
        if texture is not None and texture != self._texture:
            self._paint(self._painter_index(texture))
        self.physics.set_state(np.asarray(state, dtype=np.float64))
        self.physics.forward()
        self._frame = None
        return self.render() if self.render_mode else self._render_frame()

    @property
    def texture(self) -> str:
        """Id of the background texture in use: a pool entry such as ``train-042``, else the background."""
        return self._texture

    # -- internals -----------------------------------------------------------------------------

    def _paint(self, index: int) -> None:
        """Chooses pool texture ``index``; it is generated and uploaded only when a frame is drawn,
        so that state-only tasks on textured backgrounds pay nothing per episode."""
        pool = self._painter.pool
        if not 0 <= index < pool.size:
            raise InvalidArgumentError(f"texture index {index} is outside pool {pool.name!r} (0 to {pool.size - 1})")
        self._texture, self._unpainted = pool.texture_id(index), index

    def _render_frame(self) -> np.ndarray:
        if self._unpainted is not None:
            self._painter.paint(self._unpainted)
            for texture_id in self._painter.texture_ids:
                self._renderer.upload_texture(texture_id)
            self._unpainted = None
        return self._renderer.render(self._data)

    def _painter_index(self, texture: str) -> int:
        if self._painter is None or not texture.startswith(f"{self._painter.pool.name}-"):
            raise InvalidArgumentError(f"texture {texture!r} does not belong to background {self._background.name!r}")
        return int(texture.rsplit("-", 1)[1])

    def keypoint_info(self) -> StepInfo:
        """The ``info`` of the current state: true keypoints, physics state, texture id."""
        return self._info(self.robot.state(), self.robot.keypoints_camera())

    def _info(self, state: np.ndarray, keypoints_camera: np.ndarray | tuple) -> StepInfo:
        """``keypoints_camera``: the (K, 3) keypoints, or a ``Robot.keypoints_snapshot`` of them."""
        info = StepInfo(keypoints_2d=_PENDING, keypoints_3d=_PENDING, state=state, texture=self._texture)
        info._camera, info._robot = keypoints_camera, self.robot
        return info

    def _view(self) -> tuple[StepView, dict[str, Any]]:
        state = self.robot.state()
        self._frame = self._render_frame() if self._provider.needs_frame else None
        if not self._reads_keypoints:  # joints: the keypoints only if info is read
            return StepView(state, None, self._frame), self._info(state, self.robot.keypoints_snapshot())
        keypoints_camera = self.robot.keypoints_camera()
        return StepView(state, keypoints_camera, self._frame), self._info(state, keypoints_camera)


def make(task_id: str, **kwargs: Any) -> KeypointEnv:
    """The env of ``task_id`` (e.g. ``"walker-true-kp"``, ``"cheetah-pixels-textured-v0"``);
    ``kwargs`` as ``KeypointEnv`` takes them."""
    _refuse_unknown(task_id, kwargs.keys() - set(ENV_KWARGS))  # before the id is looked up
    return KeypointEnv(registry.spec(task_id), **kwargs)


def _refuse_unknown(task_id: str, unknown) -> None:
    if unknown:
        raise UnknownArgumentError(
            f"kpbench.make({task_id!r}): unknown keyword argument(s) {sorted(unknown)}; accepted: {list(ENV_KWARGS)}"
        )
