"""The shots of a batch: find the input files, name each one's output.

Everything here is checked before any shot runs, so a typo in an input, an output
folder that cannot be written or two inputs that would write the same output stop
the batch before it has written anything.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from .. import formats
from .._write_faults import check_out_folder
from ..errors import InputError, OutputError

_GLOB_CHARACTERS = frozenset("*?[")


@dataclass(frozen=True)
class Shot:
    """One input animation file and the output it becomes."""

    input: Path
    output: Path


def _supported(name: str) -> bool:
    return Path(name).suffix.lower() in formats.ADAPTERS


def _walk(folder: Path, skip: str) -> list[Path]:
    """Supported files under ``folder``, sorted; hidden entries, symbolic-link folders and ``skip`` left out."""
    found: list[Path] = []
    for root, dirs, files in os.walk(folder):  # does not follow links to folders: no loops
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and os.path.abspath(os.path.join(root, d)) != skip)
        found.extend(Path(root) / name for name in sorted(files) if not name.startswith(".") and _supported(name))
    return found


def _expand(entry: str, where: str, skip: str) -> list[tuple[Path, Path]]:
    """(file, the folder its output path is relative to at most) for one INPUT entry."""
    path = Path(entry)
    if path.is_dir():
        files = _walk(path, skip)
        if not files:
            raise InputError(
                f"{entry}: no animation file ({formats.supported_extensions()}) in this folder{where}; check the path"
            )
        return [(f, path) for f in files]
    if path.is_file():
        if not _supported(entry):
            raise InputError(
                f"{entry}: unknown file extension {path.suffix or '(none)'!r}{where}; supported: {formats.supported_extensions()}"
            )
        return [(path, path.parent)]
    if _GLOB_CHARACTERS & set(entry):
        found: list[tuple[Path, Path]] = []
        for match in sorted(glob.glob(entry, recursive=True)):
            m = Path(match)
            if m.is_dir():
                found.extend((f, m) for f in _walk(m, skip))
            elif m.is_file() and _supported(match):
                found.append((m, m.parent))
        if not found:
            raise InputError(
                f"{entry}: the pattern matches no animation file ({formats.supported_extensions()}){where}; check the pattern"
            )
        return found
    raise InputError(f"{entry}: no such file or folder{where}; check the path")


def _read_list(entry: str) -> list[tuple[str, str]]:
    """The entries of ``@list.txt``: one path, folder or pattern a line; blank lines and ``#`` comments skipped."""
    path = Path(entry[1:])
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{entry}: list file {path} not found; check the path after '@'") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{entry}: cannot read the list file ({exc}); give a UTF-8 text file, one path a line") from None
    lines = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if line and not line.startswith("#"):
            if line.startswith("@"):
                raise InputError(f"{path}:{number}: a list file cannot name another list ({line}); list the paths themselves")
            lines.append((line, f" (line {number} of {path})"))
    if not lines:
        raise InputError(f"{entry}: the list file names no input; write one path a line")
    return lines


def collect_inputs(inputs: Sequence[str | os.PathLike], *, skip: str | os.PathLike | None = None) -> list[tuple[Path, Path]]:
    """Every input file the INPUT entries name, in order, each once, with its base folder.

    ``skip`` is a folder not to search in (the output folder, when it is inside an input folder).
    """
    if not inputs:
        raise InputError("no input given; name animation files, folders, patterns or @list.txt")
    skip_path = os.path.abspath(skip) if skip is not None else ""
    entries: list[tuple[str, str]] = []
    for item in inputs:
        text = os.fspath(item)
        entries.extend(_read_list(text) if text.startswith("@") else [(text, "")])
    found: list[tuple[Path, Path]] = []
    seen: set[str] = set()
    for entry, where in entries:
        for file, base in _expand(entry, where, skip_path):
            key = os.path.realpath(file)
            if key not in seen:  # the same file named twice (a folder and a file in it) is one shot
                seen.add(key)
                found.append((file, base))
    return found


def plan_shots(inputs: Sequence[str | os.PathLike], out_dir: str | os.PathLike, *, suffix: str = "") -> list[Shot]:
    """The shots of a batch: each input and its output under ``out_dir``.

    An output keeps its input's path relative to the inputs' common folder (a folder
    given as INPUT counts as such a folder, a file its own folder), the extension,
    and gets ``suffix`` before the extension.

    Raises
    ------
    InputError
        An entry names nothing readable, or a bad ``suffix``.
    OutputError
        Two inputs would write one output (also when the names differ only in case,
        which clash on some file systems), an output would overwrite an input, or
        ``out_dir`` cannot be written.
    """
    if "/" in suffix or os.sep in suffix or suffix in (".", ".."):
        raise InputError(f"--suffix {suffix!r}: a suffix is added to file names; give one without '/' (for example _detailed)")
    out_dir = Path(out_dir)
    check_out_folder(out_dir)
    found = collect_inputs(inputs, skip=out_dir)
    common = os.path.commonpath([os.path.abspath(base) for _, base in found])
    shots = []
    for file, _ in found:
        rel = Path(os.path.relpath(os.path.abspath(file), common))
        shots.append(Shot(file, out_dir / rel.with_name(f"{rel.stem}{suffix}{rel.suffix}")))
    _check_clashes(shots)
    return shots


def _check_clashes(shots: Sequence[Shot]) -> None:
    inputs = {os.path.realpath(s.input): s for s in shots}
    by_output: dict[str, Shot] = {}
    for shot in shots:
        real = os.path.realpath(shot.output)
        if real in inputs:
            raise OutputError(
                f"{shot.output}: the output of {shot.input} would overwrite the input {inputs[real].input}; "
                f"choose an --out-dir outside the input folders (or a --suffix)"
            )
        key = real.casefold()
        if key in by_output:
            other = by_output[key]
            raise OutputError(
                f"{shot.output}: {other.input} and {shot.input} would both be written here (names that differ only "
                f"in case clash on some file systems); rename one of them or detail them in separate runs"
            )
        by_output[key] = shot
