"""The compiled engine, loaded on first use, and what numba's cache holds of it (private)."""

from __future__ import annotations

import os

import numpy as np

from pikupiku_usd.options import SamplerOptions
from pikupiku_usd.sampler._plan import Plan, TwinPlan, plan, plan_twins


def run(plan: Plan) -> np.ndarray:
    """The detailed curve of a plan, by the compiled exact search."""
    # Imported here so that importing the package does not import numba (~0.3 s).
    from pikupiku_usd.sampler import _kernel

    return _kernel.run(plan)


def run_twins(plan: TwinPlan) -> tuple[np.ndarray, np.ndarray]:
    """The detailed curves of two coupled twins, by the compiled exact search."""
    from pikupiku_usd.sampler import _kernel

    return _kernel.run_twins(plan)


def compile_kernels() -> None:
    """Compile (or load from numba's cache) every kernel in the calling thread: both modes and twins."""
    for options in (SamplerOptions(window=3, mode="paper"), SamplerOptions(window=3, mode="lively", k=2, band=0.5, seed=0)):
        run(plan(np.zeros(5), [np.arange(8.0)], **options.as_kwargs(), channel=None))
    twins = SamplerOptions(window=3, mode="lively", k=2, band=0.5, seed=0).twin_kwargs()
    run_twins(plan_twins(np.zeros(5), np.zeros(5), [np.arange(8.0)], [np.arange(8.0)], **twins, channel=None))


def kernels_cached() -> bool:
    """Whether numba's cache holds the compiled kernels, so a run loads them instead of compiling.

    Read from the cache's index files of the kernels a run calls from Python (numba's own
    layout; the functions they call are compiled into them): a stale entry (another numba
    version or CPU) still compiles, silently, but a fresh install or a cleared cache is told
    apart. Imports numba (about 0.3 s).
    """
    from pikupiku_usd.sampler import _kernel

    for function in _kernel.ENTRY_KERNELS:
        cache = getattr(function, "_cache", None)
        index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
        if index is not None and not os.path.exists(index):
            return False
    return True
