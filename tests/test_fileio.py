from pathlib import Path

import numpy as np
import pytest

from kpbench import media
from kpbench.fileio import atomic_path, portable_argument, portable_path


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


def test_stale_temporaries_of_dead_writers_are_removed(tmp_path):
    import subprocess
    import sys

    from kpbench.fileio import remove_stale_temporaries

    target = tmp_path / "data.h5"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".data.h5.{dead.stdout.strip()}.abc123.tmp.h5"
    stale.write_bytes(b"partial")
    with atomic_path(target) as live:  # our own, still being written: kept
        assert remove_stale_temporaries(target) == [stale]
        assert live.exists() and not stale.exists()
        live.write_bytes(b"whole")
    assert target.read_bytes() == b"whole"


def test_portable_paths_drop_the_machine_s_folders(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    inside, outside = tmp_path / "runs" / "a", Path("/elsewhere/data/x.h5")
    assert portable_path(inside) == "runs/a" and portable_path(outside) == "x.h5"
    assert portable_path("relative/y.h5") == "relative/y.h5"
    assert portable_argument(str(inside)) == "runs/a" and portable_argument(f"--out={outside}") == "--out=x.h5"
    assert portable_argument("--lr") == "--lr" and portable_argument("1e-3") == "1e-3"
