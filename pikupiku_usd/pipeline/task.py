"""One shot of a batch, wherever it runs: in this process, a pool worker or a Dask worker.

:func:`run_shot` details one shot with :func:`~.shot.detail_file` and turns a project
error into a failed :class:`ShotResult`, so a batch goes on; it collects the shot's
warnings, skips an output that is up to date (``--skip-existing``), and reuses the
run's references loaded once per process.
"""

from __future__ import annotations

import contextlib
import threading
import time
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

from .. import __version__, formats
from .._write_faults import write_error
from ..errors import PikupikuError, PikupikuWarning
from ..mapping import FacsMap
from ..results import DONE, FAILED, SKIPPED
from .run_options import Extras, Review, RunOptions
from .shot import detail_file
from .shots import Shot


@dataclass(frozen=True)
class ShotResult:
    """One shot of a batch: its files, what came of it, and its warnings."""

    input: Path
    output: Path
    status: str
    error: str | None = None
    frames: int = 0
    seconds: float = 0.0
    warnings: tuple[str, ...] = ()
    #: the shot's row of the review page (:class:`pikupiku_usd.review.ShotReview`), when one is asked for
    review: Any = field(default=None, repr=False, compare=False)

    def error_line(self) -> str:
        """The failure as one line naming the shot (``SHOT: message``)."""
        text = self.error or ""
        return text if text.startswith(f"{self.input}:") else f"{self.input}: {text}"

    def review_row(self):
        """The shot's row of the review page: the one its worker made, or its status and error line."""
        from ..errors import one_line
        from ..review import ShotReview

        if self.review is not None:
            return self.review
        return ShotReview(
            input=str(self.input),
            output=str(self.output),
            status=self.status,
            error=one_line(self.error_line()) if self.status == FAILED else None,
        )


# ---------------------------------------------------------------------------
# --skip-existing: does an output already hold what this run would write?


def run_digests(facs_map: FacsMap, options: RunOptions) -> dict[str, Any]:
    """The content hashes of what every shot of a run shares: the map, each reference file and the built-in take.

    Computed once per batch (the provenance of each output records them too).
    """
    from ..reference import builtin
    from .provenance import sha256_of

    references = [s.path for s in facs_map.references] + list(options.references)
    return {
        "map": sha256_of(facs_map.path) if facs_map.path else None,
        "references": [[str(p), sha256_of(p)] for p in references],
        "built_in_take": builtin.sha256(),
    }


def expected_provenance(shot: Shot, facs_map: FacsMap, options: RunOptions, digests: Mapping[str, Any]) -> dict[str, Any]:
    """The parts of the provenance an up-to-date output of ``shot`` records.

    The tool version, the content hashes of the input, the map, every reference
    file and the built-in take (``digests``: :func:`run_digests`), and the run's effective options: what
    decides the output's bytes besides the paths. (The command line as typed is not
    compared: the same options in another order give the same output.)
    """
    from .provenance import sha256_of
    from .shot import run_record

    return {
        "version": __version__,
        "input": sha256_of(shot.input),
        "map": digests["map"],
        "references": digests["references"],
        "built_in_take": digests["built_in_take"],
        "run": run_record(facs_map, options),
    }


def _recorded(record: Mapping[str, Any]) -> dict[str, Any]:
    """The comparable parts of a recorded provenance, shaped as :func:`expected_provenance`."""
    return {
        "version": record.get("version"),
        "input": (record.get("input") or {}).get("sha256"),
        "map": (record.get("map") or {}).get("sha256"),
        "references": [[r.get("path"), r.get("sha256")] for r in record.get("references") or []],
        "built_in_take": (record.get("built_in_take") or {}).get("sha256"),
        "run": record.get("run"),
    }


def _up_to_date(output: Path, expected: Mapping[str, Any]) -> bool:
    """Whether ``output`` exists and records the provenance this run would write."""
    read_provenance = getattr(formats, "read_provenance", None)  # the adapters' reader of what they record
    if read_provenance is None or not output.is_file():
        return False
    try:
        record = read_provenance(output)
    except PikupikuError:
        return False  # unreadable or not ours: redo it
    if not isinstance(record, Mapping):
        return False
    import json

    # through JSON, so a tuple and a list, or 1 and 1.0, compare as the file stores them
    def canonical(value: Any) -> str:
        return json.dumps(value, sort_keys=True, allow_nan=True)

    return expected["input"] is not None and canonical(_recorded(record)) == canonical(expected)


# ---------------------------------------------------------------------------
# One shot, wherever it runs


@dataclass(frozen=True)
class Task:
    """Everything a worker needs for one shot (picklable)."""

    shot: Shot
    facs_map: FacsMap
    options: RunOptions
    argv: tuple[str, ...] | None
    skip_existing: bool
    digests: Mapping[str, Any]
    #: the shot's row of the review page to make (its ``folder`` None: the batch writes the page)
    review: Review | None = None


