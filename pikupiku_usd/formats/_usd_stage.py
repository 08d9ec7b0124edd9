"""What reading and writing USD share: pxr itself, its diagnostics, opening a stage, guarded value reads."""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys
import threading
import warnings
from pathlib import Path
from typing import Any, Callable, Iterator

try:
    import resource
except ImportError:  # Windows: no memory cap
    resource = None  # type: ignore[assignment]

from .._signals import deferred
from ..errors import InputError, OutputError, PikupikuWarning
from . import ADAPTERS

# usd-core's import runs its plugins' Python code under its own exception handling: a
# Ctrl-C there is printed and swallowed. Held back, the signal arrives right after.
with deferred():
    from pxr import Sdf, Tf, Usd, UsdSkel, UsdUtils, Vt  # noqa: F401  (re-exported to the USD modules)

#: extensions of the USD family, from ``formats.ADAPTERS``
EXTENSIONS = tuple(ext for ext, (family, _) in ADAPTERS.items() if family == "USD")

# One diagnostic of a Tf.ErrorException: "Error in 'function' at line N in file F : 'message'".
_TF_DIAGNOSTIC = re.compile(r"Error in '.*?' at line \d+ in file .*? : '(.*?)'\s*(?=Error in '|\Z)", re.S)
_ADDRESS = re.compile(r"\s*<0x[0-9a-fA-F]+>")


def tf_messages(exc: Tf.ErrorException) -> list[str]:
    """The distinct messages of a ``Tf.ErrorException``, once each, without pxr's C++ source locations.

    usd-core repeats a message for every buffer it fails to write: a full disk gives
    thousands of the same two lines, which come out once each here.
    """
    text = str(exc)
    messages = [" ".join(m.split()) for m in _TF_DIAGNOSTIC.findall(text)]
    return list(dict.fromkeys(messages)) if messages else [" ".join(text.split())]


def tf_message(exc: Tf.ErrorException) -> str:
    """The distinct messages of a ``Tf.ErrorException`` on one line (:func:`tf_messages`)."""
    return "; ".join(tf_messages(exc))


@contextlib.contextmanager
def usd_diagnostics(path: Path, *, report: bool) -> Iterator[None]:
    """Keep USD's own warnings (a missing sublayer, ...) off stderr while the block runs.

    USD prints them itself, past ``--quiet`` and the warning filters. With ``report``
    each distinct one becomes a :class:`PikupikuWarning` when the block succeeds
    (object addresses removed, so runs print the same text); otherwise they are
    dropped. Errors still arrive as ``Tf.ErrorException``.
    """
    delegate = UsdUtils.CoalescingDiagnosticDelegate()
    try:
        yield
        messages = [_ADDRESS.sub("", d.commentary).strip() for d in delegate.TakeUncoalescedDiagnostics()]
    finally:
        del delegate
    if report:
        for message in dict.fromkeys(messages):
            warnings.warn(f"{path}: USD reports: {message}", PikupikuWarning, stacklevel=4)


#: memory a read may take on beyond what the process uses: at least this much ...
MIN_BUDGET = 1 << 30
#: ... or this many times the file's size (crate arrays are compressed: a damaged count
#: in a small file can otherwise make USD allocate, and fill, many gigabytes)
BUDGET_PER_BYTE = 64

_budget_lock = threading.Lock()
_budget: dict[str, Any] = {"total": 0, "base": 0, "saved": None}


