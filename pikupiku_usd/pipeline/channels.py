"""Detail the mapped channels of animations: map -> coverage -> twins -> sample -> blend -> trace guard.

No file I/O but the references. Which channels are detailed (ALGORITHM.md rule 6,
:mod:`.coverage`) and which are coupled as twins (rule 7's conditions, :mod:`.twins`) is
decided here; the sampler only samples.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Callable, Sequence

import numpy as np

from .. import quality, sampler
from ..errors import PikupikuWarning, ReferenceDataError
from ..mapping import IDLE_REASON, ChannelPlan, FacsMap, skips_idle
from ..model import BlendshapeAnimation
from ..options import ChannelPolicy, SamplerOptions
from ..reference.library import ReferenceLibrary, Segment
from ..results import TRACE, ChannelResult, TwinResult, Untouched
from . import twins as twin_rules
from .coverage import coverage, strays
from .run_options import RunOptions, channel_seed

ProgressCallback = Callable[[int, int], None]

#: A level-match scale above this says the reference barely covers the blocking (a warning).
RANGE_SCALE_WARNING = 2.0


def _first(names: Sequence[str], shown: int) -> str:
    """The first ``shown`` names, and how many more, for a one-line message."""
    more = f" and {len(names) - shown} more" if len(names) > shown else ""
    return ", ".join(names[:shown]) + more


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
            f"{facs_map.label}: {len(rest)} map channel(s) are not in the input: {_first(rest, 8)}",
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


@dataclass(frozen=True)
class _Work:
    """One covered channel to detail, and where its result goes."""

    animation: int
    plan: ChannelPlan
    options: SamplerOptions  # seeded
    policy: ChannelPolicy  # effective
    blocked: np.ndarray
    segments: tuple[Segment, ...]
    range_scale: float

    @property
    def references(self) -> tuple[np.ndarray, ...]:
        return tuple(seg.curve for seg in self.segments)


def _check_range_scales(work: Sequence[_Work]) -> None:
    wide = [w for w in work if w.range_scale > RANGE_SCALE_WARNING]
    if wide:
        names = [f"{w.plan.channel} ({w.plan.action_unit or 'by name'}, x{w.range_scale:.1f})" for w in wide]
        warnings.warn(
            f"{len(wide)} channel(s) need their reference scaled by more than {RANGE_SCALE_WARNING:g} to reach the "
            f"blocking: {_first(names, 6)}; the reference barely covers them: add reference motion in which those "
            "action units reach the blocked levels",
            PikupikuWarning,
            stacklevel=4,
        )


def _pairs(work: Sequence[_Work]) -> list[twin_rules.Pair]:
    """The twin pairs among the covered channels, animation by animation, as indices into ``work``."""
    found: list[twin_rules.Pair] = []
    for animation in dict.fromkeys(w.animation for w in work):
        where = [i for i, w in enumerate(work) if w.animation == animation]
        candidates = [twin_rules.Candidate(work[i].plan.channel, work[i].options, work[i].policy, work[i].segments) for i in where]
        found += [replace(p, a=where[p.a], b=where[p.b]) for p in twin_rules.pair_twins(candidates)]
    return found


def _twin_result(pair: twin_rules.Pair, work: Sequence[_Work], curves: dict[int, np.ndarray], animations) -> TwinResult:
    a, b = work[pair.a], work[pair.b]
    anim = animations[a.animation]
    effective = a.options.effective(a.blocked.size)
    joint = sampler.joint_steps(a.blocked, b.blocked, max(effective.window, 1), effective.couple_tolerance)
    measure = quality.twin_quality(
        a.blocked, b.blocked, curves[pair.a], curves[pair.b], a.references, b.references,
        fps=anim.fps, joint=joint, coupled=pair.coupled,
    )
    return TwinResult(anim.name, a.plan.channel, b.plan.channel, measure, pair.note)


def detail_animations(
    animations: Sequence[BlendshapeAnimation],
    facs_map: FacsMap,
    options: RunOptions,
    *,
    progress: ProgressCallback | None = None,
    library: ReferenceLibrary | None = None,
) -> DetailedAnimations:
    """Detail every mapped channel of ``animations`` (no file I/O but the references).

    ``library``: the run's references already loaded (a batch reuses one over its shots).
    """
    library = library or ReferenceLibrary.for_run(facs_map, options.references)

    all_channels = [c for a in animations for c in a.channels]
    _warn_missing(facs_map, all_channels)

    work: list[_Work] = []
    untouched: list[Untouched] = []
    no_reference: list[str] = []
    considered = 0
    for a_index, anim in enumerate(animations):
        plan = facs_map.plan(anim.channels, cli_options=options.sampler, animation=anim.name)
        untouched.extend(Untouched(anim.name, ch, why) for ch, why in plan.untouched)
        for ch_plan in plan.detailed:
            blocked = np.asarray(anim.channel(ch_plan.channel))
            if skips_idle(facs_map, blocked):
                untouched.append(Untouched(anim.name, ch_plan.channel, IDLE_REASON))
                continue
            segments = tuple(library.segments_for(ch_plan, anim.fps))
            if not segments:
                untouched.append(Untouched(anim.name, ch_plan.channel, "no reference data"))
                no_reference.append(f"{ch_plan.channel} ({ch_plan.action_unit or 'no AU'})")
                continue
            considered += 1
            seeded = replace(ch_plan.options, seed=channel_seed(options.seed, anim.name, ch_plan.channel))
            policy = ch_plan.policy.effective(seeded.mode)
            found = coverage(blocked, [s.curve for s in segments], seeded, policy)
            if not found.covered:
                untouched.append(Untouched(anim.name, ch_plan.channel, found.reason, found.detail()))
                continue
            work.append(_Work(a_index, ch_plan, seeded, policy, blocked, segments, found.scale))

    if no_reference:
        message = (
            f"{len(no_reference)} mapped channel(s) have no reference curve (by AU or by name) in "
            f"{', '.join(library.labels)}: {_first(no_reference, 6)}"
        )
        if not options.allow_missing_reference:
            raise ReferenceDataError(
                f"{facs_map.label}: {message}; add a reference that has them, map them to null, or pass --allow-missing-reference"
            )
        warnings.warn(f"{message}; left untouched (--allow-missing-reference)", PikupikuWarning, stacklevel=2)

    if not considered:
        reasons: dict[str, int] = {}
        for item in untouched:
            reasons[item.reason] = reasons.get(item.reason, 0) + 1
        counts = "; ".join(f"{n} {why}" for why, n in reasons.items())
        raise ReferenceDataError(
            f"{facs_map.label}: no channel of the input is detailed ({len(all_channels)} channel(s): {counts}); "
            f"check the channel names in the map against the input"
            + (", or set 'idle_channels: detail' in the map" if IDLE_REASON in reasons else "")
        )
    _check_range_scales(work)

    pairs = _pairs(work)
    jobs = [
        sampler.ChannelJob(name=f"{animations[w.animation].name}:{w.plan.channel}", blocked=w.blocked,
                           references=w.references, options=w.options)
        for w in work
    ]
    coupled = [(p.a, p.b) for p in pairs if p.coupled]
    outputs = sampler.detail_many(jobs, pairs=coupled, workers=options.workers, progress=progress)
    partner = {a: b for a, b in coupled} | {b: a for a, b in coupled}

    new_weights = [np.array(a.weights, copy=True) for a in animations]
    results: list[ChannelResult] = []
    kept: dict[int, np.ndarray] = {}
    for i, (w, out) in enumerate(zip(work, outputs)):
        anim = animations[w.animation]
        # This form gives strength 1 the sampler's output and 0 the blocked curve exactly
        # (blocked + s * (out - blocked) is off by an ulp at s = 1).
        strength = w.policy.strength
        final = (1.0 - strength) * w.blocked + strength * np.asarray(out, dtype=np.float64)
        error = strays(w.blocked, final, w.policy)
        if error is not None:  # restored: the weights stay as blocked
            untouched.append(Untouched(
                anim.name, w.plan.channel, TRACE,
                f"trace error {error:.3f} of its range > max_trace {w.policy.max_trace:g}: restored to the blocked curve",
            ))
            continue
        kept[i] = final
        new_weights[w.animation][:, anim.channels.index(w.plan.channel)] = final
        results.append(
            ChannelResult(
                animation=anim.name,
                channel=w.plan.channel,
                action_unit=w.plan.action_unit,
                options=w.options.effective(w.blocked.size),
                strength=strength,
                times=anim.times,
                blocked=w.blocked,
                detailed=final,
                reference_frames=sum(len(r) for r in w.references),
                range_scale=w.range_scale,
                references=w.references,
                quality=quality.channel_quality(w.blocked, final, w.references, fps=anim.fps, range_scale=w.range_scale),
                policy=w.policy,
                twin=work[partner[i]].plan.channel if i in partner else None,
            )
        )
    twins = tuple(_twin_result(p, work, kept, animations) for p in pairs if p.a in kept and p.b in kept)
    return DetailedAnimations(
        animations=tuple(replace(a, weights=wt) for a, wt in zip(animations, new_weights)),
        results=tuple(results),
        untouched=tuple(untouched),
        references=library.labels,
        twins=twins,
    )
