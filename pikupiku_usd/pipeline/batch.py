"""Many shots in one run: on this machine's cores, or as tasks on a Dask cluster.

:func:`detail_batch` details every input with :func:`~.shot.detail_file`, so each
output has the bytes the single-file command writes for the same shot. Shots are
independent: one that fails is reported and the others go on; each output is written
atomically, so an interrupted run leaves the finished shots and no partial file.
Finding the inputs and naming the outputs is :mod:`.shots`; one shot, wherever it runs, :mod:`.task`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from .. import __version__, _signals
from ..errors import InputError
from ..mapping import FacsMap
from .run_options import Review, RunOptions
from .shots import Shot, plan_shots
from .task import DONE, FAILED, SKIPPED, ShotResult, Task, run_digests, run_shot, run_shot_in_thread, warm_up

#: how long to try to reach a Dask scheduler
CONNECT_TIMEOUT = "15s"

ResultCallback = Callable[[ShotResult], None]
ProgressCallback = Callable[[int, int], None]


@dataclass(frozen=True)
class BatchSummary:
    """What a batch did, shot by shot, and how long it took."""

    results: tuple[ShotResult, ...]
    seconds: float

    def count(self, status: str) -> int:
        return sum(1 for r in self.results if r.status == status)

    @property
    def ok(self) -> bool:
        return all(r.status != FAILED for r in self.results)

    @property
    def frames(self) -> int:
        return sum(r.frames for r in self.results if r.status == DONE)

    def text(self) -> str:
        n = len(self.results)
        rate = n / self.seconds if self.seconds > 0 else 0.0
        return (
            f"Batch of {n} shot(s): {self.count(DONE)} done, {self.count(FAILED)} failed, "
            f"{self.count(SKIPPED)} skipped (up to date); {self.frames} frames detailed in "
            f"{self.seconds:.1f} s ({rate:.2f} shots/s)."
        )

    def as_dict(self) -> dict[str, Any]:
        """A JSON-compatible record of the batch (the ``--report`` file)."""
        return {
            "tool": "pikupiku-usd",
            "version": __version__,
            "shots": len(self.results),
            "done": self.count(DONE),
            "failed": self.count(FAILED),
            "skipped": self.count(SKIPPED),
            "frames": self.frames,
            "seconds": round(self.seconds, 3),
            "results": [
                {"input": str(r.input), "output": str(r.output), "status": r.status, "error": r.error,
                 "frames": r.frames, "seconds": round(r.seconds, 3), "warnings": list(r.warnings)}
                for r in self.results
            ],
        }


# ---------------------------------------------------------------------------
# Local process pool


def _ignore_stopping_signals() -> None:
    """In a pool worker: the batch process handles Ctrl-C, SIGTERM and SIGHUP.

    It drops the shots not started and waits for the running ones, which finish and
    are written whole: a worker is never stopped in the middle of a shot, so no
    half-done state (a temporary file, a half-renamed pair of glTF files) is left.
    """
    for signum in _signals.SIGNALS:
        signal.signal(signum, signal.SIG_IGN)


#: numerical libraries' own thread pools, one thread each in a worker: the shots are the parallelism
#: (N workers with N BLAS threads each would fight over the cores; Dask's nanny does the same)
_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _worker_environment() -> Iterator[None]:
    """While workers are started: one thread for the numerical libraries, unless the user set it."""
    saved = {name: os.environ.get(name) for name in _ONE_THREAD}
    for name in _ONE_THREAD:
        os.environ.setdefault(name, "1")
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _pool_init() -> None:
    _ignore_stopping_signals()
    _signals.ignore_file_size_signal()  # past the file-size limit a shot fails with EFBIG; the worker lives
    warm_up()


def _run_local(tasks: list[Task], jobs: int, report: Callable[[ShotResult], None]) -> None:
    if jobs == 1 or len(tasks) == 1:
        for task in tasks:
            report(run_shot(task))
        return
    import multiprocessing

    # spawn: a fresh interpreter per worker (no fork of this process's threads or USD state)
    pool = ProcessPoolExecutor(
        max_workers=min(jobs, len(tasks)), mp_context=multiprocessing.get_context("spawn"), initializer=_pool_init
    )
    futures: dict = {}
    pending: set = set()
    try:
        with _worker_environment():  # spawn starts a worker per submit, up to max_workers
            futures = {pool.submit(run_shot, task): task for task in tasks}
        pending = set(futures)
        while pending:
            # a signal is taken between waits, never inside one (an interrupted wait() can leave
            # futures' locks taken, and the pool then hangs when it shuts down)
            with _signals.deferred():
                finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            for future in finished:
                report(_outcome(future, futures[future].shot))
    except BaseException:
        # the shots not started are dropped; the running ones finish, written whole
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _outcome(future, shot: Shot) -> ShotResult:
    """A future's shot result; a worker that died fails only its shot."""
    try:
        return future.result()
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # a crashed worker or a lost task: this shot failed, the batch goes on
        return ShotResult(shot.input, shot.output, FAILED, error=f"{type(exc).__name__}: {exc}; run this shot alone to see why")


# ---------------------------------------------------------------------------
# Dask


