"""Metrics aggregated over channels, for the report and the closing summary."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from ._measures import MIN_HOLD_RUN
from .channel import ChannelQuality, json_safe

# ---------------------------------------------------------------------------
# Many channels


@dataclass(frozen=True)
class MetricSummary:
    """One metric over the channels where it is defined (``periodicity``: over the hold runs).

    ``worst`` is the largest value (the smallest for the hold jerk ratio, where less
    motion than the reference is worse), ``worst_channel`` its channel (the first on a
    tie); all None when no channel defines the metric.
    """

    count: int
    mean: float | None
    median: float | None
    worst: float | None
    worst_channel: str | None


#: Metrics of :class:`ChannelQuality` that :class:`QualitySummary` aggregates.
SUMMARIZED = (
    "trace_rms_over_range",
    "trace_max",
    "frozen_hold_fraction",
    "reference_frozen_fraction",
    "hold_jerk_ratio",
    "start_jump",
    "end_jump",
    "reference_coverage",
    "range_scale",
    "realism_ks",
    "realism_floor",
)
#: Summarized over the hold runs of every channel (``ChannelQuality.periodicity_runs``), not over channels.
PER_RUN = "periodicity"
#: Metrics whose worst value is the smallest.
_LOWER_IS_WORSE = ("hold_jerk_ratio", "reference_coverage")


def _summary(name: str, named: Sequence[tuple[str, float | None]]) -> MetricSummary:
    defined = [(ch, float(v)) for ch, v in named if v is not None]
    if not defined:
        return MetricSummary(0, None, None, None, None)
    values = np.array([v for _, v in defined])
    i = int(np.argmin(values) if name in _LOWER_IS_WORSE else np.argmax(values))
    return MetricSummary(len(defined), float(values.mean()), float(np.median(values)), float(values[i]), defined[i][0])


@dataclass(frozen=True)
class QualitySummary:
    """Metrics aggregated over channels (:func:`summarize`): one :class:`MetricSummary` each."""

    channels: int
    metrics: dict[str, MetricSummary]

    def __getitem__(self, name: str) -> MetricSummary:
        return self.metrics[name]

    def as_dict(self) -> dict:
        """JSON-safe: ``{"channels": n, "metrics": {name: {count, mean, median, worst, worst_channel}}}``."""
        return {
            "channels": self.channels,
            "metrics": {
                name: {k: json_safe(v) if k != "worst_channel" else v for k, v in asdict(m).items()}
                for name, m in self.metrics.items()
            },
        }

    def text(self) -> str:
        """One line: how alive the holds are against the reference, and the least alive channel."""
        frozen = self["frozen_hold_fraction"]
        if frozen.count == 0:
            return "Holds: no hold frames in the blocked curves (nothing held still above 0.05)."
        ref = self["reference_frozen_fraction"]
        ref_text = f" (reference {ref.mean:.0%})" if ref.mean is not None else ""
        jerk = self["hold_jerk_ratio"]
        loops = self[PER_RUN]
        loops_text = (
            f"loops: mean {loops.mean:.2f}, worst {loops.worst:.2f} ({loops.worst_channel})"
            if loops.count
            else f"loops: no moving hold of {MIN_HOLD_RUN} frames or more"
        )
        jerk_text = (
            f"hold jerk {jerk.median:.2f}x the reference's (median)"
            if jerk.median is not None
            else "hold jerk not comparable (too little reference at the hold levels)"
        )
        return (
            f"Holds: {frozen.mean:.0%} of hold frames frozen{ref_text}; {jerk_text}; "
            f"least alive: {frozen.worst_channel} ({frozen.worst:.0%} frozen); {loops_text}"
        )


def summarize(qualities: Sequence[tuple[str, ChannelQuality]]) -> QualitySummary:
    """Aggregate channels given as ``(name, ChannelQuality)`` pairs.

    Each metric of :data:`SUMMARIZED` gets the mean, the median and the worst over the
    channels where it is defined (a channel without hold frames does not count towards
    the frozen fraction), with the worst channel's name. ``periodicity`` is taken over the
    hold runs of all channels that have one (count: runs), its worst the largest, with the
    channel of that run.
    """
    qualities = list(qualities)
    metrics = {
        name: _summary(name, [(ch, getattr(q, name)) for ch, q in qualities]) for name in SUMMARIZED
    }
    metrics[PER_RUN] = _summary(PER_RUN, [(ch, run.periodicity) for ch, q in qualities for run in q.periodicity_runs])
    return QualitySummary(channels=len(qualities), metrics=metrics)
