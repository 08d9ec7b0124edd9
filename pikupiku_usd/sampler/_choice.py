"""Which compiled engine a run uses, and its kernels (private): the one place that chooses.

Two engines run the same kernels, with the same results bit for bit and the same draws:

* ``"c"``, the extension ``pikupiku_usd.sampler._ckernel`` that ``pip install`` compiles
  (``setup.py``): nothing to compile at run time;
* ``"numba"``, the kernels of ``_kernel.py``, ``_search.py`` and ``_index.py``, compiled
  by numba at the first run (about a minute) and then loaded from numba's cache: the
  fallback where the extension was not built (no C compiler at install time).

The environment variable ``PIKUPIKU_SAMPLER_ENGINE`` chooses: ``numba`` always takes
numba's; ``c``, or unset, takes the extension when it is there, else numba's. The kernel
modules ask :func:`chosen` for their kernels, so this module imports none of them.
"""

from __future__ import annotations

import importlib
import os
from typing import Callable

from pikupiku_usd.errors import SamplerError
from pikupiku_usd.sampler import _jit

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


def chosen(numba_kernels: Callable[[], object]):
    """The C extension when the engine is ``"c"``, else ``numba_kernels()`` (numba imported only then).

    A kernel module passes a function that gathers its own kernels by the names in ``KERNELS``,
    called after numba's dispatchers are in place.
    """
    if engine() == "c":
        return _c_extension()
    _jit.materialise()  # numba imported (~0.3 s) only now: the C engine never needs it
    return numba_kernels()
