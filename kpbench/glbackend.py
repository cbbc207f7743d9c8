"""Chooses the headless OpenGL back-end before mujoco is imported.

MuJoCo and dm_control read ``MUJOCO_GL`` once, at import time, so this module must be imported
before either of them (``kpbench/__init__.py`` does so first) and must not import them itself.
"""

from __future__ import annotations

import ctypes.util
import os

from kpbench.errors import RenderBackendError

#: Debian packages that provide each back-end.
DEBIAN_PACKAGES = {"egl": "libegl1 libgl1-mesa-dri", "osmesa": "libosmesa6"}


_LIBRARIES = {"egl": "EGL", "osmesa": "OSMesa"}


def _available(backend: str) -> bool:
    return ctypes.util.find_library(_LIBRARIES[backend]) is not None


#: Environment variables that kpbench set itself (and that a "plain dm_control" run would not have).
SET_BY_KPBENCH: set[str] = set()


def choose_backend() -> str:
    """Sets ``MUJOCO_GL`` (unless the user did) to EGL, else OSMesa, and returns it.

    With neither library present, rendering is disabled so that mujoco still imports and the
    state-based tasks still run; the first frame then raises the one-line message below.
    """
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if not chosen:
        chosen = next((backend for backend in ("egl", "osmesa") if _available(backend)), "disable")
        os.environ["MUJOCO_GL"] = chosen
    elif chosen in DEBIAN_PACKAGES and not _available(chosen):
        # mujoco itself would fail to import, with a PyOpenGL traceback that names nothing useful.
        raise RenderBackendError(missing_backend_message(chosen, f"lib{_LIBRARIES[chosen]} not found"))
    # Mesa's llvmpipe render threads cost more than they give at 128x128; render in the caller.
    if not os.environ.get("LP_NUM_THREADS"):
        os.environ["LP_NUM_THREADS"] = "0"
        SET_BY_KPBENCH.add("LP_NUM_THREADS")
    return chosen


def missing_backend_message(backend: str, error: BaseException) -> str:
    """One line telling the user what failed and which packages fix it."""
    return (
        f"kpbench could not render with MUJOCO_GL={backend} ({error}); "
        f"install the Debian packages '{DEBIAN_PACKAGES['egl']}' (EGL) or "
        f"'{DEBIAN_PACKAGES['osmesa']}' and set MUJOCO_GL=osmesa"
    )


BACKEND = choose_backend()