def _absolute(task: Task) -> Task:
    """The task with absolute paths: Dask workers do not share this process's working folder."""
    m = task.facs_map
    refs = tuple(dataclasses.replace(s, path=Path(s.path).absolute()) for s in m.references)
    if m.path is not None:
        m = dataclasses.replace(m, path=m.path.absolute(), label=str(m.path.absolute()), references=refs)
    else:
        m = dataclasses.replace(m, references=refs)
    options = dataclasses.replace(task.options, references=tuple(Path(p).absolute() for p in task.options.references))
    shot = Shot(task.shot.input.absolute(), task.shot.output.absolute())
    argv = None if task.argv is None else (str(shot.input), str(shot.output), *task.argv[2:])
    return dataclasses.replace(task, shot=shot, facs_map=m, options=options, argv=argv)


def _run_dask(tasks: list[Task], scheduler: str, report: Callable[[ShotResult], None]) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError(
            f"--scheduler {scheduler}: Dask is not installed; install the extra: pip install 'pikupiku-usd[dask]'"
        ) from None
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(
            f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc}); start 'dask scheduler' there or fix the address"
        ) from None
    futures = {}
    try:
        for i, task in enumerate(tasks):
            future = client.submit(run_shot_in_thread, task, key=f"pikupiku-shot-{i}-{os.getpid()}-{time.time_ns()}", pure=False)
            futures[future] = task
        for future in as_completed(list(futures), loop=client.loop):
            report(_outcome(future, futures[future].shot))
    except BaseException:
        # tasks already running finish on their workers (atomically); the others are dropped
        client.cancel(list(futures))
        raise
    finally:
        client.close()


# ---------------------------------------------------------------------------
# The API


def detail_batch(
    inputs: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    facs_map: FacsMap,
    options: RunOptions = RunOptions(),
    *,
    suffix: str = "",
    jobs: int | None = None,
    scheduler: str | None = None,
    skip_existing: bool = False,
    arguments: Sequence[str] | None = None,
    progress: ProgressCallback | None = None,
    on_result: ResultCallback | None = None,
    review: Review | None = None,
) -> BatchSummary:
    """Detail many animation files, each as :func:`~.shot.detail_file` would.

    Parameters
    ----------
    inputs : sequence of str or path-like
        Files, folders (searched recursively for the supported extensions), glob
        patterns, or ``@list.txt`` (one such entry a line).
    out_dir : path-like
        Each output keeps its input's path relative to the inputs' common folder, under here.
    facs_map, options
        As for :func:`~.shot.detail_file`; each shot details its channels on one thread
        unless ``options.workers`` says otherwise.
    suffix : str
        Added to each output's file name before the extension (``_detailed``).
    jobs : int, optional
        Shots at once on this machine (default: one per CPU core).
    scheduler : str, optional
        A Dask scheduler address (``tcp://HOST:8786``): the shots become tasks on that cluster.
    skip_existing : bool
        Leave a shot whose output records the provenance this run would write.
    arguments : sequence of str, optional
        The detail options as typed; each shot records ``[IN, OUT, *arguments]`` as its
        command line, which is what the single-file command records for it.
    progress : callable(done, total), optional
    on_result : callable(ShotResult), optional
        Called as each shot ends (in the calling thread).
    review : Review, optional
        Each shot makes its row of the review page where it runs (``ShotResult.review``); with
        ``review.folder`` the page (``index.html`` and its images) is written there once every
        shot has ended, failed ones included (:func:`pikupiku_usd.review.write_review`).

    Raises
    ------
    PikupikuError
        Before any work, for inputs that cannot be found or outputs that clash; a
        failing shot is not raised but reported in the summary.
    KeyboardInterrupt
        When interrupted: the shots not started are dropped; pool workers finish the
        shots they are running (Dask workers too), one running in this process is
        stopped; the finished shots' outputs stay, no partial file is left.
    """
    started = time.perf_counter()
    shots = plan_shots(inputs, out_dir, suffix=suffix)
    if review is not None and review.folder is not None:
        from ..review import check_review_folder

        check_review_folder(review.folder)
    if jobs is not None and jobs < 1:
        raise InputError(f"--jobs {jobs}: give a whole number >= 1")
    if options.workers is None:
        options = dataclasses.replace(options, workers=1)
    tasks = [
        Task(shot, facs_map, options, None if arguments is None else (str(shot.input), str(shot.output), *arguments),
              skip_existing, {}, None if review is None else Review(previews=review.previews))
        for shot in shots
    ]
    if scheduler:
        tasks = [_absolute(t) for t in tasks]
    from ..reference.library import ReferenceLibrary

    ReferenceLibrary.for_run(tasks[0].facs_map, tasks[0].options.references)  # no reference at all: one error, now
    digests = run_digests(tasks[0].facs_map, tasks[0].options)
    tasks = [dataclasses.replace(t, digests=digests) for t in tasks]
    results: list[ShotResult] = []

    def report(result: ShotResult) -> None:
        results.append(result)
        if on_result is not None:
            on_result(result)
        if progress is not None:
            progress(len(results), len(tasks))

    if scheduler:
        _run_dask(tasks, scheduler, report)
    else:
        jobs = jobs or os.cpu_count() or 1
        if jobs > 1 and len(tasks) > 1:
            from ..sampler import compile_kernels

            compile_kernels()  # fill numba's cache once, so the workers load the kernels instead of compiling them
        _run_local(tasks, jobs, report)
    order = {t.shot.input: i for i, t in enumerate(tasks)}
    ordered = tuple(sorted(results, key=lambda r: order.get(r.input, 0)))
    if review is not None and review.folder is not None:
        from ..review import write_review

        write_review(review.folder, [r.review_row() for r in ordered], previews=review.previews)
    return BatchSummary(ordered, time.perf_counter() - started)

