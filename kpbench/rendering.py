"""The one offscreen renderer: fast settings, a persistent scene, and a GL context per env.

dm_control's ``physics.render`` builds a new scene on every call and renders with shadows,
4x multisampling, reflections and a skybox: about 60 frames/s at 128x128 on one core here. With
those off and the scene kept between frames this renderer reaches about 1,000 frames/s.

An EGL context is current to one thread at a time, and stays bound to a thread that made it
current even after that thread has ended: an env rendered in a worker thread could then be closed
by no other (``EGL_BAD_ACCESS``, again at exit). So every use of the context (open, frame,
texture upload, close) makes it current and releases it again, under a lock: any thread may
render or close an env, one at a time. The release costs about 20 us a frame here (2% at 1,000
frames/s).
"""

from __future__ import annotations

import atexit
import contextlib
import threading
import weakref
from collections.abc import Iterator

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


def _release_current() -> None:
    """Leaves no context current on this thread, so that another thread may make it current
    (EGL only: OSMesa and GLFW do not bind a context to the thread that used it last)."""
    if glbackend.BACKEND == "egl":
        import mujoco.egl

        egl = mujoco.egl.EGL
        if mujoco.egl.EGL_DISPLAY is not None:  # None: terminated at exit, or never made
            egl.eglMakeCurrent(mujoco.egl.EGL_DISPLAY, egl.EGL_NO_SURFACE, egl.EGL_NO_SURFACE, egl.EGL_NO_CONTEXT)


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
        self._lock = threading.Lock()  # one thread at a time has the context current

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        del state["_lock"]  # a copy (copy.deepcopy of an env) gets a lock of its own
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    @contextlib.contextmanager
    def _current(self) -> Iterator[None]:
        """The context current on this thread for the block, released after it."""
        with self._lock:
            if self._context is None:
                self._open()
            else:
                self._gl.make_current()
            try:
                yield
            finally:
                _release_current()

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
        with self._current():
            mujoco.mjv_updateScene(
                self._model, data, self._option, self._perturb, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
            )
            mujoco.mjr_render(self._viewport, self._scene, self._context)
            mujoco.mjr_readPixels(self._pixels, None, self._viewport, self._context)
            return self._pixels[::-1].copy()  # OpenGL's first row is the bottom one

    def render_bare(self, data: mujoco.MjData) -> None:
        """Draws the current state into the internal buffer with the context made current and
        nothing else: no lock, no release, no flipped copy. The floor that ``kpbench bench env
        --targets`` holds ``render`` to; the renderer must have drawn a frame before."""
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self._model, data, self._option, self._perturb, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        mujoco.mjr_render(self._viewport, self._scene, self._context)
        mujoco.mjr_readPixels(self._pixels, None, self._viewport, self._context)

    def upload_texture(self, texture_id: int) -> None:
        """Sends a texture edited in ``model.tex_data`` to the GPU (a no-op before the first frame)."""
        if self._context is not None:
            with self._current():
                mujoco.mjr_uploadTexture(self._model, self._context, texture_id)

    def close(self) -> None:
        """Releases the GL context, from any thread; the renderer reopens one if asked for
        another frame."""
        with self._lock:
            if self._context is None:
                return
            self._gl.make_current()
            try:
                self._context.free()
            finally:
                _release_current()
            self._context = None
            self._scene = None
            self._gl.free()
            self._gl = None
            _LIVE.discard(self)
