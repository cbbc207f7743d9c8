"""Loading observation plug-ins (the ``kpbench.observations`` entry points) so that none can
break kpbench or change a built-in observation.

- A plug-in whose import raises anything, ``SystemExit`` and other ``BaseException``s included,
  is skipped with a warning. ``KeyboardInterrupt`` is let through: it is how a person stops a
  slow import, and a plug-in raising it itself cannot be told apart from one; it ends the program
  with a traceback that names the plug-in, never silently.
- An entry point named like a built-in observation is skipped before it is imported, and so is
  a provider that declares a built-in's name.
- The namespaces of the built-in providers (``kpbench.observations`` and its modules, with every
  class defined in them) are recorded before any plug-in is imported. A plug-in whose import
  changed, added or removed anything there (``Joints.observe = ...``) has it undone and is skipped,
  and the warning says so.
- With the environment variable ``NO_PLUGINS`` set (``KPBENCH_NO_PLUGINS=1``), no plug-in is
  loaded at all: the scoring sandbox's workers set it. The guard above covers kpbench's
  observation code at import time only; code running in a process can patch anything there
  (Gymnasium, numpy), now or later, and only not running it keeps a measurement the built-ins' own.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Iterable
from importlib import metadata
from types import ModuleType

NO_PLUGINS = "KPBENCH_NO_PLUGINS"
GUARDED_PACKAGE = "kpbench.observations"

Snapshot = dict[int, tuple[object, dict[str, object]]]


def enabled() -> bool:
    """Whether plug-ins may load here: unless ``NO_PLUGINS`` is set to anything but "" or "0"."""
    return os.environ.get(NO_PLUGINS, "") in ("", "0")


def _namespaces() -> list[object]:
    """The modules of the observation package loaded so far, and the classes they define."""
    found: list[object] = []
    for name, module in list(sys.modules.items()):
        if not isinstance(module, ModuleType) or not (
            name == GUARDED_PACKAGE or name.startswith(GUARDED_PACKAGE + ".")
        ):
            continue
        found.append(module)
        found += [v for v in vars(module).values() if isinstance(v, type) and v.__module__ == name]
    return found


def snapshot() -> Snapshot:
    """What ``restore`` puts back: each guarded namespace's entries, as they are now."""
    return {id(space): (space, dict(vars(space))) for space in _namespaces()}


def _ignored(space: object, key: str, now: dict[str, object]) -> bool:
    """Changes that importing does by itself: a warning's registry, a submodule imported for the first time."""
    if key == "__warningregistry__":
        return True
    value = now.get(key)
    return (
        isinstance(space, ModuleType) and isinstance(value, ModuleType) and value.__name__ == f"{space.__name__}.{key}"
    )


def restore(recorded: Snapshot) -> list[str]:
    """Undoes every change to the recorded namespaces since ``recorded``; names what had changed."""
    changed = []
    for space, before in recorded.values():
        now = vars(space)
        label = space.__name__ if isinstance(space, ModuleType) else f"{space.__module__}.{space.__qualname__}"
        for key in sorted(set(before) | set(now)):
            if (key in before and key in now and now[key] is before[key]) or (
                key not in before and _ignored(space, key, now)
            ):
                continue
            changed.append(f"{label}.{key}")
            if key in before:
                setattr(space, key, before[key])
            else:
                delattr(space, key)
    return changed


def load(group: str, base: type, built_in: Iterable[str]) -> list[type]:
    """The provider classes (subclasses of ``base``) of the entry points in ``group``, loaded as the
    module's docstring says; the built-in names in ``built_in`` are never taken."""
    if not enabled():
        return []
    take, undo = snapshot, restore  # held here: a plug-in that patches this module cannot disarm the guard
    reserved = set(built_in)
    found = []
    for entry in metadata.entry_points(group=group):
        if entry.name in reserved:
            warnings.warn(
                f"kpbench: observation plug-in {entry.value!r} is named {entry.name!r}, a built-in "
                "observation; skipped without importing it",
                stacklevel=3,
            )
            continue
        recorded = take()
        try:
            provider = entry.load()
        except KeyboardInterrupt:
            raise
        except BaseException as error:  # SystemExit too: a broken plug-in must not end kpbench
            undo(recorded)
            reason = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
            warnings.warn(
                f"kpbench: observation plug-in {entry.value!r} failed to load ({reason}); skipped", stacklevel=3
            )
            continue
        changed = undo(recorded)
        if changed:
            warnings.warn(
                f"kpbench: observation plug-in {entry.value!r} changed kpbench's own {', '.join(changed[:3])}"
                f"{' and more' if len(changed) > 3 else ''} when imported; undid that and skipped the plug-in",
                stacklevel=3,
            )
            continue
        if not (isinstance(provider, type) and issubclass(provider, base)):
            warnings.warn(f"kpbench: plug-in {entry.value!r} is not an ObservationProvider; skipped", stacklevel=3)
            continue
        if getattr(provider, "name", None) in reserved:
            warnings.warn(
                f"kpbench: plug-in {entry.value!r} declares the built-in observation {provider.name!r}; skipped",
                stacklevel=3,
            )
            continue
        found.append(provider)
    return found
