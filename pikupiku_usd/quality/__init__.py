"""Quality metrics of a detailed channel: how closely it traces the blocking, how alive it is.

Pure functions over arrays (no I/O, no printing). :func:`channel_quality` measures one
channel against its blocked curve and the reference curves it was detailed from
(:mod:`.channel`); :func:`summarize` aggregates channels for a report and the closing
summary (:mod:`.summary`); :func:`twin_quality` measures how a left/right pair moves
together (:mod:`.twins`).

Every metric is defined exactly in :class:`ChannelQuality`. The words used there:

*hold frame*
    A frame ``t`` with ``0 < t < T-1`` where the blocked curve is still on both sides,
    ``|b[t] - b[t-1]| * fps < HOLD_SLOPE`` and ``|b[t+1] - b[t]| * fps < HOLD_SLOPE``
    (0.05 per second), and ``b[t] > HOLD_MIN_VALUE`` (0.05): a held expression.
*step*
    ``|x[t] - x[t-1]|``, the frame-to-frame change of a curve; the step *of frame t*.
*frozen*
    A frame whose step is below ``FROZEN_STEP`` (1e-4): it does not move at all.
*hold run*
    A maximal run of consecutive hold frames; runs of at least ``MIN_HOLD_RUN`` (60)
    frames are measured for *periodicity*, the largest normalised autocorrelation of
    their detail (lags ``MIN_LAG`` (8) .. half the run), near 1 when the output replays.
*hold levels*, *level band*
    The blocked values on the hold frames; a reference value is in the level band when it
    is within ``LEVEL_BAND`` (0.1) of at least one hold level.

Reference statistics are taken over the references as passed: pass them as loaded, before
any level match, so that they describe the recording. Steps and runs never cross from one
reference curve into the next.
"""

from ._measures import (
    FROZEN_STEP,
    HOLD_MIN_VALUE,
    HOLD_SLOPE,
    JERK_RUN,
    LEVEL_BAND,
    MIN_HOLD_RUN,
    MIN_LAG,
    MIN_REFERENCE_RUNS,
    frozen_frames,
    hold_frames,
    hold_jerk_ratio,
    hold_runs,
    in_level_band,
    ks_distance,
    periodicity,
    reference_jerks,
    third_differences,
)
from .channel import ChannelQuality, HoldRun, channel_quality, hold_periodicity, worst_periodicity
from .summary import SUMMARIZED, MetricSummary, QualitySummary, summarize
from .twins import TwinQuality, TwinsSummary, summarize_twins, twin_quality

__all__ = [
    "FROZEN_STEP",
    "HOLD_MIN_VALUE",
    "HOLD_SLOPE",
    "JERK_RUN",
    "LEVEL_BAND",
    "MIN_HOLD_RUN",
    "MIN_LAG",
    "MIN_REFERENCE_RUNS",
    "SUMMARIZED",
    "ChannelQuality",
    "HoldRun",
    "MetricSummary",
    "QualitySummary",
    "TwinQuality",
    "TwinsSummary",
    "channel_quality",
    "frozen_frames",
    "hold_frames",
    "hold_jerk_ratio",
    "hold_runs",
    "in_level_band",
    "ks_distance",
    "periodicity",
    "hold_periodicity",
    "worst_periodicity",
    "reference_jerks",
    "summarize",
    "summarize_twins",
    "third_differences",
    "twin_quality",
]
