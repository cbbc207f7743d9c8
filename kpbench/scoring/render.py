"""The leaderboard's outputs: ``README.md`` (a table per track, sorted by IQM, with intervals, and
the table of results claimed but not measured), ``index.html`` (one static page, no external
assets: sortable tables, the charts inlined as SVG) and ``plots/`` (interval estimates per metric
and per-task scores, PNG and SVG).
Everything is a function of the submissions: the same files give byte-identical outputs.

Text from submissions (method names, file names, the problems quoting them) is shown as plain
text everywhere: backslash-escaped in Markdown, HTML-escaped in the page, and drawn without
mathtext in the plots, so that no submission can add markup, a heading or a script."""

from __future__ import annotations

import html
import io
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from kpbench import software
from kpbench.fileio import atomic_path
from kpbench.scoring.board import Board, Entry, Rejected, Unmeasured
from kpbench.scoring.measurement import DEFAULT_PLAN
from kpbench.scoring.metrics import METRICS
from kpbench.scoring.schema import Track, is_track_slug

# Characters that would start Markdown markup (links, emphasis, code, HTML, math, table cells),
# and the ones that would end the line: Markdown's blocks are lines.
_MARKUP = re.compile(r"([\\`*_{}\[\]<>&|$~#!])")
_LINE_BREAKS = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def md_text(text: str) -> str:
    """``text`` as plain text in Markdown (GitHub's included), on one line and safe in a table cell."""
    return _MARKUP.sub(r"\\\1", _LINE_BREAKS.sub(" ", text))


def md_code(text: str) -> str:
    """``text`` as a Markdown code span (nothing inside is markup), on one line."""
    text = _LINE_BREAKS.sub(" ", text)
    fence = "`" * (max(map(len, re.findall("`+", text)), default=0) + 1)
    pad = " " if text.startswith("`") or text.endswith("`") else ""
    return f"{fence}{pad}{text}{pad}{fence}"


def _interval(value: tuple[float, float, float] | None) -> str:
    return "-" if value is None else f"{value[0]:.1f} [{value[1]:.1f}, {value[2]:.1f}]"


def _probability(value: tuple[float, float, float] | None) -> str:
    return "-" if value is None else f"{value[0]:.2f} [{value[1]:.2f}, {value[2]:.2f}]"


def _seeds(entry: Entry) -> str:
    return ", ".join(f"{task.rsplit('-v', 1)[0]} ({len(s)})" for task, s in sorted(entry.scores.items()))


