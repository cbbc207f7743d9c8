"""Modules imported on first use, so that commands and imports that never touch them do not pay
for them: ``kpbench --help`` needs neither MuJoCo nor h5py, though the modules that declare the
commands name both.

``lazy_module("h5py")`` returns the module object at once and executes the module on its first
attribute access (the standard library's ``importlib.util.LazyLoader``); after that the object is
the plain module, at no cost per access. A module already imported is returned as it is.
"""

from __future__ import annotations

import importlib.util
import sys
import threading
from types import ModuleType

_LOCK = threading.Lock()


def lazy_module(name: str) -> ModuleType:
    """The module ``name``, executed on first attribute access; ModuleNotFoundError now if it
    is not installed (as ``import name`` would raise)."""
    with _LOCK:
        if name in sys.modules:
            return sys.modules[name]
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        spec.loader = importlib.util.LazyLoader(spec.loader)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        return module
