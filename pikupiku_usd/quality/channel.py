"""The metrics of one detailed channel (:class:`ChannelQuality`, :func:`channel_quality`)."""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from ._measures import (
    FROZEN_STEP,
    MIN_HOLD_RUN,
    fraction,
    hold_runs,
    periodicity,
    rms,
    step_sizes,
    frozen_frames,
    hold_jerk_ratio,
    hold_frames,
    in_level_band,
    ks_distance,
    reference_jerks,
    third_differences,
)

# ---------------------------------------------------------------------------
# One channel


@dataclass(frozen=True)
class ChannelQuality:
    """The metrics of one detailed channel ``s`` against its blocked curve ``b`` (length T).

    Undefined metrics are None (never NaN). Hold frames, steps, frozen frames, hold levels
    and the level band are defined in the module docstring.

    Attributes
    ----------
    frames : int
        T.
    blocked_range : float
        ``max(b) - min(b)``.
    trace_rms : float
        ``sqrt(mean((s - b)^2))`` over all T frames.
    trace_max : float
        ``max |s - b|`` over all T frames.
    trace_rms_over_range : float or None
        ``trace_rms / blocked_range``; None for a constant blocked curve.
    hold_frames : int
        Number of hold frames.
    frozen_hold_fraction : float or None
        Frozen hold frames of ``s`` / hold frames; None without hold frames.
    reference_frozen_fraction : float or None
        The same in the reference: steps below ``FROZEN_STEP`` / all reference steps
        between two consecutive frames that are both in the level band (the reference
        steps of ``realism_ks``); None when there is none.
    hold_jerk : float or None
        RMS of the third differences of ``s`` over every run of 4 consecutive hold frames;
        None without such a run.
    reference_jerk : float or None
        RMS of the third differences of the references over every run of 4 consecutive
        frames of one reference curve whose 4 values are all in the level band.
    reference_jerk_runs : int
        Number of those reference runs.
    hold_jerk_ratio : float or None
        ``hold_jerk / reference_jerk`` (1 moves as much as the reference at the same
        levels, 0 is perfectly smooth); None when either is undefined, when
        ``reference_jerk_runs < MIN_REFERENCE_RUNS`` or when ``reference_jerk`` is 0.
    start_jump, end_jump : float
        ``|s[0] - b[0]|`` and ``|s[T-1] - b[T-1]|``.
    reference_frames : int
        Frames in all reference curves together.
    reference_min, reference_max : float or None
        Lowest and highest reference value; None without reference frames.
    reference_coverage : float or None
        Fraction of the blocked range ``[min(b), max(b)]`` that lies inside
        ``[reference_min, reference_max]``; for a constant blocked curve 1 if its value
        is inside, else 0; None without reference frames.
    range_scale : float
        The range-match scale the sampler used for the channel (reported, not computed).
    realism_ks : float or None
        Kolmogorov-Smirnov distance (:func:`ks_distance`) between the steps of ``s`` on
        its hold frames and the reference steps between consecutive frames both in the
        level band; 0 is the same distribution of frame-to-frame motion, 1 disjoint.
        None when either sample is empty.
    realism_floor : float or None
        The references' own split-half distance: those reference steps, in reference and
        frame order, split into the first ``n // 2`` and the rest, and the KS distance of
        the two halves. Distances near it are as close as the reference is to itself.
        None below 2 reference steps.
    hold_steps, reference_steps : int
        Sizes of the two samples of ``realism_ks``.
    periodicity_runs : tuple of HoldRun
        Every hold run of at least ``MIN_HOLD_RUN`` (60) frames (a maximal run of
        consecutive hold frames), in frame order, with the periodicity
        (:func:`~pikupiku_usd.quality._measures.periodicity`) of the detail ``s - b`` over
        its frames: the largest normalised autocorrelation of that detail less its
        least-squares line, for lags 8 .. half the run; near 1 when a stretch of the
        output plays again. A run whose detail does not move has None.
    periodicity : float or None
        The mean periodicity over the runs of ``periodicity_runs`` that have one; None
        without such a run (no hold of 60 frames, or the detail does not move).
    periodicity_worst : float or None
        The largest of them; None likewise.
    """

    frames: int
    blocked_range: float
    trace_rms: float
    trace_max: float
    trace_rms_over_range: float | None
    hold_frames: int
    frozen_hold_fraction: float | None
    reference_frozen_fraction: float | None
    hold_jerk: float | None
    reference_jerk: float | None
    reference_jerk_runs: int
    hold_jerk_ratio: float | None
    start_jump: float
    end_jump: float
    reference_frames: int
    reference_min: float | None
    reference_max: float | None
    reference_coverage: float | None
    range_scale: float
    realism_ks: float | None
    realism_floor: float | None
    hold_steps: int
    reference_steps: int
    periodicity_runs: tuple[HoldRun, ...]
    periodicity: float | None
    periodicity_worst: float | None

    def as_dict(self) -> dict:
        """The metrics by name, as JSON-safe ints, floats and None (no NaN or inf);
        ``periodicity_runs`` as a list of ``{"start", "frames", "periodicity"}``."""
        d = {k: json_safe(v) for k, v in asdict(self).items() if k != "periodicity_runs"}
        d["periodicity_runs"] = [{k: json_safe(v) for k, v in asdict(run).items()} for run in self.periodicity_runs]
        return d


@dataclass(frozen=True)
class HoldRun:
    """One hold run of at least ``MIN_HOLD_RUN`` frames: frames ``start .. start + frames - 1``."""

    start: int
    frames: int
    periodicity: float | None