def _claimed(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


COLUMNS = ["rank", "method", *METRICS, "P(> PPO joints)", "tasks (seeds)", "claimed mean", "simulator"]
UNMEASURED_COLUMNS = ["method", "task", "budget", "seeds", "claimed mean", "why not ranked"]
# What the legends say a score is.
MEASURED = (
    "Every ranked score is kpbench's own measurement of the seed's ONNX policy: "
    f"{DEFAULT_PLAN.first} to {DEFAULT_PLAN.most} episodes (more while the standard error of the mean is above "
    f"{DEFAULT_PLAN.target_se:g} return points) on evaluation seeds drawn from the OS's entropy when it was made "
    "and recorded with every return in measurements.json (`kpbench score --audit` repeats them). "
    'Claims (claimed mean) are shown, never ranked. A track named "vN, superseded" ranks results on an '
    "older version of its tasks, never beside the current version's."
)


REFERENCE_MARK = " (reference)"


def _rows(entries: list[Entry], text: Callable[[str], str] = str, mark: bool = False) -> list[list[str]]:
    """The table's cells, the submissions' own text in them passed through ``text`` (an escape);
    with ``mark``, the reference entries' methods end in ``REFERENCE_MARK``."""
    return [
        [
            str(rank),
            text(e.submission.method) + (REFERENCE_MARK if mark and e.submission.is_reference else ""),
            *(_interval(e.metrics[name]) for name in METRICS),
            _probability(e.improvement),
            _seeds(e),
            _claimed(e.claimed_mean),
            software.simulator_label({k: v if v is None else text(v) for k, v in e.submission.software.items()}),
        ]
        for rank, e in enumerate(entries, 1)
    ]


def _unmeasured_rows(unmeasured: list[Unmeasured], text: Callable[[str], str] = str) -> list[list[str]]:
    return [
        [text(u.submission.method), u.task, u.track.budget, str(u.seeds), _claimed(u.claimed_mean), text(u.reason)]
        for u in unmeasured
    ]


def _markdown_table(columns: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def _table(entries: list[Entry], mark: bool = False) -> list[str]:
    return _markdown_table(COLUMNS, _rows(entries, md_text, mark))


UNMEASURED_HEADING = "Claimed, not measured"
UNMEASURED_NOTE = "Results without measured policies: listed with their claims, ranked nowhere, compared with nothing."


def _unmeasured(board: Board) -> list[str]:
    if not board.unmeasured:
        return ["None."]
    return _markdown_table(UNMEASURED_COLUMNS, _unmeasured_rows(board.unmeasured, md_text))


def tables(board: Board, note: str = "") -> str:
    """``note`` (``preview_note``), then each track's heading and table, the reference entries
    marked, and the unmeasured results, as Markdown (what ``kpbench score FILE`` prints)."""
    lines = [note] if note else []
    for track, entries in board.tracks.items():
        lines += [f"## {track.name}", "", *_table(entries, mark=True), ""]
    if board.unmeasured:
        lines += [f"## {UNMEASURED_HEADING}", "", *_unmeasured(board), ""]
    return "\n".join(lines)


def preview_note(references: list[str], left_out: int) -> str:
    """What a preview (``kpbench score FILE``) is and where its reference entries come from:
    ``references``, the reference submissions the package's reference board holds (none: left
    out), ``left_out`` of their results not measured yet. Files that exist only in the
    repository are named by their full URL."""
    from kpbench.scoring.reference import repository_url
    from kpbench.version import __version__

    lines = [
        f"# kpbench score: a preview (kpbench {__version__})",
        "",
        f"Not the published board ({repository_url('leaderboard/README.md')}): the files given, scored beside ",
    ]
    if references:
        named = ", ".join(repository_url(f"leaderboard/submissions/{name}") for name in references)
        lines[-1] += (
            f"kpbench's reference entries (marked{REFERENCE_MARK}), the measured results of {named} as "
            f"kpbench {__version__} ships them (kpbench/scoring/reference_board.json, made from "
            f"{repository_url('leaderboard/references.json')} and the records in "
            f"{repository_url('leaderboard/measurements.json')})"
        )
        lines[-1] += f"; {left_out} reference result(s) not measured yet are left out." if left_out else "."
    else:
        lines[-1] += "no reference entries (--no-references): P(> PPO joints) is not computed."
    lines += [
        "",
        f"{MEASURED} A result without a measurement is listed under {UNMEASURED_HEADING!r}: "
        f"`kpbench score FILE --measure` measures its policies here. Submitting: "
        f"{repository_url('leaderboard/SUBMITTING.md')}.",
        "",
    ]
    return "\n".join(lines)


def markdown(board: Board, rejected: list[Rejected], warnings: list[str] = ()) -> str:
    """The board as the leaderboard's README.md."""
    lines = [
        "# kpbench leaderboard",
        "",
        "Generated by `kpbench score` from `submissions/` (do not edit by hand). Scores are normalized "
        "returns (return / 1000 x 100) per training seed; IQM, mean, median and optimality gap with 95% "
        "stratified-bootstrap intervals (rliable's protocol); P(> PPO joints): probability that a run "
        "beats the reference PPO on joints of the same robot (measured too). "
        f"{MEASURED} Submitting: see [SUBMITTING.md](SUBMITTING.md). Charts: [index.html](index.html), `plots/`.",
    ]
    for track, entries in board.tracks.items():
        lines += ["", f"## {track.name}", "", *_table(entries)]
        lines += ["", f"![{track.name}](plots/{track.slug}-intervals.png)"]
    lines += ["", f"## {UNMEASURED_HEADING}", "", UNMEASURED_NOTE, "", *_unmeasured(board)]
    lines += ["", "## Simulator versions", ""]
    lines.append(
        "Each entry's MuJoCo and dm_control, as its submission states them. Entries made with other "
        "versions than the reference entries':"
    )
    lines += [""] + ([f"- ⚠ {md_text(w)}" for w in warnings] or ["None."])
    lines += ["", "## Rejected submissions", ""]
    if not rejected:
        lines.append("None.")
    for r in rejected:
        lines.append(f"- {md_code(r.path.name)}:")
        lines += [f"  - {md_text(p)}" for p in r.problems]
    return "\n".join(lines) + "\n"


def _svg(figure) -> str:
    buffer = io.StringIO()
    figure.savefig(buffer, format="svg", metadata={"Date": None})
    text = buffer.getvalue()
    return text[text.index("<svg") :]


def _save(figure, path: Path) -> str:
    """Writes path.png and path.svg; returns the SVG text for inlining."""
    with atomic_path(path.with_suffix(".png")) as temporary:
        figure.savefig(temporary, dpi=110, metadata={"Software": None})
    svg = _svg(figure)
    with atomic_path(path.with_suffix(".svg")) as temporary:
        temporary.write_text(svg)
    return svg


# Stable element ids (identical files run to run); submissions' text drawn as it is, never as
# mathtext or TeX (a method named "$\alert{x}$" would stop the board, "$x^2$" become a formula).
PLOT_STYLE = {"svg.hashsalt": "kpbench", "text.parse_math": False, "text.usetex": False}


# Which way each interval plot's metric improves, and what its axis measures: the optimality gap
# is how far scores fall short of 100, so it is the one where lower is better.
METRIC_DIRECTION = {"IQM": "higher", "mean": "higher", "median": "higher", "optimality gap": "lower"}
METRIC_AXIS = {"optimality gap": "normalized points below 100"}


def plots(board: Board, folder: Path) -> dict[str, list[str]]:
    """Per track: interval estimates (a panel per metric) and per-task scores; returns SVGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with plt.rc_context(PLOT_STYLE):
        svgs = {track.slug: _track_plots(plt, track, entries, folder) for track, entries in board.tracks.items()}
    _remove_stale(folder, {f"{slug}-{name}" for slug in svgs for name in ("intervals", "tasks")})
    return svgs


def _remove_stale(folder: Path, current: set[str]) -> None:
    """Deletes the charts of tracks the board no longer has (a track renamed when its task version
    was superseded, say), so that plots/ shows this board alone: only files named as a track's
    chart (``is_track_slug``), every other file is left alone."""
    for path in folder.glob("*"):
        slug, _, kind = path.stem.rpartition("-")
        chart = path.suffix in (".png", ".svg") and kind in ("intervals", "tasks") and is_track_slug(slug)
        if chart and path.is_file() and not path.is_symlink() and path.stem not in current:
            path.unlink()


def _track_plots(plt, track: Track, entries: list[Entry], folder: Path) -> list[str]:
    svgs = []
    for name, figure in (
        ("intervals", interval_figure(plt, track, entries)),
        ("tasks", task_figure(plt, track, entries)),
    ):
        svgs.append(_save(figure, folder / f"{track.slug}-{name}"))
        plt.close(figure)
    return svgs


def interval_figure(plt, track: Track, entries: list[Entry]):
    """A panel per metric: each entry's 95% interval (bar) and point estimate (tick); every
    title says which way is better (the optimality gap is the one where lower is)."""
    names = [e.submission.method for e in entries][::-1]
    figure, axes = plt.subplots(1, len(METRICS), figsize=(3.2 * len(METRICS), 0.5 * len(entries) + 1.9))
    for axis, metric in zip(axes, METRICS):
        values = np.array([e.metrics[metric] for e in entries][::-1])
        axis.hlines(range(len(entries)), values[:, 1], values[:, 2], linewidth=6, alpha=0.5)
        axis.plot(values[:, 0], range(len(entries)), "k|", markersize=12)
        axis.set_title(f"{metric}\n({METRIC_DIRECTION[metric]} is better)")
        axis.set_yticks(range(len(entries)), names if axis is axes[0] else [""] * len(entries))
        axis.set_xlabel(METRIC_AXIS.get(metric, "normalized score"))
        axis.grid(axis="x", alpha=0.3)
    axes[0].set_ylabel("method")
    figure.suptitle(f"{track.name}: 95% stratified-bootstrap intervals (bar) and point estimates (tick)")
    figure.tight_layout()
    return figure


def task_figure(plt, track: Track, entries: list[Entry]):
    """Each entry's per-task mean (bar) and seeds (dots), its legend beside the axes, never over
    a bar or a dot."""
    tasks = sorted({t for e in entries for t in e.scores})
    figure, axis = plt.subplots(figsize=(1.8 * len(tasks) + 5, 3.4))
    width = 0.8 / len(entries)
    handles = []  # one bar per entry, passed to the legend: it would drop labels starting with "_"
    for i, entry in enumerate(entries):
        bars = []
        for j, task in enumerate(tasks):
            if task in entry.scores:
                scores = entry.scores[task]
                x = j + (i - (len(entries) - 1) / 2) * width
                bars.append(axis.bar(x, scores.mean(), width, color=f"C{i}", alpha=0.6))
                axis.plot(np.full(len(scores), x), scores, "k.", markersize=4)
        handles.append(bars[0])
    axis.set_xticks(range(len(tasks)), [t.rsplit("-v", 1)[0] for t in tasks])
    axis.set_xlabel("task")
    axis.set_ylabel("normalized score\n(higher is better)")
    axis.set_ylim(0, 100)
    axis.legend(
        handles,
        [e.submission.method for e in entries],
        fontsize=8,
        loc="upper left",
        bbox_to_anchor=(1.02, 1),
        title="bars: mean, dots: seeds",
        title_fontsize=8,
    )
    axis.set_title(f"{track.name}: per-task scores")
    figure.tight_layout()
    return figure


PAGE_STYLE = """body{font-family:system-ui,sans-serif;margin:2em;color:#222;max-width:1400px}
table{border-collapse:collapse;margin:1em 0}th,td{border:1px solid #ccc;padding:4px 8px;font-size:14px}
th{background:#eef;cursor:pointer}th:hover{background:#dde}td.num{text-align:right;font-variant-numeric:tabular-nums}
.charts svg{max-width:100%;height:auto}.rejected{color:#a00}"""
# Click a header to sort by it (numbers by their point estimate); click again to reverse.
PAGE_SCRIPT = """document.querySelectorAll('table.board').forEach(function(t){
 t.querySelectorAll('th').forEach(function(th,i){th.addEventListener('click',function(){
  var rows=Array.from(t.tBodies[0].rows),asc=th.dataset.asc!=='1';th.dataset.asc=asc?'1':'0';
  rows.sort(function(a,b){var x=a.cells[i].textContent,y=b.cells[i].textContent,
   fx=parseFloat(x),fy=parseFloat(y);var c=(isNaN(fx)||isNaN(fy))?x.localeCompare(y):fx-fy;return asc?c:-c;});
  rows.forEach(function(r){t.tBodies[0].appendChild(r);});});});});"""


def page(board: Board, rejected: list[Rejected], svgs: dict[str, list[str]], warnings: list[str] = ()) -> str:
    """The board as a self-contained HTML page with its plots inline."""
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>kpbench leaderboard</title>",
        f"<style>{PAGE_STYLE}</style></head><body><h1>kpbench leaderboard</h1>",
        "<p>Normalized return (return / 1000 x 100); 95% stratified-bootstrap intervals. "
        f"{html.escape(MEASURED.replace('`', ''))} Click a column header to sort.</p>",
    ]
    for track, entries in board.tracks.items():
        parts.append(f"<h2 id='{track.slug}'>{html.escape(track.name)}</h2><table class='board'><thead><tr>")
        parts += [f"<th>{html.escape(c)}</th>" for c in COLUMNS]
        parts.append("</tr></thead><tbody>")
        for row in _rows(entries):
            cells = [
                f"<td class='num'>{html.escape(v)}</td>"
                if i == 0 or 2 <= i < 2 + len(METRICS) + 1
                else f"<td>{html.escape(v)}</td>"
                for i, v in enumerate(row)
            ]
            parts.append("<tr>" + "".join(cells) + "</tr>")
        parts.append("</tbody></table><div class='charts'>" + "".join(svgs.get(track.slug, [])) + "</div>")
    parts.append(f"<h2>{UNMEASURED_HEADING}</h2><p>{html.escape(UNMEASURED_NOTE)}</p>")
    if board.unmeasured:
        parts.append("<table><thead><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in UNMEASURED_COLUMNS))
        parts.append("</tr></thead><tbody>")
        for row in _unmeasured_rows(board.unmeasured):
            parts.append("<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in row) + "</tr>")
        parts.append("</tbody></table>")
    else:
        parts.append("<p>None.</p>")
    parts.append("<h2>Simulator versions</h2><p>Entries made with other MuJoCo or dm_control versions than the ")
    parts.append("reference entries':</p>")
    parts.append(
        "<ul>" + "".join(f"<li>⚠ {html.escape(w)}</li>" for w in warnings) + "</ul>" if warnings else "<p>None.</p>"
    )
    parts.append("<h2>Rejected submissions</h2>")
    if not rejected:
        parts.append("<p>None.</p>")
    for r in rejected:
        items = "".join(f"<li>{html.escape(p)}</li>" for p in r.problems)
        parts.append(f"<p class='rejected'>{html.escape(r.path.name)}</p><ul>{items}</ul>")
    parts.append(f"<script>{PAGE_SCRIPT}</script></body></html>\n")
    return "".join(parts)


def write(board: Board, rejected: list[Rejected], out: Path, warnings: list[str] = ()) -> list[Path]:
    """Writes README.md, index.html and the plots into ``out``; returns the paths written."""
    svgs = plots(board, out / "plots")
    written = []
    pages = (("README.md", markdown(board, rejected, warnings)), ("index.html", page(board, rejected, svgs, warnings)))
    for name, text in pages:
        with atomic_path(out / name) as temporary:
            temporary.write_text(text, encoding="utf-8")
        written.append(out / name)
    return written
