"""A domain's declarations resolved against its compiled model: index arrays, no name look-ups
on the hot path; and the sizes (joints, velocities, keypoints, frame) every space is made of."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import inspect
import json
import logging
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kpbench import camera
from kpbench.domain import Domain, Keypoint
from kpbench.fileio import write_json_atomic
from kpbench.rendering import HIDDEN_GEOM_GROUP
from kpbench.spec import RenderSettings, TaskSpec
from kpbench.tasks import DOMAINS

if TYPE_CHECKING:  # imported where used: sizes from the cache (kpbench list) load no MuJoCo
    import mujoco

SITE_PREFIX = "kpbench_"


@dataclasses.dataclass(frozen=True)
class Sizes:
    """What observation and action spaces are made of, read from the compiled model and the spec."""

    joints: int  # joint positions of the joints observation
    nv: int  # joint velocities
    keypoints: int  # ground-truth keypoints
    actions: int
    frame: tuple[int, int, int]  # (height, width, 3)


def add_keypoint_sites(xml: str, keypoints: Sequence[Keypoint]) -> str:
    """``xml`` with one invisible, massless site per declared keypoint, so that MuJoCo computes
    the keypoints' world positions during kinematics. Sites carry no mass and never collide: the
    dynamics are those of the unedited model."""
    root = ET.fromstring(xml)
    bodies = {body.get("name"): body for body in root.iter("body")}
    for keypoint in keypoints:
        if keypoint.body not in bodies:
            raise ValueError(f"keypoint {keypoint.name!r} names body {keypoint.body!r}, which the model does not have")
        ET.SubElement(
            bodies[keypoint.body],
            "site",
            name=SITE_PREFIX + keypoint.name,
            pos=" ".join(map(str, keypoint.offset)),
            size="0.01",
            group=str(HIDDEN_GEOM_GROUP),
            rgba="0 0 0 0",
        )
    return ET.tostring(root, encoding="unicode")


def model_xml(domain: Domain) -> tuple[str, dict[str, bytes]]:
    """The domain's MJCF with its keypoint sites, and the assets it names."""
    xml, assets = domain.model_and_assets()
    return add_keypoint_sites(xml, domain.keypoints), assets


@contextlib.contextmanager
def quiet_model_warnings():
    """Silences dm_control's logger while a model compiles: dm_control's cheetah.xml uses a
    compiler attribute that MuJoCo now calls deprecated, a warning about dm_control's file that
    a kpbench user cannot act on."""
    logger = logging.getLogger("absl")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _sizes_cache() -> Path:
    return Path(os.environ.get("KPBENCH_HOME") or Path.home() / ".cache" / "kpbench") / "model-sizes.json"


def _sizes_key(domain: Domain) -> str:
    """What decides a domain's nv and nu: its module's source (which edits the XML), and the
    dm_control (which ships the XML) and MuJoCo (which compiles it) installed."""
    try:
        source = Path(inspect.getsourcefile(domain.model_and_assets)).read_bytes()
    except (TypeError, OSError):  # no source file (a built-in, a frozen app): key on the code's name
        source = f"{domain.model_and_assets.__module__}.{domain.model_and_assets.__qualname__}".encode()
    installed = []
    for distribution in ("mujoco", "dm-control"):
        try:
            installed.append(metadata.version(distribution))
        except metadata.PackageNotFoundError:
            installed.append("")
    return ":".join((domain.name, hashlib.sha256(source).hexdigest(), *installed))


@functools.cache
def _model_dims(domain_name: str) -> tuple[int, int]:
    """(nv, nu) of the domain's compiled model. Compiling needs dm_control's suite and MuJoCo
    (about a second of imports), so the numbers are kept in ``$KPBENCH_HOME/model-sizes.json``
    under a key naming what decides them; ``kpbench list`` then compiles nothing."""
    domain = DOMAINS[domain_name]
    key, cache = _sizes_key(domain), _sizes_cache()
    try:
        known = json.loads(cache.read_text())
    except (OSError, ValueError):  # none yet, or unreadable: compiled and written below
        known = {}
    if not isinstance(known, dict):
        known = {}
    if isinstance(dims := known.get(key), list) and len(dims) == 2 and all(isinstance(d, int) for d in dims):
        return dims[0], dims[1]
    import mujoco

    xml, assets = model_xml(domain)
    with quiet_model_warnings():
        model = mujoco.MjModel.from_xml_string(xml, assets)
    with contextlib.suppress(OSError):  # a read-only home only costs the next call the compile
        write_json_atomic(cache, {**known, key: [model.nv, model.nu]})
    return model.nv, model.nu


