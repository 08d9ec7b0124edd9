"""Many channels at once, spread over threads (the compiled search releases the GIL) (private)."""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from pikupiku_usd.errors import SamplerError
from pikupiku_usd.options import SamplerOptions
from pikupiku_usd.sampler import _engine
from pikupiku_usd.sampler._entry import emit
from pikupiku_usd.sampler._plan import Plan, TwinPlan, is_integer, plan as _plan, plan_twins as _plan_twins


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


def _check(jobs: Sequence, pairs: Sequence, workers) -> list[tuple[int, int]]:
    if workers is not None and (not is_integer(workers) or workers < 1):
        raise SamplerError(f"sampler: workers={workers!r}; expected an integer >= 1, or None for one per CPU core")
    for i, job in enumerate(jobs):
        if not isinstance(job, ChannelJob):
            raise SamplerError(f"sampler: jobs[{i}] is a {type(job).__name__}; expected a ChannelJob")
        if not isinstance(job.options, SamplerOptions):
            raise SamplerError(
                f"sampler (channel {job.name!r}): options is a {type(job.options).__name__}; expected a SamplerOptions"
            )
    checked: list[tuple[int, int]] = []
    paired: set[int] = set()
    for n, pair in enumerate(pairs):
        try:
            a, b = (int(x) if is_integer(x) else None for x in pair)
        except (TypeError, ValueError):
            a = b = None
        if a is None or b is None or not (0 <= a < len(jobs) and 0 <= b < len(jobs)) or a == b:
            raise SamplerError(f"sampler: pairs[{n}] = {pair!r}; expected two different job indices (A, B) below {len(jobs)}")
        if a in paired or b in paired:
            raise SamplerError(f"sampler: pairs[{n}] = {pair!r}: a job may be in one pair only")
        first, second = (dataclasses.replace(jobs[i].options, seed=None) for i in (a, b))
        if first != second:
            raise SamplerError(
                f"sampler: pairs[{n}]: twins {jobs[a].name!r} and {jobs[b].name!r} have different options "
                f"({first} and {second}); expected the same options but the seed: detail them alone"
            )
        paired.update((a, b))
        checked.append((a, b))
    return checked


def detail_many(
    jobs: Sequence[ChannelJob],
    *,
    pairs: Sequence[tuple[int, int]] = (),
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[np.ndarray]:
    """Detail many channels, spread over threads (the compiled search releases the GIL).

    Parameters
    ----------
    jobs : sequence of ChannelJob
        The channels, each with its own references and options.
    pairs : sequence of (int, int), optional
        Twins to couple (:func:`pikupiku_usd.sampler.detail_twins`): indices into
        ``jobs`` of the left twin A and the other B. Each job is in at most one
        pair, and a pair's options are equal but for the seed (each twin's own).
    workers : int or None, optional
        Number of threads; None means one per CPU core (at most one per task).
    progress : callable or None, optional
        Called as ``progress(done, total)`` (in channels) from the calling thread
        after each channel or pair of twins finishes.

    Returns
    -------
    list of numpy.ndarray
        The detailed curves, in job order. The result does not depend on
        ``workers`` or on scheduling: each channel (or pair) is computed on its
        own, with its own generator when ``k > 1``.

    Raises
    ------
    SamplerError
        As :func:`detail` or :func:`detail_twins`, naming the channel; all jobs are
        checked, in order, before any is run. Also if ``workers`` is not an integer
        >= 1, or ``pairs`` is not as described.

    Warns
    -----
    PikupikuWarning
        As :func:`detail`, emitted from the calling thread, in job order, naming
        the channel.
    """
    jobs = list(jobs)
    pairs = _check(jobs, pairs, workers)
    partner = {a: b for a, b in pairs}
    in_pair = {b for _, b in pairs} | set(partner)
    tasks: list[tuple[tuple[int, ...], Plan | TwinPlan]] = []
    for i, job in enumerate(jobs):
        if i in partner:
            other = jobs[partner[i]]
            options = job.options.twin_kwargs() | {"seed": (job.options.seed, other.options.seed)}
            plan: Plan | TwinPlan = _plan_twins(
                job.blocked, other.blocked, job.references, other.references, **options, channel=(job.name, other.name)
            )
            tasks.append(((i, partner[i]), plan))
        elif i not in in_pair:
            tasks.append(((i,), _plan(job.blocked, job.references, channel=job.name, **job.options.as_kwargs())))
    # Validation and warnings happen here, in the calling thread: the workers only
    # run the compiled search, so nothing is warned from another thread.
    for _, plan in tasks:
        emit(plan)
    total = len(jobs)
    results: list[np.ndarray | None] = [None] * total
    if not tasks:
        return []

    def run(plan: Plan | TwinPlan) -> tuple[np.ndarray, ...]:
        return _engine.run_twins(plan) if isinstance(plan, TwinPlan) else (_engine.run(plan),)

    n_threads = min(len(tasks), workers if workers is not None else (os.cpu_count() or 1))
    _engine.compile_kernels()  # once, here, rather than racing in the workers
    done = 0

    def finish(where: tuple[int, ...], curves: tuple[np.ndarray, ...]) -> None:
        nonlocal done
        for i, curve in zip(where, curves):
            results[i] = curve
        done += len(where)
        if progress is not None:
            progress(done, total)

    if n_threads == 1:
        for where, plan in tasks:
            finish(where, run(plan))
        return results
    pool = ThreadPoolExecutor(max_workers=n_threads, thread_name_prefix="pikupiku-sampler")
    try:
        futures = {pool.submit(run, plan): where for where, plan in tasks}
        for future in as_completed(futures):
            finish(futures[future], future.result())
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return results
