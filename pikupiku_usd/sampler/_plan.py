"""Checking and planning one channel for the sampler's engines (private).

:func:`plan` validates the arguments of :func:`pikupiku_usd.sampler.detail` (and of
its exhaustive twin), applies the short-curve rule and the level match, and returns a
:class:`Plan` that either engine runs. The weights of every kind of step come from
here too, so both engines weigh alike; the exhaustive engine restricts its sums to
the positions that exist on its own, from the step's frame.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from pikupiku_usd.errors import SamplerError
from pikupiku_usd.options import (
    DEFAULTS, LIVELY_DEFAULT, LIVELY_ONLY, LIVELY_VERSIONS, MODES, RANGE_BY_MODE, RANGES, SIGMA_DIVISOR,
)
from pikupiku_usd.sampler.levels import level_match

#: Version 4's guard tenure: at step t the guard holds the last ``G + r_t`` steps, ``r_t`` uniform in ``0 .. TENURE_SPREAD * G``.
TENURE_SPREAD = 12


@dataclass(frozen=True)
class Plan:
    """A validated channel, ready for either engine."""

    channel: str | None
    mode: str
    blocked: np.ndarray
    references: tuple[np.ndarray, ...]  # only those long enough to give a patch; range-matched
    window: int
    weights: np.ndarray  # alpha * g_j left of the centre, (1 - alpha) * g_j from it on
    falloff: np.ndarray  # g_j
    k: int
    seed: object
    guard: int  # lively: frames (at most the curve's length); 0 off (and in paper mode)
    band: float | None  # lively: None off
    lively: int | None  # lively mode's version (3 or 4); None in paper mode
    guards: np.ndarray  # (T,) int64 lively: the guard's tenure G_t at each step (version 3: all ``guard``)
    tenure_guard: int  # the G whose T tenure values this channel's generator drew before any k draw (0: none drawn)
    scale: float  # the level-match scale c applied to the references (1: unchanged)
    warnings: tuple[str, ...]
    unchanged: bool  # curve too short for any window: returned as it is

    @property
    def half(self) -> int:
        return (self.window - 1) // 2

    def generator(self) -> np.random.Generator:
        """The channel's generator as the k draws find it: after the tenure's draws, if this channel made them.

        Version 4 seeds it with 0 when no seed is given (its tenure is drawn at every step).
        """
        seed = 0 if self.seed is None and self.lively == 4 else self.seed
        rng = np.random.default_rng(seed)
        if self.tenure_guard:
            _draw_tenure(rng, self.tenure_guard, self.guards.size)
        return rng

    def paper_weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The weights of the paper's start (right part, g_j), scan and finish (left part, g_j)."""
        left = np.arange(self.window) < self.half
        return np.where(left, 0.0, self.falloff), self.weights, np.where(left, self.falloff, 0.0)


def _draw_tenure(rng: np.random.Generator, base: int, length: int) -> np.ndarray:
    """``r_t`` for ``t = 0 .. T-1``: one call, ``rng.integers(0, TENURE_SPREAD * base + 1, size=T)``."""
    return rng.integers(0, TENURE_SPREAD * base + 1, size=length)


def tenure(seed, lively: int | None, guard: int, length: int) -> tuple[np.ndarray, int]:
    """``(G_t for every step, the G the draws used or 0)`` of a lively channel whose guard (as applied, at most T) is ``guard``.

    Version 3: ``G_t = guard``, nothing drawn. Version 4 with ``guard > 0``: ``G_t = min(guard + r_t, T)``,
    ``r_t`` from ``numpy.random.default_rng(seed)`` (seed None: 0) by :func:`_draw_tenure`
    (docs/algorithm.md, rule 9).
    """
    if lively != 4 or guard == 0:
        return np.full(length, min(guard, length), np.int64), 0
    r = _draw_tenure(np.random.default_rng(0 if seed is None else seed), guard, length)
    return np.minimum(guard + r, length).astype(np.int64), guard


def where(channel: str | None) -> str:
    return f"sampler (channel {channel!r})" if channel is not None else "sampler"


