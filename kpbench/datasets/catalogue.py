"""The catalogue of standard datasets (``catalogue.json``, shipped in the package) and the cache.

Each entry names the exact collection that makes the dataset, the URLs it may be downloaded
from, and the file's sha256, size and frame count as built on the reference machine. Frames
depend on the GL driver, so a dataset regenerated elsewhere may differ in its frames (and so in
its file sha256) but never in ``state_sha256``: keypoints, states, actions and splits.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from pathlib import Path

from kpbench.datasets import sources
from kpbench.datasets.collection import Plan
from kpbench.datasets.schema import DatasetError
from kpbench.fileio import file_sha256, write_json_atomic

CATALOGUE = Path(__file__).with_name("catalogue.json")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
# A dataset's name becomes a file name in the cache and the last part of a mirror's URL: letters,
# digits, '.', '_' and '-', never a separator, never '..' (``../../x`` would leave the cache).
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")  # fullmatch: "$" would let "abc\n" through


def check_name(name: object) -> str:
    """``name`` where it is a safe dataset name; else DatasetError saying what one is."""
    if not isinstance(name, str) or not _NAME.fullmatch(name) or ".." in name:
        raise DatasetError(
            f"{str(name)[:80]!r} is not a dataset name: use letters, digits, '.', '_' and '-' (at most 128, "
            "starting with a letter or digit, no '..')"
        )
    return name


@dataclasses.dataclass(frozen=True)
class Entry:
    name: str
    description: str
    plan: Plan
    urls: tuple[str, ...]
    sha256: str
    state_sha256: str
    size: int
    frames: int
    policies: tuple[tuple[str, str], ...] = ()  # (policy path, sha256) of each policy source
    mean_return: float | None = None  # over the episodes of its random and policy sources

    def policy_files(self) -> dict[str, Path]:
        """Policy path -> the file a local collection reads it from: the policy shipped with
        kpbench that has the sha256 this entry records (whatever the working folder), else the
        path itself where it holds that policy. Raises ``DatasetError`` where it holds another
        (a collection with another policy would make another dataset) or neither is at hand.
        Policy sources the entry records no sha256 for are read from their path."""
        found = {}
        for path, sha256 in self.policies:
            shipped = sources.shipped_policy(sha256)
            if shipped is not None:
                found[path] = shipped
            elif not Path(path).is_file():
                raise DatasetError(
                    f"{self.name}: policy {path} (sha256 {sha256[:12]}…) is not shipped with this kpbench "
                    "and not at hand; collect from a clone of the repository that made this catalogue"
                )
            elif (actual := file_sha256(path)) != sha256:
                raise DatasetError(
                    f"{self.name}: policy {path} is not the one it was collected with (sha256 "
                    f"{actual[:12]}… vs {sha256[:12]}…); restore it from the repository"
                )
            else:
                found[path] = Path(path)
        return found

    def check_policies(self) -> None:
        """Raises ``DatasetError`` where a policy source cannot be had as the file the dataset was
        made with (``policy_files``); returns nothing."""
        self.policy_files()

    @property
    def collect_command(self) -> str:
        """The command that collects this entry on any machine."""
        return self.plan.command.replace("FILE.h5", f"{self.name}.h5")


def cache_dir() -> Path:
    """``$KPBENCH_HOME`` (default ``~/.cache/kpbench``) / datasets."""
    return Path(os.environ.get("KPBENCH_HOME") or Path.home() / ".cache" / "kpbench") / "datasets"


def cache_path(name: str) -> Path:
    """Where the cache keeps dataset ``name``: always a file directly in ``cache_dir()``, since a
    name that is not a dataset name (a separator, ``..``) is a DatasetError. Everything ``get``
    writes or removes is this path or a sibling named after it."""
    return cache_dir() / f"{check_name(name)}.h5"


def lock_path(path: Path) -> Path:
    """The lock file beside cached ``path`` that one ``get`` of it holds at a time."""
    return path.with_name(f".{path.name}.lock")


def _marker(path: Path) -> Path:
    return path.with_name(f".{path.name}.verified")


def _stamp(path: Path, entry: Entry) -> dict[str, int | str]:
    """What a verification of ``path`` against ``entry`` holds for: the file as it was (any write,
    rename or copy changes its ctime or inode) and the digests it matched."""
    status = path.stat()
    return {
        "size": status.st_size,
        "mtime_ns": status.st_mtime_ns,
        "ctime_ns": status.st_ctime_ns,
        "inode": status.st_ino,
        "sha256": entry.sha256,
        "state_sha256": entry.state_sha256,
    }


def is_verified(path: Path, entry: Entry) -> bool:
    """Whether ``path`` was verified against ``entry`` (``mark_verified``) and has not changed since."""
    try:
        return json.loads(_marker(path).read_text()) == _stamp(path, entry)
    except (OSError, ValueError):
        return False


def mark_verified(path: Path, entry: Entry) -> None:
    """Records beside ``path`` that it matches ``entry`` as it is now; returns nothing."""
    write_json_atomic(_marker(path), _stamp(path, entry))


def forget_verified(path: Path) -> None:
    """Removes ``path``'s verification record, if any; returns nothing."""
    _marker(path).unlink(missing_ok=True)