def model_sizes(task: TaskSpec) -> Sizes:
    """The sizes of ``task``'s model and frames, from a compiled model alone (no physics, no GL;
    its nv and nu cached across processes, ``_model_dims``)."""
    domain = DOMAINS[task.domain]
    nv, nu = _model_dims(task.domain)
    return Sizes(len(domain.joint_positions), nv, len(domain.keypoints), nu, task.render.frame_shape)


class Robot:
    """Reads joints and ground-truth keypoints of one domain out of one ``mujoco.MjData``.

    MjData's arrays live as long as the MjData does, so the views are taken once: a property
    look-up costs about a microsecond, which adds up on a 50-microsecond step.
    """

    def __init__(self, domain: Domain, model: mujoco.MjModel, data: mujoco.MjData, render: RenderSettings) -> None:
        self.domain = domain
        self.keypoint_names = domain.keypoint_names
        self.joint_names = domain.joint_positions
        self.camera_id = model.camera(render.camera).id
        self.fovy = float(model.cam_fovy[self.camera_id])
        self.width, self.height = render.width, render.height
        self.nv = model.nv
        self.sizes = Sizes(len(self.joint_names), model.nv, len(self.keypoint_names), model.nu, render.frame_shape)
        qpos_index = np.array([model.jnt_qposadr[model.joint(name).id] for name in self.joint_names])
        # Where the joints observation (positions, then every velocity) sits inside state().
        self.velocity_slice = slice(model.nq, model.nq + model.nv)
        self.joint_state_index = np.concatenate([qpos_index, np.arange(model.nq, model.nq + model.nv)])
        self._sites = np.array([model.site(SITE_PREFIX + name).id for name in self.keypoint_names])
        self._intrinsic = camera.intrinsic(self.fovy, self.width, self.height)
        self._intrinsic_t = self._intrinsic.T.copy()
        self._qpos, self.qvel, self._act = data.qpos, data.qvel, data.act
        first = int(self._sites[0])
        contiguous = np.array_equal(self._sites, np.arange(first, first + len(self._sites)))
        # Sites are numbered in body order, so the declared keypoints usually form one block: a view.
        self._keypoint_xpos = data.site_xpos[first : first + len(self._sites)] if contiguous else None
        self._site_xpos = data.site_xpos
        self._cam_xpos = data.cam_xpos[self.camera_id]
        self._cam_xmat = data.cam_xmat[self.camera_id].reshape(3, 3)

    @property
    def intrinsic(self) -> np.ndarray:
        """The 3x3 camera-frame -> homogeneous-pixel matrix of the rendered frame."""
        return self._intrinsic.copy()

    @property
    def num_keypoints(self) -> int:
        """K, the number of ground-truth keypoints."""
        return len(self.keypoint_names)

    def keypoints_camera(self) -> np.ndarray:
        """(K, 3) keypoints in the tracking camera's frame (bounded however far the robot runs)."""
        world = self._site_xpos[self._sites] if self._keypoint_xpos is None else self._keypoint_xpos
        return camera.to_camera_frame(world, self._cam_xpos, self._cam_xmat)

    def keypoints_snapshot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of what ``keypoints_camera`` reads (world keypoints, camera position and
        rotation), cheaper than computing it: ``keypoints_camera_of`` turns them into exactly
        the keypoints ``keypoints_camera`` gives now, however the physics moved on since."""
        world = self._site_xpos[self._sites] if self._keypoint_xpos is None else self._keypoint_xpos.copy()
        return world, self._cam_xpos.copy(), self._cam_xmat.copy()

    @staticmethod
    def keypoints_camera_of(snapshot: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
        """The (K, 3) camera-frame keypoints of a ``keypoints_snapshot``."""
        return camera.to_camera_frame(*snapshot)

    def project(self, keypoints_camera: np.ndarray) -> np.ndarray:
        """(K, 3) camera-frame keypoints -> (K, 2) float32 pixel coordinates in the rendered frame."""
        return camera.project(keypoints_camera, self._intrinsic_t)

    def state(self) -> np.ndarray:
        """The physics state (qpos, qvel, act), laid out as ``dm_control``'s ``Physics.get_state``."""
        return np.concatenate((self._qpos, self.qvel, self._act))

    def camera_matrix(self) -> np.ndarray:
        """The 3x4 world -> pixel projection matrix of the tracking camera now."""
        return camera.matrix(self._cam_xpos, self._cam_xmat, self.fovy, self.width, self.height)
