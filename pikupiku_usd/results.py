"""What a run produced: per-channel results, the run's summary and its JSON report."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ._atomic import atomic_output
from .model import short_name
from .options import ChannelPolicy, SamplerOptions
from .quality import ChannelQuality, QualitySummary, TwinQuality, TwinsSummary

#: Why docs/algorithm.md rule 6 left a channel exactly as blocked: its references do not move it,
#: they would have to be scaled too far, or the detail strayed from the blocking.
STILL, SCALE, TRACE = "still", "scale", "trace"
#: What a shot of a batch came to (:class:`pikupiku_usd.pipeline.ShotResult`, the review page's rows).
DONE, FAILED, SKIPPED = "done", "failed", "skipped"
#: How the closing summary says each, and what to do about it.
LEFT_AS_BLOCKED = {
    STILL: ("the references do not move", "add a take that moves them"),
    SCALE: ("the references would have to be scaled more than 3x to reach", "add a take that reaches their levels"),
    TRACE: ("whose detail strayed too far from the blocking (max_trace)", "add a take with motion at their levels, or raise --max-trace"),
}
#: Where a detailed channel's reference curves came from: the run's references (the map's and
#: --reference), or the built-in take for a channel they left as blocked (docs/algorithm.md rule 8).
REFERENCES, BUILT_IN = "references", "built-in"


class Untouched(NamedTuple):
    """A channel the run left as it was, and why ("null in map", "not in map", "still", ...).

    ``detail`` says more, with figures, where there is more to say (the report).
    """

    animation: str
    channel: str
    reason: str
    detail: str = ""


@dataclass(frozen=True)
class ChannelResult:
    """One detailed channel: what went in, what came out, and with which options.

    ``fps`` is the animation's frame rate as its file states it (or as given), not one
    derived from ``times``. ``options`` are the effective options (defaults resolved for this curve), and
    ``range_scale`` the scale level match applied to the channel's reference (1: none).
    ``references`` are the channel's reference curves as loaded (before level match).
    ``twin`` names the channel it was coupled with (docs/algorithm.md rule 7), if any;
    ``source`` says whose curves those are: :data:`REFERENCES` or :data:`BUILT_IN` (rule 8).
    ``draws`` is how many times the sampler drew it (rule 12: more than 1 when its first draw looped) and
    ``draw`` which of them it kept (1: the first; draw ``j > 1`` used the seed
    :func:`pikupiku_usd.pipeline.detail_pass.redraw_seed` of ``options.seed`` and ``j - 1``).
    """

    animation: str
    channel: str
    action_unit: str | None
    options: SamplerOptions
    strength: float
    times: np.ndarray
    fps: float
    blocked: np.ndarray
    detailed: np.ndarray
    reference_frames: int
    range_scale: float = 1.0
    references: tuple[np.ndarray, ...] = field(default=(), repr=False)
    quality: ChannelQuality | None = None
    policy: ChannelPolicy = field(default_factory=ChannelPolicy)
    twin: str | None = None
    source: str = REFERENCES
    draws: int = 1
    draw: int = 1

    @property
    def change(self) -> float:
        """Mean absolute change from the blocked curve (used to rank plots)."""
        return float(np.mean(np.abs(self.detailed - self.blocked))) if self.blocked.size else 0.0


@dataclass(frozen=True)
class TwinResult:
    """A left/right pair of detailed channels: whether they were coupled (``note``: why not) and its measure."""

    animation: str
    a: str
    b: str
    quality: TwinQuality
    note: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"animation": self.animation, "a": self.a, "b": self.b, "note": self.note, **self.quality.as_dict()}


@dataclass(frozen=True)
class RunSummary:
    """What a run did, for the closing paragraph, the plot and the report."""

    input: Path
    output: Path
    animations: tuple[str, ...]
    results: tuple[ChannelResult, ...]
    untouched: tuple[Untouched, ...]
    frames: int
    references: tuple[str, ...]
    seconds: float = 0.0
    extras: tuple[Path, ...] = ()
    quality: QualitySummary | None = None
    twins: tuple[TwinResult, ...] = ()
    twins_summary: TwinsSummary | None = None
    #: the shot's row of the review page (:class:`pikupiku_usd.review.ShotReview`), when one was asked for
    review: Any = field(default=None, repr=False, compare=False)

    def text(self) -> str:
        """The closing paragraph: what was done, which channels the built-in take filled, a line per
        reason channels were left as blocked, how alive the holds are, and how the twins move together."""
        lines = [self._done(), *self.filled_from_built_in(), *self.left_as_blocked()]
        if self.quality is not None:
            lines.append(self.quality.text())
        twins = self.twins_summary.text() if self.twins_summary is not None else None
        if twins:
            lines.append(twins)
        return "\n".join(lines)

    def left_as_blocked(self) -> list[str]:
        """``Left as blocked: N channel(s) <why> (names); <what to do>``, one line per reason of rule 6."""
        lines = []
        for reason, (why, fix) in LEFT_AS_BLOCKED.items():
            names = [f"{short_name(u.animation)}:{u.channel}" for u in self.untouched if u.reason == reason]
            if names:
                lines.append(f"Left as blocked: {len(names)} channel(s) {why} ({', '.join(names)}); {fix}")
        return lines

    def filled_from_built_in(self) -> list[str]:
        """``Filled from the built-in take: N channel(s) ... (names); ...``: the channels rule 8 detailed, if any."""
        names = [f"{short_name(r.animation)}:{r.channel}" for r in self.results if r.source == BUILT_IN]
        if not names:
            return []
        return [
            f"Filled from the built-in take: {len(names)} channel(s) the references leave as blocked ({', '.join(names)}); "
            "add a take that moves them, or pass --fallback none to leave them"
        ]

    def _done(self) -> str:
        refs = ", ".join(self.references) if self.references else "none"
        also = f" and {', '.join(map(str, self.extras))}" if self.extras else ""
        where = "the --report file or 'pikupiku-usd inspect IN --map MAP' lists them" if self.untouched else ""
        untouched = f"left {len(self.untouched)} channel(s) untouched" + (f" ({where})" if where else "")
        return (
            f"Detailed {len(self.results)} channel(s) in {len(self.animations)} animation(s) of {self.input} "
            f"({self.frames} frames in all); {untouched}; "
            f"references: {refs}; wrote {self.output}{also} in {self.seconds:.1f} s."
        )


def _json_number(value: float | None) -> float | None:
    return None if value is None or not np.isfinite(value) else float(value)


def report(summary: RunSummary, provenance: dict[str, Any]) -> dict[str, Any]:
    """The ``--report`` document: per channel its effective options, range scale and metrics; the twins."""
    channels = []
    for r in summary.results:
        channels.append({
            "animation": r.animation,
            "channel": r.channel,
            "action_unit": r.action_unit,
            "options": r.options.record(),
            "policy": r.policy.record(),
            "twin": r.twin,
            "source": r.source,
            "draws": r.draws,
            "draw": r.draw,
            "strength": r.strength,
            "range_scale": _json_number(r.range_scale),
            "frames": int(r.times.size),
            "fps": r.fps,
            "reference_frames": r.reference_frames,
            "quality": r.quality.as_dict() if r.quality is not None else None,
        })
    return {
        "input": str(summary.input),
        "output": str(summary.output),
        "provenance": provenance,
        "channels": channels,
        "quality": summary.quality.as_dict() if summary.quality is not None else None,
        "twins": [t.as_dict() for t in summary.twins],
        "twins_summary": summary.twins_summary.as_dict() if summary.twins_summary is not None else None,
        "untouched": [u._asdict() for u in summary.untouched],
    }


def write_json(path: str | os.PathLike, document: dict[str, Any]) -> None:
    """Write a JSON document (sorted keys, so the same run gives the same bytes)."""
    text = json.dumps(document, indent=2, sort_keys=True, allow_nan=False) + "\n"
    with atomic_output(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
