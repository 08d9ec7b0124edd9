"""One shot's row of the review page, made where the shot ran (picklable: it comes back from a worker)."""

from __future__ import annotations

import contextvars
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

from ..errors import InputError
from ..model import BlendshapeAnimation, short_name
from ..results import BUILT_IN, DONE, FAILED, LEFT_AS_BLOCKED, SKIPPED, RunSummary
from ._figures import shot_figures

__all__ = ["DONE", "FAILED", "SKIPPED", "ShotReview", "shot_review"]

#: the plot's panels (the most changed channels) and the thumbnail's
PLOT_PANELS, THUMB_PANELS = 12, 3
#: a review preview's frame size (smaller than the preview command's default: one per shot)
PREVIEW_SIZE = (320, 180)


@dataclass(frozen=True)
class ShotReview:
    """What the page shows of one shot.

    ``figures`` and ``channels``: :func:`~._figures.shot_figures` (None unless detailed);
    ``left``: (why, channel names) per reason a channel was left as blocked; ``filled``: the
    channels detailed from the built-in take; ``plot`` and ``thumbnail``: SVG documents;
    ``previews``: (file-name-safe animation name, GIF bytes) per animation.
    """

    input: str
    output: str
    status: str
    error: str | None = None
    figures: Mapping[str, float | None] | None = None
    channels: Mapping[str, str | None] = field(default_factory=dict)
    left: tuple[tuple[str, tuple[str, ...]], ...] = ()
    filled: tuple[str, ...] = ()
    plot: str | None = None
    thumbnail: str | None = None
    previews: tuple[tuple[str, bytes], ...] = field(default=(), repr=False)


def _previews(summary: RunSummary, animations: Sequence[BlendshapeAnimation], allow_external_uris: bool) -> tuple[tuple[str, bytes], ...]:
    """Each animation's blocked | detailed GIF, made in a private temporary folder and read back."""
    from ..preview import preview_names, write_preview

    def make(folder: Path, curves: bool) -> list[Path]:
        return write_preview(summary.input, animations, folder / "preview.gif", size=PREVIEW_SIZE, curves=curves,
                             allow_external_uris=allow_external_uris)

    with tempfile.TemporaryDirectory(prefix="pikupiku-review-") as tmp:
        folder = Path(tmp)
        # in a context of its own: outside the run's output transaction, so the files are there to read now
        try:
            paths = contextvars.Context().run(make, folder, False)
        except InputError:  # no mesh to draw: the animated curves instead
            paths = contextvars.Context().run(make, folder, True)
        names = preview_names(animations) if len(paths) > 1 else ["preview"]
        return tuple((name, path.read_bytes()) for name, path in zip(names, paths))


def shot_review(
    summary: RunSummary,
    *,
    animations: Sequence[BlendshapeAnimation] = (),
    previews: bool = False,
    allow_external_uris: bool = False,
) -> ShotReview:
    """The row of a detailed shot: its figures, channels left as blocked, plot (and previews)."""
    from ..plot import choose_results
    from ._svg import plot_svg

    figures, channels = shot_figures(summary)
    left = []
    for reason, (why, _) in LEFT_AS_BLOCKED.items():
        names = tuple(f"{short_name(u.animation)}:{u.channel}" for u in summary.untouched if u.reason == reason)
        if names:
            left.append((f"{reason} ({why})", names))
    filled = tuple(f"{short_name(r.animation)}:{r.channel}" for r in summary.results if r.source == BUILT_IN)
    plot = thumbnail = None
    if summary.results:
        chosen = choose_results(summary.results, max_panels=PLOT_PANELS)
        plot = plot_svg(chosen)
        thumbnail = plot_svg(chosen[:THUMB_PANELS], panel=(120, 56), titles=False)
    return ShotReview(
        input=str(summary.input),
        output=str(summary.output),
        status=DONE,
        figures=figures,
        channels=channels,
        left=tuple(left),
        filled=filled,
        plot=plot,
        thumbnail=thumbnail,
        previews=_previews(summary, animations, allow_external_uris) if previews and animations else (),
    )
