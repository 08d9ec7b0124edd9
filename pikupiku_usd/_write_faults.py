"""What a failed write says: the machine's fault (full disk, file-size limit, read-only folder) as one line.

Every writer's OS error ends up here, whether Python raised it (``OSError`` from the
JSON, PNG and GIF writers) or a library reported it as text (usd-core's diagnostics,
ffmpeg's log): :func:`write_error` turns it into ``OUT: cannot write (REASON); FIX``,
with a reason and a fix that fit the errno, and :func:`errno_in` finds the errno a
library's text names by its ``strerror``.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Iterable

from .errors import OutputError

_FREE_SPACE = "free space or choose another folder"
_WRITABLE = "choose a writable folder"

#: errno -> (reason, fix): the machine's faults a write meets
FAULTS: dict[int, tuple[str, str]] = {
    errno.ENOSPC: ("no space left on device", _FREE_SPACE),
    errno.EDQUOT: ("disk quota exceeded", "free space within your quota or choose another folder"),
    errno.EFBIG: ("file too large for the file-size limit", "raise the limit (ulimit -f) or choose another folder"),
    errno.EIO: ("input/output error", "check the disk or choose another folder"),
    errno.EROFS: ("read-only file system", _WRITABLE),
    errno.EACCES: ("permission denied", f"{_WRITABLE} or fix its permissions"),
    errno.EPERM: ("operation not permitted", f"{_WRITABLE} or fix its permissions"),
}
#: the fix for any other OS error
OTHER_FIX = "check the output folder, its free space and permissions"


def reason(code: int | None, text: str | None = None) -> str:
    """The reason a write failed, in the error line's words (``no space left on device``)."""
    if code in FAULTS:
        return FAULTS[code][0]
    if text:
        return text
    return os.strerror(code) if code else "unknown error"


def write_error(target: os.PathLike | str, fault: OSError | int, *, doing: str = "cannot write", after: str = "") -> OutputError:
    """The :class:`OutputError` for an OS error met while writing ``target``.

    Parameters
    ----------
    target : path-like
        The file the user asked for (never the temporary file it is written as).
    fault : OSError or int
        The error, or its errno.
    doing : str
        What failed, as the line says it: ``cannot write``, ``cannot create a file in DIR``.
    after : str
        Text added after the fix (``; nothing was written``).
    """
    code = fault.errno if isinstance(fault, OSError) else fault
    text = (fault.strerror or str(fault)) if isinstance(fault, OSError) else None
    fix = FAULTS[code][1] if code in FAULTS else OTHER_FIX
    return OutputError(f"{os.fspath(target)}: {doing} ({reason(code, text)}); {fix}{after}")


def unwritable(folder: os.PathLike | str) -> str:
    """Why a folder ``os.access`` calls unwritable cannot be written, in the error line's words."""
    try:
        read_only = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):  # no statvfs (Windows)
        read_only = False
    return reason(errno.EROFS if read_only else errno.EACCES)


def check_out_folder(out_dir: Path, option: str = "--out-dir") -> None:
    """Refuse an output folder (created if missing) that is a file or cannot be made or written."""
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: {option} is a file; give a folder (it is created if missing)")
    existing = out_dir.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise OutputError(f"{out_dir}: cannot write in {existing} ({unwritable(existing)}); choose a writable {option}")


def errno_in(messages: Iterable[str]) -> int | None:
    """The first write fault (errno of :data:`FAULTS`) a library's messages name by its ``strerror`` text."""
    names = {os.strerror(code).lower(): code for code in FAULTS}
    for message in messages:
        lowered = message.lower()
        found = [(lowered.find(name), code) for name, code in names.items() if name in lowered]
        if found:
            return min(found)[1]
    return None
