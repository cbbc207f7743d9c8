"""kpbench: joints vs. true keypoints vs. learned keypoints, on dm_control's cheetah and walker."""

import re
from pathlib import Path

from setuptools import setup

HERE = Path(__file__).parent
VERSION = re.search(r'__version__ = "([^"]+)"', (HERE / "kpbench" / "version.py").read_text()).group(1)

setup(
    name="kpbench",
    version=VERSION,
    description="A versioned benchmark of state representations (joints, keypoints, learned keypoints, pixels) "
    "for RL on dm_control's cheetah and walker.",
    long_description=(HERE / "README.md").read_text(encoding="utf-8"),
    long_description_content_type="text/markdown",
    python_requires=">=3.10",
    # The repository keeps task definitions at top level (tasks/, like dm_control/suite); they are
    # installed as kpbench.tasks so that a generic top-level name never lands in site-packages.
    packages=[
        "kpbench",
        "kpbench.datasets",
        "kpbench.detector",
        "kpbench.rl",
        "kpbench.scoring",
        "kpbench.tasks",
        "kpbench.baselines",
    ],
    package_dir={"kpbench": "kpbench", "kpbench.tasks": "tasks", "kpbench.baselines": "baselines"},
    # The shipped learned-kp detectors: weights (safetensors) and their model cards.
    # The reference PPO configs (baselines/*.toml) travel with the package; results and policies do not.
    package_data={
        "kpbench.datasets": ["catalogue.json"],
        "kpbench.detector": ["shipped/*/detector.*"],
        "kpbench.baselines": ["*.toml"],
    },
    install_requires=[
        "dm-control>=1.0.20",
        "mujoco>=3.1",
        "gymnasium>=1.0",
        "numpy>=1.24",
        "h5py>=3.8",
        "opencv-python-headless>=4.8",
        # Install the CPU build first (pip install torch==2.13.0); a bare "torch" pulls a CUDA build.
        "torch>=2.6",
        "rsl-rl-lib>=5.0",
        "tqdm>=4.60",
        "safetensors>=0.4",
        "onnxruntime>=1.17",
        "onnx>=1.15",
        "matplotlib>=3.7",  # learning curves and leaderboard charts
        "tomli>=2; python_version < '3.11'",
    ],
    extras_require={
        # Ray is in the test extra too: the sweep test starts a real local Ray instance.
        "test": ["pytest>=8", "pytest-timeout>=2.2", "ruff>=0.5", "ray>=2.9"],
        "ray": ["ray>=2.9"],
    },
    entry_points={"console_scripts": ["kpbench=kpbench.cli:main"]},
    classifiers=[
        "Programming Language :: Python :: 3",
        "Topic :: Scientific/Engineering :: Artificial Intelligence",
    ],
)
