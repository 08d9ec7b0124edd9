"""Level match (docs/algorithm.md, version 3, rule 5): bring a channel's reference to the blocked levels.

Per channel, before patches are made, over all the channel's reference values pooled
(every curve, the short ones too; numpy's default linear percentile): ``lo_r = p1``,
``hi_r = p99``; of the blocked curve ``lo_b = min``, ``hi_b = max``. Then
``new_lo = min(lo_r, lo_b)`` and ``new_hi = max(hi_r, 1.05 * hi_b)``. If
``hi_r <= lo_r`` or ``(new_lo, new_hi) == (lo_r, hi_r)`` the values are unchanged and
the scale is ``c = 1``; otherwise ``c = (new_hi - new_lo) / (hi_r - lo_r)`` and every
value ``x`` becomes ``min(max(new_lo + (x - lo_r) * c, 0), max(1, hi_b))``.

With ``lo_r = 0`` and ``lo_b >= 0`` this is version 2's range match, bit for bit
(``c = (1.05 * hi_b) / p99`` and ``x * c``); it also brings down a take whose rest sits
above the blocked rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: ``new_hi`` reaches this factor above the blocked peak.
HEADROOM = 1.05
#: The percentiles taken as the reference's low and high level.
LOW_PERCENTILE, HIGH_PERCENTILE = 1, 99


@dataclass(frozen=True)
class LevelMatch:
    """The level match of one channel: the reference's levels, the new ones and the scale.

    Attributes
    ----------
    reference_low, reference_high : float
        ``lo_r`` (p1) and ``hi_r`` (p99) of the pooled reference values (0 without values).
    low, high : float
        ``new_lo`` and ``new_hi``.
    cap : float
        ``max(1, hi_b)``: no matched value exceeds it.
    scale : float
        ``c``; 1 when the values are unchanged. May be inf for a nearly still reference.
    changes : bool
        Whether the values are transformed (else they are used as they are).
    """

    reference_low: float
    reference_high: float
    low: float
    high: float
    cap: float
    scale: float
    changes: bool

    @property
    def spread(self) -> float:
        """``p99 - p1`` of the pooled reference: how much it moves."""
        return self.reference_high - self.reference_low

    def apply(self, curve: np.ndarray) -> np.ndarray:
        """``curve`` matched (a new contiguous float64 array; the same values when unchanged)."""
        values = np.asarray(curve, dtype=np.float64)
        if not self.changes:
            return np.ascontiguousarray(values)
        with np.errstate(over="ignore", invalid="ignore"):
            moved = self.low + (values - self.reference_low) * self.scale
        return np.ascontiguousarray(np.minimum(np.maximum(moved, 0.0), self.cap))


def level_match(blocked: Sequence[float] | np.ndarray, references: Sequence[Sequence[float] | np.ndarray]) -> LevelMatch:
    """The level match of one channel (see the module docstring).

    Parameters
    ----------
    blocked : array_like of float
        The channel's blocked curve.
    references : sequence of array_like of float
        All the channel's reference curves (those shorter than the window too).

    Returns
    -------
    LevelMatch
        Unchanged (``scale == 1``) without blocked or reference values.
    """
    curve = np.asarray(blocked, dtype=np.float64).ravel()
    pool = [np.asarray(r, dtype=np.float64).ravel() for r in references]
    values = np.concatenate(pool) if pool else np.empty(0)
    if curve.size == 0 or values.size == 0:
        return LevelMatch(0.0, 0.0, 0.0, 0.0, 1.0, 1.0, False)
    lo_r, hi_r = (float(p) for p in np.percentile(values, (LOW_PERCENTILE, HIGH_PERCENTILE)))  # one partition for both
    lo_b, hi_b = float(curve.min()), float(curve.max())
    new_lo = min(lo_r, lo_b)
    with np.errstate(over="ignore"):
        new_hi = max(hi_r, float(np.float64(HEADROOM) * hi_b))
    cap = max(1.0, hi_b)
    if hi_r <= lo_r or (new_lo, new_hi) == (lo_r, hi_r):
        return LevelMatch(lo_r, hi_r, lo_r, hi_r, cap, 1.0, False)
    with np.errstate(over="ignore", invalid="ignore"):
        scale = float(np.float64(new_hi - new_lo) / np.float64(hi_r - lo_r))
    return LevelMatch(lo_r, hi_r, new_lo, new_hi, cap, scale, True)
