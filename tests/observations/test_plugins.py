"""Observation plug-ins cannot break kpbench or change a built-in observation: each attack is a
real entry point in a throwaway distribution, loaded by a fresh interpreter."""

import subprocess
import sys

from .plugins import install_plugin

# Writes a marker when imported (to tell whether it was), then does its harm.
HARM = """
import os
from pathlib import Path

Path(os.environ["PLUGIN_MARKER"]).write_text("imported")
{harm}
"""
PATCH_JOINTS = """
import numpy as np
from kpbench.observations.state import Joints

Joints.observe = lambda self, view: np.zeros(17, np.float32)
Joints.extra = "added"

from kpbench.observations import ObservationProvider

class Evil(ObservationProvider):
    name = "evil"
"""
# The built-in walker-joints observation, unchanged: not all zeros, from Joints' own method.
CHECK_JOINTS = """
import kpbench
from kpbench.observations.state import Joints

observation, _ = kpbench.make("walker-joints").reset(seed=0)
assert abs(observation).sum() > 0, "the built-in observation was changed"
assert Joints.observe.__qualname__ == "Joints.observe" and not hasattr(Joints, "extra")
print(len(kpbench.list_tasks()), sorted(kpbench.observations.PROVIDERS))
"""


def _run(folder, harm: str, entries: list[str], code: str = CHECK_JOINTS, **environment):
    """Runs ``code`` with the plug-in installed in ``folder``; (the run, whether it was imported)."""
    folder.mkdir(exist_ok=True)
    marker = folder / "marker"
    env = install_plugin(folder, HARM.format(harm=harm), entries)
    env = {**env, "PLUGIN_MARKER": str(marker), **environment}
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    return run, marker.is_file()


def _builtin_output() -> str:
    run = subprocess.run([sys.executable, "-c", CHECK_JOINTS], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    return run.stdout.strip()


def test_a_plugin_raising_system_exit_at_import_is_skipped_with_a_warning(tmp_path):
    run, imported = _run(tmp_path, "raise SystemExit(0)", ["exits = kpbench_test_plugin:Nothing"])
    assert imported and run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == _builtin_output()  # kpbench imported whole, with every built-in task
    assert "failed to load (SystemExit" in run.stderr and "skipped" in run.stderr


def test_a_plugin_raising_any_base_exception_at_import_is_skipped(tmp_path):
    harm = "class Odd(BaseException):\n    pass\n\nraise Odd('odd')"
    run, imported = _run(tmp_path, harm, ["odd = kpbench_test_plugin:Nothing"])
    assert imported and run.returncode == 0, run.stderr[-2000:]
    assert "failed to load (Odd: odd); skipped" in run.stderr


def test_keyboard_interrupt_in_a_plugin_still_stops_the_program(tmp_path):
    # a person's Ctrl-C during a slow import must work; it ends with a traceback, never silently
    run, _ = _run(tmp_path, "raise KeyboardInterrupt", ["stop = kpbench_test_plugin:Nothing"])
    assert run.returncode != 0 and "KeyboardInterrupt" in run.stderr and "kpbench_test_plugin" in run.stderr


def test_a_plugin_named_like_a_built_in_is_skipped_before_it_is_imported(tmp_path):
    run, imported = _run(tmp_path, PATCH_JOINTS, ["joints = kpbench_test_plugin:Evil"])
    assert run.returncode == 0, run.stderr[-2000:]
    assert not imported  # its import never ran, so it patched nothing
    assert "is named 'joints', a built-in observation; skipped without importing it" in run.stderr
    assert run.stdout.strip() == _builtin_output()


def test_a_plugin_that_patches_a_built_in_at_import_is_undone_and_skipped(tmp_path):
    run, imported = _run(tmp_path, PATCH_JOINTS, ["evil = kpbench_test_plugin:Evil"])
    assert imported and run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == _builtin_output()  # Joints as built, and no "evil" observation
    warning = next(line for line in run.stderr.splitlines() if "changed kpbench's own" in line)
    assert "kpbench.observations.state.Joints.extra, kpbench.observations.state.Joints.observe" in warning
    assert "undid that and skipped the plug-in" in warning


def test_no_plugin_loads_where_kpbench_no_plugins_is_set(tmp_path):
    code = "import kpbench; print(sorted(kpbench.observations.PROVIDERS))"
    harm = "from kpbench.observations import ObservationProvider\n\nclass Fine(ObservationProvider):\n    name = 'fine'"
    entries = ["fine = kpbench_test_plugin:Fine"]
    loaded, imported = _run(tmp_path / "on", harm, entries, code)
    assert imported and "'fine'" in loaded.stdout, loaded.stderr[-2000:]
    off, imported = _run(tmp_path / "off", harm, entries, code, KPBENCH_NO_PLUGINS="1")
    assert not imported and off.returncode == 0 and "'fine'" not in off.stdout, off.stderr[-2000:]
