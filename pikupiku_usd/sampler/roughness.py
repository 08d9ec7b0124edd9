"""Lively version 4's finish after sampling, per channel: drift removal and the roughness match (pure).

The sampled detail ``d = s - b`` carries two things the blocking should not get from it:

* slow drift: over a long hold the copied stretches sit a little above or below the held
  level for seconds at a time (a slow wander that reads as a loop or a sag);
* roughness: where the output jumps from patch to patch, its hold jerk (:mod:`pikupiku_usd.quality`:
  RMS of the third differences over runs of 4 hold frames) exceeds the reference's.

:func:`roughness_match` removes the first by subtracting the detail's Gaussian low-pass of
:data:`DRIFT_WIDTH` frames, then smooths the rest by the least Gaussian width of
:data:`ROUGHNESS_LADDER` that brings the channel's hold jerk ratio to at most
:data:`ROUGHNESS_TARGET`, and returns ``b + d'``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: The Gaussian low-pass (width in frames) whose output is subtracted from the detail: its slow drift.
DRIFT_WIDTH = 10.0
#: The Gaussian widths tried, in frames, in this order (0: the detail as it is).
ROUGHNESS_LADDER = (0.0, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0, 1.1, 1.2, 1.35, 1.5)
#: The hold jerk ratio (the output's over the reference's) a width must bring the channel to.
ROUGHNESS_TARGET = 1.1
#: A kernel reaches this many widths on each side (rounded up to whole frames).
KERNEL_REACH = 4.0


@dataclass(frozen=True)
class RoughnessMatch:
    """The result of :func:`roughness_match`."""

    curve: np.ndarray  # b + the finished detail
    width: float  # the ladder's width used (frames; 0: none)
    ratio: float | None  # the hold jerk ratio after drift removal, before smoothing; None: undefined


def smooth(values: np.ndarray, width: float) -> np.ndarray:
    """``values`` convolved with a Gaussian of ``width`` frames, renormalised at the ends.

    Taps ``w_i = exp(-i^2 / (2 width^2))`` for ``|i| <= R = ceil(KERNEL_REACH * width)``;
    ``out[t] = sum_i w_i x[t+i] / sum_i w_i`` over the ``i`` with ``0 <= t+i < T``.
    ``width == 0`` returns a copy.
    """
    x = np.asarray(values, dtype=np.float64)
    if width == 0 or x.size == 0:
        return x.copy()
    reach = int(math.ceil(KERNEL_REACH * width))
    taps = np.exp(-np.arange(-reach, reach + 1, dtype=np.float64) ** 2 / (2.0 * width * width))
    total = np.convolve(x, taps, mode="full")[reach : reach + x.size]
    weight = np.convolve(np.ones(x.size), taps, mode="full")[reach : reach + x.size]
    return total / weight


def roughness_match(
    blocked: np.ndarray,
    sampled: np.ndarray,
    references: Sequence[np.ndarray],
    fps: float,
    *,
    drift: float = DRIFT_WIDTH,
    ladder: Sequence[float] = ROUGHNESS_LADDER,
    target: float = ROUGHNESS_TARGET,
) -> RoughnessMatch:
    """Version 4's finish of one sampled channel: drift removal, then the least smoothing of ``ladder`` that reaches ``target``.

    ``d = s - b``; ``d1 = d - smooth(d, drift)``; every curve below is clipped to
    ``[min(0, b.min(), s.min()), max(1, b.max(), s.max())]`` (a weight's range, or the wider one
    the blocking or the sampled curve already use) before its ratio is measured. The ratio of a curve is
    :attr:`pikupiku_usd.quality.ChannelQuality.hold_jerk_ratio` against ``references`` (the
    channel's curves as loaded) at ``fps``. When ``b + d1``'s ratio is undefined (no run of 4
    hold frames, too few reference runs) or at most ``target``, the result is ``b + d1``;
    otherwise (clipped) ``b + smooth(d1, w)`` for the first ``w`` of ``ladder`` whose ratio is at most
    ``target``, or the last ``w`` when none is.
    """
    from pikupiku_usd.quality import hold_frames, hold_jerk_ratio, reference_jerks, third_differences
    from pikupiku_usd.quality._measures import rms

    b = np.asarray(blocked, dtype=np.float64)
    detail = np.asarray(sampled, dtype=np.float64) - b
    detail = detail - smooth(detail, drift)
    holds = hold_frames(b, fps)
    jerks_ref = reference_jerks([np.asarray(r, dtype=np.float64) for r in references], b[holds])

    def ratio(curve: np.ndarray) -> float | None:
        return hold_jerk_ratio(rms(third_differences(curve, holds)), jerks_ref)

    # The finish never takes a weight out of 0 .. 1 (or the wider range the blocking or the sampled
    # curve already use). Without this, drift removal and smoothing dip a curve that rests at 0 to
    # -0.0004: a weight Blender clamps to 0 and a rig may show as an inverted shape.
    s = np.asarray(sampled, dtype=np.float64)
    low = min(0.0, b.min(), s.min()) if b.size else 0.0
    high = max(1.0, b.max(), s.max()) if b.size else 1.0
    curve = np.clip(b + detail, low, high)
    first = ratio(curve)
    width = 0.0
    if first is not None and first > target:
        for width in ladder:
            if width == 0:
                continue
            curve = np.clip(b + smooth(detail, width), low, high)
            found = ratio(curve)
            if found is not None and found <= target:
                break
    return RoughnessMatch(curve, float(width), first)
