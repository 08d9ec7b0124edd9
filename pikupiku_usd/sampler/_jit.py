"""numba's ``njit`` for the sampler's kernels, applied only when numba's engine is first used (private).

With the C engine (``_ckernel.c``) a run never calls numba's kernels, so importing numba
(about 0.3 s a process) would be start-up time for nothing. The kernel modules
(``_kernel.py``, ``_search.py``, ``_index.py``) decorate their kernels with :func:`njit`
from here: each is a :class:`Kernel` until :func:`materialise`, which the first call of
any of them (or :func:`pikupiku_usd.sampler._choice.chosen` for numba's engine) runs:
it imports numba, makes every kernel's dispatcher (``numba.njit(**options)``, the same as
decorating it directly) and puts the dispatchers in place of the :class:`Kernel` objects
in the kernel modules, so that numba, compiling one kernel, finds the others it calls
as dispatchers. A :class:`Kernel` held elsewhere (``ENTRY_KERNELS``, a test's import)
forwards its calls and attributes to its dispatcher.
"""

from __future__ import annotations

import functools
import threading

_PENDING: list[Kernel] = []
_LOCK = threading.Lock()
_DONE: list[bool] = []


class Kernel:
    """A function that numba compiles, with the options of :func:`njit`, once numba's engine is used."""

    def __init__(self, function, options: dict):
        functools.update_wrapper(self, function)
        self.function = function
        self.options = options
        self.dispatcher = None

    def __call__(self, *args, **kwargs):
        materialise()
        return self.dispatcher(*args, **kwargs)

    def __getattr__(self, name):  # what numba's dispatcher has (signatures, its cache, ...)
        if name in ("function", "options", "dispatcher") or name.startswith("__"):
            raise AttributeError(name)
        materialise()
        return getattr(self.dispatcher, name)


def njit(**options):
    """``numba.njit(**options)``, applied at :func:`materialise`."""

    def decorate(function):
        with _LOCK:
            if _DONE:  # a kernel module imported after numba's engine was first used
                import numba

                return numba.njit(**options)(function)
            kernel = Kernel(function, options)
            _PENDING.append(kernel)
            return kernel

    return decorate


def materialise() -> None:
    """Import numba and make every kernel numba's dispatcher, in the kernel modules too (once)."""
    if _DONE:
        return
    with _LOCK:
        if _DONE:
            return
        import numba

        for kernel in _PENDING:
            kernel.dispatcher = numba.njit(**kernel.options)(kernel.function)
        for kernel in _PENDING:  # in each kernel's module: its own kernels and those it imported
            namespace = kernel.function.__globals__
            for name, value in list(namespace.items()):
                if isinstance(value, Kernel):
                    namespace[name] = value.dispatcher
        _DONE.append(True)