def _data_size() -> int | None:
    """The process's data segment (``VmData``: the memory ``RLIMIT_DATA`` limits), or None."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmData:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _set_data_limit(soft: int) -> None:
    limits = _budget["saved"]
    resource.setrlimit(resource.RLIMIT_DATA, (soft, limits[1]))


@contextlib.contextmanager
def memory_budget(path: Path) -> Iterator[None]:
    """Cap the memory the process may take on while USD reads ``path`` (``RLIMIT_DATA``, Linux).

    Within the cap a damaged count fails to allocate: USD reports the value as
    corrupt (a :class:`Tf.ErrorException` the readers turn into an InputError), or
    Python raises ``MemoryError``, here an :class:`InputError`. Concurrent reads add
    their budgets. Where the limit cannot be read or is already tighter, no cap.
    """
    try:
        size = path.stat().st_size
    except OSError:
        size = 0
    budget = max(MIN_BUDGET, BUDGET_PER_BYTE * size)
    capped = False
    with _budget_lock:
        if resource is not None:
            if _budget["total"] == 0:
                base, limits = _data_size(), resource.getrlimit(resource.RLIMIT_DATA)
                if base is not None and limits[0] == limits[1] == resource.RLIM_INFINITY:
                    _budget.update(base=base, saved=limits)
            if _budget["saved"] is not None:
                _budget["total"] += budget
                _set_data_limit(_budget["base"] + _budget["total"])
                capped = True
    try:
        yield
    except MemoryError:
        raise InputError(
            f"{path}: reading it needs more memory than a file of its size can account for ({budget >> 20} MiB); "
            "the file is damaged, export it again from the application that made it"
        ) from None
    finally:
        if capped:
            with _budget_lock:
                _budget["total"] -= budget
                if _budget["total"] == 0:
                    resource.setrlimit(resource.RLIMIT_DATA, _budget["saved"])
                    _budget["saved"] = None
                else:
                    _set_data_limit(_budget["base"] + _budget["total"])


def damaged(path: Path, where: str, exc: Tf.ErrorException) -> InputError:
    """The error for a value USD cannot read from an opened file."""
    return InputError(
        f"{path}: cannot read {where} ({tf_message(exc)}); the file is damaged, export it again from the application that made it"
    )


#: what pxr prints on stderr when it cannot convert a damaged value (with its own error besides)
_STRAY = re.compile(r"^TypeError: No to_python \(by-value\) converter found for C\+\+ type: .*\n?", re.M)


@contextlib.contextmanager
def reading(path: Path, where: str | Callable[[], str], *, capture: bool = True) -> Iterator[None]:
    """Turn a USD error while the block reads values into an :class:`InputError` naming ``where``.

    A damaged value also makes pxr print a stray ``TypeError: No to_python ...`` line
    on stderr: with ``capture`` stderr is held while the block runs and passed on
    without such lines (the error says more).
    """
    held = io.StringIO()
    try:
        with contextlib.redirect_stderr(held) if capture else contextlib.nullcontext():
            yield
    except Tf.ErrorException as exc:
        raise damaged(path, where() if callable(where) else where, exc) from None
    finally:
        text = _STRAY.sub("", held.getvalue())
        if text:
            sys.stderr.write(text)


def get(path: Path, attr: Usd.Attribute, time_code: float | None = None) -> Any:
    """``attr``'s value (at ``time_code``), an :class:`InputError` naming it when the file is damaged."""
    if time_code is None:
        with reading(path, lambda: str(attr.GetPath())):
            return attr.Get()
    with reading(path, lambda: f"{attr.GetPath()} at time code {time_code:g}"):
        return attr.Get(Usd.TimeCode(time_code))


def path_text(path: Path, *, error: type, role: str) -> str:
    """``path`` as the UTF-8 text USD takes; a name that is not UTF-8 is refused (rename it)."""
    text = os.fspath(path)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise error(f"{os.fspath(path)!r}: the {role} file name is not valid UTF-8, which USD cannot open; rename the file") from None
    return text


def open_stage(path: Path) -> Usd.Stage:
    if path.suffix.lower() not in EXTENSIONS:
        raise InputError(f"{path}: not a USD file extension {path.suffix or '(none)'!r}; expected one of {', '.join(EXTENSIONS)}")
    if not path.is_file():
        raise InputError(f"{path}: no such file; check the path")
    text = path_text(path, error=InputError, role="input")
    try:
        stage = Usd.Stage.Open(text, Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        raise InputError(f"{path}: cannot open as a USD stage ({tf_message(exc)}); check that it is a valid USD file") from exc
    if stage is None:
        raise InputError(f"{path}: cannot open as a USD stage; check that it is a valid USD file")
    return stage


def blend_shapes(path: Path, anim: UsdSkel.Animation) -> tuple[str, ...]:
    """The ``blendShapes`` names, refused unless authored as names (the schema's ``token[]``)."""
    # GetTypeName() reports the schema's type, Get() returns what was authored: check the value.
    value = get(path, anim.GetBlendShapesAttr())
    if value is not None and not isinstance(value, (Vt.TokenArray, Vt.StringArray)):
        raise InputError(
            f"{path}: {anim.GetPrim().GetPath()}.blendShapes is authored as {type(value).__name__} {value!r:.60}; "
            "expected uniform token[] (one name per blend shape), fix the attribute's type"
        )
    return tuple(str(c) for c in (value if value is not None else ()))


def check_asset_path(text: str, *, path: Path, source: Path) -> None:
    """Refuse a sublayer path USD cannot hold (a control character, such as a newline, in a name)."""
    try:
        Sdf.AssetPath(text)
    except Tf.ErrorException as exc:
        raise OutputError(
            f"{path}: USD cannot refer to the input {os.fspath(source)!r} from the output ({tf_message(exc)}); "
            "rename the input file (or its folder) without control characters such as a newline or tab"
        ) from None
