"""The building blocks of the quality metrics: hold frames and runs, steps, frozen frames, jerk, periodicity, level band, KS (private).

The words are defined in :mod:`pikupiku_usd.quality`.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import ks_2samp

#: A hold frame's blocked slope is below this on both sides, in weight units per second.
HOLD_SLOPE = 0.05
#: A hold frame's blocked value is above this (a held expression, not the neutral face).
HOLD_MIN_VALUE = 0.05
#: A frame whose step is below this is frozen.
FROZEN_STEP = 1e-4
#: Reference values within this of a hold level are at that level.
LEVEL_BAND = 0.1
#: Frames in a run of the third difference (``x[t] - 3x[t-1] + 3x[t-2] - x[t-3]``).
JERK_RUN = 4
#: Fewer reference runs at the hold levels than this leave the hold jerk ratio undefined.
MIN_REFERENCE_RUNS = 30
#: A hold run of fewer frames than this has no periodicity.
MIN_HOLD_RUN = 60
#: The shortest lag of the periodicity, in frames; the longest is half the run.
MIN_LAG = 8
#: A run whose detail, less its least-squares line, stays within this of 0 does not move: no periodicity.
FLAT_DETAIL = 1e-9


# ---------------------------------------------------------------------------
# Building blocks


def hold_frames(blocked: np.ndarray, fps: float) -> np.ndarray:
    """Boolean mask of the hold frames of a blocked curve (see the module docstring).

    The first and last frames have one side only and are never hold frames.
    """
    b = np.asarray(blocked, dtype=np.float64)
    mask = np.zeros(b.size, dtype=bool)
    if b.size < 3:
        return mask
    slope = np.abs(np.diff(b)) * float(fps)
    still = slope < HOLD_SLOPE
    mask[1:-1] = still[:-1] & still[1:] & (b[1:-1] > HOLD_MIN_VALUE)
    return mask


def hold_runs(blocked: np.ndarray, fps: float, min_frames: int = MIN_HOLD_RUN) -> list[tuple[int, int]]:
    """The maximal runs of consecutive hold frames (:func:`hold_frames`) of at least ``min_frames``.

    Each run as ``(start, stop)``: frames ``start .. stop - 1``, in frame order.
    """
    mask = hold_frames(blocked, fps)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return [(int(a), int(b)) for a, b in zip(edges[0::2], edges[1::2]) if b - a >= min_frames]


def periodicity(detail: np.ndarray) -> float | None:
    """How much a stretch of detail repeats itself: its largest normalised autocorrelation.

    ``d`` is the detail less its least-squares line (over the frame index). For each lag
    ``MIN_LAG <= k <= n // 2`` (n frames) the normalised autocorrelation over the overlap is
    ``sum d[t] d[t+k] / sqrt(sum d[t]^2 * sum d[t+k]^2)``, the sums over ``0 <= t < n - k``;
    a lag whose denominator is 0 scores 0. The result is the largest of them: near 1 when a
    stretch is played again ``k`` frames later. None when ``n // 2 < MIN_LAG`` or when ``d``
    stays within ``FLAT_DETAIL`` of 0 (nothing moves, so nothing can be said to repeat).
    """
    x = np.asarray(detail, dtype=np.float64)
    n = x.size
    if n // 2 < MIN_LAG:
        return None
    t = np.arange(n, dtype=np.float64)
    slope, intercept = np.polyfit(t, x, 1)
    d = x - (slope * t + intercept)
    if np.max(np.abs(d)) <= FLAT_DETAIL:
        return None
    lags = np.arange(MIN_LAG, n // 2 + 1)
    products = np.correlate(d, d, mode="full")[n - 1 + lags]
    squares = np.concatenate(([0.0], np.cumsum(d * d)))
    head = squares[n - lags]  # sum of d[t]^2 for t < n - k
    tail = squares[n] - squares[lags]  # sum of d[t + k]^2 for t < n - k
    denominator = np.sqrt(head * tail)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(denominator > 0, products / denominator, 0.0)
    return float(np.max(r))


def step_sizes(curve: np.ndarray) -> np.ndarray:
    """``steps[t] = |x[t] - x[t-1]|`` for ``t >= 1``; ``steps[0]`` is inf (no step)."""
    x = np.asarray(curve, dtype=np.float64)
    steps = np.full(x.size, np.inf)
    steps[1:] = np.abs(np.diff(x))
    return steps


def frozen_frames(curve: np.ndarray) -> np.ndarray:
    """Boolean mask: frame ``t >= 1`` is frozen when ``|x[t] - x[t-1]| < FROZEN_STEP``.

    Frame 0 has no step and is never frozen.
    """
    return step_sizes(curve) < FROZEN_STEP


def run_ends(mask: np.ndarray, run: int) -> np.ndarray:
    """Indices ``t`` such that ``mask[t-run+1 .. t]`` are all True."""
    mask = np.asarray(mask, dtype=bool)
    if mask.size < run:
        return np.zeros(0, dtype=np.intp)
    window = np.lib.stride_tricks.sliding_window_view(mask, run)
    return np.flatnonzero(window.all(axis=1)) + (run - 1)


def third_differences(curve: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """``x[t] - 3 x[t-1] + 3 x[t-2] - x[t-3]`` for every run of 4 frames ``t-3 .. t``.

    With ``mask``, only runs whose 4 frames are all True in it, in frame order.
    """
    x = np.asarray(curve, dtype=np.float64)
    if mask is None:
        mask = np.ones(x.size, dtype=bool)
    ends = run_ends(mask, JERK_RUN)
    return x[ends] - 3.0 * x[ends - 1] + 3.0 * x[ends - 2] - x[ends - 3]


def in_level_band(values: np.ndarray, levels: np.ndarray, band: float = LEVEL_BAND) -> np.ndarray:
    """Boolean mask: each value is within ``band`` of at least one of ``levels``.

    No levels: all False.
    """
    v = np.asarray(values, dtype=np.float64)
    lv = np.unique(np.asarray(levels, dtype=np.float64))
    if lv.size == 0 or v.size == 0:
        return np.zeros(v.size, dtype=bool)
    i = np.searchsorted(lv, v)
    below = lv[np.clip(i - 1, 0, lv.size - 1)]
    above = lv[np.clip(i, 0, lv.size - 1)]
    nearest = np.minimum(np.abs(v - below), np.abs(v - above))
    return nearest <= band


def reference_jerks(references, levels: np.ndarray) -> np.ndarray:
    """The third differences of every run of 4 consecutive frames of one reference curve whose 4 values
    are all within :data:`LEVEL_BAND` of one of ``levels`` (the hold levels), curve by curve, in order."""
    jerks = [third_differences(r, in_level_band(r, levels)) for r in references]
    return np.concatenate(jerks) if jerks else np.zeros(0)


def hold_jerk_ratio(hold_jerk: float | None, jerks_ref: np.ndarray) -> float | None:
    """``hold_jerk / RMS(jerks_ref)``; None when either is undefined or 0, or with fewer than
    :data:`MIN_REFERENCE_RUNS` reference runs."""
    reference_jerk = rms(jerks_ref)
    if hold_jerk is None or not reference_jerk or jerks_ref.size < MIN_REFERENCE_RUNS:
        return None
    return hold_jerk / reference_jerk


def ks_distance(a: np.ndarray, b: np.ndarray) -> float | None:
    """Two-sample Kolmogorov-Smirnov statistic ``sup_x |F_a(x) - F_b(x)|`` (``scipy.stats.ks_2samp``).

    None when either sample is empty.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.size == 0 or b.size == 0:
        return None
    # The statistic does not depend on the method; "asymp" only skips the exact p-value,
    # which is slow for large samples and warns when it fails to converge. The p-value
    # (unused) divides by zero for tiny samples: its floating-point warnings are silenced.
    with np.errstate(all="ignore"):
        return float(ks_2samp(a, b, method="asymp").statistic)


def rms(values: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else None


def fraction(mask: np.ndarray, of: np.ndarray) -> float | None:
    n = int(np.count_nonzero(of))
    return float(np.count_nonzero(mask & of)) / n if n else None
