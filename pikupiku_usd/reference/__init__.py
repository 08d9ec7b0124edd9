"""Reference motion: read real facial recordings into per-channel curves.

The sampler re-assembles real motion, so this package reads the files people have, one
module per recording format:

- :mod:`.openface`: OpenFace 2.x FeatureExtraction CSV (action-unit intensities);
- :mod:`.live_link_face`: Live Link Face CSV (ARKit blendshapes, timed by timecode);
- :mod:`.mediapipe`: MediaPipe FaceLandmarker blendshape scores saved as ``.npy``;
- :mod:`.animation`: any animation file the tool reads (USD, glTF), through
  :func:`pikupiku_usd.formats.read`.

:data:`READERS` is the dispatch table: each format's ``sniff(path, head)`` looks at the
file's first bytes (CSV and ``.npy`` by content, so an odd extension does not matter;
animation files by extension, as everywhere else in the tool) and the first that accepts
the file reads it with ``read(path, *, min_confidence, source_fps)``, which returns the
format's label and its :class:`~.segments.SampleTable` list. Every format then ends in
:func:`~.segments.to_segments` (filter, split, clip, resample). CSV files are read within
the limits of :mod:`._csv`; a gzip-compressed CSV is read as the CSV it holds
(:data:`GZIP_READERS`), decompressed as it is read.

:mod:`.library` (which reference curves a channel draws on) builds on this package.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .. import formats
from .._frames import as_frame_rate
from ..errors import ReferenceDataError
from . import animation, live_link_face, mediapipe, openface
from ._csv import is_gzip, read_head
from .arkit import ARKIT_BLENDSHAPES
from .live_link_face import DEFAULT_TIMECODE_RATE, LIVE_LINK_FACE, TIMECODE_RATES
from .mediapipe import MEDIAPIPE, MEDIAPIPE_BLENDSHAPES
from .openface import DEFAULT_MIN_CONFIDENCE, OPENFACE, PLAUSIBLE_FPS
from .segments import (
    CLIP_TOLERANCE,
    DEFAULT_SOURCE_FPS,
    GAP_FACTOR,
    ReferenceSegment,
    SampleTable,
    resample,
    to_segments,
)

__all__ = [
    "ARKIT_BLENDSHAPES",
    "CLIP_TOLERANCE",
    "DEFAULT_MIN_CONFIDENCE",
    "DEFAULT_SOURCE_FPS",
    "DEFAULT_TIMECODE_RATE",
    "GAP_FACTOR",
    "GZIP_READERS",
    "LIVE_LINK_FACE",
    "MEDIAPIPE",
    "MEDIAPIPE_BLENDSHAPES",
    "OPENFACE",
    "PLAUSIBLE_FPS",
    "READERS",
    "TIMECODE_RATES",
    "ReferenceRecording",
    "ReferenceSegment",
    "load_reference",
    "read_reference",
    "resample",
]

Sniff = Callable[[Path, bytes], bool]
Reader = Callable[..., tuple[str, list[SampleTable]]]

#: (sniff, read) per recording format, in the order tried; the first sniff that accepts a
#: file's first bytes chooses its reader (content before extension: a CSV named .usda is a CSV).
READERS: tuple[tuple[Sniff, Reader], ...] = (
    (mediapipe.sniff, mediapipe.read),
    (openface.sniff, openface.read),
    (live_link_face.sniff, live_link_face.read),
    (animation.sniff, animation.read),
)
#: The formats a gzip-compressed file may hold: the CSV ones, whose reader decompresses as it reads.
GZIP_READERS: tuple[tuple[Sniff, Reader], ...] = (
    (openface.sniff, openface.read),
    (live_link_face.sniff, live_link_face.read),
)

# How much of a file the sniffs see.
_SNIFF_BYTES = 1 << 16


@dataclass(frozen=True)
class ReferenceRecording:
    """A reference file read into segments (what :func:`read_reference` returns).

    Parameters
    ----------
    path : str
        The file read.
    format : str
        :data:`OPENFACE`, :data:`LIVE_LINK_FACE`, :data:`MEDIAPIPE`, or the animation
        family ("USD", "glTF").
    fps : float
        Frames per second the segments were resampled to.
    source_fps : float
        The recording's own frame rate: distinct frame times per second over its whole
        length (dropped frames included).
    segments : tuple of ReferenceSegment
        In file order (time order within one animation).
    """

    path: str
    format: str
    fps: float
    source_fps: float
    segments: tuple[ReferenceSegment, ...]

    @property
    def channels(self) -> tuple[str, ...]:
        """Curve names, in order of first appearance."""
        return tuple(dict.fromkeys(name for seg in self.segments for name in seg.channels))

    @property
    def frame_count(self) -> int:
        """Frames over all segments (each segment's frames count once)."""
        return sum(seg.frame_count for seg in self.segments)

    def curves(self) -> dict[str, list[np.ndarray]]:
        """Per-channel curves: name -> list of contiguous 1-D float64 segments."""
        out: dict[str, list[np.ndarray]] = {name: [] for name in self.channels}
        for seg in self.segments:
            for column, name in enumerate(seg.channels):
                out[name].append(np.array(seg.values[:, column], dtype=np.float64, order="C"))  # own copy
        return out


def load_reference(
    path: str | os.PathLike,
    *,
    fps: float,
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
    source_fps: float | None = None,
) -> dict[str, list[np.ndarray]]:
    """Read a reference-motion file into named curves resampled to ``fps``.

    Parameters
    ----------
    path : str or os.PathLike
        An OpenFace 2.x CSV, a Live Link Face CSV, MediaPipe ``.npy`` scores (all three
        recognised by content), or a USD/glTF animation file (recognised by extension).
    fps : float
        Frames per second of the returned curves.
    min_confidence : float, optional
        OpenFace frames with ``confidence`` below this are dropped (default 0.8); frames
        exactly at it are kept.
    source_fps : float, optional
        Frame rate of OpenFace ``frame`` numbers, used only when the timestamps are unusable
        (default 30, with a warning either way), and of MediaPipe ``.npy`` rows, which carry
        no time at all (default 30 with a warning).

    Returns
    -------
    dict of str to list of numpy.ndarray
        Curve name (``AU12``, ``eyeBlinkLeft``, or an animation's channel name) to its
        contiguous segments, each a 1-D float64 array of values in [0, 1] at ``fps``.

    Raises
    ------
    ReferenceDataError
        Unrecognised format, no AU or blendshape columns, a non-numeric cell, times going
        backwards, a file past a size limit, or no usable frames left after filtering.

    Warns
    -----
    PikupikuWarning
        Once per file and cause: dropped frames (with counts), unusable timestamps, extra
        faces ignored, segments too short to keep, values clipped far outside [0, 1].
    """
    return read_reference(path, fps=fps, min_confidence=min_confidence, source_fps=source_fps).curves()


def read_reference(
    path: str | os.PathLike,
    *,
    fps: float,
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
    source_fps: float | None = None,
) -> ReferenceRecording:
    """Read a reference-motion file into resampled segments with their start times.

    The parameters, errors and warnings are those of :func:`load_reference`, which returns
    ``read_reference(...).curves()``.

    Returns
    -------
    ReferenceRecording
        The detected format, the recording's own frame rate and the segments.
    """
    _check_rate("fps", fps)
    if source_fps is not None:
        _check_rate("source_fps", source_fps)
    if not (0.0 <= min_confidence <= 1.0):
        raise ReferenceDataError(f"min_confidence={min_confidence!r} is outside [0, 1]; give a value such as 0.8")
    path = Path(path)
    if not path.is_file():
        raise ReferenceDataError(f"{path}: no such reference file; check the path")
    with open(path, "rb") as f:
        head = f.read(_SNIFF_BYTES)
    compressed = is_gzip(head)
    if compressed:
        head = read_head(path, _SNIFF_BYTES)
    read = next((reader for sniff, reader in (GZIP_READERS if compressed else READERS) if sniff(path, head)), None)
    if read is None:
        if compressed:
            raise ReferenceDataError(
                f"{path}: a gzip-compressed file that holds no OpenFace or Live Link Face CSV; only those CSVs may be "
                "given compressed: decompress other references"
            )
        raise _unrecognised(path, head)
    kind, tables = read(path, min_confidence=min_confidence, source_fps=source_fps)
    segments: list[ReferenceSegment] = []
    intervals = span = 0.0
    for table in tables:
        new, (table_intervals, table_span) = to_segments(path, table, fps=fps)
        segments.extend(new)
        intervals += table_intervals
        span += table_span
    if not segments:
        fix = (
            f"lower min_confidence (now {min_confidence:g}) or use a recording where the face is tracked"
            if kind == OPENFACE
            else "use a recording with at least two frames in a row"
        )
        raise ReferenceDataError(
            f"{path}: no usable frames left after filtering ({kind}, {sum(t.times.shape[0] for t in tables)} rows); {fix}"
        )
    source_rate = intervals / span if span > 0 else float("nan")
    return ReferenceRecording(str(path), kind, float(fps), source_rate, tuple(segments))


def _check_rate(name: str, value: float) -> None:
    if as_frame_rate(value) is None:
        raise ReferenceDataError(f"{name}={value!r} is not a positive frame rate; give frames per second such as 30")


def _unrecognised(path: Path, head: bytes) -> ReferenceDataError:
    """The error for a file no reader accepts: a rename hint for an animation file, else the formats."""
    family = formats.sniff_family(head)
    if family is not None:
        return ReferenceDataError(
            f"{path}: looks like a {family} file but has extension {path.suffix.lower() or '(none)'!r}; "
            f"rename it with one of {formats.supported_extensions()}"
        )
    return ReferenceDataError(
        f"{path}: not a recognised reference format; supported: OpenFace 2.x FeatureExtraction CSV (AUxx_r columns), "
        "Live Link Face CSV (Timecode, BlendShapeCount and ARKit columns), MediaPipe blendshape scores (.npy, "
        f"frames x 52), USD/glTF animation ({formats.supported_extensions()})"
    )
