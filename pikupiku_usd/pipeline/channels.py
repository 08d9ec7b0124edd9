"""Detail the mapped channels of animations: map -> a pass against the references -> a pass against the built-in take.

No file I/O but the references. Each pass (:mod:`.detail_pass`) decides which channels
are detailed (docs/algorithm.md rule 6, :mod:`.coverage`) and which are coupled as twins (rule
7's conditions, :mod:`.twins`); what the first leaves as blocked, the second details
against the built-in take alone (rule 8), and what that leaves stays as blocked. The
sampler only samples.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from .. import quality, sampler
from ..errors import PikupikuWarning, ReferenceDataError
from ..mapping import IDLE_REASON, FacsMap, skips_idle
from ..model import BlendshapeAnimation
from ..options import BUILT_IN_FALLBACK
from ..reference import builtin
from ..reference.library import ReferenceLibrary
from ..results import BUILT_IN, REFERENCES, ChannelResult, TwinResult, Untouched
from . import twins as twin_rules
from .detail_pass import Channel, Pass, ProgressCallback, detail_pass, first_names
from .run_options import RunOptions, channel_seed

def _warn_missing(facs_map: FacsMap, all_channels: Sequence[str]) -> None:
    """Map entries the input lacks: one warning for likely typos each, one for the rest."""
    missing = facs_map.missing_from(all_channels)
    typos = facs_map.typos(all_channels, missing)
    for key, channel in typos:
        warnings.warn(
            f"{facs_map.line_of(key)}: channels.{key}: the input has no such channel; did you mean {channel!r}? "
            f"(the input's {channel} is not in the map, so it stays blocked)",
            PikupikuWarning,
            stacklevel=4,
        )
    rest = [key for key in missing if key not in dict(typos)]
    if rest:
        warnings.warn(
            f"{facs_map.label}: {len(rest)} map channel(s) are not in the input: {first_names(rest, 8)}",
            PikupikuWarning,
            stacklevel=4,
        )


@dataclass(frozen=True)
class DetailedAnimations:
    """What :func:`detail_animations` gives back."""

    animations: tuple[BlendshapeAnimation, ...]
    results: tuple[ChannelResult, ...]
    untouched: tuple[Untouched, ...]
    references: tuple[str, ...]
    twins: tuple[TwinResult, ...] = ()


def detail_animations(
    animations: Sequence[BlendshapeAnimation],
    facs_map: FacsMap,
    options: RunOptions,
    *,
    progress: ProgressCallback | None = None,
    library: ReferenceLibrary | None = None,
    built_in: ReferenceLibrary | None = None,
) -> DetailedAnimations:
    """Detail every mapped channel of ``animations`` (no file I/O but the references).

    ``library``: the run's references already loaded (a batch reuses one over its shots);
    ``built_in``: the built-in take's (default :meth:`ReferenceLibrary.built_in`, read only
    when a channel falls back to it).
    """
    library = library or ReferenceLibrary.for_run(facs_map, options.references)

    all_channels = [c for a in animations for c in a.channels]
    _warn_missing(facs_map, all_channels)

    # Each channel's place among the untouched, in version 3's order: an Untouched where the
    # map, idleness or missing data decide; the index of a channel whose pass decides.
    slots: list[Untouched | int] = []
    channels: list[Channel] = []
    no_reference: list[str] = []
    for a_index, anim in enumerate(animations):
        plan = facs_map.plan(anim.channels, cli_options=options.sampler, animation=anim.name)
        slots.extend(Untouched(anim.name, ch, why) for ch, why in plan.untouched)
        for ch_plan in plan.detailed:
            blocked = np.asarray(anim.channel(ch_plan.channel))
            if skips_idle(facs_map, blocked):
                slots.append(Untouched(anim.name, ch_plan.channel, IDLE_REASON))
                continue
            segments = tuple(library.segments_for(ch_plan, anim.fps))
            if not segments:
                slots.append(Untouched(anim.name, ch_plan.channel, "no reference data"))
                no_reference.append(f"{ch_plan.channel} ({ch_plan.action_unit or 'no AU'})")
                continue
            seeded = replace(ch_plan.options, seed=channel_seed(options.seed, anim.name, ch_plan.channel))
            slots.append(len(channels))
            channels.append(Channel(a_index, ch_plan, seeded, ch_plan.policy.effective(seeded.mode), blocked, segments))

    if no_reference:
        message = (
            f"{len(no_reference)} mapped channel(s) have no reference curve (by AU or by name) in "
            f"{', '.join(library.labels)}: {first_names(no_reference, 6)}"
        )
        if not options.allow_missing_reference:
            raise ReferenceDataError(
                f"{facs_map.label}: {message}; add a reference that has them, map them to null, or pass --allow-missing-reference"
            )
        warnings.warn(f"{message}; left untouched (--allow-missing-reference)", PikupikuWarning, stacklevel=2)

    if not channels:
        reasons: dict[str, int] = {}
        for item in slots:
            reasons[item.reason] = reasons.get(item.reason, 0) + 1
        counts = "; ".join(f"{n} {why}" for why, n in reasons.items())
        raise ReferenceDataError(
            f"{facs_map.label}: no channel of the input is detailed ({len(all_channels)} channel(s): {counts}); "
            f"check the channel names in the map against the input"
            + (", or set 'idle_channels: detail' in the map" if IDLE_REASON in reasons else "")
        )

    first = detail_pass(channels, animations, source=REFERENCES, workers=options.workers, progress=progress)
    sampled = len(channels) - len(first.uncovered)  # the progress the second pass goes on from
    filled, left, twins = _fall_back(channels, first, animations, facs_map, options, built_in, progress, sampled)
    results = first.results | filled

    new_weights = [np.array(a.weights, copy=True) for a in animations]
    for i in sorted(results):
        anim = animations[channels[i].animation]
        new_weights[channels[i].animation][:, anim.channels.index(results[i].channel)] = results[i].detailed
    untouched: list[Untouched] = []
    for slot in slots:
        if isinstance(slot, Untouched):
            untouched.append(slot)
        elif slot in first.uncovered and slot in left:
            untouched.append(left[slot])
    untouched += [left[i] for i in first.restored if i in left]
    return DetailedAnimations(
        animations=tuple(replace(a, weights=wt) for a, wt in zip(animations, new_weights)),
        results=tuple(results[i] for i in sorted(results)),
        untouched=tuple(untouched),
        references=library.labels,
        twins=first.twins + twins + _mixed_twins(channels, results, animations),
    )


def _fall_back(
    channels: Sequence[Channel],
    first: Pass,
    animations: Sequence[BlendshapeAnimation],
    facs_map: FacsMap,
    options: RunOptions,
    built_in: ReferenceLibrary | None,
    progress: ProgressCallback | None,
    done: int,
) -> tuple[dict[int, ChannelResult], dict[int, Untouched], tuple[TwinResult, ...]]:
    """Rule 8: what the first pass left as blocked, detailed once more against the built-in take alone.

    Returns the channels it filled, what stays as blocked (the first pass's reason, with
    what the built-in take did added to its detail) and the twin pairs it detailed, each
    by the channel's index in ``channels``.
    """
    left = dict(first.left)
    tried = [i for i in left if channels[i].policy.fallback == BUILT_IN_FALLBACK]
    if not tried:
        return {}, left, ()
    built_in = built_in or ReferenceLibrary.built_in(facs_map)
    retry: dict[int, Channel] = {}
    for i in tried:
        segments = tuple(built_in.segments_for(channels[i].plan, animations[channels[i].animation].fps))
        if segments:
            retry[i] = replace(channels[i], segments=segments)
        else:
            left[i] = left[i]._replace(detail=f"{left[i].detail}; {builtin.LABEL} has no curve for it either")
    index = list(retry)
    offset = None if progress is None else (lambda n, total: progress(done + n, done + total))
    second = detail_pass(list(retry.values()), animations, source=BUILT_IN, label=" (built-in take)",
                         warn_scales=False, workers=options.workers, progress=offset)
    for j, why in second.left.items():
        i = index[j]
        left[i] = left[i]._replace(detail=f"{left[i].detail}; {builtin.LABEL} does not fill it either ({why.reason}: {why.detail})")
    filled = {index[j]: result for j, result in second.results.items()}
    for i in filled:
        del left[i]
    return filled, left, second.twins


_FROM = {REFERENCES: "the references", BUILT_IN: "the built-in take"}


def _mixed_twins(channels: Sequence[Channel], results: dict[int, ChannelResult], animations) -> tuple[TwinResult, ...]:
    """Twins both detailed, one against the references and the other against the built-in take.

    Rule 8 details each of them alone (their curves are not the same recording); they are
    measured as twins all the same, with a note saying why they were not coupled.
    """
    found: list[TwinResult] = []
    for animation in dict.fromkeys(channels[i].animation for i in sorted(results)):
        where = [i for i in sorted(results) if channels[i].animation == animation]
        candidates = [twin_rules.Candidate(channels[i].plan.channel, channels[i].options, channels[i].policy, ()) for i in where]
        for pair in twin_rules.pair_twins(candidates):
            a, b = results[where[pair.a]], results[where[pair.b]]
            if a.source == b.source:
                continue  # a pair of one pass: measured by that pass
            joint = sampler.joint_steps(a.blocked, b.blocked, max(a.options.window, 1), a.options.couple_tolerance)
            measure = quality.twin_quality(a.blocked, b.blocked, a.detailed, b.detailed, (), (),
                                           fps=animations[animation].fps, joint=joint, coupled=False)
            note = f"{a.channel} is detailed from {_FROM[a.source]} and {b.channel} from {_FROM[b.source]} (rule 8), each alone"
            found.append(TwinResult(a.animation, a.channel, b.channel, measure, note))
    return tuple(found)
