"""Downloads that can only ever leave a complete, verified file at the final path.

The bytes go to ``<final>.part`` beside the final path; an interrupted transfer resumes from
there (HTTP Range; an offset into file:// sources); only once size and sha256 match does
``os.replace`` put the file in place. D4RL and Minari write straight to the final path and trust
whatever is there, so a truncated download later opens as a corrupt HDF5. No transfer writes
more than the catalogue's size, and none hangs: one that stays below ``MIN_RATE`` or runs past
``DEADLINE_SECONDS`` stops, keeping its ``.part`` for the next try to resume.
"""

from __future__ import annotations

import http.client
import os
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from kpbench.datasets.schema import DatasetError
from kpbench.fileio import file_sha256

RETRIES = 3
BACKOFF_SECONDS = 0.5
TIMEOUT_SECONDS = 30  # the longest a read may wait for a byte
BLOCK = 1 << 16
MIN_RATE = 20_000  # bytes/s over each RATE_WINDOW_SECONDS: slower, and the transfer stops
RATE_WINDOW_SECONDS = 60.0
DEADLINE_SECONDS = 3600.0  # one fetch, every URL and retry included
SCHEMES = ("http", "https", "file")


class ChecksumError(DatasetError):
    """A complete download whose sha256 or size is not the expected one."""


class _Restart(Exception):
    """The server ignored or refused the range: start the file over."""


class _Stalled(Exception):
    """A transfer below the minimum rate or past the deadline: keep the .part and stop."""


def supported(url: str) -> bool:
    """Whether ``url`` is one that ``fetch`` can download: http(s):// or file://."""
    return urllib.parse.urlparse(url).scheme in SCHEMES


def _partial(final: Path) -> Path:
    return final.with_name(final.name + ".part")


class _Pace:
    """The limits of one fetch: ``seconds`` for all of it, and at least ``min_rate`` bytes/s over
    each ``window`` seconds of a transfer; ``update`` raises _Stalled past either."""

    def __init__(self, seconds: float, min_rate: float, window: float) -> None:
        self.seconds, self.min_rate, self.window = seconds, min_rate, window
        self.deadline = time.monotonic() + seconds
        self.restart()

    def restart(self) -> None:
        """Starts the rate window of a new transfer."""
        self.start, self.bytes = time.monotonic(), 0

    def late(self) -> str | None:
        """Why the transfer must not go on, where it is past the deadline."""
        return f"past the {self.seconds:g} s deadline" if time.monotonic() > self.deadline else None

    def timeout(self) -> float:
        """How long one read may wait: TIMEOUT_SECONDS, or less near the deadline."""
        return max(0.1, min(TIMEOUT_SECONDS, self.deadline - time.monotonic()))

    def update(self, received: int) -> None:
        now = time.monotonic()
        if late := self.late():
            raise _Stalled(late)
        self.bytes += received
        if now - self.start >= self.window:
            if self.bytes < self.min_rate * (now - self.start):
                raise _Stalled(f"below {self.min_rate / 1000:g} kB/s for {now - self.start:.0f} s")
            self.start, self.bytes = now, 0


def _copy(read: Callable[[int], bytes], partial: Path, wanted: int, bar: tqdm, pace: _Pace) -> None:
    """Appends what ``read`` gives to ``partial``, ``wanted`` bytes at the most."""
    with open(partial, "ab") as writer:
        while wanted > 0 and (block := read(min(BLOCK, wanted))):
            writer.write(block)
            wanted -= len(block)
            bar.update(len(block))
            pace.update(len(block))


