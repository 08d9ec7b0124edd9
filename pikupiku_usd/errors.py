"""The project's error and warning types.

The library raises these and never prints or exits; the CLI catches
:class:`PikupikuError` and turns it into one line on stderr and exit status 1.
Messages say what was found, what was expected and how to fix it, and name the
file (and the prim path, JSON pointer, YAML path or line) they concern;
:func:`one_line` keeps each line the command line prints within :data:`LINE_LIMIT`.
"""

from __future__ import annotations

import re

#: the longest error line the command line prints (characters)
LINE_LIMIT = 300
#: where a line that is too long is cut (its start names the file, its end says the fix)
ELLIPSIS = " … "
_BREAKS = re.compile(r"[ ]*[\r\n\t\v\f]+\s*")


class PikupikuError(Exception):
    """Base class of every error this package raises on purpose."""


class InputError(PikupikuError):
    """An input animation file cannot be read or holds nothing to detail."""


class OutputError(PikupikuError):
    """The output cannot be written where or how it was asked for."""


class MappingError(PikupikuError):
    """The blendshape-to-action-unit map table is invalid."""


class ReferenceDataError(PikupikuError):
    """A reference-motion file cannot be read or gives no usable frames.

    (Not called ``ReferenceError``, which would shadow the Python builtin.)
    """


class SamplerError(PikupikuError, ValueError):
    """Invalid arguments to the sampler (also a :class:`ValueError`)."""


class PikupikuWarning(UserWarning):
    """A non-fatal problem: a short curve, dropped frames, an unused map entry."""


def one_line(text: str, limit: int = LINE_LIMIT) -> str:
    """``text`` on one line of at most ``limit`` characters.

    A line break (a library's newlines, tabs) and the spaces around it become one
    space; a longer text keeps its start (the file it concerns) and its end (the
    fix) around :data:`ELLIPSIS`, so a long path or a library's detail cannot push
    either out.
    """
    line = _BREAKS.sub(" ", str(text)).strip()
    if len(line) <= limit:
        return line
    keep = limit - len(ELLIPSIS)
    tail = keep // 3
    return line[: keep - tail].rstrip() + ELLIPSIS + line[len(line) - tail :].lstrip()
