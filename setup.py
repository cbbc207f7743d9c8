"""kpbench: joints vs. true keypoints vs. learned keypoints, on dm_control's cheetah and walker."""

import json
import re
from pathlib import Path

from setuptools import setup

HERE = Path(__file__).parent
VERSION = re.search(r'__version__ = "([^"]+)"', (HERE / "kpbench" / "version.py").read_text()).group(1)


def catalogue_policies() -> list[str]:
    """The policies the standard datasets are collected with (the catalogue's policy sources),
    relative to baselines/: they ship, so that `kpbench data get NAME --generate` works anywhere;
    the rest of baselines/policies stays in the repository."""
    catalogue = json.loads((HERE / "kpbench" / "datasets" / "catalogue.json").read_text())
    sources = {s for entry in catalogue["datasets"] for s in entry["collect"]["sources"] if s.startswith("policy:")}
    paths = {s.removeprefix("policy:").split("@")[0] for s in sources}
    return sorted(path.removeprefix("baselines/") for path in paths)


# The docs site (docs/, Sphinx with Furo and MyST), at the releases it was built with.
DOCS = ["sphinx>=9.0.4,<10", "furo>=2025.12.19,<2027", "myst-parser>=5.2.0,<6"]

setup(
    name="kpbench",
    version=VERSION,
    description="A versioned benchmark of state representations (joints, keypoints, learned keypoints, pixels) "
    "for RL on dm_control's cheetah and walker.",
    long_description=(HERE / "README.md").read_text(encoding="utf-8"),
    long_description_content_type="text/markdown",
    # Apache-2.0, as dm_control and MuJoCo: the code, the shipped detector weights and the dataset cards.
    license="Apache-2.0",
    license_files=["LICENSE"],
    python_requires=">=3.10",
    # The repository keeps task definitions at top level (tasks/, like dm_control/suite); they are
    # installed as kpbench.tasks so that a generic top-level name never lands in site-packages.
    packages=[
        "kpbench",
        "kpbench.datasets",
        "kpbench.detector",
        "kpbench.evaluation",
        "kpbench.observations",
        "kpbench.rl",
        "kpbench.scoring",
        "kpbench.tasks",
        "kpbench.baselines",
    ],
    package_dir={"kpbench": "kpbench", "kpbench.tasks": "tasks", "kpbench.baselines": "baselines"},
    # The shipped learned-kp detectors: weights (safetensors) and their model cards.
    # The reference PPO configs (baselines/*.toml) and the policies the standard datasets are
    # collected with travel with the package; results and the other policies do not. The
    # reference submissions' measurements travel as kpbench/scoring/reference_board.json.
    package_data={
        "kpbench.datasets": ["catalogue.json"],
        "kpbench.observations": ["shipped/manifest.json", "shipped/*/detector.*"],
        "kpbench.baselines": ["*.toml", *catalogue_policies()],
        "kpbench.scoring": ["reference_board.json"],
    },
    # Every range stops at the next release that may break kpbench: the next major, or the next
    # minor where a project breaks minors (MuJoCo changes dynamics in minors, rsl-rl its API).
    # Every floor is a release kpbench works with: MuJoCo 4.0.1 and dm_control 1.0.52 are the
    # oldest whose physics give the states tests/tasks/test_dynamics.py pins (MuJoCo 3.2.1 with
    # dm_control 1.0.22 moves the walker's state by 0.13 in 200 steps; before 3.2.1 MuJoCo has no
    # tex_data, which the textured backgrounds write); Gymnasium 1.1 added the AutoresetMode the
    # vector env declares. The other floors are the oldest releases the default test tier passes
    # with, all of them at once (bash scripts/check_floors.sh). requirements-lock.txt pins the
    # exact versions tested; scripts/setup.sh installs those.
    install_requires=[
        "dm-control>=1.0.52,<1.1",
        "mujoco>=4.0.1,<4.1",
        "gymnasium>=1.1.1,<2",
        "numpy>=1.24.4,<3",
        "h5py>=3.10,<4",  # 3.10 bundles HDF5 1.14, whose chunk index the frame checks read
        "opencv-python-headless>=4.8.1.78,<6",
        # Install the CPU build first (pip install torch==2.13.0); a bare "torch" pulls a CUDA build.
        "torch>=2.6,<3",
        # 5.5.0-5.5.1 take as_onnx(verbose), 5.5.2 and 6.x as_onnx(); kpbench handles both.
        "rsl-rl-lib>=5.5,<6.2",  # before 5.5 the pixels PPO fails in rsl-rl (torch.cat of no tensors)
        "tensordict>=0.7.2,<1",  # rsl-rl's observations (TensorDict), which kpbench builds itself
        "tensorboard>=2.14.1,<3",  # training logs (torch.utils.tensorboard)
        "tqdm>=4.60,<5",
        "safetensors>=0.4.5,<1",
        "onnxruntime>=1.17.3,<2",
        "onnx>=1.16.2,<2",  # rsl-rl needs onnxscript, which needs onnx 1.16
        "matplotlib>=3.10,<4",  # charts; before 3.10 the per-task chart loses labels like "$x^2$"
        "tomli>=2,<3; python_version < '3.11'",
    ],
    extras_require={
        # Ray is in the test extra too: the sweep test starts a real local Ray instance. rliable is
        # what kpbench.scoring.metrics is tested against; its bootstrap (arch 7.x) does not import
        # with pandas 3.
        "test": [
            "pytest>=8,<10",
            "pytest-timeout>=2.2,<3",
            "pytest-xdist>=3.5,<4",  # scripts/test.sh runs the tests on every core (-n)
            "ruff>=0.5,<0.18",
            "ray>=2.9,<3",
            "rliable>=1.2,<2",
            "pandas>=1.4,<3",
            "minari[hdf5]>=0.5.4,<0.6",  # the Minari export is tested against the real package
            *DOCS,  # the docs site is built offline by a test, warnings as errors
        ],
        "docs": DOCS,
        "ray": ["ray>=2.9,<3"],
        # kpbench data export --minari (tested with 0.5.4; its jpeg_encoding=False keeps images lossless).
        "minari": ["minari[hdf5]>=0.5.4,<0.6"],
    },
    entry_points={"console_scripts": ["kpbench=kpbench.cli:main"]},
    keywords=["reinforcement learning", "benchmark", "keypoints", "dm_control", "mujoco", "gymnasium"],
    classifiers=[
        "Development Status :: 4 - Beta",
        "Intended Audience :: Science/Research",
        "Operating System :: POSIX :: Linux",
        "Programming Language :: Python :: 3",
        "Programming Language :: Python :: 3 :: Only",
        "Programming Language :: Python :: 3.10",
        "Programming Language :: Python :: 3.11",
        "Topic :: Scientific/Engineering :: Artificial Intelligence",
    ],
)
