"""The public sampler functions: check and plan the arguments, warn, then run an engine (private).

:func:`detail` / :func:`detail_brute_force` (one channel) and :func:`detail_twins` /
:func:`detail_twins_brute_force` (two coupled twins) differ only in the engine that
runs the plan, so each pair is made here with one signature and one docstring.
"""

from __future__ import annotations

import warnings
from typing import Callable

import numpy as np

from pikupiku_usd.errors import PikupikuWarning
from pikupiku_usd.options import DEFAULTS
from pikupiku_usd.sampler import _brute, _engine
from pikupiku_usd.sampler._plan import Plan, TwinPlan, plan as _plan, plan_twins as _plan_twins


def emit(plan: Plan | TwinPlan) -> None:
    """Warn the plan's notes (of both twins), from the calling thread."""
    for one in (plan.a, plan.b) if isinstance(plan, TwinPlan) else (plan,):
        for note in one.warnings:
            warnings.warn(note, PikupikuWarning, stacklevel=4)


_DOC_OPTIONS = """
    window : int, optional
        Sampling window size N, odd and >= 3.
    alpha : float, optional
        Weight in [0, 1] of the left (already synthesized) part of the window;
        ``1 - alpha`` weighs the right (blocked) part.
    sigma : float or None, optional
        Width of the Gaussian falloff; None means ``window / 6.4`` (of the window
        actually used, see Warns).
    k : int, optional
        Pick uniformly among the k nearest patches (>= 1; 1 is deterministic).
    mode : {'lively', 'paper'}, optional
        Lively mode (cut window, guard, level match, band) or the paper's four steps.
    guard : int or None, optional
        Lively mode: a patch whose centre frame one of the last ``guard`` steps
        copied is not a candidate (unless none would be left); None means the
        window actually used, 0 turns it off.
    range : {'match', 'reference'} or None, optional
        ``match`` brings the references to the blocked levels first
        (:func:`level_match`); None means ``match`` in lively mode and
        ``reference`` (as recorded) in paper mode.
    band : float or None, optional
        Lively mode: only patches whose centre is within ``band`` of the blocked
        value are candidates (unless none is); None is off.
    lively : {3, 4} or None, optional
        Lively mode's version (None: 4). Version 4 draws the guard's tenure at every
        step, ``G_t = min(G + r_t, T)`` with ``G`` the guard and ``r_t`` uniform in
        ``0 .. 12 G``, from the channel's generator (docs/algorithm.md, "Version 4");
        3 is version 3 exactly. The sampler returns the sampled curve; version 4's
        finish (drift removal, roughness match) is :func:`roughness_match`, applied
        by the pipeline."""

_DOC_RAISES = """
    Raises
    ------
    SamplerError
        On an even or < 3 window, alpha outside [0, 1], a non-positive sigma,
        k < 1, an unknown mode or range, a negative or non-integer guard, a
        non-positive or non-finite band, lively not 3, 4 or None, guard, band or
        lively given with mode='paper', an
        invalid seed, a level-match scale that would be infinite, non-finite values
        in ``blocked`` or a reference (naming which reference and index), an empty
        ``blocked`` or ``references``, no reference long enough to give a patch, or
        values so far apart that distances would overflow."""

_DOC_WARNS = """
    Warns
    -----
    PikupikuWarning
        Once (per channel), if T < window: the largest odd window that fits (T or
        T - 1) is used; if that is below 3 the curve is returned unchanged.
"""

_DOC_ONE = (
    """
    Parameters
    ----------
    blocked : array_like of float, shape (T,)
        The blocked curve of one channel.
    references : sequence of array_like of float
        One or more reference curves for the channel, in the blocked curve's units
        and frame rate. A reference shorter than the window gives no patch."""
    + _DOC_OPTIONS
    + """
    seed : None or int, optional
        Seed of ``numpy.random.default_rng`` for ``k > 1`` and version 4's tenure
        (None: 0 in version 4, fresh entropy otherwise); unused when ``k == 1`` in
        paper mode and version 3.
    channel : str or None, optional
        Name of the channel, used only in warnings and error messages.

    Returns
    -------
    numpy.ndarray of float64, shape (T,)
        A new array: the detailed curve. Every value is copied from a reference.
"""
    + _DOC_RAISES
    + _DOC_WARNS
)

