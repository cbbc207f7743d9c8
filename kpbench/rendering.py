"""The one offscreen renderer: fast settings, a persistent scene, and a GL context per env.

dm_control's ``physics.render`` builds a new scene on every call and renders with shadows,
4x multisampling, reflections and a skybox: about 60 frames/s at 128x128 on one core here. With
those off and the scene kept between frames this renderer reaches about 1,000 frames/s.
"""

from __future__ import annotations

import atexit
import weakref

import numpy as np

from kpbench import glbackend
from kpbench.errors import RenderBackendError
from kpbench.lazy import lazy_module
from kpbench.spec import RenderSettings

mujoco = lazy_module("mujoco")  # executed on first use: importing this module stays cheap

#: Geom group that background settings use to hide a geom from the camera (physics unaffected).
HIDDEN_GEOM_GROUP = 5


_LIVE: weakref.WeakSet[Renderer] = weakref.WeakSet()
_CLOSER_REGISTERED = False


def _close_all() -> None:
    for renderer in list(_LIVE):
        renderer.close()


def _register_closer() -> None:
    # Registered after the back-end made its display (mujoco.egl registers its own teardown on the
    # first context): atexit is last-in first-out, so every context is freed before the display.
    global _CLOSER_REGISTERED
    if not _CLOSER_REGISTERED:
        atexit.register(_close_all)
        _CLOSER_REGISTERED = True


class Renderer:
    """Renders one model from one camera. The GL context is created on the first frame, so that
    an env built in a parent process and used in a forked worker never shares a context."""

    def __init__(self, model: mujoco.MjModel, settings: RenderSettings, skybox: bool) -> None:
        self._model = model
        self._settings = settings
        self._skybox = skybox
        self._gl = None
        self._context: mujoco.MjrContext | None = None
        self._viewport = mujoco.MjrRect(0, 0, settings.width, settings.height)
        self._pixels = np.empty((settings.height, settings.width, 3), dtype=np.uint8)
        camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, settings.camera)
        if camera_id < 0:
            raise ValueError(f"model has no camera named {settings.camera!r}")
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = camera_id
        self._option = mujoco.MjvOption()
        self._option.geomgroup[HIDDEN_GEOM_GROUP] = 0
        self._option.sitegroup[HIDDEN_GEOM_GROUP] = 0
        self._perturb = mujoco.MjvPerturb()
        self._scene: mujoco.MjvScene | None = None

    def _open(self) -> None:
        model, settings = self._model, self._settings
        model.vis.quality.offsamples = settings.multisamples
        if not settings.shadows:
            model.vis.quality.shadowsize = 0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, settings.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, settings.height)
        try:
            self._gl = mujoco.GLContext(settings.width, settings.height)
            self._gl.make_current()
        except Exception as error:  # the back-ends raise ImportError, RuntimeError or GLError
            raise RenderBackendError(glbackend.missing_backend_message(glbackend.BACKEND, error)) from None
        _register_closer()
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(model, maxgeom=200)
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = settings.shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = settings.reflections
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = self._skybox
        _LIVE.add(self)

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """Returns a fresh (height, width, 3) uint8 RGB frame of the current state."""
        if self._context is None:
            self._open()
        else:
            self._gl.make_current()
        mujoco.mjv_updateScene(
            self._model, data, self._option, self._perturb, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        mujoco.mjr_render(self._viewport, self._scene, self._context)
        mujoco.mjr_readPixels(self._pixels, None, self._viewport, self._context)
        return self._pixels[::-1].copy()  # OpenGL's first row is the bottom one

    def upload_texture(self, texture_id: int) -> None:
        """Sends a texture edited in ``model.tex_data`` to the GPU (a no-op before the first frame)."""
        if self._context is not None:
            self._gl.make_current()
            mujoco.mjr_uploadTexture(self._model, self._context, texture_id)

    def close(self) -> None:
        """Releases the GL context; the renderer reopens one if asked for another frame."""
        if self._context is None:
            return
        self._gl.make_current()
        self._context.free()
        self._context = None
        self._scene = None
        self._gl.free()
        self._gl = None
        _LIVE.discard(self)
