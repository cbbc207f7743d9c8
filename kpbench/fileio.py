"""kpbench's file I/O: files that must appear whole or not at all (and the temporaries a killed
writer leaves behind), a full disk as one line, JSON written that way, locks between processes,
file digests, portable paths, torch state."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from kpbench.errors import WriteError

# A write that cannot go on for want of room: a full disk or quota, a file past its
# filesystem's or the process's size limit (``ulimit -f``; CPython ignores SIGXFSZ, so such a
# write fails with EFBIG instead of killing the process).
_NO_ROOM = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}
# HDF5 reports the system's error in its text: "... errno = 28, error message = '...'".
_HDF5_ERRNO = re.compile(r"errno = (\d+)")


def no_room(error: BaseException) -> int | None:
    """The errno of ``error`` where it says that a write found no room (ENOSPC, EDQUOT, EFBIG),
    raised by the system or by HDF5 (h5py's OSError or RuntimeError); else None."""
    code = getattr(error, "errno", None)
    if code is None and isinstance(error, (OSError, RuntimeError)):
        match = _HDF5_ERRNO.search(str(error))
        code = int(match[1]) if match else None
    return code if code in _NO_ROOM else None


# Below this many free bytes, a write error that names no errno is taken for a full disk.
NEARLY_FULL = 1 << 20


def _existing_folder(path: Path) -> Path:
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return folder


def _written_for(path: Path) -> Iterator[Path]:
    """``path`` and what is being written for it: ``atomic_path``'s temporaries and staging
    folders beside it (``.<name>.…``), with the files in them."""
    candidates = [path] + (sorted(path.parent.glob(f".{path.name}.*")) if path.parent.is_dir() else [])
    for candidate in candidates:
        if candidate.is_file():
            yield candidate
        elif candidate.is_dir():
            yield from (inner for inner in candidate.rglob("*") if inner.is_file())


def probe_room(path: str | os.PathLike) -> int | None:
    """What a write error that names no errno (torch's writer says "unexpected pos", pyarrow its
    own words) most likely was: EFBIG where a file written for ``path`` has reached this
    process's size limit, ENOSPC where its filesystem has less than ``NEARLY_FULL`` bytes free;
    else None."""
    import resource

    path = Path(path)
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY and any(f.stat().st_size >= limit for f in _written_for(path)):
        return errno.EFBIG
    try:
        return errno.ENOSPC if shutil.disk_usage(_existing_folder(path)).free < NEARLY_FULL else None
    except OSError:
        return None


def _megabytes(size: int) -> str:
    """``size`` bytes as ``12.3 MB`` (or kB, GB: the unit that keeps it readable)."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:,.1f} {unit}"
    return f"{size} bytes"


def no_room_message(path: str | os.PathLike, code: int, needed: int | None = None) -> str:
    """One line: what stopped the write to ``path`` (errno ``code``), the space it needs where
    known, and what to do."""
    folder = _existing_folder(Path(path))
    need = f"; it needs about {_megabytes(needed)}" if needed else ""
    if code == errno.EFBIG:
        import resource

        limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        if limit != resource.RLIM_INFINITY:
            return (
                f"{path}: the file size limit of this process ({_megabytes(limit)}, `ulimit -f`) stopped the "
                f"write{need}; raise the limit (`ulimit -f unlimited`) or write less"
            )
        return f"{path}: larger than its filesystem allows{need}; write it to another filesystem"
    try:
        free = f", {_megabytes(shutil.disk_usage(folder).free)} free there"
    except OSError:
        free = ""
    quota = " (disk quota exceeded)" if code == errno.EDQUOT else ""
    return f"{path}: no space left on the device{quota}{need}{free}; free some space or write elsewhere"


@contextlib.contextmanager
def room_checked(path: str | os.PathLike, needed: int | Callable[[], int | None] | None = None) -> Iterator[None]:
    """A block whose writes to ``path`` (or files for it) end, where the disk is full or a size
    limit is reached, in one ``WriteError`` naming ``path`` and the space ``needed`` (bytes, or a
    function that estimates them when the error comes) instead of h5py's or the system's
    traceback (an error that names no errno counts where ``probe_room`` finds the disk full or
    a file at the limit); other errors pass unchanged. The caller still removes what it left
    (``atomic_path`` does). ``train``, ``score`` or any writer: ``with room_checked(out, needed=estimate): ...``."""
    try:
        yield
    except WriteError:
        raise
    except (OSError, RuntimeError) as error:
        code = no_room(error) or probe_room(path)
        if code is None:
            raise
        size = needed() if callable(needed) else needed
        raise WriteError(no_room_message(path, code, size)) from None


def _prefix(final: Path) -> str:
    return f".{final.name}."


@contextlib.contextmanager
def atomic_path(
    final: str | os.PathLike,
    verify: Callable[[Path], None] | None = None,
    needed: int | Callable[[], int | None] | None = None,
) -> Iterator[Path]:
    """Yields a temporary path beside ``final``; on success runs ``verify`` on it (if given) and
    moves it into place with ``os.replace``; on any error removes it. A reader never sees a
    partial file at ``final``. The temporary's name carries the writer's pid, so that one left by
    a killed writer can be told apart (``remove_stale_temporaries``). A full disk or a file size
    limit is one ``WriteError`` naming ``final`` and the space ``needed`` (``room_checked``)."""
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    # The final suffix stays last: writers such as OpenCV choose the format by it.
    fd, temporary = tempfile.mkstemp(
        prefix=f"{_prefix(final)}{os.getpid()}.", suffix=f".tmp{final.suffix}", dir=final.parent
    )
    os.close(fd)
    temporary = Path(temporary)
    try:
        with room_checked(final, needed):
            yield temporary
            if verify is not None:
                verify(temporary)
        # mkstemp makes the file private (0600); give it the mode a plain open() would have.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        os.replace(temporary, final)
    finally:
        temporary.unlink(missing_ok=True)


@contextlib.contextmanager
def exclusive_lock(path: str | os.PathLike, waiting: Callable[[], None] | None = None) -> Iterator[None]:
    """Holds an exclusive ``flock`` on ``path`` (created if need be, never removed: removing a
    lock file lets a third process lock a new file while a second holds the old one) for the
    block; a lock held by another process or thread makes it wait, calling ``waiting`` first.
    The lock ends with the block, or with the process however it ends."""
    import fcntl

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if waiting is not None:
                waiting()
            fcntl.flock(descriptor, fcntl.LOCK_EX)
        yield
    finally:
        os.close(descriptor)  # releases the lock


def write_json_atomic(
    path: str | os.PathLike, data: Any, *, indent: int | None = 2, sort_keys: bool = False, end: str = ""
) -> Path:
    """Writes ``json.dumps(data, indent=indent, sort_keys=sort_keys) + end`` to ``path`` through
    ``atomic_path``; returns the final path."""
    with atomic_path(path) as temporary:
        temporary.write_text(json.dumps(data, indent=indent, sort_keys=sort_keys) + end)
    return Path(path)


def file_sha256(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """The hex sha256 of a file's bytes, read ``chunk`` bytes at a time (datasets are gigabytes)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` is running (on this machine, in this PID namespace)."""
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):  # overflow: no pid is that large
        return False
    except PermissionError:
        return True
    return True


