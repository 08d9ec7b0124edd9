"""A shot's figures for the review page, and the targets (the README's) they are held to.

:func:`shot_figures` takes the figures of a detailed shot from its quality summary (the
report's ``quality`` and ``twins_summary`` blocks); :data:`TARGETS` says, once, where each
figure should lie. A metric the quality summary does not have (``periodicity`` before it is
measured) gives no figure, and the page shows no column for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

from ..results import RunSummary


@dataclass(frozen=True)
class Target:
    """Where a figure should lie: ``ok(value)``, in words ``text``; ``badness(value)``: larger is worse."""

    text: str
    ok: Callable[[float], bool]
    badness: Callable[[float], float]


def _at_most(limit: float) -> Target:
    return Target(f"at most {limit:g}", lambda v: v <= limit, lambda v: v)


#: figure name -> its target (the README's table "Targets" says the same)
TARGETS: Mapping[str, Target] = {
    "trace_mean": _at_most(0.065),
    "trace_worst": _at_most(0.15),
    # frozen hold frames against the take's own at those levels (a ratio)
    "frozen_ratio": _at_most(1.5),
    "jerk": Target("from 0.8 to 1.25", lambda v: 0.8 <= v <= 1.25, lambda v: abs(math.log(max(v, 1e-9)))),
    "loops_mean": _at_most(0.5),
    "loops_worst": _at_most(0.7),
    "twins": Target("at least 0.8", lambda v: v >= 0.8, lambda v: -v),
}


def _metric(summary: RunSummary, name: str, part: str):
    if summary.quality is None or name not in summary.quality.metrics:
        return None
    return getattr(summary.quality.metrics[name], part)


def shot_figures(summary: RunSummary) -> tuple[dict[str, float | None], dict[str, str | None]]:
    """The figures of a detailed shot, by name, and the channel each worst one is of.

    ``trace_mean`` / ``trace_worst``: RMS distance to the blocking over its range, mean and worst
    over the detailed channels; ``frozen`` / ``frozen_reference``: mean fraction of frozen hold
    frames, the output's and the take's, and ``frozen_ratio`` the one over the other; ``jerk``: hold
    jerk over the take's, median; ``loops_mean`` / ``loops_worst``: periodicity, when measured;
    ``twins`` / ``twins_reference``: the twins' step correlation, the detail's and the take's.
    """
    frozen = _metric(summary, "frozen_hold_fraction", "mean")
    frozen_reference = _metric(summary, "reference_frozen_fraction", "mean")
    ratio = None
    if frozen is not None and frozen_reference is not None:
        ratio = frozen / frozen_reference if frozen_reference > 0 else (0.0 if frozen == 0 else math.inf)
    twins = summary.twins_summary
    figures = {
        "trace_mean": _metric(summary, "trace_rms_over_range", "mean"),
        "trace_worst": _metric(summary, "trace_rms_over_range", "worst"),
        "frozen": frozen,
        "frozen_reference": frozen_reference,
        "frozen_ratio": ratio,
        "jerk": _metric(summary, "hold_jerk_ratio", "median"),
        "loops_mean": _metric(summary, "periodicity", "mean"),
        "loops_worst": _metric(summary, "periodicity", "worst"),
        "twins": twins.step_correlation if twins is not None else None,
        "twins_reference": twins.reference_correlation if twins is not None else None,
    }
    channels = {
        "trace_worst": _metric(summary, "trace_rms_over_range", "worst_channel"),
        "loops_worst": _metric(summary, "periodicity", "worst_channel"),
    }
    return figures, channels


def outside(figures: Mapping[str, float | None]) -> list[str]:
    """The names of the figures outside their targets, in :data:`TARGETS`' order."""
    return [name for name, target in TARGETS.items() if figures.get(name) is not None and not target.ok(figures[name])]