_DOC_TWINS = (
    """
    Parameters
    ----------
    blocked_a, blocked_b : array_like of float, shape (T,)
        The blocked curves of the left twin (A: ``Left``, ``_L``) and the other (B).
    references_a, references_b : sequence of array_like of float
        Each twin's reference curves, from the same recording segments in the same
        order: the same number of curves, with equal lengths, so that a patch
        position ``(r, p)`` means one moment of one recording for both."""
    + _DOC_OPTIONS
    + """
    couple_tolerance : float, optional
        A step is joint when ``|bA[u] - bB[u]| <= couple_tolerance`` for every
        existing right-part frame ``u = t .. min(T-1, t+h)``.
    seed : None, int or (int or None, int or None), optional
        Seeds of each twin's ``numpy.random.default_rng`` for ``k > 1`` (one value:
        the same seed for both generators); a joint step draws from A's only, and
        version 4's tenure (one a step, for both) is drawn from A's.
    channel : str, (str, str) or None, optional
        Names of the twins (one value: both), used only in warnings and errors.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray) of float64, shape (T,) each
        New arrays: the detailed curves of A and B.
"""
    + _DOC_RAISES
    + """ Also on ``mode='paper'`` (twins are lively only), a negative or non-finite
        ``couple_tolerance``, blocked curves of different lengths, or references
        of different lengths.
"""
    + _DOC_WARNS
)


def _entry_point(run: Callable, name: str, summary: str) -> Callable[..., np.ndarray]:
    def entry(
        blocked,
        references,
        *,
        window: int = DEFAULTS["window"],
        alpha: float = DEFAULTS["alpha"],
        sigma: float | None = DEFAULTS["sigma"],
        k: int = DEFAULTS["k"],
        mode: str = DEFAULTS["mode"],
        guard: int | None = DEFAULTS["guard"],
        range: str | None = DEFAULTS["range"],
        band: float | None = DEFAULTS["band"],
        lively: int | None = DEFAULTS["lively"],
        seed=None,
        channel: str | None = None,
    ) -> np.ndarray:
        plan = _plan(
            blocked, references, window=window, alpha=alpha, sigma=sigma, k=k,
            mode=mode, guard=guard, range=range, band=band, lively=lively, seed=seed, channel=channel,
        )
        emit(plan)
        return run(plan)

    entry.__name__ = entry.__qualname__ = name
    entry.__doc__ = summary + _DOC_ONE
    return entry


def _twin_entry_point(run: Callable, name: str, summary: str) -> Callable[..., tuple[np.ndarray, np.ndarray]]:
    def entry(
        blocked_a,
        blocked_b,
        references_a,
        references_b,
        *,
        window: int = DEFAULTS["window"],
        alpha: float = DEFAULTS["alpha"],
        sigma: float | None = DEFAULTS["sigma"],
        k: int = DEFAULTS["k"],
        mode: str = DEFAULTS["mode"],
        guard: int | None = DEFAULTS["guard"],
        range: str | None = DEFAULTS["range"],
        band: float | None = DEFAULTS["band"],
        lively: int | None = DEFAULTS["lively"],
        couple_tolerance: float = DEFAULTS["couple_tolerance"],
        seed=None,
        channel=None,
    ) -> tuple[np.ndarray, np.ndarray]:
        plan = _plan_twins(
            blocked_a, blocked_b, references_a, references_b, window=window, alpha=alpha, sigma=sigma, k=k,
            mode=mode, guard=guard, range=range, band=band, lively=lively, couple_tolerance=couple_tolerance, seed=seed,
            channel=channel,
        )
        emit(plan)
        return run(plan)

    entry.__name__ = entry.__qualname__ = name
    entry.__doc__ = summary + _DOC_TWINS
    return entry


detail = _entry_point(
    _engine.run,
    "detail",
    """Detail one channel: the sampler of docs/algorithm.md, with a fast exact search.

    Returns the same frames as :func:`detail_brute_force` (bit for bit): the search
    prunes patches only on safe lower bounds of their distance.
""",
)

detail_brute_force = _entry_point(
    _brute.run,
    "detail_brute_force",
    """Detail one channel by exhaustive search over all patches (plain NumPy).

    The reference implementation and test oracle of :func:`detail`: at every choice
    it computes the distance to every patch as
    ``d += w[j] * abs(P[:, j] - W[j])`` for ``j = 0 .. N-1`` and takes the first
    minimum (or ranks by ``(distance, r, p)`` for ``k > 1``).
""",
)

detail_twins = _twin_entry_point(
    _engine.run_twins,
    "detail_twins",
    """Detail two twins coupled where their blocking agrees (docs/algorithm.md rule 7), with the fast exact search.

    At a joint step one patch position is chosen for both by ``dA + dB`` (each
    twin's lively distance summed on its own, then added), and each copies its own
    value there; every other step is two independent lively steps. Each twin keeps
    its own level match, patches, guard list and generator. Returns the same frames
    as :func:`detail_twins_brute_force` (bit for bit).
""",
)

detail_twins_brute_force = _twin_entry_point(
    _brute.run_twins,
    "detail_twins_brute_force",
    """Detail two coupled twins by exhaustive search (plain NumPy): the oracle of :func:`detail_twins`.
""",
)
