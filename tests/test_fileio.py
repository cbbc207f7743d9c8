import numpy as np
import pytest

from kpbench import media
from kpbench.fileio import atomic_path


def test_failed_write_leaves_nothing_at_the_final_path(tmp_path):
    target = tmp_path / "frame.png"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as temporary:
            temporary.write_bytes(b"half a file")
            raise RuntimeError("killed mid-write")
    assert list(tmp_path.iterdir()) == []
    media.save_png(target, np.zeros((8, 8, 3), np.uint8))
    assert [p.name for p in tmp_path.iterdir()] == ["frame.png"]


def test_files_get_the_usual_permissions(tmp_path):
    target = tmp_path / "frame.png"
    media.save_png(target, np.zeros((8, 8, 3), np.uint8))
    assert target.stat().st_mode & 0o044  # readable by others, as open() would have made it
