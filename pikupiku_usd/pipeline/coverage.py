"""Which channels are detailed at all (docs/algorithm.md rule 6): coverage, and the trace guard.

A channel is *uncovered*, and left exactly as blocked, when its pooled reference does not
move (``p99 - p1 < STILL_SPREAD``: reason ``still``, checked first; its scale is then 1)
or, with ``range: match``, when the level match needs a scale above ``MAX_SCALE``
(reason ``scale``). After sampling and the strength blend, a channel whose trace error
``RMS(s - b) / max(max(b) - min(b), MIN_RANGE)`` exceeds ``max_trace`` is restored to the
blocked curve (reason ``trace``). ``coverage: detail`` turns the first check off,
``max_trace: none`` the second. This is policy around the pure sampler, which never
decides what to leave alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..options import ChannelPolicy, SamplerOptions
from ..results import SCALE, STILL
from ..sampler import level_match

#: A pooled reference whose 1st to 99th percentile spread is below this does not move the channel.
STILL_SPREAD = 0.02
#: A level match scaling the reference by more than this stretches its twitches too far.
MAX_SCALE = 3.0
#: The trace error divides by the blocked range, but by at least this (a nearly flat blocking).
MIN_RANGE = 0.1


@dataclass(frozen=True)
class Coverage:
    """What rule 6 says of a channel before sampling.

    ``reason`` is None (covered), ``"still"`` or ``"scale"``; ``scale`` is the level
    match's ``c`` (1 when still, or when the range is not matched), ``spread`` the pooled
    reference's ``p99 - p1``.
    """

    reason: str | None
    scale: float
    spread: float

    @property
    def covered(self) -> bool:
        return self.reason is None

    def detail(self) -> str:
        """Why, in a few words with the figures (report, inspect)."""
        if self.reason == STILL:
            return f"the references do not move it (their 1st and 99th percentiles lie {self.spread:.3f} apart, under {STILL_SPREAD:g})"
        if self.reason == SCALE:
            return f"the references would have to be scaled x{self.scale:.1f} (more than x{MAX_SCALE:g}) to reach its levels"
        return f"covered (level match x{self.scale:.2f})" if self.scale != 1.0 else "covered"


def coverage(blocked: np.ndarray, references: Sequence[np.ndarray], options: SamplerOptions, policy: ChannelPolicy) -> Coverage:
    """Rule 6's coverage check of one channel, with its effective options.

    With ``coverage: detail`` every channel is covered; the scale is still reported.
    A curve under 3 frames is returned unchanged by the sampler: no level match applies.
    """
    effective = options.effective(np.asarray(blocked).size)
    match = level_match(blocked, references)
    matched = effective.range == "match" and effective.window >= 3
    if policy.coverage == "skip" and match.spread < STILL_SPREAD:
        return Coverage(STILL, 1.0, match.spread)
    scale = match.scale if matched else 1.0
    if policy.coverage == "skip" and matched and not scale <= MAX_SCALE:  # inf too
        return Coverage(SCALE, scale, match.spread)
    return Coverage(None, scale, match.spread)


def trace_error(blocked: np.ndarray, detailed: np.ndarray) -> float:
    """``RMS(s - b) / max(max(b) - min(b), MIN_RANGE)``: how far the detail strays from the blocking."""
    b = np.asarray(blocked, dtype=np.float64)
    s = np.asarray(detailed, dtype=np.float64)
    rms = float(np.sqrt(np.mean(np.square(s - b)))) if b.size else 0.0
    return rms / max(float(b.max() - b.min()) if b.size else 0.0, MIN_RANGE)


def strays(blocked: np.ndarray, detailed: np.ndarray, policy: ChannelPolicy) -> float | None:
    """The trace error when it exceeds the policy's ``max_trace`` (the channel is then restored), else None."""
    if policy.max_trace is None:
        return None
    error = trace_error(blocked, detailed)
    return error if error > policy.max_trace else None
