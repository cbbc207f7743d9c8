import html
import re
import shutil
import subprocess

import cv2
import numpy as np
import pytest
from matplotlib.font_manager import findfont, get_font

from kpbench.cli import main
from kpbench.scoring import board, measurement, render
from kpbench.scoring.render import COLUMNS

from .conftest import load, submission

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _chromium(*args, timeout=120):
    command = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (scripts/setup.sh installs it as root)")
def test_the_page_opens_in_headless_chromium_and_its_screenshot_shows_the_table(measured, tmp_path):
    measured("a.json", submission("Alpha"), is_reference=True)
    measured("b.json", submission("Beta", {"cheetah-joints-v0": [900.0, 910, 920], "walker-joints-v0": [1.0, 2, 3]}))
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


INJECTION = "<script>alert(1)</script> | *b* [l](https://e.org) `c` $y$"


def test_submission_text_is_plain_text_in_the_readme_and_the_page(measured, write, tmp_path):
    measured("a.json", submission(INJECTION))
    write("b<img src=x onerror=alert(1)>.json", submission("B", {"<b>x</b>": [1.0, 2, 3]}))
    assert main(["score", "--reps", "20", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]) == 2
    readme = (tmp_path / "README.md").read_text()
    assert "<script>" not in readme and "<b>" not in readme
    (name,) = [line for line in readme.splitlines() if re.search(r"(?<!\\)<img", line)]
    assert name == "- `b<img src=x onerror=alert(1)>.json`:"  # a code span: nothing in it is markup
    (row,) = [line for line in readme.splitlines() if "alert(1)" in line and line.startswith("| 1 |")]
    assert len(re.split(r"(?<!\\)\|", row)) == len(COLUMNS) + 2  # the method's pipe is no cell border
    assert render.md_text(INJECTION) in row
    page = (tmp_path / "index.html").read_text()
    assert page.count("<script>") == 1 and "<img" not in page and "<b>" not in page  # the page's own script
    assert html.escape(INJECTION) in page


def test_a_line_break_in_submission_text_never_starts_a_markdown_block(tmp_path):
    sneaky = "M\n## owned\r\n- item\u2028# more"
    records = measurement.Records({}, {})
    scored = board.score([board.Submission(tmp_path / "m.json", submission(sneaky), "0" * 64)], records, reps=20)
    rejected = [board.Rejected(tmp_path / f"{sneaky}.json", [f"{sneaky}: problem"])]
    text = render.markdown(scored, rejected, [f"{sneaky}: warning"])
    assert not [line for line in text.splitlines() if "owned" in line and not line.startswith(("|", "- ", "  - "))]
    # the method in the unmeasured table's two rows, the file's name, its problem, the warning
    assert text.count("owned") == 5 and "`M ## owned  - item # more.json`" in text


def test_method_names_are_drawn_as_plain_text_in_the_plots(measured, tmp_path):
    measured("a.json", submission(r"$\alert{x}$"))  # not mathtext: it would stop the board
    measured("b.json", submission("$x^2$"))
    measured("c.json", submission("_hidden"))  # matplotlib's legend leaves out labels starting with "_"
    assert main(["score", "--reps", "20", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]) == 0
    intervals = (tmp_path / "plots" / "joints-black-1M-intervals.svg").read_text()
    tasks = (tmp_path / "plots" / "joints-black-1M-tasks.svg").read_text()
    assert "<!-- $\\alert{x}$ -->" in intervals and "<!-- $x^2$ -->" in intervals
    dollar = get_font(findfont("DejaVu Sans")).get_char_index(ord("$"))  # glyph ids: its index, or before
    ids = (f'id="DejaVuSans-{dollar:x}"', f'id="DejaVuSans-{ord("$"):x}"')  # matplotlib 3.8 its code point
    assert any(i in intervals for i in ids)  # "$" drawn as a glyph, not read as math
    assert all(f"<!-- {name} -->" in tasks for name in (r"$\alert{x}$", "$x^2$", "_hidden"))


def test_every_interval_panel_says_which_way_is_better_and_the_legend_covers_no_bar(measured, tmp_path):
    import matplotlib.pyplot as plt

    first = measured("a.json", submission("first method"), is_reference=True)
    second = measured("b.json", submission("second method"))
    accepted, _ = load(first, second)
    scored = board.score(accepted, measurement.load(tmp_path), reps=20)
    track, entries = next(iter(scored.tracks.items()))
    figure = render.interval_figure(plt, track, entries)
    titles = {axis.get_title() for axis in figure.axes}
    assert "optimality gap\n(lower is better)" in titles and "IQM\n(higher is better)" in titles
    assert all(axis.get_xlabel() for axis in figure.axes) and figure.axes[0].get_ylabel() == "method"
    plt.close(figure)
    figure = render.task_figure(plt, track, entries)
    figure.canvas.draw()
    (axis,) = figure.axes
    legend = axis.get_legend().get_window_extent()
    assert not legend.overlaps(axis.get_window_extent()) and axis.get_xlabel() == "task"
    plt.close(figure)
