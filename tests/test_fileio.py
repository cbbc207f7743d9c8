import contextlib
import errno
import hashlib
import json
import re
import resource
from pathlib import Path

import numpy as np
import pytest

from kpbench import media
from kpbench.errors import WriteError
from kpbench.fileio import (
    atomic_path,
    file_sha256,
    no_room,
    portable_argument,
    portable_path,
    room_checked,
    write_json_atomic,
)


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


@contextlib.contextmanager
def file_size_limit(size: int):
    """This process's file size limit (``ulimit -f``) at ``size`` bytes for the block: a write
    past it fails with EFBIG (CPython ignores SIGXFSZ, which would otherwise end the process)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (size, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def test_a_full_disk_is_one_write_error_naming_the_path_and_the_space(tmp_path):
    target = tmp_path / "out" / "data.bin"
    with pytest.raises(WriteError) as caught:
        with room_checked(target, needed=5_000_000):
            with open("/dev/full", "wb") as full:  # a real ENOSPC from the kernel
                full.write(b"x" * 10)
                full.flush()
    message = str(caught.value)
    assert (
        message.startswith(f"{target}: no space left on the device; it needs about 5.0 MB, ")
        and "free there" in message
    )
    assert "\n" not in message and caught.value.__cause__ is None


def test_a_file_size_limit_in_atomic_path_is_one_line_and_leaves_nothing(tmp_path):
    target = tmp_path / "big.bin"
    with pytest.raises(WriteError) as caught, file_size_limit(10_000):
        with atomic_path(target, needed=lambda: 123_456_789) as temporary:
            temporary.write_bytes(bytes(50_000))
    assert str(caught.value) == (
        f"{target}: the file size limit of this process (10.0 kB, `ulimit -f`) stopped the write; it needs about "
        "123.5 MB; raise the limit (`ulimit -f unlimited`) or write less"
    )
    assert list(tmp_path.iterdir()) == []


def test_hdf5_s_own_text_of_a_full_disk_is_recognized(tmp_path):
    """h5py raises RuntimeError or OSError without an errno: the system's errno is in its text."""
    import h5py

    target = tmp_path / "data.h5"
    with pytest.raises(WriteError, match=re.escape(f"{target}: the file size limit")), file_size_limit(10_000):
        with atomic_path(target) as temporary, h5py.File(temporary, "w") as file:
            file["x"] = np.zeros(100_000)
    assert list(tmp_path.iterdir()) == []
    assert no_room(RuntimeError("Can't write data (file write failed: errno = 28, error message = 'No space')")) == 28
    assert no_room(RuntimeError("Can't decrement id ref count (errno = 2)")) is None
    assert no_room(ValueError("errno = 28")) is None and no_room(OSError(errno.ENOSPC, "full")) == errno.ENOSPC


def test_a_writer_whose_error_names_no_errno_is_recognized_by_the_file_it_left(tmp_path):
    """torch.save past the limit raises RuntimeError("... unexpected pos 576 vs 534"), no errno:
    the temporary at the limit tells what happened."""
    import torch

    target = tmp_path / "checkpoint.pt"
    with pytest.raises(WriteError, match=re.escape(f"{target}: the file size limit")), file_size_limit(20_000):
        with atomic_path(target) as temporary:
            torch.save({"weights": torch.zeros(100_000)}, temporary)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RuntimeError, match="not about room"), room_checked(target):
        raise RuntimeError("not about room")  # far from any limit: passes unchanged