def _transfer(url: str, partial: Path, size: int, bar: tqdm, pace: _Pace) -> None:
    """Appends the rest of ``url`` to ``partial``, up to ``size`` bytes in all."""
    have = partial.stat().st_size if partial.exists() else 0
    if have > size:
        raise _Restart()
    bar.reset(total=size)
    bar.update(have)
    if have == size:
        return
    if urllib.parse.urlparse(url).scheme == "file":
        source = Path(urllib.request.url2pathname(urllib.parse.urlparse(url).path))
        if source.stat().st_size != size:
            raise ChecksumError(f"{url}: {source.stat().st_size} bytes, not the catalogue's {size}")
        with open(source, "rb") as reader:
            reader.seek(have)
            _copy(reader.read, partial, size - have, bar, pace)
        return
    request = urllib.request.Request(url, headers={"Range": f"bytes={have}-"} if have else {})
    try:
        response = urllib.request.urlopen(request, timeout=pace.timeout())
    except urllib.error.HTTPError as error:
        if error.code == 416:  # the range starts at or past the end: what we have is suspect
            raise _Restart() from None
        raise
    with response:
        if have and response.status != 206:
            raise _Restart()  # the server sent the whole file: start again from zero
        if response.length is not None and response.length != size - have:
            raise ChecksumError(f"{url}: serves {have + response.length} bytes, not the catalogue's {size}")
        # read1: whatever has arrived, so that a trickle still passes the pace checks
        _copy(response.read1, partial, size - have, bar, pace)


def fetch(
    urls: list[str],
    final: str | os.PathLike,
    sha256: str,
    size: int,
    progress: bool = True,
    deadline_seconds: float | None = None,
    min_rate: float | None = None,
) -> Path:
    """Downloads the first URL that answers into ``final``, verified; returns ``final``. Stops a
    transfer below ``min_rate`` bytes/s (default ``MIN_RATE``) and the whole fetch past
    ``deadline_seconds`` (default ``DEADLINE_SECONDS``), keeping what came in ``<final>.part``.
    Raises DatasetError naming every URL tried and why it failed."""
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    partial = _partial(final)
    failures = []
    if not urls:
        raise DatasetError(
            f"could not download {final.name} (the catalogue lists no URL and KPBENCH_DATA_URL is unset)"
        )
    pace = _Pace(
        DEADLINE_SECONDS if deadline_seconds is None else deadline_seconds,
        MIN_RATE if min_rate is None else min_rate,
        RATE_WINDOW_SECONDS,
    )
    # delay: attempts that fail at once (404, refused) print no bar
    with tqdm(total=size, unit="B", unit_scale=True, desc=final.name, disable=not progress, delay=1.0) as bar:
        for url in urls:
            if pace.late():
                break  # said once, for the URL it stopped
            if not supported(url):
                failures.append(f"{url}: not an http(s):// or file:// URL")
                continue
            for attempt in range(RETRIES):
                if late := pace.late():
                    failures.append(f"{url}: {late}")
                    break
                try:
                    pace.restart()
                    _transfer(url, partial, size, bar, pace)
                    have = partial.stat().st_size
                    if have < size:
                        raise ConnectionError(f"transfer ended at byte {have} of {size}")  # resume next try
                    if file_sha256(partial) != sha256:
                        partial.unlink()
                        raise ChecksumError(f"{url}: sha256 mismatch (expected {sha256[:12]}…, {size} bytes)")
                    os.replace(partial, final)
                    return final
                except _Restart:
                    partial.unlink(missing_ok=True)
                except _Stalled as error:
                    failures.append(f"{url}: {error}")
                    break  # the next URL may be faster
                except urllib.error.HTTPError as error:
                    failures.append(f"{url}: HTTP {error.code} {error.reason}")
                    if error.code < 500:
                        break  # not there: a retry will not help
                except ChecksumError as error:
                    failures.append(str(error))
                    break
                except (urllib.error.URLError, OSError, http.client.HTTPException) as error:
                    reason = getattr(error, "reason", error)
                    if attempt == RETRIES - 1:
                        failures.append(f"{url}: {reason}")
                time.sleep(BACKOFF_SECONDS * 2**attempt)
    kept = partial.stat().st_size if partial.exists() else 0
    resume = f"; {kept} of {size} bytes are kept in {partial}: the same command resumes" if kept else ""
    raise DatasetError(f"could not download {final.name} ({'; '.join(failures) or 'every transfer was cut'}){resume}")
