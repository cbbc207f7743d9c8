"""``kpbench data publish --out DIR``: a folder ready for any static host.

The folder holds each dataset file, its dataset card (``NAME.md``, Markdown with Hugging Face-style
YAML front matter: what it is, where its frames come from, the policies' sha256, returns per
episode, sizes and digests), ``SHA256SUMS`` (``sha256sum -c`` checks an upload) and
``catalogue.json``: the entries to paste into kpbench's catalogue, each with its URL under
``--url-base`` once the folder is served there. Every file is verified before it is copied, and
the folder appears only once complete.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from kpbench.datasets import episodes as episodes_module
from kpbench.datasets import schema
from kpbench.errors import InvalidArgumentError
from kpbench.fileio import file_sha256, room_checked


def _size_category(steps: int) -> str:
    for bound, label in ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K"), (1_000_000, "100K<n<1M")):
        if steps < bound:
            return label
    return "1M<n<10M"


def _returns(path: Path) -> dict[str, dict[str, Any]]:
    """Per source with actions: each episode's return and their summary."""
    out = {}
    for name, returns in episodes_module.returns_by_source(path).items():
        values = np.array(returns)
        out[name] = {
            "episodes": len(values),
            "mean": round(float(values.mean()), 2),
            "std": round(float(values.std()), 2),
            "min": round(float(values.min()), 2),
            "max": round(float(values.max()), 2),
            "per_episode": [round(float(v), 2) for v in values],
        }
    return out


def card(path: str | os.PathLike, entry: dict[str, Any]) -> str:
    """The dataset card of a verified file and its catalogue ``entry`` (``datasets.publish``)."""
    path = Path(path)
    with schema.open_checked(path) as file:
        info = schema.read_attributes(file)
    returns = _returns(path)
    steps = info["frames"] - info["episodes"]
    front = [
        "---",
        f"pretty_name: {entry['name']}",
        "license: apache-2.0",  # as kpbench itself (LICENSE), and dm_control and MuJoCo
        "task_categories:\n- reinforcement-learning\n- robotics",
        "tags:\n- kpbench\n- dm_control\n- mujoco\n- keypoints\n- offline-rl",
        f"size_categories:\n- {_size_category(steps)}",
        "---",
    ]
    lines = [
        f"# {entry['name']}",
        "",
        entry.get("description", ""),
        "",
        "| | |",
        "| --- | --- |",
        f"| task | `{info['task_id']}` (background `{info['background']}`) |",
        f"| frames | {info['frames']:,} in {info['episodes']} episodes ({steps:,} steps) |",
        f"| test split | episodes {', '.join(map(str, info['test_episodes']))} (the rest: train) |",
        f"| file | `{entry['name']}.h5`, {entry['size']:,} bytes |",
        f"| sha256 | `{entry['sha256']}` |",
        f"| state_sha256 | `{entry['state_sha256']}` (keypoints, states, actions, splits: equal on any machine) |",
        f"| schema | kpbench dataset schema {info['schema_version']}, kpbench {info['kpbench_version']} |",
        f"| collected by | `{info['command'].replace('FILE.h5', entry['name'] + '.h5')}` |",
        "",
        "## Sources",
        "",
        "| source | policy sha256 |",
        "| --- | --- |",
    ]
    policies = entry.get("policies", {})
    for source in info["sources"]:
        path_part = source.removeprefix("policy:").rpartition("@")[0] if source.startswith("policy:") else ""
        digest = policies.get(path_part, "unknown (file not at hand)" if path_part else "")
        lines.append(f"| `{source}` | {f'`{digest}`' if digest else '-'} |")
    if returns:
        lines += [
            "",
            "## Returns",
            "",
            "| source | episodes | mean | std | min | max |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for source, r in returns.items():
            lines.append(f"| `{source}` | {r['episodes']} | {r['mean']} | {r['std']} | {r['min']} | {r['max']} |")
        for source, r in returns.items():
            lines += ["", f"Per episode (`{source}`): {', '.join(map(str, r['per_episode']))}"]
    lines += [
        "",
        "## Use",
        "",
        "```",
        f"kpbench data get {entry['name']}",
        f"kpbench data export {entry['name']} --minari kpbench/{entry['name']}  # a Minari dataset",
        "```",
        "```python",
        "from kpbench import datasets",
        "",
        f'episodes = datasets.load("{entry["name"]}", kind="episodes")  # whole episodes',
        f'frames = datasets.load("{entry["name"]}", split="train")  # frames, for detector training',
        "```",
        "",
        "Software it was collected with: " + ", ".join(f"{k} {v}" for k, v in sorted(info.get("software", {}).items())),
        "",
    ]
    return "\n".join(front + lines)


def publish_folder(
    paths: Sequence[str | os.PathLike], out: str | os.PathLike, url_base: str | None = None
) -> list[dict[str, Any]]:
    """Writes the folder ``out`` (which must not exist, or be empty) for ``paths``; returns the
    catalogue entries. Each file is verified in full first."""

    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InvalidArgumentError(f"{out} exists and is not an empty folder: publish into a new one")
    if url_base is not None and not url_base.startswith(("https://", "http://", "file://")):
        raise InvalidArgumentError(f"--url-base {url_base!r} is not an http(s):// or file:// URL")
    names = [Path(p).stem for p in paths]
    if len(set(names)) != len(names):
        raise InvalidArgumentError(f"two files share a name: {names}")
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    needed = sum(Path(p).stat().st_size for p in paths if Path(p).is_file())  # and cards, sums: a few kB
    try:
        with room_checked(out, needed):
            entries = _stage(paths, staging, url_base)
        os.chmod(staging, 0o755)
        if out.exists():
            out.rmdir()
        os.replace(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return entries


def _stage(paths: Sequence[str | os.PathLike], staging: Path, url_base: str | None) -> list[dict[str, Any]]:
    """Writes the folder's files into ``staging``; returns the catalogue entries."""
    from kpbench import datasets

    entries, sums = [], []
    for path in map(Path, paths):
        urls = (f"{url_base.rstrip('/')}/{path.name}",) if url_base else ()
        entry = datasets.publish(path, urls)  # verifies it
        shutil.copyfile(path, staging / path.name)
        if file_sha256(staging / path.name) != entry["sha256"]:
            raise OSError(f"{path}: the copy differs from the file")
        (staging / f"{path.stem}.md").write_text(card(path, entry))
        sums.append(f"{entry['sha256']}  {path.name}")
        entries.append(entry)
    (staging / "SHA256SUMS").write_text("\n".join(sums) + "\n")
    (staging / "catalogue.json").write_text(json.dumps({"datasets": entries}, indent=2) + "\n")
    return entries
