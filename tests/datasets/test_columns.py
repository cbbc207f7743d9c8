"""Files whose columns and state digest were crafted consistently, so that every byte-level check
passes, and whose values mean nothing: each was read, verified or published before, and failed
later with a raw IndexError, UnicodeDecodeError or ValueError, a 14.9 GiB allocation, or not at
all. Each is now one DatasetError naming the file, the field and the first bad row, from
``verify``, both loaders and ``publish`` alike."""

import re
import subprocess
import sys

import h5py
import numpy as np
import pytest

from kpbench import datasets
from kpbench.datasets import DatasetError, schema
from tests.datasets.conftest import write_synthetic

DIMS = schema.Dims(height=8, width=8, keypoints=3, nq=5, nv=4, actions=2)
NAN_STATE = np.zeros((6, 5))
NAN_STATE[4, 2] = np.nan
INF_REWARD = np.zeros(6)
INF_REWARD[1] = np.inf

ATTACKS = {
    "source index past the table": ({"source": [0, 0, 0, 5, 5, 5]}, "field source row 3 is 5, but attribute sources"),
    "texture not UTF-8": (
        {"texture": [b"train-001"] * 3 + [b"\xff\xfe"] * 3},
        r"field texture row 3 is b'\xff\xfe', not UTF-8 text",
    ),
    "negative episode id": ({"episode": [0, 0, 0, -1, -1, -1]}, "field episode row 3 is -1 after 0"),
    "episode id 2x10^9": ({"episode": [0, 0, 0, 2 * 10**9, 2 * 10**9, 2 * 10**9]}, "field episode row 3 is 2000000000"),
    "episode first id not 0": ({"episode": [1, 1, 1, 2, 2, 2]}, "field episode row 0 is 1: episodes are numbered"),
    "episode split in two runs": (
        {"episode": [0, 0, 1, 1, 0, 0], "step": [0, 1, 0, 1, 0, 1]},
        "field episode row 4 is 0 after 1",
    ),
    "step restarts inside an episode": ({"step": [0, 1, 0, 0, 1, 2]}, "field step row 2 is 0, not 2"),
    "step skips": ({"step": [0, 1, 2, 0, 2, 3]}, "field step row 4 is 2, not 1"),
    "NaN in the stored state": ({"qpos": NAN_STATE}, "field qpos row 4 holds nan, not a finite number"),
    "infinite reward": ({"rewards": INF_REWARD}, "field rewards row 1 holds inf"),
    "split of half an episode": ({"split": [0, 0, 0, 1, 1, 0]}, "field split row 5 is 0, but its episode began with 1"),
    "split against test_episodes": (
        {"split": [0] * 6},
        "field split row 3 is 0, but attribute test_episodes lists episode 1",
    ),
    "split value 7": ({"split": [0, 0, 0, 7, 7, 7]}, "field split row 3 is 7, not 0 (train) or 1 (test)"),
    "source changes inside an episode": (
        {"source": [0, 0, 1, 0, 0, 0]},
        "field source row 2 is 1, but its episode began",
    ),
    "texture changes inside an episode": (
        {"texture": [b"a", b"a", b"b", b"c", b"c", b"c"]},
        "field texture row 2 is b'b', but its episode began with b'a'",
    ),
}


@pytest.mark.parametrize("columns, message", ATTACKS.values(), ids=ATTACKS.keys())
def test_a_crafted_column_is_one_dataset_error_everywhere(tmp_path, columns, message):
    path = tmp_path / "crafted.h5"
    write_synthetic(path, DIMS, **columns)
    checks = {
        "verify": lambda: datasets.verify(path),
        "numpy": lambda: datasets.load(path, split="all", kind="numpy"),
        "episodes": lambda: datasets.load(path, split="all", kind="episodes"),
        "publish": lambda: datasets.publish(path),
    }
    for name, check in checks.items():
        with pytest.raises(DatasetError, match=re.escape(message)) as caught:
            check()
        text = str(caught.value)
        assert text.startswith(f"{path}: ") and "\n" not in text and text.endswith(schema.FIX), (name, text)


def test_the_synthetic_file_itself_is_sound(tmp_path):
    path = tmp_path / "sound.h5"
    write_synthetic(path, DIMS)
    assert datasets.verify(path)["frames"] == 6
    assert len(datasets.load(path, split="test", kind="numpy")) == 3
    assert len(datasets.load(path, split="all", kind="episodes")) == 2


@pytest.mark.parametrize(
    "attribute, value, message",
    [
        ("episodes", 3, "attribute episodes is 3, the rows hold 2"),
        ("test_episodes", np.array([1, 1]), "attribute test_episodes is not an increasing list of episode ids below 2"),
        ("test_episodes", np.array([5]), "attribute test_episodes is not an increasing list"),
        ("sources", np.array([b"\xff\xfe"]), "attribute sources holds names that are not UTF-8 text"),
        ("keypoint_names", np.array([b"a", b"b"]), "attribute keypoint_names does not name the fields' 3 keypoints"),
        ("plan", "{}", "attribute plan lacks ['task_id', 'frames', 'sources', 'seed', 'episode_steps', 'shards']"),
    ],
)
def test_attributes_that_disagree_with_the_columns_are_refused(tmp_path, attribute, value, message):
    path = tmp_path / "crafted.h5"
    write_synthetic(path, DIMS)
    with h5py.File(path, "a") as file:
        file.attrs[attribute] = value
    for check in (lambda: datasets.verify(path), lambda: datasets.load(path, kind="numpy")):
        with pytest.raises(DatasetError, match=re.escape(message)) as caught:
            check()
        assert str(caught.value).startswith(f"{path}: ") and "\n" not in str(caught.value)


def test_an_episode_id_of_2e9_is_refused_before_any_allocation(tmp_path):
    """``publish`` summed the returns with a bincount of 2x10^9 + 1 float64 bins (14.9 GiB); here
    in 3 GiB of address space it is one line, exit 2."""
    path = tmp_path / "huge-id.h5"
    write_synthetic(path, DIMS, episode=[0, 0, 0, 2 * 10**9, 2 * 10**9, 2 * 10**9])
    capped = (
        "import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30)); "
        "from kpbench import cli; sys.exit(cli.main(sys.argv[1:]))"
    )
    result = subprocess.run(
        [sys.executable, "-c", capped, "data", "publish", str(path)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr[-2000:]
    assert f"{path}: field episode row 3 is 2000000000 after 0" in result.stderr
