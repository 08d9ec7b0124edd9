"""Dask worker preload: ``dask worker tcp://HOST:8786 --preload pikupiku_usd.dask_preload``.

At worker start it imports the format adapters (usd-core, pygltflib) and loads the
sampler's compiled kernels (the C extension; with numba's fallback, from numba's cache,
compiling them if the cache is empty), so the first shot a worker gets costs what every
other shot costs. It also
keeps SIGXFSZ ignored, so that a shot writing past the file-size limit fails with
its one line instead of killing the worker.
"""

from __future__ import annotations

from ._signals import ignore_file_size_signal
from .pipeline.task import warm_up


def dask_setup(worker=None) -> None:
    """Called by ``dask worker`` once the preload is imported."""
    ignore_file_size_signal()
    warm_up()
