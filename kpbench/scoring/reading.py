"""Reading one submission file within limits, so that no file can stop or stall the board: at most
``MAX_FILE_BYTES``, a regular UTF-8 file, JSON nested at most ``MAX_DEPTH`` deep, numbers finite
and below ``MAX_MAGNITUDE`` (integers of at most ``MAX_DIGITS`` digits), no key twice in one
object. Every way a file breaks these is one ``UnreadableSubmission`` whose message names it."""

from __future__ import annotations

import json
import math
import os
import re
import stat
from pathlib import Path
from typing import Any

from kpbench.errors import KpbenchError

MAX_FILE_BYTES = 1_000_000  # the reference submission, curves and all, is 21 kB
MAX_DEPTH = 16  # the format itself nests 7 deep (results.<id>.seeds[i].curve[j][k])
MAX_DIGITS = 18  # every int64 seed fits; Python refuses to parse ints above 4,300 digits
MAX_MAGNITUDE = 1e18

# A string (to its closing quote, or to the end of an unterminated one: never backtracks over
# the rest of the file) or a bracket; the depth is counted over brackets outside strings.
_TOKEN = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*(?:"|\\?\Z)|[\[\]{}]', re.DOTALL)


class UnreadableSubmission(KpbenchError, ValueError):
    """A submission file that cannot be read as the leaderboard's JSON; the message says why."""


def read_bytes(path: Path) -> bytes:
    """The file's bytes; refuses anything but a regular file of at most ``MAX_FILE_BYTES``, and a
    symlink (its target would be read from wherever it points, and the board's list of rejected
    files would tell whether some path outside the folder exists)."""
    try:
        # lstat first: opening a FIFO or a device would block or never end
        mode = os.lstat(path).st_mode
        if stat.S_ISLNK(mode):
            raise UnreadableSubmission("a symlink; submit the file itself")
        if not stat.S_ISREG(mode):
            raise UnreadableSubmission("not a regular file; submit a plain JSON file")
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        with open(descriptor, "rb") as handle:
            raw = handle.read(MAX_FILE_BYTES + 1)
    except OSError as error:
        raise UnreadableSubmission(f"cannot be read ({error.strerror or error})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise UnreadableSubmission(
            f"over {MAX_FILE_BYTES:,} bytes; shorten the text fields or drop the curves to stay within it"
        )
    return raw


def _depth_within(text: str, limit: int) -> bool:
    depth = 0
    for token in _TOKEN.finditer(text):
        bracket = token.group()
        if bracket in "[{":
            depth += 1
            if depth > limit:
                return False
        elif bracket in "]}":
            depth -= 1
    return True


def _integer(literal: str) -> int:
    if len(literal.lstrip("-")) > MAX_DIGITS:
        raise UnreadableSubmission(
            f"an integer of {len(literal.lstrip('-')):,} digits ({literal[:12]}...); "
            f"numbers may have at most {MAX_DIGITS} digits"
        )
    return int(literal)


def _number(literal: str) -> float:
    value = float(literal)
    if not math.isfinite(value) or abs(value) >= MAX_MAGNITUDE:
        raise UnreadableSubmission(
            f"the number {literal[:24]} is too large; numbers must be finite and below {MAX_MAGNITUDE:.0e}"
        )
    return value


def _constant(name: str) -> float:
    raise UnreadableSubmission(f"{name} is not a JSON number; give a finite number")


def _object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    seen: set[str] = set()
    for key, _ in pairs:
        if key in seen:
            shown = key if len(key) <= 40 else key[:40] + "..."
            # json.loads would keep the last one silently: which one the submitter meant is unknown
            raise UnreadableSubmission(f"key {shown!r} appears twice in one object; give each key once")
        seen.add(key)
    return dict(pairs)


def parse(raw: bytes) -> Any:
    """The JSON value of ``raw``, within the limits of this module."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise UnreadableSubmission(f"not UTF-8 ({error.reason} at byte {error.start}); save it as UTF-8") from None
    if not _depth_within(text, MAX_DEPTH):
        raise UnreadableSubmission(f"nested more than {MAX_DEPTH} levels deep; the format needs 7")
    try:
        return json.loads(
            text, parse_int=_integer, parse_float=_number, parse_constant=_constant, object_pairs_hook=_object
        )
    except UnreadableSubmission:
        raise
    except ValueError as error:
        raise UnreadableSubmission(f"not readable JSON ({error})") from None


def read(path: str | os.PathLike) -> tuple[Any, bytes]:
    """The JSON value of the submission at ``path`` and its bytes (for the sha256)."""
    raw = read_bytes(Path(path))
    return parse(raw), raw
