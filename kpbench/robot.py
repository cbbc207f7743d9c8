"""A domain's declarations resolved against its compiled model: index arrays, no name look-ups
on the hot path."""

from __future__ import annotations

import types
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from kpbench import camera
from kpbench.rendering import HIDDEN_GEOM_GROUP

SITE_PREFIX = "kpbench_"


def add_keypoint_sites(xml: str, keypoints: tuple) -> str:
    """Adds one invisible, massless site per declared keypoint, so that MuJoCo computes the
    keypoints' world positions during kinematics. Sites carry no mass and never collide: the
    dynamics are those of the unedited model."""
    root = ET.fromstring(xml)
    bodies = {body.get("name"): body for body in root.iter("body")}
    for name, body, offset in keypoints:
        if body not in bodies:
            raise ValueError(f"keypoint {name!r} names body {body!r}, which the model does not have")
        ET.SubElement(
            bodies[body],
            "site",
            name=SITE_PREFIX + name,
            pos=" ".join(map(str, offset)),
            size="0.01",
            group=str(HIDDEN_GEOM_GROUP),
            rgba="0 0 0 0",
        )
    return ET.tostring(root, encoding="unicode")


class Robot:
    """Reads joints and ground-truth keypoints of one domain out of one ``mujoco.MjData``.

    MjData's arrays live as long as the MjData does, so the views are taken once: a property
    look-up costs about a microsecond, which adds up on a 50-microsecond step.
    """

    def __init__(
        self, domain: types.ModuleType, model: mujoco.MjModel, data: mujoco.MjData, width: int, height: int
    ) -> None:
        self.domain = domain
        self.keypoint_names = tuple(name for name, _, _ in domain.KEYPOINTS)
        self.joint_names = tuple(domain.JOINT_POSITIONS)
        self.camera_id = model.camera(domain.CAMERA).id
        self.fovy = float(model.cam_fovy[self.camera_id])
        self.width, self.height = width, height
        self.nv = model.nv
        qpos_index = np.array([model.jnt_qposadr[model.joint(name).id] for name in domain.JOINT_POSITIONS])
        # Where the joints observation (positions, then every velocity) sits inside state().
        self.velocity_slice = slice(model.nq, model.nq + model.nv)
        self.joint_state_index = np.concatenate([qpos_index, np.arange(model.nq, model.nq + model.nv)])
        self._sites = np.array([model.site(SITE_PREFIX + name).id for name in self.keypoint_names])
        self._intrinsic = camera.intrinsic(self.fovy, width, height)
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
        """K, the number of declared keypoints."""
        return len(self.keypoint_names)

    def keypoints_camera(self) -> np.ndarray:
        """(K, 3) keypoints in the tracking camera's frame (bounded however far the robot runs)."""
        world = self._site_xpos[self._sites] if self._keypoint_xpos is None else self._keypoint_xpos
        return camera.to_camera_frame(world, self._cam_xpos, self._cam_xmat)

    def project(self, keypoints_camera: np.ndarray) -> np.ndarray:
        """(K, 3) camera-frame keypoints -> (K, 2) float32 pixel coordinates in the rendered frame."""
        return camera.project(keypoints_camera, self._intrinsic_t)

    def state(self) -> np.ndarray:
        """The physics state (qpos, qvel, act), laid out as ``dm_control``'s ``Physics.get_state``."""
        return np.concatenate((self._qpos, self.qvel, self._act))

    def camera_matrix(self) -> np.ndarray:
        """The 3x4 world -> homogeneous-pixel projection of the tracking camera now (``camera.matrix``)."""
        return camera.matrix(self._cam_xpos, self._cam_xmat, self.fovy, self.width, self.height)
