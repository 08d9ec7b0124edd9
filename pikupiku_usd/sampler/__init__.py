"""The non-parametric sampler: re-synthesise a blocked curve from reference motion.

This module implements ``ALGORITHM.md`` (the paper's section 3 and its lively
mode): every run of ``window`` consecutive reference frames is a patch, and each
frame of the output is copied from the patch nearest (Gaussian-weighted L1,
``alpha`` on the synthesized left part, ``1 - alpha`` on the blocked right part) to
the window around it.

* ``mode='lively'`` (the default): every frame ``t = 0 .. T-1`` is one step whose
  window is cut at the curve's ends; a patch whose centre frame was copied in the
  last ``guard`` steps is not a candidate, nor (with ``band``) one whose centre is
  farther than ``band`` from the blocked value, unless that would leave none; with
  ``range='match'`` (the default here) the references are first scaled up to the
  blocked curve's range by :func:`range_scale`.
* ``mode='paper'``: the paper's four steps, a start patch chosen on the right part
  of the first window, a scan, and a finish patch chosen on the left part.

Two implementations of the same contract live here:

* :func:`detail_brute_force`: plain NumPy, an exhaustive search over all patches
  at every choice (:mod:`pikupiku_usd.sampler._brute`). It is the reference and the
  test oracle.
* :func:`detail` (the default): a compiled exact search with pruning that returns
  bit-for-bit the same frames; how it prunes, and why that is exact, is described
  once, in :mod:`pikupiku_usd.sampler._search`.

Random choice among the k nearest (``k > 1``), one exact rule shared by both:
every choice (paper: start, each scan frame in order, finish; lively: each frame in
order) ranks the candidates by ``(distance, r, p)`` (a stable sort of the distances
in patch order), keeps the first ``k_eff = min(k, number of candidates)``, and
takes the one at rank ``rng.integers(k_eff)``, one scalar draw per choice from a
single ``numpy.random.default_rng(seed)`` made for the channel. With ``k == 1`` nothing
is drawn and ``seed`` is unused.
"""

from __future__ import annotations

import os
import warnings
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from pikupiku_usd.sampler import _brute
from pikupiku_usd.sampler._plan import Plan, gaussian_falloff, is_integer, plan as _plan, range_scale
from pikupiku_usd.errors import PikupikuWarning, SamplerError
from pikupiku_usd.options import DEFAULTS, SamplerOptions

__all__ = ["ChannelJob", "detail", "detail_brute_force", "detail_many", "gaussian_falloff", "kernels_cached", "range_scale"]

@dataclass(frozen=True)
class ChannelJob:
    """One channel for :func:`detail_many`.

    Parameters
    ----------
    name : str
        Channel name, used in warnings and error messages.
    blocked : numpy.ndarray
        The blocked curve (1-D).
    references : tuple of numpy.ndarray
        The channel's reference curves (each 1-D).
    options : SamplerOptions
        Every sampler option for this channel (mode, window, alpha, ..., seed).
    """

    name: str
    blocked: np.ndarray
    references: tuple[np.ndarray, ...]
    options: SamplerOptions = field(default_factory=SamplerOptions)


def _emit(plan: Plan) -> None:
    for note in plan.warnings:
        warnings.warn(note, PikupikuWarning, stacklevel=3)


# ---------------------------------------------------------------------------
# The fast path


def _run_fast(plan: Plan) -> np.ndarray:
    # Imported here so that importing the package does not import numba (~0.3 s).
    from pikupiku_usd.sampler import _kernel

    return _kernel.run(plan)


def _compile() -> None:
    """Compile (or load from numba's cache) the kernels of both modes in the calling thread."""
    for options in (SamplerOptions(window=3, mode="paper"), SamplerOptions(window=3, mode="lively", k=2, band=0.5, seed=0)):
        _run_fast(_plan(np.zeros(5), [np.arange(8.0)], **options.as_kwargs(), channel=None))


def kernels_cached() -> bool:
    """Whether numba's cache holds the compiled kernels, so a run loads them instead of compiling.

    Read from the cache's index files beside the kernel modules (numba's own layout);
    a stale entry (another numba version or CPU) still compiles, silently, but a
    fresh install or a cleared cache is told apart. Imports numba (about 0.3 s).
    """
    from pikupiku_usd.sampler import _kernel, _search

    for module in (_kernel, _search):
        for function in vars(module).values():
            cache = getattr(function, "_cache", None)
            index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
            if index is not None and not os.path.exists(index):
                return False
    return True


# ---------------------------------------------------------------------------
# Public API

