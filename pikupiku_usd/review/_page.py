"""The review page's HTML: one table row per shot, its columns sortable by a small inline script.

Everything that comes from files (paths, channel and animation names, error text) goes through
:func:`html.escape`; the page names no resource outside its folder (no fonts, no scripts, no
style sheets), and its Content-Security-Policy lets only its own inline script and style run,
and only images from its folder load, so an unescaped name could not run a script either.
"""

from __future__ import annotations

import base64
import hashlib
import html
import math
from dataclasses import dataclass
from typing import Callable, Sequence

from .. import __version__
from ._figures import TARGETS, outside
from .entry import DONE, FAILED, SKIPPED, ShotReview

#: the thumbnail's size on the page (the SVG's own, so it is drawn 1:1)
THUMB_SIZE = (360, 56)
PREVIEW_WIDTH = 160

STYLE = """
body { font-family: sans-serif; margin: 1.2em; color: #222; }
h1 { font-size: 1.3em; margin: 0 0 0.3em 0; }
p.summary { margin: 0.2em 0 0.8em 0; }
table { border-collapse: collapse; font-size: 0.85em; }
th, td { border-bottom: 1px solid #ddd; padding: 0.3em 0.5em; text-align: left; vertical-align: top; }
th button { font: inherit; font-weight: bold; background: none; border: none; padding: 0; cursor: pointer; text-decoration: underline dotted; }
th[aria-sort=descending] button::after { content: " \\25BC"; }
th[aria-sort=ascending] button::after { content: " \\25B2"; }
td.num { text-align: right; white-space: nowrap; }
td.out, td.mark { background: #fde2e4; }
tr.failed td.status, td.error { color: #a4161a; }
td.error { font-family: monospace; white-space: pre-wrap; }
.small { display: block; color: #666; font-size: 0.85em; }
td ul { margin: 0; padding-left: 1.1em; }
img { border: 1px solid #ccc; }
dl.targets { font-size: 0.85em; color: #444; }
dl.targets dt { display: inline; font-weight: bold; }
dl.targets dd { display: inline; margin: 0 1em 0 0.3em; }
""".strip()

SCRIPT = """
(function () {
  var table = document.getElementById("shots");
  var body = table.tBodies[0];
  var current = null, descending = true;
  function order(a, b) {
    return Number(a.getAttribute("data-sort-row")) - Number(b.getAttribute("data-sort-row"));
  }
  Array.prototype.forEach.call(table.querySelectorAll("th button[data-key]"), function (button) {
    button.addEventListener("click", function () {
      var key = button.getAttribute("data-key");
      var text = button.getAttribute("data-type") === "text";
      descending = key === current ? !descending : button.getAttribute("data-first") !== "ascending";
      current = key;
      var rows = Array.prototype.slice.call(body.rows);
      rows.sort(function (a, b) {
        var x = a.getAttribute("data-sort-" + key), y = b.getAttribute("data-sort-" + key);
        if (x === null || y === null) {
          return x === y ? order(a, b) : (x === null ? 1 : -1);
        }
        var c = text ? x.localeCompare(y) : Number(x) - Number(y);
        return (descending ? -c : c) || order(a, b);
      });
      rows.forEach(function (row) { body.appendChild(row); });
      Array.prototype.forEach.call(table.querySelectorAll("th"), function (th) { th.removeAttribute("aria-sort"); });
      button.parentNode.setAttribute("aria-sort", descending ? "descending" : "ascending");
    });
  });
})();
""".strip()


def image_names(index: int, count: int, entry: ShotReview) -> tuple[str, str, list[str]]:
    """The file names of a row's images, numbered by row: the plot, the thumbnail, each preview."""
    stem = f"{index:0{max(3, len(str(count)))}d}"
    return f"{stem}-plot.svg", f"{stem}-thumb.svg", [f"{stem}-{label}.gif" for label, _ in entry.previews]


def _hash(text: str) -> str:
    return "sha256-" + base64.b64encode(hashlib.sha256(text.encode("utf-8")).digest()).decode("ascii")


#: only the page's own script and style run; images only from its folder; nothing else loads
POLICY = f"default-src 'none'; img-src 'self'; style-src '{_hash(STYLE)}'; script-src '{_hash(SCRIPT)}'"

e = html.escape


def _number(value: float) -> str:
    """A sort key as the script reads it (``Number(...)``): finite, so infinity sorts as the largest."""
    return f"{value:.6g}" if math.isfinite(value) else ("1e308" if value > 0 else "-1e308")


def _percent(value: float) -> str:
    return f"{value:.0%}"


