"""Safe output: refuse to overwrite the input, write each output to a temporary file
beside it, and move the files into place only when everything a run writes is ready.

:func:`atomic_output` (one file) and :func:`atomic_outputs` (files that belong
together) give the writer a temporary path. Inside :func:`output_transaction` (a
whole run: the output, its plot, its report) the final renames wait until the
outermost transaction ends without an error; outside one, each ``atomic_output``
is its own transaction. Either way a failure or a stopping signal at any moment
leaves no temporary file and no target touched, and the renames run with the
stopping signals held back (:func:`pikupiku_usd._signals.deferred`); if one of them
fails, the targets already replaced get their previous content back.

A fault of the machine while a writer writes (a full disk, a file-size limit, a
read-only folder: an ``OSError`` in the block) becomes the one-line
:class:`OutputError` of :func:`pikupiku_usd._write_faults.write_error`, naming the
target; an error that names a temporary file names its target instead.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from ._signals import deferred, pending
from ._write_faults import unwritable, write_error
from .errors import OutputError, PikupikuError


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two paths name one file: equal after resolving links, or one inode (a hard link)."""
    try:
        if Path(a).resolve() == Path(b).resolve():
            return True
        return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)
    except (OSError, RuntimeError):  # a symlink loop
        return os.path.abspath(a) == os.path.abspath(b)


def check_output_path(input_path: str | os.PathLike, output_path: str | os.PathLike) -> Path:
    """Validate an output path before any work is done.

    Refuses an output that is the input (after resolving links) and an output
    folder that does not exist or is not writable. Returns the output as a Path.
    """
    out = Path(output_path)
    if same_file(out, input_path):
        raise OutputError(f"{out}: output path is the input file; choose a new output path (the input is never modified)")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"{out}: output folder {folder} does not exist; create it or choose another output path")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: output folder {folder} is not writable ({unwritable(folder)}); choose a writable output folder")
    if out.is_dir():
        raise OutputError(f"{out}: output path is a folder; give a file name")
    return out


def _beside(target: Path, kind: str) -> Path:
    return target.parent / f".{target.stem}.{secrets.token_hex(6)}.{kind}{target.suffix}"


def _create_beside(target: Path) -> Path:
    """Create an empty, uniquely named temporary file beside ``target``.

    Made with mode 0o666 so the umask applies as it would to ``open(target, "w")``
    (``tempfile.mkstemp`` makes 0o600 files, and reading the umask means setting
    it, which races with other threads).
    """
    for _ in range(100):
        tmp = _beside(target, "tmp")
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {target}")


def _backup(target: Path) -> Path | None:
    """A second name for the existing ``target`` (a hard link, else a copy), or None if there is none."""
    if not os.path.lexists(target):
        return None
    for _ in range(100):
        backup = _beside(target, "bak")
        try:
            try:
                os.link(target, backup, follow_symlinks=False)
            except FileExistsError:
                raise
            except OSError:  # no hard links on this file system
                if os.path.islink(target):
                    os.symlink(os.readlink(target), backup)
                else:
                    shutil.copy2(target, backup)
            return backup
        except FileExistsError:
            continue
    raise FileExistsError(f"no free backup name beside {target}")


def _remove(path: Path | None) -> None:
    if path is not None:
        with contextlib.suppress(OSError):
            os.unlink(path)


@dataclass
class _Staged:
    tmp: Path
    target: Path
    mode: int


class _Transaction:
    """The files staged by one ``output_transaction`` block (its parent, if nested, adopts them)."""

    def __init__(self, parent: "_Transaction | None") -> None:
        self.parent = parent
        self.staged: list[_Staged] = []

    def _all_targets(self) -> Iterator[Path]:
        txn: _Transaction | None = self
        while txn is not None:
            yield from (s.target for s in txn.staged)
            txn = txn.parent

    def stage(self, target: Path) -> Path:
        if any(same_file(target, t) for t in self._all_targets()):
            raise OutputError(f"{target}: the run writes this file twice; give each output its own name")
        try:
            tmp = _create_beside(target)
        except OSError as exc:
            raise write_error(target, exc, doing=f"cannot create a file in {target.parent}") from None
        # what open(target, "w") would leave: the existing file's mode, else the new file's
        # (0o666 less the umask); writers may replace the temporary file with one of their own
        try:
            mode = target.stat().st_mode & 0o7777
        except OSError:
            mode = tmp.stat().st_mode & 0o7777
        self.staged.append(_Staged(tmp, target, mode))
        return tmp

    def discard(self) -> None:
        with deferred():
            for s in self.staged:
                _remove(s.tmp)
            self.staged.clear()

    def commit(self) -> None:
        # Take the staged list with signals held back: a signal between taking it and
        # holding them would find an empty list to discard and leave the files behind.
        with deferred():
            staged, self.staged = self.staged, []
            _commit(staged)