def hold_periodicity(blocked: np.ndarray, detailed: np.ndarray, fps: float) -> tuple[HoldRun, ...]:
    """Every hold run of ``blocked`` of at least ``MIN_HOLD_RUN`` frames, in frame order, with the
    periodicity of the detail ``detailed - blocked`` over it (:attr:`ChannelQuality.periodicity_runs`)."""
    b = np.asarray(blocked, dtype=np.float64)
    deviation = np.asarray(detailed, dtype=np.float64) - b
    return tuple(
        HoldRun(start, stop - start, periodicity(deviation[start:stop])) for start, stop in hold_runs(b, fps, MIN_HOLD_RUN)
    )


def worst_periodicity(runs: Sequence[HoldRun]) -> float | None:
    """The largest periodicity of ``runs``; None when none has one (:attr:`ChannelQuality.periodicity_worst`)."""
    return max((r.periodicity for r in runs if r.periodicity is not None), default=None)


def json_safe(value):
    if value is None or isinstance(value, (bool, int)):
        return value
    value = float(value)
    return value if math.isfinite(value) else None


def _as_curve(values, what: str) -> np.ndarray:
    curve = np.asarray(values, dtype=np.float64)
    if curve.ndim != 1:
        raise ValueError(f"quality: {what} has shape {curve.shape}; expected a 1-D curve")
    if not np.all(np.isfinite(curve)):
        raise ValueError(f"quality: {what} has non-finite values; expected finite numbers")
    return curve


def channel_quality(
    blocked: Sequence[float] | np.ndarray,
    detailed: Sequence[float] | np.ndarray,
    references: Sequence[Sequence[float] | np.ndarray],
    *,
    fps: float,
    range_scale: float = 1.0,
) -> ChannelQuality:
    """Measure one detailed channel (definitions in :class:`ChannelQuality`).

    Parameters
    ----------
    blocked, detailed : 1-D array-like
        The blocked curve and the output, same length T >= 1.
    references : sequence of 1-D array-like
        The channel's reference curves as loaded (before range match); may be empty.
    fps : float
        Frames per second of the curves (hold frames are defined by a slope per second).
    range_scale : float, optional
        The range-match scale the sampler used, reported as given.

    Returns
    -------
    ChannelQuality

    Raises
    ------
    ValueError
        Curves that are not 1-D, not finite, of different lengths or empty; fps not > 0.
    """
    b = _as_curve(blocked, "blocked")
    s = _as_curve(detailed, "detailed")
    if b.size == 0 or s.shape != b.shape:
        raise ValueError(f"quality: blocked has {b.size} frames and detailed {s.size}; expected the same number, >= 1")
    if not (isinstance(fps, numbers.Real) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"quality: fps={fps!r}; expected a number > 0")
    refs = [_as_curve(r, f"references[{i}]") for i, r in enumerate(references)]

    deviation = s - b
    blocked_range = float(b.max() - b.min())
    trace_rms = float(np.sqrt(np.mean(np.square(deviation))))

    holds = hold_frames(b, fps)
    levels = b[holds]
    frozen = fraction(frozen_frames(s), holds)
    hold_jerk = rms(third_differences(s, holds))
    hold_steps = step_sizes(s)[holds]

    ref_steps: list[np.ndarray] = []
    for r in refs:
        band = in_level_band(r, levels)
        pair = band[1:] & band[:-1]
        ref_steps.append(np.abs(np.diff(r))[pair] if r.size > 1 else np.zeros(0))
    steps_ref = np.concatenate(ref_steps) if ref_steps else np.zeros(0)
    jerks_ref = reference_jerks(refs, levels)
    reference_jerk = rms(jerks_ref)
    ratio = hold_jerk_ratio(hold_jerk, jerks_ref)

    runs = hold_periodicity(b, s, fps)
    scores = [r.periodicity for r in runs if r.periodicity is not None]

    half = steps_ref.size // 2
    floor = ks_distance(steps_ref[:half], steps_ref[half:]) if half else None

    ref_frames = sum(r.size for r in refs)
    ref_min = min((float(r.min()) for r in refs if r.size), default=None)
    ref_max = max((float(r.max()) for r in refs if r.size), default=None)
    coverage = None
    if ref_min is not None:
        lo, hi = float(b.min()), float(b.max())
        if hi > lo:
            coverage = max(0.0, min(hi, ref_max) - max(lo, ref_min)) / (hi - lo)
        else:
            coverage = 1.0 if ref_min <= lo <= ref_max else 0.0

    return ChannelQuality(
        frames=int(b.size),
        blocked_range=blocked_range,
        trace_rms=trace_rms,
        trace_max=float(np.max(np.abs(deviation))),
        trace_rms_over_range=trace_rms / blocked_range if blocked_range > 0 else None,
        hold_frames=int(np.count_nonzero(holds)),
        frozen_hold_fraction=frozen,
        reference_frozen_fraction=float(np.mean(steps_ref < FROZEN_STEP)) if steps_ref.size else None,
        hold_jerk=hold_jerk,
        reference_jerk=reference_jerk,
        reference_jerk_runs=int(jerks_ref.size),
        hold_jerk_ratio=ratio,
        start_jump=float(abs(deviation[0])),
        end_jump=float(abs(deviation[-1])),
        reference_frames=int(ref_frames),
        reference_min=ref_min,
        reference_max=ref_max,
        reference_coverage=coverage,
        range_scale=float(range_scale),
        realism_ks=ks_distance(hold_steps, steps_ref),
        realism_floor=floor,
        hold_steps=int(hold_steps.size),
        reference_steps=int(steps_ref.size),
        periodicity_runs=runs,
        periodicity=float(np.mean(scores)) if scores else None,
        periodicity_worst=worst_periodicity(runs),
    )
