"""The built-in take: the reference a run falls back to where its own leave a channel (docs/algorithm.md rule 8).

It is the sample's Live Link Face range-of-motion take, ``llf_alexdjulin_alex_rom_3.csv``
(Alexandre Donciu-Julin, MIT; 4,030 rows, 134 s, 44 of the 52 ARKit shapes moving), shipped
inside the package so that an installed tool has it without the repository: package data in
``built-in/`` (a folder no import can name), gzip-compressed (1.1 MB for the CSV's 3.3 MB),
with its licence and attribution beside it. It is read as any reference file is
(:func:`~pikupiku_usd.reference.load_reference` reads a gzip-compressed CSV as the CSV it
holds, decompressing as it reads), so its curves are the CSV's, bit for bit.
"""

from __future__ import annotations

import functools
import gzip
import hashlib
import zlib
from pathlib import Path
from typing import Any

from ..errors import ReferenceDataError

#: The take's own file name (the CSV the packaged file holds).
NAME = "llf_alexdjulin_alex_rom_3.csv"
#: The packaged file (module-level, so a test can point it elsewhere).
PATH = Path(__file__).with_name("built-in") / f"{NAME}.gz"
#: Where it stands in the installed package (the provenance records this, not a machine's path).
PACKAGED = f"pikupiku_usd/reference/built-in/{NAME}.gz"
#: How messages name it.
LABEL = f"the built-in take ({NAME})"

_CHUNK = 1 << 20


def path() -> Path:
    """The packaged file.

    Raises
    ------
    ReferenceDataError
        When the installation lacks it (a package built without its data).
    """
    if not PATH.is_file():
        raise ReferenceDataError(
            f"{PATH}: {LABEL} is missing from the installed package; reinstall pikupiku-usd, or pass --fallback none"
        )
    return PATH


def sha256() -> str | None:
    """The SHA-256 of the CSV the packaged file holds (that of the original take), or None without it.

    None rather than an error: a run with ``fallback: none`` records it but never reads it.
    """
    try:
        stat = PATH.stat()
        return _digest(PATH, stat.st_mtime_ns, stat.st_size)
    except (OSError, EOFError, zlib.error):
        return None


@functools.lru_cache(maxsize=4)
def _digest(found: Path, mtime_ns: int, size: int) -> str:  # once per process and file version
    digest = hashlib.sha256()
    with gzip.open(found, "rb") as stream:
        while chunk := stream.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def record() -> dict[str, Any]:
    """How an output's provenance names the built-in take: its name, place in the package and SHA-256."""
    return {"name": NAME, "path": PACKAGED, "sha256": sha256()}