def _commit(staged: list[_Staged]) -> None:
    """Move every temporary file onto its target, or none (the caller holds signals back)."""
    backups: list[Path | None] = []
    done: list[tuple[Path, Path | None]] = []
    keep: list[Path] = []
    try:
        for s in staged:
            try:
                backups.append(_backup(s.target))
            except OSError as exc:
                raise write_error(
                    s.target, exc, doing="cannot keep the existing file while it is replaced", after="; nothing was written"
                ) from None
        for s, backup in zip(staged, backups):
            try:
                os.chmod(s.tmp, s.mode)
                os.replace(s.tmp, s.target)
            except OSError as exc:
                raise write_error(
                    s.target, exc, doing="cannot replace the output file", after=f"; nothing was written{_roll_back(done, keep)}"
                ) from None
            done.append((s.target, backup))
        if pending() is not None:  # stopped while the files were moved into place: undo, then stop
            _roll_back(done, keep)
    finally:
        for s in staged:
            _remove(s.tmp)
        for backup in backups:
            if backup not in keep:
                _remove(backup)


def _roll_back(done: list[tuple[Path, Path | None]], keep: list[Path]) -> str:
    """Give each replaced target its previous content back (remove a new one); returns what failed, as text.

    A backup that could not be put back is added to ``keep`` (and named in the text).
    """
    failed = []
    for target, backup in reversed(done):
        try:
            if backup is None:
                os.unlink(target)
            else:
                os.replace(backup, target)
        except OSError as exc:
            if backup is None:
                failed.append(f"{target} could not be removed ({exc.strerror})")
            else:
                keep.append(backup)
                failed.append(f"{target} could not be restored ({exc.strerror}); its previous content is in {backup}")
    return f" ({'; '.join(failed)})" if failed else ""


_ACTIVE: ContextVar[_Transaction | None] = ContextVar("pikupiku_usd_output_transaction", default=None)


@contextlib.contextmanager
def output_transaction() -> Iterator[None]:
    """Defer the final renames of every :func:`atomic_output` in the block to its end.

    On success the outermost transaction moves all the staged files into place (a
    nested one hands its files to the one around it); on any exception, including
    a stopping signal, every staged temporary file is removed and no target is
    touched. Per thread and per task (a ``ContextVar``).
    """
    parent = _ACTIVE.get()
    txn = _Transaction(parent)
    token = _ACTIVE.set(txn)
    try:
        yield
        _ACTIVE.reset(token)
        token = None
        if parent is None:
            txn.commit()
        else:
            parent.staged.extend(txn.staged)
            txn.staged = []
    except BaseException:
        txn.discard()
        raise
    finally:
        if token is not None:
            _ACTIVE.reset(token)


@contextlib.contextmanager
def writing(target: str | os.PathLike) -> Iterator[None]:
    """Turn an ``OSError`` in the block into the :class:`OutputError` for writing ``target``.

    :func:`atomic_output` does this for its one target; a writer of several files
    (:func:`atomic_outputs`) says which one it is writing with this.
    """
    try:
        yield
    except OSError as exc:
        raise write_error(target, exc) from None


@contextlib.contextmanager
def _faults_named(pairs: list[tuple[Path, Path]]) -> Iterator[None]:
    """While a writer fills the temporary files of ``pairs`` (temporary, target): errors name the targets.

    An ``OSError`` becomes the write error of the target whose temporary file it names
    (else of the first); a project error's text that names a temporary file (a
    library's message about the file it was given) names the target instead.
    """
    try:
        yield
    except OSError as exc:
        named = [target for tmp, target in pairs if exc.filename is not None and os.fspath(exc.filename) == os.fspath(tmp)]
        raise write_error((named or [pairs[0][1]])[0], exc) from None
    except PikupikuError as exc:
        text = str(exc)
        for tmp, target in pairs:
            text = text.replace(os.fspath(tmp), os.fspath(target))
        if text == str(exc):
            raise
        raise type(exc)(text).with_traceback(exc.__traceback__) from exc.__cause__


@contextlib.contextmanager
def atomic_output(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success it becomes ``target``.

    The temporary file keeps the target's suffix (USD and glTF writers pick the
    encoding from it). On any exception it is removed and ``target`` is untouched;
    an ``OSError`` (a full disk, a file-size limit) becomes the one-line
    :class:`OutputError` naming ``target``. Inside :func:`output_transaction` the
    rename waits for the transaction's end.
    """
    with output_transaction():
        tmp = _ACTIVE.get().stage(Path(target))
        with _faults_named([(tmp, Path(target))]):
            yield tmp


@contextlib.contextmanager
def atomic_outputs(targets: "list[str | os.PathLike]") -> Iterator[list[Path]]:
    """Like :func:`atomic_output` for several files that belong together (``.gltf`` + ``.bin``).

    All temporaries are written first; only when the block succeeds are they moved
    into place, so a failure leaves none of the targets half written. Wrap each
    file's writing in :func:`writing` so that a fault names the file it concerns.
    """
    with output_transaction():
        txn = _ACTIVE.get()
        temporaries = [txn.stage(Path(t)) for t in targets]
        with _faults_named(list(zip(temporaries, map(Path, targets)))):
            yield temporaries
