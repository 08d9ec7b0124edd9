"""The options of a run, as the command line gives them, and each channel's derived seed."""

from __future__ import annotations

import dataclasses
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from ..options import DEFAULT_SEED, OPTION_NAMES


@dataclass(frozen=True, kw_only=True)
class RunOptions:
    """Options of one run, as the command line gives them.

    ``sampler`` holds the per-channel options given for the whole run (names of
    :data:`~pikupiku_usd.options.OPTION_NAMES`): they override the map's ``defaults:``
    but not a channel's own entry. ``seed`` is the run's base seed; each
    channel's seed is derived from it and the channel's name.
    """

    sampler: Mapping[str, Any] = field(default_factory=dict)
    seed: int = DEFAULT_SEED
    fps: float | None = None
    flatten: bool = False
    #: USD: the review variant set (blocked | detailed) in the output
    variant: bool = False
    allow_missing_reference: bool = False
    allow_external_uris: bool = False
    references: tuple[Path, ...] = ()
    workers: int | None = None

    def __post_init__(self) -> None:
        unknown = sorted(set(self.sampler) - set(OPTION_NAMES))
        if unknown:
            raise TypeError(f"RunOptions.sampler: unknown option(s) {', '.join(unknown)}; known: {', '.join(OPTION_NAMES)}")
        object.__setattr__(self, "sampler", MappingProxyType(dict(self.sampler)))

    def __reduce__(self):
        # The read-only mapping does not pickle: rebuild from plain fields (worker processes, Dask).
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return (_run_options, (fields | {"sampler": dict(self.sampler)},))


def _run_options(fields: dict[str, Any]) -> "RunOptions":
    return RunOptions(**fields)


@dataclass(frozen=True, kw_only=True)
class Review:
    """The review page (``--review``): its folder, and whether it shows each shot's preview GIFs.

    ``folder`` None makes only the shot's row (a batch's shot: the batch writes the page).
    """

    folder: Path | None = None
    previews: bool = False


@dataclass(frozen=True, kw_only=True)
class Extras:
    """Files a run writes besides its output, all or nothing with it."""

    plot: Path | None = None
    plot_channels: tuple[str, ...] | None = None
    plot_max: int = 12
    report: Path | None = None
    #: a blocked | detailed preview of the face (``.gif`` or ``.mp4``; one per animation)
    preview: Path | None = None
    #: the review page (``REVIEW_DIR/index.html`` and its images), or the shot's row of a batch's page
    review: Review | None = None

    def paths(self) -> tuple[Path, ...]:
        return tuple(p for p in (self.plot, self.report, self.preview) if p is not None)


def channel_seed(seed: int, animation: str, channel: str) -> int:
    """A per-channel seed derived from the run's seed and the channel's identity.

    It does not depend on the order channels are processed in, so results are the
    same however the work is spread over cores.
    """
    # SeedSequence takes whole non-negative ints of any size, so no bit of the seed is lost
    entropy = [int(seed), zlib.crc32(animation.encode()), zlib.crc32(channel.encode())]
    return int(np.random.SeedSequence(entropy).generate_state(1, np.uint32)[0])
