"""The reference library of a run: which reference curves each mapped channel draws on.

It joins the map table (reference files, name matching) to the readers of this package,
loading each file once per frame rate. :meth:`ReferenceLibrary.built_in` is the built-in
take alone (:mod:`.builtin`), one per process and way of matching names.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any, NamedTuple, Sequence

import numpy as np

from ..errors import ReferenceDataError
from ..mapping import ChannelPlan, FacsMap, ReferenceSpec
from . import builtin, load_reference


class Segment(NamedTuple):
    """One reference curve of a channel, and which moment of which recording it is.

    ``source`` is ``(file, segment)``: the file's place in the run's references and the
    segment's place among that curve's segments. Twins whose curves have the same
    sources in the same order, with equal lengths, share patch positions (docs/algorithm.md
    rule 7).
    """

    source: tuple[int, int]
    curve: np.ndarray


class ReferenceLibrary:
    """Reference curves by (normalized) name, loaded once per file and frame rate."""

    @classmethod
    def for_run(cls, facs_map: FacsMap, extra: Sequence[str | os.PathLike] = ()) -> "ReferenceLibrary":
        """The map's references plus those given on the command line."""
        specs = list(facs_map.references) + [ReferenceSpec(path=Path(p)) for p in extra]
        if not specs:
            raise ReferenceDataError(
                f"{facs_map.label}: no reference motion given; list files under 'references:' in the map or pass --reference FILE"
            )
        return cls(specs, facs_map)

    @classmethod
    def built_in(cls, facs_map: FacsMap) -> "ReferenceLibrary":
        """The built-in take alone, its curves matched to channels as ``facs_map`` matches names.

        One library per process, file and ``match`` mode, shared by every run and shot (the
        take is read once per frame rate).
        """
        key = (facs_map.match, builtin.path())
        with _built_in_lock:
            library = _built_in.get(key)
            if library is None:
                matching = FacsMap(path=None, channels={}, match=facs_map.match, label=builtin.LABEL)
                library = _built_in[key] = cls([ReferenceSpec(path=key[1])], matching)
        return library

    def __init__(self, specs: Sequence[ReferenceSpec], facs_map: FacsMap) -> None:
        self._specs = tuple(specs)
        self._map = facs_map
        self._by_fps: dict[float, dict[str, list[Segment]]] = {}

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(str(s.path) for s in self._specs)

    def curves(self, fps: float) -> dict[str, list[Segment]]:
        """Every curve at ``fps``, by normalized name, with its source."""
        if fps not in self._by_fps:
            merged: dict[str, list[Segment]] = {}
            for index, spec in enumerate(self._specs):
                if not Path(spec.path).is_file():
                    raise ReferenceDataError(
                        f"{spec.path}: reference file not found; fix the path under 'references:' in "
                        f"{self._map.label} or the --reference option"
                    )
                kwargs: dict[str, Any] = {"fps": fps}
                if spec.min_confidence is not None:
                    kwargs["min_confidence"] = spec.min_confidence
                if spec.source_fps is not None:
                    kwargs["source_fps"] = spec.source_fps
                for name, segments in load_reference(spec.path, **kwargs).items():
                    merged.setdefault(self._map.key_of(name), []).extend(
                        Segment((index, i), curve) for i, curve in enumerate(segments)
                    )
            self._by_fps[fps] = merged
        return self._by_fps[fps]

    def segments_for(self, plan: ChannelPlan, fps: float) -> list[Segment]:
        """The curves a channel draws on (by its AU, then by its own name), with their sources."""
        curves = self.curves(fps)
        keys = dict.fromkeys(self._map.key_of(n) for n in plan.reference_names())
        return [seg for key in keys for seg in curves.get(key, [])]

    def for_channel(self, plan: ChannelPlan, fps: float) -> list[np.ndarray]:
        """The curves a channel draws on."""
        return [seg.curve for seg in self.segments_for(plan, fps)]


_built_in: dict[tuple[str, Path], ReferenceLibrary] = {}
_built_in_lock = threading.Lock()
