"""A throwaway distribution for plug-in tests: a module and a dist-info whose entry_points.txt
declares it in the ``kpbench.observations`` group, in a folder put on a subprocess's PYTHONPATH."""

from __future__ import annotations

import os
from pathlib import Path

from kpbench import observations


def install_plugin(folder: Path, source: str, entries: list[str], module: str = "kpbench_test_plugin") -> dict:
    """Writes ``module``.py (``source``) and the metadata declaring ``entries`` (``name = module:Attr``)
    into ``folder``; returns this process's environment with ``folder`` first on PYTHONPATH."""
    (folder / f"{module}.py").write_text(source)
    info = folder / f"{module}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module.replace('_', '-')}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{observations.ENTRY_POINT_GROUP}]\n" + "\n".join(entries) + "\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")])}
