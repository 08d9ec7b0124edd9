"""How the face moves as one face: the twin measure of a left/right pair (docs/algorithm.md rule 7).

For a pair of twins (``mouthSmileLeft`` / ``mouthSmileRight``) detailed from the same
recording segments, :func:`twin_quality` correlates the detail's frame-to-frame steps
over the frames both twins hold, and gives the reference's own correlation for the same
pair beside it: twins of a real face twitch together, so a detail whose twins twitch
independently correlates far below its reference.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from ._measures import hold_frames
from .channel import _as_curve, json_safe

#: Fewer frames than this leave a correlation undefined.
MIN_CORRELATED = 3
#: A pair is *blocked alike* when at least this fraction of its frames are joint steps.
ALIKE = 0.5


def correlation(a: np.ndarray, b: np.ndarray) -> float | None:
    """Pearson's correlation of two samples; None below MIN_CORRELATED values or for a constant one."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.size < MIN_CORRELATED:
        return None
    da, db = a - a.mean(), b - b.mean()
    norm = float(np.sqrt(np.sum(da * da) * np.sum(db * db)))
    return float(np.sum(da * db) / norm) if norm > 0 else None


@dataclass(frozen=True)
class TwinQuality:
    """The twin measure of one pair (A the left twin, B the other).

    Attributes
    ----------
    hold_frames : int
        Frames that are hold frames (:func:`pikupiku_usd.quality.hold_frames`) of both blocked curves.
    step_correlation : float or None
        Pearson's correlation of ``sA[t] - sA[t-1]`` and ``sB[t] - sB[t-1]`` over those frames;
        None below 3 frames or when either twin does not move there.
    reference_correlation : float or None
        The same over every step of the twins' reference curves (position by position, within
        each curve); None when their curves are not of equal lengths (not the same segments).
    joint_fraction : float
        Fraction of frames whose step is joint under the run's tolerance (the blocked twins agree
        over the window ahead), whether or not the pair was coupled.
    coupled : bool
        Whether the sampler coupled the pair (else each twin was detailed alone).
    """

    hold_frames: int
    step_correlation: float | None
    reference_correlation: float | None
    joint_fraction: float
    coupled: bool

    @property
    def alike(self) -> bool:
        """Blocked alike: at least :data:`ALIKE` of the frames are joint steps."""
        return self.joint_fraction >= ALIKE

    def as_dict(self) -> dict:
        return {k: json_safe(v) if not isinstance(v, bool) else v for k, v in asdict(self).items()}


def twin_quality(
    blocked_a, blocked_b, detailed_a, detailed_b,
    references_a: Sequence, references_b: Sequence,
    *, fps: float, joint: np.ndarray, coupled: bool,
) -> TwinQuality:
    """Measure one pair of twins (definitions in :class:`TwinQuality`).

    ``joint`` is the mask of joint steps (:func:`pikupiku_usd.sampler.joint_steps`).
    """
    b_a, b_b = _as_curve(blocked_a, "blocked_a"), _as_curve(blocked_b, "blocked_b")
    s_a, s_b = _as_curve(detailed_a, "detailed_a"), _as_curve(detailed_b, "detailed_b")
    if not (b_a.shape == b_b.shape == s_a.shape == s_b.shape) or b_a.size == 0:
        raise ValueError("twin quality: the four curves must have the same number of frames, >= 1")
    both = hold_frames(b_a, fps) & hold_frames(b_b, fps)
    both[0] = False  # frame 0 has no step (never a hold frame anyway)
    steps = np.flatnonzero(both)
    detail = correlation(s_a[steps] - s_a[steps - 1], s_b[steps] - s_b[steps - 1])
    reference = None
    if len(references_a) == len(references_b) and all(np.size(r) == np.size(q) for r, q in zip(references_a, references_b)):
        pieces = [(np.diff(np.asarray(r, dtype=np.float64)), np.diff(np.asarray(q, dtype=np.float64)))
                  for r, q in zip(references_a, references_b)]
        if pieces:
            reference = correlation(np.concatenate([p for p, _ in pieces]), np.concatenate([q for _, q in pieces]))
    mask = np.asarray(joint, dtype=bool)
    return TwinQuality(int(steps.size), detail, reference, float(mask.mean()) if mask.size else 0.0, bool(coupled))


@dataclass(frozen=True)
class TwinsSummary:
    """The twin measure over a run's pairs (:func:`summarize_twins`)."""

    pairs: int
    step_correlation: float | None  # mean over the pairs where it is defined
    reference_correlation: float | None
    measured: int  # pairs with a step correlation
    alike_step_correlation: float | None  # the same over the pairs blocked alike
    alike: int

    def as_dict(self) -> dict:
        return {k: json_safe(v) for k, v in asdict(self).items()}

    def text(self) -> str | None:
        """One line for the closing summary, or None without a measured pair."""
        if self.measured == 0:
            return None
        reference = f" (reference {self.reference_correlation:.2f})" if self.reference_correlation is not None else ""
        line = f"Twins: detail steps correlate {self.step_correlation:.2f}{reference} over {self.measured} pair(s)"
        if self.alike == self.measured:
            return line + ", all blocked alike"
        if self.alike == 0:
            return line + ", none blocked alike (where the blocking differs, each twin is detailed on its own)"
        return line + f"; {self.alike_step_correlation:.2f} over the {self.alike} blocked alike"


def _mean(values: list[float | None]) -> float | None:
    defined = [v for v in values if v is not None]
    return float(np.mean(defined)) if defined else None


def summarize_twins(qualities: Sequence[TwinQuality]) -> TwinsSummary:
    """Means over the pairs: all of them, and those blocked alike."""
    measured = [q for q in qualities if q.step_correlation is not None]
    alike = [q for q in measured if q.alike]
    return TwinsSummary(
        pairs=len(qualities),
        step_correlation=_mean([q.step_correlation for q in measured]),
        reference_correlation=_mean([q.reference_correlation for q in measured]),
        measured=len(measured),
        alike_step_correlation=_mean([q.step_correlation for q in alike]),
        alike=len(alike),
    )
