"""kpbench's file I/O: files that must appear whole or not at all (and the temporaries a killed
writer leaves behind), JSON written that way, locks between processes, file digests, portable
paths, torch state."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


def _prefix(final: Path) -> str:
    return f".{final.name}."


@contextlib.contextmanager
def atomic_path(final: str | os.PathLike, verify: Callable[[Path], None] | None = None) -> Iterator[Path]:
    """Yields a temporary path beside ``final``; on success runs ``verify`` on it (if given) and
    moves it into place with ``os.replace``; on any error removes it. A reader never sees a
    partial file at ``final``. The temporary's name carries the writer's pid, so that one left by
    a killed writer can be told apart (``remove_stale_temporaries``)."""
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    # The final suffix stays last: writers such as OpenCV choose the format by it.
    fd, temporary = tempfile.mkstemp(
        prefix=f"{_prefix(final)}{os.getpid()}.", suffix=f".tmp{final.suffix}", dir=final.parent
    )
    os.close(fd)
    temporary = Path(temporary)
    try:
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
