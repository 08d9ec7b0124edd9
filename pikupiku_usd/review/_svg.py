"""A shot's plot as SVG: the panels of :mod:`pikupiku_usd.plot` (blocked vs detailed), drawn as text.

The review page needs a plot for every shot of a batch; the matplotlib figure costs about a
second a shot (a detailed shot costs a few tenths), an SVG of the same curves a few
milliseconds. The panels, their order and their titles are the plot module's
(:func:`~pikupiku_usd.plot.choose_results`, :func:`~pikupiku_usd.plot.panel_title`,
:func:`~pikupiku_usd.plot.value_range`). Every text from a file (animation and channel names)
is escaped; the SVG holds no script and no link.
"""

from __future__ import annotations

import html
import math
from typing import Sequence

import numpy as np

from ..plot import panel_title, value_range
from ..results import ChannelResult

BLOCKED, DETAILED = "#888888", "#d1495b"
FONT = "font-family=\"sans-serif\""


def _points(times: np.ndarray, values: np.ndarray, x0: float, y0: float, w: float, h: float, bottom: float, top: float) -> str:
    t = np.asarray(times, dtype=np.float64)
    span = float(t[-1] - t[0]) if t.size > 1 else 1.0
    xs = x0 + (t - t[0]) / (span or 1.0) * w
    ys = y0 + h - (np.asarray(values, dtype=np.float64) - bottom) / (top - bottom) * h
    return " ".join(map("{:.1f},{:.1f}".format, xs, ys))


def plot_svg(
    results: Sequence[ChannelResult], *, columns: int = 3, panel: tuple[int, int] = (420, 150), titles: bool = True
) -> str:
    """An SVG document with one panel per result (in order), blocked grey and detailed red.

    With ``titles`` each panel has the plot module's title, the value scale and the time
    range, and the figure a legend; without, only the curves (a thumbnail).
    """
    n = len(results)
    columns = max(1, min(columns, n))
    rows = max(1, math.ceil(n / columns))
    pw, ph = panel
    head = 22 if titles else 0  # the legend's row
    title_h = 16 if titles else 2
    foot = 14 if titles else 2
    left = 28 if titles else 2
    width, height = columns * pw, head + rows * ph
    bottom, top = value_range(results) if n else (0.0, 1.0)
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}">',
        f'<rect width="{width}" height="{height}" fill="#ffffff"/>',
    ]
    if titles:
        out.append(
            f'<g {FONT} font-size="11"><line x1="{width - 170}" y1="11" x2="{width - 150}" y2="11" stroke="{BLOCKED}" stroke-width="2"/>'
            f'<text x="{width - 146}" y="15">blocked</text>'
            f'<line x1="{width - 90}" y1="11" x2="{width - 70}" y2="11" stroke="{DETAILED}" stroke-width="1.2"/>'
            f'<text x="{width - 66}" y="15">detailed</text></g>'
        )
    for i, r in enumerate(results):
        col, row = i % columns, i // columns
        x0 = col * pw + left
        y0 = head + row * ph + title_h
        w = pw - left - 8
        h = ph - title_h - foot
        out.append(f'<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="none" stroke="#cccccc" stroke-width="0.6"/>')
        if titles:
            for level in (0.0, 1.0):
                if bottom <= level <= top:
                    y = y0 + h - (level - bottom) / (top - bottom) * h
                    out.append(f'<line x1="{x0}" y1="{y:.1f}" x2="{x0 + w}" y2="{y:.1f}" stroke="#eeeeee" stroke-width="0.6"/>')
                    out.append(f'<text {FONT} font-size="9" x="{x0 - 4}" y="{y + 3:.1f}" text-anchor="end">{level:g}</text>')
            out.append(
                f'<text {FONT} font-size="10" x="{x0}" y="{y0 - 4}">{html.escape(panel_title(r))}</text>'
            )
            if r.times.size:
                out.append(f'<text {FONT} font-size="9" x="{x0}" y="{y0 + h + 11}">{float(r.times[0]):.2f} s</text>')
                out.append(
                    f'<text {FONT} font-size="9" x="{x0 + w}" y="{y0 + h + 11}" text-anchor="end">{float(r.times[-1]):.2f} s</text>'
                )
        if r.times.size:
            for values, colour, stroke in ((r.blocked, BLOCKED, 1.6), (r.detailed, DETAILED, 1.0)):
                out.append(
                    f'<polyline fill="none" stroke="{colour}" stroke-width="{stroke}" '
                    f'points="{_points(r.times, values, x0, y0, w, h, bottom, top)}"/>'
                )
    out.append("</svg>")
    return "\n".join(out) + "\n"
