"""Lively version 4's roughness match: after sampling, smooth a channel's detail just enough (pure).

A sampled channel's hold jerk (:mod:`pikupiku_usd.quality`: RMS of the third differences
over runs of 4 hold frames) may exceed the reference's at the same levels where the output
jumps between patches. :func:`roughness_match` smooths the detail ``d = s - b`` by the
least Gaussian width of :data:`ROUGHNESS_LADDER` that brings the channel's hold jerk ratio
to at most :data:`ROUGHNESS_TARGET`, and returns ``b + smoothed d``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: The Gaussian widths tried, in frames, in this order (0: the detail as sampled).
ROUGHNESS_LADDER = (0.0, 0.6, 0.65, 0.7, 0.75, 0.8, 0.9, 1.0, 1.2, 1.5)
#: The hold jerk ratio (the output's over the reference's) a width must reach.
ROUGHNESS_TARGET = 1.0
#: The kernel reaches this many widths on each side (rounded up to whole frames).
KERNEL_REACH = 4.0


@dataclass(frozen=True)
class RoughnessMatch:
    """The result of :func:`roughness_match`: the curve, the width used (frames) and the ratio before."""

    curve: np.ndarray
    width: float
    ratio: float | None  # the hold jerk ratio as sampled; None: undefined, left as sampled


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
    ladder: Sequence[float] = ROUGHNESS_LADDER,
    target: float = ROUGHNESS_TARGET,
) -> RoughnessMatch:
    """The sampled curve with its detail smoothed by the least width of ``ladder`` whose hold jerk ratio is <= ``target``.

    The ratio is :attr:`pikupiku_usd.quality.ChannelQuality.hold_jerk_ratio` of ``b + smooth(s - b, w)``
    against ``references`` (the channel's curves as loaded) at ``fps``. When the ratio is undefined
    for the sampled curve (no hold runs, too few reference runs), the curve is returned as sampled
    (width 0); when no width reaches the target, the last (widest) is used.
    """
    from pikupiku_usd.quality import hold_frames, hold_jerk_ratio, reference_jerks, third_differences
    from pikupiku_usd.quality._measures import rms

    b = np.asarray(blocked, dtype=np.float64)
    s = np.asarray(sampled, dtype=np.float64)
    holds = hold_frames(b, fps)
    jerks_ref = reference_jerks([np.asarray(r, dtype=np.float64) for r in references], b[holds])

    def ratio(curve: np.ndarray) -> float | None:
        return hold_jerk_ratio(rms(third_differences(curve, holds)), jerks_ref)

    first = ratio(s)
    if first is None or first <= target:
        return RoughnessMatch(s.copy(), 0.0, first)
    detail = s - b
    curve, width = s, 0.0
    for width in ladder:
        if width == 0:
            continue
        curve = b + smooth(detail, width)
        found = ratio(curve)
        if found is not None and found <= target:
            break
    return RoughnessMatch(curve, float(width), first)