@dataclass(frozen=True)
class Column:
    """A column of figures: its title, the targets it shows, its cell's text and its sort key (larger is worse)."""

    key: str
    title: str
    targets: tuple[str, ...]
    cell: Callable[[ShotReview], str | None]  # the cell's HTML (escaped), None without the figure
    sort: Callable[[ShotReview], float | None]


def _figure(name: str) -> Callable[[ShotReview], float | None]:
    def sort(entry: ShotReview) -> float | None:
        value = entry.figures.get(name)
        return None if value is None else TARGETS[name].badness(value)

    return sort


def _with(main: str, small: str | None) -> str:
    return main + (f'<span class="small">{small}</span>' if small else "")


def _trace_worst(entry: ShotReview) -> str | None:
    value = entry.figures.get("trace_worst")
    return None if value is None else _with(f"{value:.3f}", e(entry.channels.get("trace_worst") or ""))


def _frozen(entry: ShotReview) -> str | None:
    value, take = entry.figures.get("frozen"), entry.figures.get("frozen_reference")
    if value is None:
        return None
    return _with(_percent(value), f"take {_percent(take)}" if take is not None else None)


def _loops(entry: ShotReview) -> str | None:
    mean, worst = entry.figures.get("loops_mean"), entry.figures.get("loops_worst")
    if mean is None and worst is None:
        return None
    text = " / ".join("–" if v is None else f"{v:.2f}" for v in (mean, worst))
    return _with(text, e(entry.channels.get("loops_worst") or ""))


def _twins(entry: ShotReview) -> str | None:
    value, take = entry.figures.get("twins"), entry.figures.get("twins_reference")
    return None if value is None else _with(f"{value:.2f}", f"take {take:.2f}" if take is not None else None)


def _single(name: str, fmt: Callable[[float], str]) -> Callable[[ShotReview], str | None]:
    def cell(entry: ShotReview) -> str | None:
        value = entry.figures.get(name)
        return None if value is None else fmt(value)

    return cell


def _loops_sort(entry: ShotReview) -> float | None:
    worst = entry.figures.get("loops_worst")
    return None if worst is None else TARGETS["loops_worst"].badness(worst)


#: the figure columns, in the page's order
FIGURES: tuple[Column, ...] = (
    Column("tracemean", "trace mean", ("trace_mean",), _single("trace_mean", lambda v: f"{v:.3f}"), _figure("trace_mean")),
    Column("traceworst", "trace worst", ("trace_worst",), _trace_worst, _figure("trace_worst")),
    Column("frozen", "frozen holds", ("frozen_ratio",), _frozen, _figure("frozen_ratio")),
    Column("jerk", "hold jerk", ("jerk",), _single("jerk", lambda v: f"{v:.2f}×"), _figure("jerk")),
    Column("loops", "loops (mean / worst)", ("loops_mean", "loops_worst"), _loops, _loops_sort),
    Column("twins", "twins", ("twins",), _twins, _figure("twins")),
)
#: what each target's figure is called on the page
FIGURE_WORDS = {
    "trace_mean": "trace mean (RMS distance to the blocking over its range)",
    "trace_worst": "trace worst",
    "frozen_ratio": "frozen hold frames over the take's",
    "jerk": "hold jerk over the take's (median)",
    "loops_mean": "loops mean (periodicity)",
    "loops_worst": "loops worst",
    "twins": "twins' step correlation",
}
STATUS_ORDER = {FAILED: 2, SKIPPED: 1, DONE: 0}


def _columns(entries: Sequence[ShotReview]) -> list[Column]:
    """The figure columns the entries have: loops only once periodicity is measured."""
    detailed = [x for x in entries if x.figures is not None]
    return [c for c in FIGURES if c.key != "loops" or any(c.cell(x) is not None for x in detailed)]


def _channels_cell(entry: ShotReview) -> str:
    items = [f"<li>{e(reason)}: {e(', '.join(names))}</li>" for reason, names in entry.left]
    if entry.filled:
        items.append(f"<li>filled from the built-in take: {e(', '.join(entry.filled))}</li>")
    count = sum(len(names) for _, names in entry.left)
    head = f"{count} left as blocked" + (f", {len(entry.filled)} from the built-in take" if entry.filled else "")
    return head + (f"<ul>{''.join(items)}</ul>" if items else "")


