import re
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from kpbench.cli import main

from .conftest import submission

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _chromium(*args, timeout=120):
    command = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (scripts/setup.sh installs it as root)")
def test_the_page_opens_in_headless_chromium_and_its_screenshot_shows_the_table(write, reference, tmp_path):
    reference("a.json", submission("Alpha"))
    write("b.json", submission("Beta", {"cheetah-joints-v0": [900.0, 910, 920], "walker-joints-v0": [1.0, 2, 3]}))
    assert main(["score", "--reps", "200", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]) == 0
    page = (tmp_path / "index.html").resolve().as_uri()
    html = (tmp_path / "index.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", html) and "<link" not in html  # no external assets
    dom = _chromium("--dump-dom", page).stdout
    assert '<table class="board">' in dom and "Alpha" in dom and "Beta" in dom
    shot = tmp_path / "screenshot.png"
    _chromium(f"--screenshot={shot}", "--window-size=1400,900", page)
    image = cv2.imread(str(shot))
    assert image is not None and image.shape[:2] == (900, 1400)
    # the table's borders (#ccc) draw long horizontal lines: header, two rows, bottom, per track
    border = (np.abs(image.astype(int) - 204).max(axis=2) <= 8).sum(axis=1) > 400
    lines = np.count_nonzero(border[1:] & ~border[:-1])
    assert lines >= 4, f"{lines} table lines in {shot}"
    header = (image[:, :, 0].astype(int) - image[:, :, 2] > 10).any(axis=1)  # the header's blue-grey fill
    assert header.any()