#: reference libraries of this process, the most recent last: a worker loads a run's
#: references once for all its shots (a few kept, for long-lived Dask workers)
_libraries: OrderedDict[tuple, Any] = OrderedDict()
_libraries_lock = threading.Lock()
_LIBRARIES_KEPT = 4


def _library(task: Task):
    """The run's :class:`ReferenceLibrary` in this process, shared by its shots.

    Keyed by the references' paths, options and content hashes, so a file changed
    between two batches on the same worker is read again.
    """
    from ..reference.library import ReferenceLibrary

    m = task.facs_map
    key = (m.label, m.match, m.references, task.options.references, repr(task.digests["references"]))
    with _libraries_lock:
        library = _libraries.get(key)
        if library is None:
            library = _libraries[key] = ReferenceLibrary.for_run(m, task.options.references)
            while len(_libraries) > _LIBRARIES_KEPT:
                _libraries.popitem(last=False)
        _libraries.move_to_end(key)
    return library


_sinks = threading.local()
_hook_lock = threading.Lock()
_ALWAYS = ("always", None, PikupikuWarning, None, 0)


@contextlib.contextmanager
def _thread_warnings() -> Iterator[list[str]]:
    """Collect this thread's project warnings (Dask runs several shots at once in threads).

    ``warnings.catch_warnings`` swaps process-wide state and cannot be used from
    threads; instead one hook, installed once, hands each project warning to the
    list of the thread that raised it.
    """
    with _hook_lock:
        if not getattr(warnings.showwarning, "_pikupiku_batch", False):
            original = warnings.showwarning

            def show(message, category, filename, lineno, file=None, line=None):
                sink = getattr(_sinks, "messages", None)
                if sink is not None and issubclass(category, PikupikuWarning):
                    sink.append(str(message))
                else:
                    original(message, category, filename, lineno, file, line)

            show._pikupiku_batch = True  # type: ignore[attr-defined]
            warnings.showwarning = show
        if not warnings.filters or warnings.filters[0] != _ALWAYS:
            warnings.filters.insert(0, _ALWAYS)
            warnings._filters_mutated()  # type: ignore[attr-defined]
    _sinks.messages = []
    try:
        yield _sinks.messages
    finally:
        _sinks.messages = None


@contextlib.contextmanager
def _process_warnings() -> Iterator[list[str]]:
    """Collect the project warnings of a shot run in a process's only working thread."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PikupikuWarning)
        messages: list[str] = []
        yield messages
    for w in caught:
        if issubclass(w.category, PikupikuWarning):
            messages.append(str(w.message))
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def run_shot(task: Task, collect: Callable[[], contextlib.AbstractContextManager] = _process_warnings) -> ShotResult:
    """Detail one shot; a project error becomes a failed result, never an exception."""
    shot = task.shot
    started = time.perf_counter()
    messages: list[str] = []
    try:
        with collect() as messages:
            expected = expected_provenance(shot, task.facs_map, task.options, task.digests) if task.skip_existing else None
            if expected is not None and _up_to_date(shot.output, expected):
                return ShotResult(shot.input, shot.output, SKIPPED, seconds=time.perf_counter() - started)
            try:
                shot.output.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise write_error(exc.filename or shot.output.parent, exc, doing="cannot create the output folder") from None
            summary = detail_file(
                shot.input, shot.output, task.facs_map, task.options,
                argv=list(task.argv) if task.argv is not None else None, library=_library(task),
                extras=Extras(review=task.review),
            )
    except PikupikuError as exc:
        return ShotResult(shot.input, shot.output, FAILED, error=str(exc), seconds=time.perf_counter() - started,
                          warnings=tuple(messages))
    except OSError as exc:
        return ShotResult(shot.input, shot.output, FAILED, error=f"{exc.filename or shot.output}: {exc.strerror or exc}",
                          seconds=time.perf_counter() - started, warnings=tuple(messages))
    return ShotResult(shot.input, shot.output, DONE, frames=summary.frames, seconds=time.perf_counter() - started,
                      warnings=tuple(messages), review=summary.review)


def run_shot_in_thread(task: Task) -> ShotResult:
    """:func:`run_shot` as a Dask task (Dask workers run tasks in threads)."""
    return run_shot(task, collect=_thread_warnings)


def warm_up() -> None:
    """Import both format adapters and load (or compile) the sampler's kernels.

    A worker calls this once when it starts, so no shot pays for it: the C extension's
    kernels, or numba's from its cache, filled by the parent process before it fanned out.
    """
    import importlib

    for module in sorted({m for _, m in formats.ADAPTERS.values()}):
        importlib.import_module(f"{formats.__name__}.{module}")
    from ..sampler import compile_kernels

    compile_kernels()
