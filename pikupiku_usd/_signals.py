"""Stopping signals: SIGTERM and SIGHUP stop a run the way Ctrl-C (SIGINT) does.

:func:`install` makes each of them raise :class:`Interrupted`, a ``KeyboardInterrupt``
that carries the signal number, so every cleanup path (``finally`` blocks, the
output transaction) runs and the command line can exit ``128 + n``. A signal the
process was started with ignored (``nohup``, a background job) stays ignored.

:func:`deferred` holds these signals back while a block runs that must not be cut
(an import that swallows exceptions, the final renames of the outputs, the removal
of temporary files); a signal that arrives meanwhile is delivered when the block
ends, as the ``Interrupted`` exception at that point, and :func:`pending` tells the
block it came.

:func:`ignore_file_size_signal` keeps SIGXFSZ ignored, as CPython starts, so that a
write past the file-size limit (``ulimit -f``) fails with ``EFBIG`` (reported as one
line, its temporary file removed) instead of killing the process.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from typing import Iterator

#: the signals that stop a run (those this platform has)
SIGNALS: tuple[int, ...] = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class Interrupted(KeyboardInterrupt):
    """Raised in the main thread when a stopping signal arrives."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        """The signal's name (``"SIGTERM"``)."""
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"

    def __str__(self) -> str:
        return f"interrupted by {self.name}"


class _State:
    depth = 0  # nesting of deferred() blocks in the main thread
    pending: int | None = None  # the first signal that came during them


_main = _State()


def _handle(signum: int, frame: object) -> None:
    if _main.depth:
        if _main.pending is None:
            _main.pending = signum
        return
    raise Interrupted(signum)


def _replaceable(handler: object) -> bool:
    return handler in (signal.SIG_DFL, signal.default_int_handler)


def install() -> None:
    """Make SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` in the main thread; keep SIGXFSZ ignored.

    A signal that is ignored, or handled by a handler someone else installed, is
    left alone. Does nothing outside the main thread (Python handles signals there).
    """
    if threading.current_thread() is not threading.main_thread():
        return
    for signum in SIGNALS:
        if _replaceable(signal.getsignal(signum)):
            signal.signal(signum, _handle)
    ignore_file_size_signal()


def ignore_file_size_signal() -> None:
    """Ignore SIGXFSZ if its default action (to stop the process, leaving files behind) is in force.

    CPython ignores it at start, but an interpreter embedded in an application, or a
    library, may have restored the default. A handler someone installed is kept (the
    write fails with ``EFBIG`` all the same). Main thread only (Python's rule for signals).
    """
    if not hasattr(signal, "SIGXFSZ") or threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGXFSZ) == signal.SIG_DFL:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def interruption(exc: BaseException) -> Interrupted | None:
    """The :class:`Interrupted` that ``exc`` stands for: itself, or one it was raised from.

    A signal can land in code that wraps what it raises: Python 3.11 turns an exception
    in a descriptor's ``__set_name__`` (run while a class body is made, as when a
    library is being imported) into a ``RuntimeError`` whose cause is the original.
    Such a run was still stopped by the signal, and must end as one.
    """
    seen = set()
    while exc is not None and id(exc) not in seen and len(seen) < 64:
        if isinstance(exc, Interrupted):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def pending() -> int | None:
    """The stopping signal that arrived during the current :func:`deferred` block, if any."""
    if threading.current_thread() is not threading.main_thread() or not _main.depth:
        return None
    return _main.pending


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold the stopping signals back while the block runs, then deliver the first that came.

    Python runs signal handlers in the main thread whichever thread the system
    gives a signal to, so masking signals in one thread (``pthread_sigmask``) does
    not hold them back once another thread exists (numpy's BLAS threads do, early).
    Instead the handler notes a signal that comes during the block and returns; when
    the outermost block ends the signal is delivered as its handler would have:
    :class:`Interrupted` (after :func:`install`), ``KeyboardInterrupt`` (Python's
    default for SIGINT) or the default action (termination). Outside the main thread
    the block runs unprotected: the signal stops the main thread, not this one.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {}
    if _main.depth == 0:  # handlers that are not ours hold the signal too, for the length of the block
        _main.pending = None
        for signum in SIGNALS:
            handler = signal.getsignal(signum)
            if _replaceable(handler):
                saved[signum] = handler
                signal.signal(signum, _handle)
    _main.depth += 1
    try:
        yield
    finally:
        if _main.depth > 1:
            _main.depth -= 1
        else:
            for signum, handler in saved.items():  # still held: a signal now is noted, or the original's
                signal.signal(signum, handler)
            _main.depth = 0
            signum, _main.pending = _main.pending, None
            if signum is not None:
                _deliver(signum, saved.get(signum, _handle))


def _deliver(signum: int, handler: object) -> None:
    if handler is _handle:
        raise Interrupted(signum)
    if handler is signal.default_int_handler:
        raise KeyboardInterrupt
    os.kill(os.getpid(), signum)  # SIG_DFL, restored: the default action