# What atomic_path names a temporary, ``.<final name>.<pid>.<mkstemp's letters>.tmp<suffix>``,
# and what a writer names after it (collection's shards, ``....tmp.shard0.tmp.h5``).
_TEMPORARY = re.compile(r"^\..+\.(\d+)\.[a-z0-9_]+\.tmp(\..*)?$")


def remove_stale_temporaries(final: str | os.PathLike) -> list[Path]:
    """Removes the temporaries that ``atomic_path`` writers no longer running left in ``final``'s
    folder, whatever final name they were for; returns them. A killed writer's temporaries are
    found by any later writer to that folder, not only by one to the same path."""
    folder = Path(final).parent
    removed = []
    if folder.is_dir():
        for candidate in folder.iterdir():
            match = _TEMPORARY.match(candidate.name)
            if match and candidate.is_file() and not process_alive(int(match[1])):
                candidate.unlink(missing_ok=True)
                removed.append(candidate)
    return sorted(removed)


def portable_path(path: str | os.PathLike) -> str:
    """``path`` as a file may record it without naming this machine's folders: relative to the
    working directory when it lies inside it, else just its name."""
    path = Path(path)
    if not path.is_absolute():
        return path.as_posix()
    try:
        return path.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return path.name


def portable_argument(argument: str) -> str:
    """A command-line argument with any absolute path in it (``/x/y`` or ``--out=/x/y``) made
    portable, for commands that records keep."""
    key, sep, value = argument.rpartition("=")
    if value.startswith("/"):
        return f"{key}{sep}{portable_path(value)}"
    return argument


def load_torch_state(path: str | os.PathLike, error: type[Exception]) -> dict:
    """A torch file of tensors and plain data, read with ``weights_only=True``: a file holding code
    (any pickle beyond tensors, numbers, strings, lists and dicts) is refused with ``error``."""
    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as problem:  # torch raises UnpicklingError, RuntimeError or EOFError
        raise error(f"{path}: refused or unreadable checkpoint ({str(problem).splitlines()[0]})") from None
