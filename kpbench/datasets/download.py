"""Downloads that can only ever leave a complete, verified file at the final path.

The bytes go to ``<final>.part`` beside the final path; an interrupted transfer resumes from
there (HTTP Range; an offset into file:// sources); only once size and sha256 match does
``os.replace`` put the file in place. D4RL and Minari write straight to the final path and trust
whatever is there, so a truncated download later opens as a corrupt HDF5.
"""

from __future__ import annotations

import http.client
import os
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

from tqdm import tqdm

from kpbench.datasets.schema import DatasetError
from kpbench.fileio import file_sha256

RETRIES = 3
BACKOFF_SECONDS = 0.5
TIMEOUT_SECONDS = 30
BLOCK = 1 << 16


class ChecksumError(DatasetError):
    """A complete download whose sha256 is not the expected one."""


class _Restart(Exception):
    """The server ignored or refused the range: start the file over."""


def _partial(final: Path) -> Path:
    return final.with_name(final.name + ".part")


def _transfer(url: str, partial: Path, size: int, bar: tqdm) -> None:
    """Appends the rest of ``url`` to ``partial``."""
    have = partial.stat().st_size if partial.exists() else 0
    if have > size:
        raise _Restart()
    bar.reset(total=size)
    bar.update(have)
    if have == size:
        return
    scheme = urllib.parse.urlparse(url).scheme
    if scheme == "file":
        source = Path(urllib.request.url2pathname(urllib.parse.urlparse(url).path))
        with open(source, "rb") as reader, open(partial, "ab") as writer:
            reader.seek(have)
            while block := reader.read(BLOCK):
                writer.write(block)
                bar.update(len(block))
        return
    request = urllib.request.Request(url, headers={"Range": f"bytes={have}-"} if have else {})
    try:
        response = urllib.request.urlopen(request, timeout=TIMEOUT_SECONDS)
    except urllib.error.HTTPError as error:
        if error.code == 416:  # the range starts at or past the end: what we have is suspect
            raise _Restart() from None
        raise
    with response:
        if have and response.status != 206:
            raise _Restart()  # the server sent the whole file: start again from zero
        with open(partial, "ab") as writer:
            while block := response.read(BLOCK):
                writer.write(block)
                bar.update(len(block))


def fetch(urls: list[str], final: str | os.PathLike, sha256: str, size: int, progress: bool = True) -> Path:
    """Downloads the first URL that answers into ``final``, verified; raises DatasetError naming
    every URL tried and why it failed."""
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    partial = _partial(final)
    failures = []
    if not urls:
        raise DatasetError(
            f"could not download {final.name} (the catalogue lists no URL and KPBENCH_DATA_URL is unset)"
        )
    # delay: attempts that fail at once (404, refused) print no bar
    with tqdm(total=size, unit="B", unit_scale=True, desc=final.name, disable=not progress, delay=1.0) as bar:
        for url in urls:
            for attempt in range(RETRIES):
                try:
                    _transfer(url, partial, size, bar)
                    have = partial.stat().st_size
                    if have < size:
                        raise ConnectionError(f"transfer ended at byte {have} of {size}")  # resume next try
                    if have != size or file_sha256(partial) != sha256:
                        partial.unlink()
                        raise ChecksumError(f"{url}: sha256 or size mismatch (expected {sha256[:12]}…, {size} bytes)")
                    os.replace(partial, final)
                    return final
                except _Restart:
                    partial.unlink(missing_ok=True)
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
    raise DatasetError(f"could not download {final.name} ({'; '.join(failures) or 'every transfer was cut'})")
