import subprocess
from importlib import metadata
from pathlib import Path

import pytest

import kpbench
from kpbench import software

REPOSITORY = Path(__file__).resolve().parents[1]


def test_versions_name_every_package_that_can_change_a_score():
    found = software.versions()
    assert list(found) == ["kpbench", "mujoco", "dm_control", "gymnasium", "torch", "rsl-rl-lib", "onnxruntime"]
    assert found["kpbench"] == kpbench.__version__
    assert found["mujoco"] == metadata.version("mujoco") and found["dm_control"] == metadata.version("dm-control")
    assert all(isinstance(v, str) and v for v in found.values())


def test_simulator_differences_name_the_package_and_both_versions():
    reference = {"mujoco": "4.0.1", "dm_control": "1.0.52", "torch": "2.13.0"}
    assert software.simulator_differences({**reference, "torch": "2.14.0"}, reference) == []
    assert software.simulator_differences({**reference, "mujoco": "3.3.0"}, reference) == [
        "mujoco 3.3.0 (reference 4.0.1)"
    ]
    assert software.simulator_differences(None, reference) == [
        "mujoco not stated (reference 4.0.1)",
        "dm_control not stated (reference 1.0.52)",
    ]
    assert software.simulator_label(reference) == "mujoco 4.0.1, dm_control 1.0.52"
    assert software.simulator_label(None) == "not stated"


def _committed_files() -> list[Path]:
    listing = subprocess.run(["git", "ls-files", "-z"], cwd=REPOSITORY, capture_output=True, check=False)
    if listing.returncode != 0:
        pytest.skip("not a git checkout")
    return [REPOSITORY / name for name in listing.stdout.decode().split("\0") if name]


def test_no_committed_file_carries_a_path_of_the_machine_it_was_made_on():
    # This checkout's own folder, the home folder, and the usual roots of machine-local work.
    needles = {str(REPOSITORY).encode(), str(Path.home()).encode()} - {b"/"}
    needles |= {b"/work/", b"/tmp/", b"/root/", b"/home/", b"/Users/", b"/var/folders/"}
    offenders = []
    for path in _committed_files():
        if path.is_file() and path.resolve() != Path(__file__).resolve():
            data = path.read_bytes()
            offenders += [f"{path.relative_to(REPOSITORY)}: {n.decode()}" for n in needles if n in data]
    assert not offenders, "absolute paths in committed files (record relative paths or names):\n" + "\n".join(offenders)
