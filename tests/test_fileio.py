import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from kpbench import media
from kpbench.fileio import atomic_path, file_sha256, portable_argument, portable_path, write_json_atomic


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


def test_file_sha256_reads_in_chunks_and_equals_hashlib_on_the_whole_file(tmp_path):
    path = tmp_path / "data.bin"
    data = np.random.default_rng(0).integers(0, 256, 3 * (1 << 20) + 12345, dtype=np.uint8).tobytes()
    path.write_bytes(data)
    expected = hashlib.sha256(data).hexdigest()
    assert file_sha256(path) == expected  # default chunks: three whole ones and a partial last
    assert file_sha256(str(path), chunk=1000) == expected  # chunks that do not divide the size
    (tmp_path / "empty").write_bytes(b"")
    assert file_sha256(tmp_path / "empty") == hashlib.sha256(b"").hexdigest()


def test_write_json_atomic_writes_what_json_dumps_gives(tmp_path):
    data = {"b": [1, 2.5, None], "a": "x"}
    assert write_json_atomic(tmp_path / "d.json", data) == tmp_path / "d.json"
    assert (tmp_path / "d.json").read_text() == json.dumps(data, indent=2)
    write_json_atomic(str(tmp_path / "sorted.json"), data, sort_keys=True, end="\n")
    assert (tmp_path / "sorted.json").read_text() == json.dumps(data, indent=2, sort_keys=True) + "\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.json", "sorted.json"]  # no temporaries left


def test_a_failed_json_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "result.json"
    write_json_atomic(target, {"old": 1})
    with pytest.raises(TypeError):
        write_json_atomic(target, {"new": object()})  # not serializable: fails inside the write
    assert json.loads(target.read_text()) == {"old": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]