def _field(raw: dict, key: str, kind: type, where: str):
    if key not in raw:
        raise DatasetError(f"{where}: missing field {key!r}")
    value = raw[key]
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise DatasetError(f"{where}: field {key!r} must be {kind.__name__}, got {type(value).__name__}")
    return value


def _entry(raw: object, where: str) -> Entry:
    if not isinstance(raw, dict):
        raise DatasetError(f"{where}: an entry must be an object")
    name = _field(raw, "name", str, where)
    try:
        check_name(name)
    except DatasetError as error:
        raise DatasetError(f"{where}: field 'name': {error}") from None
    where = f"{where} ({name})"
    collect = _field(raw, "collect", dict, where)
    try:
        plan = Plan(
            task_id=_field(collect, "task", str, where),
            frames=_field(collect, "frames", int, where),
            sources=tuple(_field(collect, "sources", list, where)),
            seed=_field(collect, "seed", int, where),
            episode_steps=_field(collect, "episode_steps", int, where),
            shards=_field(collect, "shards", int, where),
        )
    except (ValueError, TypeError) as error:
        raise DatasetError(f"{where}: bad collect section ({error})") from None
    urls = _field(raw, "urls", list, where)
    if not all(isinstance(u, str) and re.match(r"^(https?|file)://", u) for u in urls):
        raise DatasetError(f"{where}: field 'urls' must list http(s):// or file:// URLs")
    digests = [_field(raw, key, str, where) for key in ("sha256", "state_sha256")]
    if not all(_SHA256.match(d) for d in digests):
        raise DatasetError(f"{where}: sha256 and state_sha256 must be 64 lowercase hex digits")
    size, frames = _field(raw, "size", int, where), _field(raw, "frames", int, where)
    if frames != plan.frames or size <= 0:
        raise DatasetError(f"{where}: 'frames' must equal collect.frames and 'size' be positive")
    policies = raw.get("policies", {})
    if not isinstance(policies, dict) or not all(
        isinstance(k, str) and isinstance(v, str) and _SHA256.match(v) for k, v in policies.items()
    ):
        raise DatasetError(f"{where}: field 'policies' must map policy paths to sha256 digests")
    returns = raw.get("returns")
    mean_return = returns.get("mean") if isinstance(returns, dict) else None
    if returns is not None and not isinstance(mean_return, (int, float)):
        raise DatasetError(f"{where}: field 'returns' must be an object with a number 'mean'")
    return Entry(
        name,
        str(raw.get("description", "")),
        plan,
        tuple(urls),
        *digests,
        size,
        frames,
        tuple(policies.items()),
        None if mean_return is None else float(mean_return),
    )


def load(path: str | os.PathLike | None = None) -> dict[str, Entry]:
    """The catalogue at ``path`` (default: the one shipped with kpbench), checked field by field."""
    path = Path(path or os.environ.get("KPBENCH_CATALOGUE") or CATALOGUE)
    try:
        raw = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise DatasetError(f"{path}: unreadable catalogue ({error})") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("datasets"), list):
        raise DatasetError(f"{path}: a catalogue is an object with a 'datasets' list")
    entries = [_entry(item, f"{path}: datasets[{i}]") for i, item in enumerate(raw["datasets"])]
    names = [e.name for e in entries]
    if len(set(names)) != len(names):
        raise DatasetError(f"{path}: dataset names repeat")
    return {e.name: e for e in entries}


def lookup(name: str, catalogue: dict[str, Entry]) -> Entry:
    """The entry ``name`` of ``catalogue``; an unknown name raises ``DatasetError`` naming the
    closest, one that is no dataset name says what one is."""
    check_name(name)
    if name not in catalogue:
        import difflib

        close = difflib.get_close_matches(name, catalogue, n=3)
        hint = f"did you mean {', '.join(map(repr, close))}?" if close else "run `kpbench data list`"
        raise DatasetError(f"unknown dataset {name!r}: {hint}")
    return catalogue[name]
