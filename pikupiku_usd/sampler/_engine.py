"""The compiled engine's runs, loaded on first use, and what numba's cache holds of it (private).

Two engines run the same kernels, with the same results bit for bit and the same draws:

* ``"c"``, the extension ``pikupiku_usd.sampler._ckernel`` that ``pip install`` compiles
  (``setup.py``): nothing to compile at run time;
* ``"numba"``, the kernels of ``_kernel.py``, ``_search.py`` and ``_index.py``, compiled
  by numba at the first run (about a minute) and then loaded from numba's cache: the
  fallback where the extension was not built (no C compiler at install time).

The environment variable ``PIKUPIKU_SAMPLER_ENGINE`` chooses: ``numba`` always takes
numba's; ``c``, or unset, takes the extension when it is there, else numba's.
"""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np

from pikupiku_usd.options import SamplerOptions
from pikupiku_usd.sampler._choice import ENGINE_VARIABLE, ENGINES, KERNELS, _c_extension, engine
from pikupiku_usd.sampler._plan import Plan, TwinPlan, plan, plan_twins

__all__ = ["ENGINE_VARIABLE", "ENGINES", "KERNELS", "engine", "kernels", "run", "run_twins", "compile_kernels",
           "kernels_cached"]


def kernels():
    """The kernels of the engine a run uses, by the names in ``KERNELS``."""
    if engine() == "c":
        return _c_extension()
    from pikupiku_usd.sampler import _index, _kernel

    return SimpleNamespace(**vars(_kernel.kernels()), **vars(_index.kernels()))


def run(plan: Plan) -> np.ndarray:
    """The detailed curve of a plan, by the compiled exact search."""
    from pikupiku_usd.sampler import _kernel

    return _kernel.run(plan)


def run_twins(plan: TwinPlan) -> tuple[np.ndarray, np.ndarray]:
    """The detailed curves of two coupled twins, by the compiled exact search."""
    from pikupiku_usd.sampler import _kernel

    return _kernel.run_twins(plan)


def compile_kernels() -> None:
    """Compile (or load from numba's cache) every kernel in the calling thread: both modes and twins.

    With the C extension there is nothing to compile: the tiny runs below take well under a millisecond.
    """
    for options in (SamplerOptions(window=3, mode="paper"), SamplerOptions(window=3, mode="lively", k=2, band=0.5, seed=0)):
        run(plan(np.zeros(5), [np.arange(8.0)], **options.as_kwargs(), channel=None))
    twins = SamplerOptions(window=3, mode="lively", k=2, band=0.5, seed=0).twin_kwargs()
    run_twins(plan_twins(np.zeros(5), np.zeros(5), [np.arange(8.0)], [np.arange(8.0)], **twins, channel=None))


def kernels_cached() -> bool:
    """Whether a run finds its kernels compiled: the C extension, or numba's cache holding them.

    For numba, read from the cache's index files of the kernels a run calls from Python
    (numba's own layout; the functions they call are compiled into them): a stale entry
    (another numba version or CPU) still compiles, silently, but a fresh install or a
    cleared cache is told apart. Imports numba (about 0.3 s).
    """
    if engine() == "c":
        return True
    from pikupiku_usd.sampler import _kernel

    for function in _kernel.ENTRY_KERNELS:
        cache = getattr(function, "_cache", None)
        index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
        if index is not None and not os.path.exists(index):
            return False
    return True