def _row(index: int, entry: ShotReview, columns: Sequence[Column], files: "Files", count: int) -> str:
    plot, thumbnail, gifs = image_names(index, count, entry)
    keys = {"row": str(index), "shot": entry.input.casefold(), "status": str(STATUS_ORDER.get(entry.status, 0))}
    cells = [
        f'<td class="num">{index}</td>',
        f'<td class="shot">{e(entry.input)}<span class="small">→ {e(entry.output)}</span></td>',
        f'<td class="status">{e(entry.status)}</td>',
    ]
    span = len(columns) + 3 + (1 if files.previews else 0)
    if entry.status == FAILED:
        cells.append(f'<td class="error" colspan="{span}">{e(entry.error or "")}</td>')
    elif entry.status != DONE or entry.figures is None:
        cells.append(
            f'<td class="note" colspan="{span}">up to date: not detailed again by this run '
            "(its figures are in the review of the run that wrote it)</td>"
        )
    else:
        out = outside(entry.figures)
        keys["outside"] = str(len(out))
        cells.append(
            f'<td class="num mark">{len(out)} outside<span class="small">{e(", ".join(FIGURE_WORDS[n].split(" (")[0] for n in out))}</span></td>'
            if out else '<td class="num">within</td>'
        )
        for column in columns:
            html_text = column.cell(entry)
            sort = column.sort(entry)
            if sort is not None:
                keys[column.key] = _number(sort)
            bad = [n for n in column.targets if n in out]
            title = "; ".join(f"{FIGURE_WORDS[n]}: {TARGETS[n].text}" for n in column.targets)
            cls = "num out" if bad else "num"
            cells.append(f'<td class="{cls}" title="{e(title)}">{html_text if html_text is not None else "–"}</td>')
        keys["channels"] = _number(sum(len(n) for _, n in entry.left) + len(entry.filled) / 1000)
        cells.append(f"<td>{_channels_cell(entry)}</td>")
        if entry.plot is not None:
            alt = e(f"plot of {entry.input}")
            cells.append(
                f'<td><a href="{plot}"><img src="{thumbnail}" width="{THUMB_SIZE[0]}" '
                f'height="{THUMB_SIZE[1]}" alt="{alt}"></a></td>'
            )
        else:
            cells.append("<td>–</td>")
        if files.previews:
            shown = [
                f'<a href="{gif}"><img src="{gif}" width="{PREVIEW_WIDTH}" alt="{e(f"preview of {label}")}"></a>'
                for gif, (label, _) in zip(gifs, entry.previews)
            ]
            cells.append(f"<td>{''.join(shown) or '–'}</td>")
    attributes = " ".join(f'data-sort-{k}="{e(v)}"' for k, v in keys.items())
    return f'<tr class="{e(entry.status)}" {attributes}>' + "".join(cells) + "</tr>"


@dataclass(frozen=True)
class Files:
    """Which images the page has."""

    previews: bool


def _header(columns: Sequence[Column], files: Files) -> str:
    def button(key: str, title: str, *, text: bool = False, first: str = "descending") -> str:
        extra = (' data-type="text"' if text else "") + (f' data-first="{first}"' if first != "descending" else "")
        return f'<th><button type="button" data-key="{key}"{extra}>{e(title)}</button></th>'

    cells = [
        button("row", "#", first="ascending"),
        button("shot", "shot", text=True, first="ascending"),
        button("status", "status"),
        button("outside", "targets"),
        *[button(c.key, c.title) for c in columns],
        button("channels", "channels left as blocked"),
        "<th>plot</th>",
    ]
    if files.previews:
        cells.append("<th>preview</th>")
    return "<tr>" + "".join(cells) + "</tr>"


def page(entries: Sequence[ShotReview], *, previews: bool) -> str:
    """The page for ``entries`` (in the batch's order); its images are named ``NNN-plot.svg`` and so on."""
    columns = _columns(entries)
    files = Files(previews=previews)
    counts = {s: sum(1 for x in entries if x.status == s) for s in (DONE, FAILED, SKIPPED)}
    flagged = sum(1 for x in entries if x.status == DONE and x.figures is not None and outside(x.figures))
    shown = [n for c in columns for n in c.targets]
    targets = "".join(f"<dt>{e(FIGURE_WORDS[n])}</dt><dd>{e(TARGETS[n].text)}</dd>" for n in shown)
    rows = "\n".join(_row(i, x, columns, files, len(entries)) for i, x in enumerate(entries, start=1))
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="{e(POLICY)}">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>pikupiku-usd review: {len(entries)} shot(s)</title>
<style>{STYLE}</style>
</head>
<body>
<h1>pikupiku-usd review</h1>
<p class="summary">{len(entries)} shot(s): {counts[DONE]} done, {counts[FAILED]} failed, {counts[SKIPPED]} skipped; {flagged} outside the targets. Click a column's title to sort by it (the worst first; again to reverse). A plot opens at full size when clicked.</p>
<dl class="targets">{targets}</dl>
<table id="shots">
<thead>{_header(columns, files)}</thead>
<tbody>
{rows}
</tbody>
</table>
<p class="small">Written by pikupiku-usd {e(__version__)}.</p>
<script>{SCRIPT}</script>
</body>
</html>
"""
