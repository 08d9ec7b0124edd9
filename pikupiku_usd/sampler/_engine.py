"""The compiled engine a run uses, loaded on first use, and what numba's cache holds of it (private).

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

import importlib
import os
from types import SimpleNamespace

import numpy as np

from pikupiku_usd.errors import SamplerError
from pikupiku_usd.options import SamplerOptions
from pikupiku_usd.sampler._plan import Plan, TwinPlan, plan, plan_twins

#: The environment variable that chooses the engine.
ENGINE_VARIABLE = "PIKUPIKU_SAMPLER_ENGINE"
ENGINES = ("c", "numba")
#: The names every engine gives its kernels (the C extension's functions, numba's dispatchers).
KERNELS = ("paper", "lively", "twins", "part_sums", "block_envelopes", "coarser_envelopes", "keys", "unpack")

_extension: list = []  # [module or None], once imported or found missing


def _c_extension():
    """The compiled extension, or None where it was not built."""
    if not _extension:
        try:
            _extension.append(importlib.import_module("pikupiku_usd.sampler._ckernel"))
        except ImportError:
            _extension.append(None)
    return _extension[0]


def engine() -> str:
    """The engine a run uses: ``"c"`` (the extension) or ``"numba"`` (see the module docstring)."""
    asked = os.environ.get(ENGINE_VARIABLE, "").strip().lower()
    if asked not in ("", *ENGINES):
        raise SamplerError(f"{ENGINE_VARIABLE}={asked!r}: set it to 'c' or 'numba', or leave it unset")
    if asked == "numba":
        return "numba"
    return "c" if _c_extension() is not None else "numba"


def kernels():
    """The kernels of the engine a run uses, by the names in ``KERNELS``."""
    if engine() == "c":
        return _c_extension()
    from pikupiku_usd.sampler import _index, _jit, _kernel

    _jit.materialise()  # numba imported (~0.3 s) only now: the C engine never needs it
    return SimpleNamespace(
        paper=_kernel.paper,
        lively=_kernel.lively,
        twins=_kernel.twins,
        part_sums=_index.part_sums,
        block_envelopes=_index.block_envelopes,
        coarser_envelopes=_index.coarser_envelopes,
        keys=_index._keys,
        unpack=_index._unpack,
    )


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
