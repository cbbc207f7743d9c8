"""Chooses the headless OpenGL back-end before mujoco is imported.

MuJoCo and dm_control read ``MUJOCO_GL`` once, at import time, so this module must be imported
before either of them (``kpbench/__init__.py`` does so first) and must not import them itself.
"""

from __future__ import annotations

import ctypes.util
import os

#: Debian packages that provide each back-end.
DEBIAN_PACKAGES = {"egl": "libegl1 libgl1-mesa-dri", "osmesa": "libosmesa6"}


def _available(backend: str) -> bool:
    library = {"egl": "EGL", "osmesa": "OSMesa"}[backend]
    return ctypes.util.find_library(library) is not None


def choose_backend() -> str:
    """Sets ``MUJOCO_GL`` (unless the user did) to EGL, else OSMesa, and returns it."""
    chosen = os.environ.get("MUJOCO_GL")
    if not chosen:
        chosen = "egl" if _available("egl") or not _available("osmesa") else "osmesa"
        os.environ["MUJOCO_GL"] = chosen
    # Mesa's llvmpipe render threads cost more than they give at 128x128; render in the caller.
    os.environ.setdefault("LP_NUM_THREADS", "0")
    return chosen


def missing_backend_message(backend: str, error: BaseException) -> str:
    """One line telling the user what failed and which packages fix it."""
    return (
        f"kpbench could not create an OpenGL context with MUJOCO_GL={backend} ({error}); "
        f"install the Debian packages '{DEBIAN_PACKAGES['egl']}' (EGL) or "
        f"'{DEBIAN_PACKAGES['osmesa']}' and set MUJOCO_GL=osmesa"
    )


BACKEND = choose_backend()