_DOC_PARAMETERS = """
    Parameters
    ----------
    blocked : array_like of float, shape (T,)
        The blocked curve of one channel.
    references : sequence of array_like of float
        One or more reference curves for the channel, in the blocked curve's units
        and frame rate. A reference shorter than the window gives no patch.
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
        Lively mode (cut window, guard, range match, band) or the paper's four steps.
    guard : int or None, optional
        Lively mode: a patch whose centre frame one of the last ``guard`` steps
        copied is not a candidate (unless none would be left); None means the
        window actually used, 0 turns it off.
    range : {'match', 'reference'} or None, optional
        ``match`` scales the references by :func:`range_scale` first; None means
        ``match`` in lively mode and ``reference`` (as recorded) in paper mode.
    band : float or None, optional
        Lively mode: only patches whose centre is within ``band`` of the blocked
        value are candidates (unless none is); None is off.
    seed : None or int, optional
        Seed of ``numpy.random.default_rng`` for ``k > 1``; unused when ``k == 1``.
    channel : str or None, optional
        Name of the channel, used only in warnings and error messages.

    Returns
    -------
    numpy.ndarray of float64, shape (T,)
        A new array: the detailed curve. Every value is copied from a reference.

    Raises
    ------
    SamplerError
        On an even or < 3 window, alpha outside [0, 1], a non-positive sigma,
        k < 1, an unknown mode or range, a negative or non-integer guard, a
        non-positive or non-finite band, guard or band given with mode='paper', an
        invalid seed, a range scale that would be infinite, non-finite values in ``blocked`` or a reference
        (naming which reference and index), an empty ``blocked`` or
        ``references``, no reference long enough to give a patch, or values so far
        apart that distances would overflow.

    Warns
    -----
    PikupikuWarning
        Once, if T < window: the largest odd window that fits (T or T - 1) is used;
        if that is below 3 the curve is returned unchanged.
"""


def _entry_point(run: Callable, name: str) -> Callable[..., np.ndarray]:
    """A public sampler function: check and plan the arguments, warn, then ``run`` the plan.

    :func:`detail` and :func:`detail_brute_force` differ only in the search that runs
    the plan, so they are made here with one signature.
    """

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
        seed=None,
        channel: str | None = None,
    ) -> np.ndarray:
        plan = _plan(
            blocked, references, window=window, alpha=alpha, sigma=sigma, k=k,
            mode=mode, guard=guard, range=range, band=band, seed=seed, channel=channel,
        )
        _emit(plan)
        return run(plan)

    entry.__name__ = entry.__qualname__ = name
    return entry


detail = _entry_point(_run_fast, "detail")
detail_brute_force = _entry_point(_brute.run, "detail_brute_force")

detail.__doc__ = (
    """Detail one channel: the sampler of ALGORITHM.md, with a fast exact search.

    Returns the same frames as :func:`detail_brute_force` (bit for bit): the search
    prunes patches only on safe lower bounds of their distance.
"""
    + _DOC_PARAMETERS
)

detail_brute_force.__doc__ = (
    """Detail one channel by exhaustive search over all patches (plain NumPy).

    The reference implementation and test oracle of :func:`detail`: at every choice
    it computes the distance to every patch as
    ``d += w[j] * abs(P[:, j] - W[j])`` for ``j = 0 .. N-1`` and takes the first
    minimum (or ranks by ``(distance, r, p)`` for ``k > 1``).
"""
    + _DOC_PARAMETERS
)


def detail_many(
    jobs: Sequence[ChannelJob],
    *,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[np.ndarray]:
    """Detail many channels, spread over threads (the compiled search releases the GIL).

    Parameters
    ----------
    jobs : sequence of ChannelJob
        The channels, each with its own references and options.
    workers : int or None, optional
        Number of threads; None means one per CPU core (at most one per job).
    progress : callable or None, optional
        Called as ``progress(done, total)`` from the calling thread after each
        channel finishes.

    Returns
    -------
    list of numpy.ndarray
        The detailed curves, in job order. The result does not depend on
        ``workers`` or on scheduling: each channel is computed on its own, with its
        own generator when ``k > 1``.

    Raises
    ------
    SamplerError
        As :func:`detail`, naming the channel; all jobs are checked, in order,
        before any is run. Also if ``workers`` is not an integer >= 1.

    Warns
    -----
    PikupikuWarning
        As :func:`detail`, emitted from the calling thread, in job order, naming
        the channel.
    """
    jobs = list(jobs)
    if workers is not None and (not is_integer(workers) or workers < 1):
        raise SamplerError(f"sampler: workers={workers!r}; expected an integer >= 1, or None for one per CPU core")
    plans = []
    for i, job in enumerate(jobs):
        if not isinstance(job, ChannelJob):
            raise SamplerError(f"sampler: jobs[{i}] is a {type(job).__name__}; expected a ChannelJob")
        if not isinstance(job.options, SamplerOptions):
            raise SamplerError(
                f"sampler (channel {job.name!r}): options is a {type(job.options).__name__}; expected a SamplerOptions"
            )
        plans.append(_plan(job.blocked, job.references, channel=job.name, **job.options.as_kwargs()))
    # Validation and warnings happen here, in the calling thread: the workers only
    # run the compiled search, so nothing is warned from another thread.
    for plan in plans:
        _emit(plan)
    total = len(plans)
    results: list[np.ndarray | None] = [None] * total
    if total == 0:
        return []
    n_threads = min(total, workers if workers is not None else (os.cpu_count() or 1))
    _compile()  # once, here, rather than racing in the workers
    if n_threads == 1:
        for i, plan in enumerate(plans):
            results[i] = _run_fast(plan)
            if progress is not None:
                progress(i + 1, total)
        return results
    pool = ThreadPoolExecutor(max_workers=n_threads, thread_name_prefix="pikupiku-sampler")
    try:
        futures = {pool.submit(_run_fast, plan): i for i, plan in enumerate(plans)}
        for done, future in enumerate(as_completed(futures), start=1):
            results[futures[future]] = future.result()
            if progress is not None:
                progress(done, total)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return results