def is_integer(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_finite(value) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:  # an int too large for a float
        return False


def _as_curve(values, what: str, place: str) -> np.ndarray:
    try:
        curve = np.array(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:  # Overflow: an int too large for a float
        raise SamplerError(f"{place}: {what} is not an array of numbers ({exc}); pass a 1-D sequence of floats") from None
    if curve.ndim != 1:
        raise SamplerError(f"{place}: {what} has shape {curve.shape}; expected a 1-D curve (one value per frame)")
    bad = np.flatnonzero(~np.isfinite(curve))
    if bad.size:
        i = int(bad[0])
        raise SamplerError(
            f"{place}: {what} has a non-finite value ({curve[i]}) at index {i} ({bad.size} in all); "
            "expected finite numbers: fill or drop the missing frames first"
        )
    return np.ascontiguousarray(curve)


def gaussian_falloff(window: int, sigma: float) -> np.ndarray:
    """``g_j = exp(-(j - h)^2 / (2 sigma^2))`` for ``j = 0 .. window-1``, ``h = (window-1)//2``."""
    h = (window - 1) // 2
    offsets = np.arange(window, dtype=np.float64) - h
    # For sigma below ~1e-154, 2 sigma^2 underflows to 0: the centre would be 0/0.
    # exp(-0 / x) is exactly 1 for any x > 0, so fixing the centre changes nothing else.
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.exp(-(offsets**2) / (2.0 * sigma * sigma))
    g[h] = 1.0
    return g


def _as_references(references, place: str) -> tuple[np.ndarray, np.ndarray]:
    """``(pool, ends)``: the references end to end (a new float64 array) and where each ends.

    One check of the pooled values, not one a curve: a library of takes may have
    hundreds. On any problem the curves are checked one by one, for the message.
    """
    try:
        arrays = [np.asarray(r, dtype=np.float64) for r in references]
        fine = all(a.ndim == 1 for a in arrays)
    except (TypeError, ValueError, OverflowError):
        fine = False
    if fine:
        pool = np.concatenate(arrays)
        fine = bool(np.isfinite(pool).all())
    if not fine:  # raises, naming the first bad curve and index
        arrays = [_as_curve(r, f"references[{i}]", place) for i, r in enumerate(references)]
        pool = np.concatenate(arrays)
    return pool, np.cumsum([a.size for a in arrays])


def _match_levels(pool: np.ndarray, curve: np.ndarray, place: str) -> tuple[np.ndarray, float]:
    match = level_match(curve, (pool,))
    if not math.isfinite(match.scale):
        raise SamplerError(
            f"{place}: the level match would scale the references by an infinite factor (their 1st to 99th "
            f"percentiles, {match.reference_low:g} to {match.reference_high:g}, are too close against the blocked "
            f"range {curve.min():g} to {curve.max():g}); expected references that move: add some, or use range='reference'"
        )
    return match.apply(pool), match.scale


def _check_options(place, window, alpha, sigma, k, mode, guard, range, band, lively, seed) -> None:
    if mode not in MODES:
        raise SamplerError(f"{place}: mode={mode!r}; expected one of {', '.join(MODES)}")
    if mode == "paper":
        given = [f"{name}={value!r}" for name, value in zip(LIVELY_ONLY, (guard, band, lively)) if value is not None]
        if given:
            raise SamplerError(
                f"{place}: {', '.join(given)} given with mode='paper'; {', '.join(LIVELY_ONLY)} belong to "
                "lively mode: drop them or use mode='lively'"
            )
    if range is not None and range not in RANGES:
        raise SamplerError(f"{place}: range={range!r}; expected None or one of {', '.join(RANGES)}")
    if not is_integer(window) or window < 3 or window % 2 == 0:
        raise SamplerError(f"{place}: window={window!r}; expected an odd integer >= 3 (e.g. {DEFAULTS['window']})")
    if not _is_real(alpha) or not 0.0 <= alpha <= 1.0:
        raise SamplerError(f"{place}: alpha={alpha!r}; expected a number in [0, 1] (e.g. {DEFAULTS['alpha']})")
    if sigma is not None and (not _is_real(sigma) or not _is_finite(sigma) or sigma <= 0):
        raise SamplerError(f"{place}: sigma={sigma!r}; expected a finite number > 0, or None for window / {SIGMA_DIVISOR}")
    if not is_integer(k) or k < 1:
        raise SamplerError(f"{place}: k={k!r}; expected an integer >= 1 (1 picks the nearest patch)")
    if guard is not None and (not is_integer(guard) or guard < 0):
        raise SamplerError(
            f"{place}: guard={guard!r}; expected an integer >= 0 (frames; 0 turns it off), or None for the window"
        )
    if lively is not None and (not is_integer(lively) or lively not in LIVELY_VERSIONS):
        raise SamplerError(
            f"{place}: lively={lively!r}; expected one of {', '.join(map(str, LIVELY_VERSIONS))} (3: version 3's output "
            f"exactly), or None for {LIVELY_DEFAULT}"
        )
    if band is not None and (not _is_real(band) or not _is_finite(band) or band <= 0):
        raise SamplerError(f"{place}: band={band!r}; expected a finite number > 0 (weight units), or None (off)")
    # Only what the docs promise: a Generator (or BitGenerator, SeedSequence) would be
    # shared, not copied, by default_rng, so results would depend on call order and,
    # in detail_many, on thread scheduling.
    if seed is not None and (not is_integer(seed) or seed < 0):
        raise SamplerError(f"{place}: seed={seed!r} is not a valid seed; expected None or an integer >= 0")


def plan(blocked, references, *, window, alpha, sigma, k, mode, guard, range, band, lively=None, seed, channel) -> Plan:
    """Validate one channel's arguments and prepare it (see :func:`pikupiku_usd.sampler.detail`)."""
    place = where(channel)
    _check_options(place, window, alpha, sigma, k, mode, guard, range, band, lively, seed)
    lively = (LIVELY_DEFAULT if lively is None else int(lively)) if mode == "lively" else None
    window, alpha, k = int(window), float(alpha), int(k)
    band = None if band is None else float(band)
    matched = (RANGE_BY_MODE[mode] if range is None else range) == "match"

    curve = _as_curve(blocked, "blocked", place)
    if curve.size == 0:
        raise SamplerError(f"{place}: blocked is empty; expected at least one frame")
    if isinstance(references, (str, bytes)) or not isinstance(references, (Sequence, np.ndarray)):
        raise SamplerError(
            f"{place}: references is a {type(references).__name__}; expected a sequence of 1-D curves (e.g. [curve])"
        )
    if len(references) == 0:
        raise SamplerError(f"{place}: references is empty; expected at least one reference curve")
    pool, ends = _as_references(references, place)
    sizes = np.diff(ends, prepend=0)

    length = curve.size
    notes: list[str] = []
    if length < window:
        fitted = length if length % 2 == 1 else length - 1
        if fitted < 3:
            notes.append(
                f"{place}: the curve has {length} frame(s), fewer than the 3 any window needs; it is returned unchanged"
            )
            empty = np.empty(0)
            return Plan(channel, mode, curve, (), window, empty, empty, k, seed, 0, band, lively,
                        np.zeros(length, np.int64), 0, 1.0, tuple(notes), True)
        notes.append(f"{place}: the curve has {length} frames, fewer than window={window}; using window={fitted} for it")
        window = fitted
    if not (sizes >= window).any():
        lengths = ", ".join(str(size) for size in sizes)
        raise SamplerError(
            f"{place}: no reference is long enough to give a patch of window={window} frames "
            f"(reference lengths: {lengths}); expected at least one reference with >= {window} frames: "
            "add longer reference motion or use a smaller window"
        )
    scale = 1.0
    if matched:  # over every reference, the short ones too
        pool, scale = _match_levels(pool, curve, place)
    usable = tuple(pool[end - size : end] for end, size in zip(ends.tolist(), sizes.tolist()) if size >= window)
    values = pool if len(usable) == sizes.size else np.concatenate(usable)

    lowest = min(float(curve.min()), float(values.min()))
    highest = max(float(curve.max()), float(values.max()))
    # A distance is at most window * (highest - lowest); past the float range it
    # would be inf (or nan) and no patch nearer than another.
    if not math.isfinite(2.0 * window * (highest - lowest)):
        raise SamplerError(
            f"{place}: values range from {lowest:g} to {highest:g}, too wide for finite distances; "
            "expected curves of a sane scale (blendshape weights are about 0 to 1): rescale them"
        )

    g = gaussian_falloff(window, float(window) / SIGMA_DIVISOR if sigma is None else float(sigma))
    left = np.arange(window) < (window - 1) // 2
    weights = np.where(left, alpha * g, (1.0 - alpha) * g)
    # The guarded steps go back at most to step 0: a longer guard is the same guard.
    guard = min((window if guard is None else int(guard)) if mode == "lively" else 0, length)
    guards, tenure_guard = tenure(seed, lively, guard, length)
    return Plan(channel, mode, curve, usable, window, weights, g, k, seed, guard, band, lively,
                guards, tenure_guard, scale, tuple(notes), False)


@dataclass(frozen=True)
class TwinPlan:
    """Two validated channels coupled as twins (docs/algorithm.md rule 7): ``a`` the left, ``b`` the other.

    Both are lively plans of the same length whose references have the same lengths in
    the same order, so a patch position means one moment of one recording for both.
    """

    a: Plan
    b: Plan
    tolerance: float  # a step is joint when the blocked twins are this close over its right part

    @property
    def unchanged(self) -> bool:
        return self.a.unchanged


def _pair(value, what: str, place: str) -> tuple:
    if isinstance(value, tuple):
        if len(value) != 2:
            raise SamplerError(f"{place}: {what} is a tuple of {len(value)}; expected one value for both twins or a pair (A, B)")
        return value
    return value, value


def plan_twins(blocked_a, blocked_b, references_a, references_b, *, couple_tolerance, seed, channel, **options) -> TwinPlan:
    """Validate two twins' arguments and plan each (see :func:`pikupiku_usd.sampler.detail_twins`).

    ``seed`` and ``channel`` are one value for both twins or a pair ``(A, B)``; every
    other option is the same for both.
    """
    names = _pair(channel, "channel", "sampler")
    place = where(f"{names[0]} / {names[1]}" if names[0] is not None else None)
    mode = options.get("mode")
    if mode == "paper":
        raise SamplerError(
            f"{place}: twins are coupled in lively mode only (docs/algorithm.md rule 7); mode='paper' details each "
            "channel alone: use detail() for each, or mode='lively'"
        )
    if not _is_real(couple_tolerance) or not _is_finite(couple_tolerance) or couple_tolerance < 0:
        raise SamplerError(f"{place}: couple_tolerance={couple_tolerance!r}; expected a finite number >= 0 (weight units)")
    seeds = _pair(seed, "seed", place)
    a = plan(blocked_a, references_a, seed=seeds[0], channel=names[0], **options)
    b = plan(blocked_b, references_b, seed=seeds[1], channel=names[1], **options)
    if a.blocked.size != b.blocked.size:
        raise SamplerError(
            f"{place}: the twins' blocked curves have {a.blocked.size} and {b.blocked.size} frames; "
            "expected the same number (twins are channels of one animation)"
        )
    # One tenure a step for the pair, drawn from A's generator; B's is not advanced by it.
    b = dataclasses.replace(b, guards=a.guards, tenure_guard=0)
    lengths_a = [np.asarray(r).size for r in references_a]
    lengths_b = [np.asarray(r).size for r in references_b]
    if lengths_a != lengths_b:
        raise SamplerError(
            f"{place}: the twins' references have lengths {lengths_a[:6]} and {lengths_b[:6]}; expected the same "
            "recording segments for both (the same number of curves with equal lengths, in the same order)"
        )
    return TwinPlan(a, b, float(couple_tolerance))


def joint_steps(blocked_a: np.ndarray, blocked_b: np.ndarray, window: int, tolerance: float) -> np.ndarray:
    """Boolean mask of the twins' joint steps (docs/algorithm.md rule 7).

    Step ``t`` is joint when ``|bA[u] - bB[u]| <= tolerance`` for every existing
    right-part frame ``u = t .. min(T-1, t+h)``, ``h = (window - 1) // 2``.
    """
    a = np.asarray(blocked_a, dtype=np.float64)
    b = np.asarray(blocked_b, dtype=np.float64)
    h = (int(window) - 1) // 2
    close = np.abs(a - b) <= tolerance
    # far[t]: frames from t on that are not close, counted backwards; joint when none in t .. t+h
    apart = np.concatenate([np.cumsum(~close[::-1])[::-1], [0]])
    ends = np.minimum(np.arange(a.size) + h + 1, a.size)
    return (apart[: a.size] - apart[ends]) == 0


def lively_step_weights(plan: Plan) -> np.ndarray:
    """The weights of lively mode's step kinds, one row each, zero where the cut window has no position.

    Row 0: an inner step (the whole window). Row ``c`` for ``1 <= c <= h``: step
    ``t = h - c`` (its first ``c`` positions are before frame 0). Row ``h + c``: step
    ``t = T - 1 - h + c`` (its last ``c`` positions are after frame ``T - 1``).
    """
    h = plan.half
    rows = np.repeat(plan.weights[None, :], 2 * h + 1, axis=0)
    for c in range(1, h + 1):
        rows[c, :c] = 0.0
        rows[h + c, plan.window - c :] = 0.0
    return rows

