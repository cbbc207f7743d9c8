"""Registers kpbench's ids with Gymnasium when Gymnasium is imported, rather than when kpbench is.

``import kpbench`` promises ``gymnasium.make("kpbench/walker-joints-v0")``, but importing Gymnasium
(NumPy with it) and kpbench's registry costs about 0.25 s of CPU: more than ``kpbench --version``
or ``kpbench --help`` may take, and neither needs Gymnasium. So ``install()`` registers the ids at
once where Gymnasium is already imported, and otherwise puts an import hook in ``sys.meta_path``
that registers them right after Gymnasium's own module has run, whoever imports it (a user's
``import gymnasium``, or kpbench's env). Either way the ids are there before any code outside
the import can call ``gymnasium.make``.

The hook only wraps the loader that Python's own finders choose for ``gymnasium``; it removes
itself once it has fired. Gymnasium is often first imported by kpbench's own modules: where that
is the registry or the observations it is built from, the registry cannot be imported yet, so
the registering waits for the end of their import (``register_now``).
"""

from __future__ import annotations

import importlib
import importlib.abc
import sys
import threading
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import Any

GYMNASIUM = "gymnasium"
REGISTRY = "kpbench.registry"
OBSERVATIONS = "kpbench.observations"
_LOCK = threading.RLock()


def _initializing(name: str) -> bool:
    """Whether module ``name`` is being imported at this moment (it is in ``sys.modules``, its
    code not yet run to the end)."""
    module = sys.modules.get(name)
    return module is not None and getattr(getattr(module, "__spec__", None), "_initializing", False)


_pending = False


def register_now(observations_ready: bool = False) -> None:
    """Registers every id with Gymnasium, importing the registry if need be. Where the registry,
    or the observations it is built from, are themselves being imported at this moment (they
    import Gymnasium), it is left to them: the registry registers at the end of its import, and
    ``kpbench.observations`` calls ``settle()`` at the end of its own."""
    global _pending
    if _initializing(REGISTRY):
        return
    if _initializing(OBSERVATIONS) and not observations_ready:
        _pending = True
        return
    _pending = False
    registry = importlib.import_module(REGISTRY)  # registers at the end of its first import
    registry.register_with_gymnasium()  # no-op for the ids already there


def settle() -> None:
    """Registers the ids if Gymnasium was imported while the observations were (called by
    ``kpbench.observations`` once its providers are declared)."""
    if _pending:
        register_now(observations_ready=True)


class _RegisteringLoader(importlib.abc.Loader):
    """Gymnasium's own loader, which registers kpbench's ids after running the module."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self._loader = loader

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._loader.exec_module(module)
        register_now()

    def __getattr__(self, name: str) -> Any:  # resources, source, is_package: as the real loader
        return getattr(self._loader, name)


class _GymnasiumHook(importlib.abc.MetaPathFinder):
    """Finds ``gymnasium`` with the other finders and hands back their spec with its loader
    wrapped; every other name is left to them."""

    def find_spec(self, name: str, path: Any = None, target: ModuleType | None = None) -> ModuleSpec | None:
        if name != GYMNASIUM:
            return None
        uninstall()  # fires once; also keeps the search below from finding this finder
        spec = next((s for f in sys.meta_path if (s := _find(f, name, path, target)) is not None), None)
        if spec is not None and spec.loader is not None:
            spec.loader = _RegisteringLoader(spec.loader)
        return spec


def _find(finder: Any, name: str, path: Any, target: ModuleType | None) -> ModuleSpec | None:
    find_spec = getattr(finder, "find_spec", None)
    return find_spec(name, path, target) if find_spec is not None else None


_HOOK = _GymnasiumHook()


def install() -> None:
    """Registers the ids now if Gymnasium is imported, else when it is."""
    with _LOCK:
        if GYMNASIUM in sys.modules:
            register_now()
        elif _HOOK not in sys.meta_path:
            sys.meta_path.insert(0, _HOOK)


def uninstall() -> None:
    """Removes the import hook (the ids already registered stay)."""
    with _LOCK:
        if _HOOK in sys.meta_path:
            sys.meta_path.remove(_HOOK)
