"""The review page: a static ``REVIEW_DIR/index.html`` with its images beside it, for a batch or one shot.

What a supervisor looks at before the shots go on: one row per shot, in the batch's order, its
status, a failed shot's error line, a detailed shot's quality figures (held to the README's
targets, :data:`TARGETS`), the channels left as blocked or filled from the built-in take, and a
thumbnail of its plot that opens the full plot (``--review-previews``: each animation's preview
GIF too). It opens from ``file://`` with no network: no resource outside its folder, only
relative links, a small inline script that sorts the columns.

Each shot's row is made where the shot ran (:func:`shot_review`, in :func:`~pikupiku_usd.pipeline.detail_file`);
:func:`write_review` writes the page and its images as one transaction (:mod:`pikupiku_usd._atomic`):
all of them or none, nothing half written after a failure or a signal, a write the machine
refuses as one error line. Text from files is escaped (:mod:`._page`).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator, Sequence

from .._atomic import atomic_output, output_transaction
from .._signals import deferred
from .._write_faults import check_out_folder, write_error
from ._figures import TARGETS, outside, shot_figures
from ._page import image_names, page
from .entry import ShotReview, shot_review

__all__ = [
    "TARGETS",
    "ShotReview",
    "check_review_folder",
    "outside",
    "review_folder",
    "shot_figures",
    "shot_review",
    "write_review",
]

INDEX = "index.html"


def check_review_folder(folder: str | os.PathLike) -> Path:
    """Refuse a review folder that is a file or cannot be made or written, before any work."""
    folder = Path(folder)
    check_out_folder(folder, "--review")
    return folder


@contextlib.contextmanager
def review_folder(folder: str | os.PathLike) -> Iterator[Path]:
    """Make the folder (and its missing parents) for the block; on any failure remove those it made, if empty."""
    folder = Path(folder)
    made: list[Path] = []
    missing = folder
    while not missing.exists():
        made.append(missing)
        missing = missing.parent
    try:
        for path in reversed(made):
            try:
                path.mkdir()
            except FileExistsError:
                made.remove(path)
            except OSError as exc:
                raise write_error(path, exc, doing="cannot create the --review folder") from None
        yield folder
    except BaseException:
        with deferred():
            for path in made:  # deepest first
                with contextlib.suppress(OSError):
                    path.rmdir()
        raise


def _files(entries: Sequence[ShotReview]) -> list[tuple[str, str | bytes]]:
    files: list[tuple[str, str | bytes]] = []
    for i, entry in enumerate(entries, start=1):
        plot, thumbnail, gifs = image_names(i, len(entries), entry)
        if entry.plot is not None:
            files.append((plot, entry.plot))
        if entry.thumbnail is not None:
            files.append((thumbnail, entry.thumbnail))
        files.extend((gif, data) for gif, (_, data) in zip(gifs, entry.previews))
    return files


def write_review(folder: str | os.PathLike, entries: Sequence[ShotReview], *, previews: bool = False) -> list[Path]:
    """Write ``folder/index.html`` for ``entries`` (in order) and its images; returns the files written.

    One transaction: every file or none (inside a run's :func:`~pikupiku_usd._atomic.output_transaction`,
    with the run's outputs). ``previews``: the page has a preview column (the entries' GIFs).

    Raises
    ------
    OutputError
        The folder cannot be made or written (one line naming the file, its cause and the fix).
    """
    folder = check_review_folder(folder)
    entries = list(entries)
    text = page(entries, previews=previews)
    written = []
    with review_folder(folder), output_transaction():
        for name, data in [*_files(entries), (INDEX, text)]:
            target = folder / name
            with atomic_output(target) as tmp:
                if isinstance(data, bytes):
                    Path(tmp).write_bytes(data)
                else:
                    Path(tmp).write_text(data, encoding="utf-8")
            written.append(target)
    return written
