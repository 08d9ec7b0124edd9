"""Figures of blocked vs detailed curves (the paper's Figure 4), headless (Agg)."""

from __future__ import annotations

import math
import re
import os
from typing import Sequence

from ._atomic import atomic_output
from .errors import OutputError
from .model import short_name
from .results import ChannelResult

#: inches per panel; with the DPI below a 3-column figure is 1800 px wide
PANEL_SIZE = (5.0, 2.4)
DPI = 120


def choose_results(
    results: Sequence[ChannelResult], *, channels: Sequence[str] | None = None, max_panels: int = 12
) -> list[ChannelResult]:
    """The results to plot: the named channels (in that order), else the most changed first."""
    if channels:
        known = {r.channel for r in results}
        unknown = [c for c in channels if c not in known]
        if unknown:
            raise OutputError(
                f"--plot-channels: {', '.join(unknown)} not among the detailed channels; "
                f"choose from {', '.join(sorted(known))}"
            )
        chosen = [r for c in channels for r in results if r.channel == c]
    else:
        chosen = sorted(results, key=lambda r: (-r.change, r.animation, r.channel))
    return chosen[:max_panels]


def panel_title(result: ChannelResult) -> str:
    """Panel title: animation, channel, AU and the options, on one line above the curves."""
    # A USD animation is named by its prim path (last component: "happy"); a glTF one
    # "/animations/0(Key|Take 001)/nodes/2(Head)": the last name in parentheses, so that
    # two nodes one animation drives get titles of their own.
    names = re.findall(r"\(([^()]*)\)", result.animation)
    anim = names[-1] if names else short_name(result.animation)
    o = result.options
    extra = (f"  k={o.k}" if o.k != 1 else "") + (f"  strength={result.strength:g}" if result.strength != 1 else "")
    return f"{anim}: {result.channel} ({result.action_unit or 'by name'})   {o.mode}  N={o.window}  α={o.alpha:g}{extra}"


def value_range(results: Sequence[ChannelResult]) -> tuple[float, float]:
    """The panels' shared value scale: 0..1, widened to the lowest and highest value plotted."""
    top = max(1.0, max(float(max(r.blocked.max(), r.detailed.max())) for r in results))
    bottom = min(0.0, min(float(min(r.blocked.min(), r.detailed.min())) for r in results))
    return bottom, top


def figure_for(results: Sequence[ChannelResult], *, columns: int = 3):
    """A matplotlib Figure with one panel per result (shared value scale 0..1+)."""
    # A bare Figure (no pyplot) saves through Agg by itself, so there is no need to
    # switch the process-wide backend under a host application (a notebook, a DCC).
    from matplotlib.figure import Figure

    n = len(results)
    if n == 0:
        raise OutputError("--plot: no detailed channel to plot")
    columns = max(1, min(columns, n))
    rows = math.ceil(n / columns)
    fig = Figure(figsize=(PANEL_SIZE[0] * columns, PANEL_SIZE[1] * rows + 0.6), dpi=DPI, layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False, sharey=True)
    bottom, top = value_range(results)
    for ax, result in zip(axes.flat, results):
        ax.plot(result.times, result.blocked, color="#888888", linewidth=1.6, label="blocked")
        ax.plot(result.times, result.detailed, color="#d1495b", linewidth=1.0, label="detailed")
        ax.set_title(panel_title(result), fontsize=9, loc="left")
        ax.set_ylim(bottom - 0.02, top + 0.02)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("weight", fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper right", ncols=2, fontsize=8, frameon=False)
    return fig


def plot_results(
    results: Sequence[ChannelResult],
    path: str | os.PathLike,
    *,
    channels: Sequence[str] | None = None,
    max_panels: int = 12,
):
    """Write a PNG with a panel per chosen channel; returns the Figure.

    Parameters
    ----------
    results : sequence of ChannelResult
        From :class:`pikupiku_usd.pipeline.RunSummary`.
    path : path-like
        The ``.png`` to write (atomically).
    channels : sequence of str, optional
        Channels to show, in order; default: the most changed first.
    max_panels : int
        At most this many panels.
    """
    fig = figure_for(choose_results(results, channels=channels, max_panels=max_panels))
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png")
    return fig
