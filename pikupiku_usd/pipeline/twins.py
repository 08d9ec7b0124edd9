"""Which detailed channels are twins, coupled by the sampler (docs/algorithm.md rule 7's conditions).

Two channels of one animation are twins when their names, normalised as the map's
``match: normalized`` does (:func:`pikupiku_usd.mapping.normalize_name`), differ only by
the side (``mouthSmileLeft`` / ``mouthSmileRight``, ``browDown_L`` / ``browDown_R``,
namespaced names too). They are coupled when both are covered (the caller passes only
those), both ask for ``couple: twins``, both have the same sampler options (all but the
seed, each twin's own) and their reference curves come from the same recording segments
in the same order with equal lengths. A pair that fails a condition is detailed alone,
with a note saying why.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Sequence

from ..mapping import normalize_name
from ..options import ChannelPolicy, SamplerOptions
from ..reference.library import Segment

LEFT, RIGHT = "left", "right"


@dataclass(frozen=True)
class Candidate:
    """What the pairing needs to know of one detailed channel."""

    channel: str
    options: SamplerOptions
    policy: ChannelPolicy  # effective (couple resolved for the mode)
    segments: tuple[Segment, ...]


@dataclass(frozen=True)
class Pair:
    """Two twins by their indices among the candidates: ``a`` the left one, ``b`` the other.

    ``note`` is None when they are coupled, else why they are detailed alone.
    """

    a: int
    b: int
    note: str | None

    @property
    def coupled(self) -> bool:
        return self.note is None


def side_of(name: str) -> tuple[str, str] | None:
    """``(base, side)`` of a channel name that ends in a side, normalised; None otherwise."""
    key = normalize_name(name)
    for side in (LEFT, RIGHT):
        if key.endswith(side) and len(key) > len(side):
            return key[: -len(side)], side
    return None


def _sources(segments: Sequence[Segment]) -> list[tuple[tuple[int, int], int]]:
    return [(seg.source, seg.curve.size) for seg in segments]


def _why_alone(a: Candidate, b: Candidate) -> str | None:
    for name, policy in ((a.channel, a.policy), (b.channel, b.policy)):
        if policy.couple != "twins":
            return f"{name} has couple {policy.couple}"
    first, second = (dataclasses.replace(c.options, seed=None).record() for c in (a, b))
    differ = [k for k in first if first[k] != second[k]]
    if differ:
        return "their sampler options differ (" + ", ".join(f"{k} {first[k]!r} / {second[k]!r}" for k in differ) + ")"
    if _sources(a.segments) != _sources(b.segments):
        return (
            f"their reference curves are not the same recording segments ({len(a.segments)} and {len(b.segments)} "
            "curves, or other files or lengths): give both the same takes"
        )
    return None


def pair_twins(candidates: Sequence[Candidate]) -> list[Pair]:
    """Every twin pair among ``candidates`` (one animation's covered channels), left twin first.

    A name with two candidates on one side (``browDown_L`` and ``browDownLeft``) pairs
    with none. Pairs come in the order of their left twins.
    """
    by_key: dict[tuple[str, str], list[int]] = {}
    for i, candidate in enumerate(candidates):
        found = side_of(candidate.channel)
        if found is not None:
            by_key.setdefault(found, []).append(i)
    pairs = []
    for (base, side), left in by_key.items():
        right = by_key.get((base, RIGHT), [])
        if side != LEFT or len(left) != 1 or len(right) != 1:
            continue
        a, b = left[0], right[0]
        pairs.append(Pair(a, b, _why_alone(candidates[a], candidates[b])))
    return sorted(pairs, key=lambda p: p.a)

