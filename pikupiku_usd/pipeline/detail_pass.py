"""One pass of the detail over channels with their reference curves: coverage -> twins -> sample -> finish -> blend -> trace guard.

The finish is lively version 4's rules 10 and 11 (:func:`pikupiku_usd.sampler.roughness_match`), per channel;
rule 12 then draws a channel whose hold runs loop again, with derived seeds (:func:`redraw_seed`).

A run makes this pass once against its own references and, for what docs/algorithm.md rule 6
left as blocked, once more against the built-in take alone (rule 8, :mod:`.channels`): the
same flow, the same rules (coverage and the trace guard, :mod:`.coverage`; twins under
rule 7's conditions, :mod:`.twins`), only the curves differ. No file I/O; the sampler
only samples.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Callable, Sequence

import numpy as np

from .. import quality, sampler
from ..errors import PikupikuWarning
from ..mapping import ChannelPlan
from ..model import BlendshapeAnimation
from ..options import MAX_DRAWS, ChannelPolicy, SamplerOptions
from ..reference.library import Segment
from ..results import TRACE, ChannelResult, TwinResult, Untouched
from . import twins as twin_rules
from .coverage import coverage, strays

ProgressCallback = Callable[[int, int], None]

#: A level-match scale above this says the reference barely covers the blocking (a warning).
RANGE_SCALE_WARNING = 2.0


def first_names(names: Sequence[str], shown: int) -> str:
    """The first ``shown`` names, and how many more, for a one-line message."""
    more = f" and {len(names) - shown} more" if len(names) > shown else ""
    return ", ".join(names[:shown]) + more


@dataclass(frozen=True)
class Channel:
    """One mapped channel the animator moved, with its options and the reference curves a pass gives it."""

    animation: int
    plan: ChannelPlan
    options: SamplerOptions  # seeded
    policy: ChannelPolicy  # effective
    blocked: np.ndarray
    segments: tuple[Segment, ...]

    @property
    def references(self) -> tuple[np.ndarray, ...]:
        return tuple(seg.curve for seg in self.segments)


@dataclass(frozen=True)
class Pass:
    """What one pass did, each channel by its index among those it was given.

    ``uncovered``: left as blocked before sampling (rule 6's ``still``, ``scale``);
    ``restored``: sampled, then restored by the trace guard (``trace``), in sampling order;
    ``results``: detailed; ``twins``: the twin pairs both detailed.
    """

    results: dict[int, ChannelResult]
    uncovered: dict[int, Untouched]
    restored: dict[int, Untouched]
    twins: tuple[TwinResult, ...]

    @property
    def left(self) -> dict[int, Untouched]:
        """Every channel the pass left as blocked, and why."""
        return self.uncovered | self.restored


@dataclass(frozen=True)
class _Work:
    """A covered channel, by its index among the pass's channels, and its level-match scale."""

    index: int
    channel: Channel
    range_scale: float


def _check_range_scales(work: Sequence[_Work]) -> None:
    wide = [w for w in work if w.range_scale > RANGE_SCALE_WARNING]
    if wide:
        names = [f"{w.channel.plan.channel} ({w.channel.plan.action_unit or 'by name'}, x{w.range_scale:.1f})" for w in wide]
        warnings.warn(
            f"{len(wide)} channel(s) need their reference scaled by more than {RANGE_SCALE_WARNING:g} to reach the "
            f"blocking: {first_names(names, 6)}; the reference barely covers them: add reference motion in which those "
            "action units reach the blocked levels",
            PikupikuWarning,
            stacklevel=5,
        )


def _pairs(work: Sequence[_Work]) -> list[twin_rules.Pair]:
    """The twin pairs among the covered channels, animation by animation, as indices into ``work``."""
    found: list[twin_rules.Pair] = []
    for animation in dict.fromkeys(w.channel.animation for w in work):
        where = [i for i, w in enumerate(work) if w.channel.animation == animation]
        candidates = [
            twin_rules.Candidate(c.plan.channel, c.options, c.policy, c.segments) for c in (work[i].channel for i in where)
        ]
        found += [replace(p, a=where[p.a], b=where[p.b]) for p in twin_rules.pair_twins(candidates)]
    return found


def _twin_result(pair: twin_rules.Pair, work: Sequence[_Work], curves: dict[int, np.ndarray], animations) -> TwinResult:
    a, b = work[pair.a].channel, work[pair.b].channel
    anim = animations[a.animation]
    effective = a.options.effective(a.blocked.size)
    joint = sampler.joint_steps(a.blocked, b.blocked, max(effective.window, 1), effective.couple_tolerance)
    measure = quality.twin_quality(
        a.blocked, b.blocked, curves[pair.a], curves[pair.b], a.references, b.references,
        fps=anim.fps, joint=joint, coupled=pair.coupled,
    )
    return TwinResult(anim.name, a.plan.channel, b.plan.channel, measure, pair.note)


def redraw_seed(seed: int | None, draw: int) -> int:
    """The seed of a channel's draw ``draw`` (1: the first re-draw) under rule 12, from its own seed (None: 0)."""
    entropy = [0 if seed is None else int(seed), int(draw)]
    return int(np.random.SeedSequence(entropy).generate_state(1, np.uint32)[0])


def _finished(channel: Channel, sampled: np.ndarray, fps: float) -> np.ndarray:
    """Version 4's finish (rules 10, 11) when it applies, then the strength blend: the channel's output."""
    if channel.options.effective(channel.blocked.size).lively == 4:
        sampled = sampler.roughness_match(channel.blocked, sampled, channel.references, fps).curve
    # This form gives strength 1 the sampler's output and 0 the blocked curve exactly
    # (blocked + s * (out - blocked) is off by an ulp at s = 1).
    strength = channel.policy.strength
    return (1.0 - strength) * channel.blocked + strength * np.asarray(sampled, dtype=np.float64)


def _loops(channel: Channel, final: np.ndarray, fps: float) -> float:
    """The worst hold run's periodicity of a channel's output, as the report measures it (-inf: none)."""
    worst = quality.worst_periodicity(quality.hold_periodicity(channel.blocked, final, fps))
    return -np.inf if worst is None else worst


def _draw(
    work: Sequence[_Work],
    jobs: Sequence[sampler.ChannelJob],
    coupled: Sequence[tuple[int, int]],
    animations: Sequence[BlendshapeAnimation],
    *,
    workers: int | None,
    progress: ProgressCallback | None,
) -> list[tuple[np.ndarray, int, int]]:
    """Sample and finish every job; rule 12 re-draws what loops. Per job: its output, how many draws
    it took and which of them it kept (1: the first).

    A unit is a job alone or a coupled pair (drawn together). After each round, a unit is drawn
    again when rule 12 applies to it (lively version 4) and one of its channels' worst hold run,
    in the unit's best draw so far, exceeds that channel's ``max_loops``, up to ``MAX_DRAWS`` draws
    in all. Round ``j`` gives each channel of such a unit the seed :func:`redraw_seed` (its seed, j)
    and runs them all through one :func:`~pikupiku_usd.sampler.detail_many`. A unit keeps the draw
    whose worst run over its channels is the lowest, the earliest of equals.
    """
    outputs = sampler.detail_many(jobs, pairs=coupled, workers=workers, progress=progress)
    fps = [animations[w.channel.animation].fps for w in work]
    finals = [_finished(w.channel, out, f) for w, out, f in zip(work, outputs, fps)]
    draws = [1] * len(work)
    chosen = [1] * len(work)
    in_pair = {i for pair in coupled for i in pair}
    units = [tuple(pair) for pair in coupled] + [(i,) for i in range(len(work)) if i not in in_pair]
    units.sort()
    loops = {i: _loops(work[i].channel, finals[i], fps[i]) for i in range(len(work))}

    def loops_too_much(unit: tuple[int, ...]) -> bool:
        return any(
            work[i].channel.options.effective(work[i].channel.blocked.size).lively == 4
            and work[i].channel.policy.max_loops is not None
            and loops[i] > work[i].channel.policy.max_loops
            for i in unit
        )

    for draw in range(1, MAX_DRAWS):
        todo = [unit for unit in units if loops_too_much(unit)]
        if not todo:
            break
        order = [i for unit in todo for i in unit]
        where = {i: n for n, i in enumerate(order)}
        again = [
            replace(jobs[i], options=replace(jobs[i].options, seed=redraw_seed(jobs[i].options.seed, draw))) for i in order
        ]
        pairs = [(where[unit[0]], where[unit[1]]) for unit in todo if len(unit) == 2]
        with warnings.catch_warnings():  # the first draw warned of these channels; only their seeds differ
            warnings.simplefilter("ignore", PikupikuWarning)
            outputs = sampler.detail_many(again, pairs=pairs, workers=workers)
        for unit in todo:
            candidates = {i: _finished(work[i].channel, outputs[where[i]], fps[i]) for i in unit}
            scores = {i: _loops(work[i].channel, candidates[i], fps[i]) for i in unit}
            for i in unit:
                draws[i] = draw + 1
            if max(scores.values()) < max(loops[i] for i in unit):
                for i in unit:
                    finals[i], loops[i], chosen[i] = candidates[i], scores[i], draw + 1
    return list(zip(finals, draws, chosen))


def detail_pass(
    channels: Sequence[Channel],
    animations: Sequence[BlendshapeAnimation],
    *,
    source: str,
    label: str = "",
    warn_scales: bool = True,
    workers: int | None = None,
    progress: ProgressCallback | None = None,
) -> Pass:
    """Rules 5-7 and 6 over ``channels``, each against its own ``segments``.

    ``source`` is what each result records as its curves' origin; ``label`` is added to the
    sampler's name for each channel (its warnings and errors); ``warn_scales`` warns of
    channels whose reference barely covers them (the run's own references: the user can add
    motion to those).
    """
    uncovered: dict[int, Untouched] = {}
    work: list[_Work] = []
    for i, ch in enumerate(channels):
        found = coverage(ch.blocked, ch.references, ch.options, ch.policy)
        if not found.covered:
            uncovered[i] = Untouched(animations[ch.animation].name, ch.plan.channel, found.reason, found.detail())
            continue
        work.append(_Work(i, ch, found.scale))
    if warn_scales:
        _check_range_scales(work)

    pairs = _pairs(work)
    jobs = [
        sampler.ChannelJob(name=f"{animations[w.channel.animation].name}:{w.channel.plan.channel}{label}",
                           blocked=w.channel.blocked, references=w.channel.references, options=w.channel.options)
        for w in work
    ]
    coupled = [(p.a, p.b) for p in pairs if p.coupled]
    drawn = _draw(work, jobs, coupled, animations, workers=workers, progress=progress)
    partner = {a: b for a, b in coupled} | {b: a for a, b in coupled}

    results: dict[int, ChannelResult] = {}
    restored: dict[int, Untouched] = {}
    kept: dict[int, np.ndarray] = {}
    for n, (w, (final, draws, draw)) in enumerate(zip(work, drawn)):
        ch, anim = w.channel, animations[w.channel.animation]
        error = strays(ch.blocked, final, ch.policy)
        if error is not None:  # restored: the weights stay as blocked
            restored[w.index] = Untouched(
                anim.name, ch.plan.channel, TRACE,
                f"trace error {error:.3f} of its range > max_trace {ch.policy.max_trace:g}: restored to the blocked curve",
            )
            continue
        kept[n] = final
        results[w.index] = ChannelResult(
            animation=anim.name,
            channel=ch.plan.channel,
            action_unit=ch.plan.action_unit,
            options=ch.options.effective(ch.blocked.size),
            strength=ch.policy.strength,
            times=anim.times,
            fps=anim.fps,
            blocked=ch.blocked,
            detailed=final,
            reference_frames=sum(len(r) for r in ch.references),
            range_scale=w.range_scale,
            references=ch.references,
            quality=quality.channel_quality(ch.blocked, final, ch.references, fps=anim.fps, range_scale=w.range_scale),
            policy=ch.policy,
            twin=work[partner[n]].channel.plan.channel if n in partner else None,
            source=source,
            draws=draws,
            draw=draw,
        )
    twins = tuple(_twin_result(p, work, kept, animations) for p in pairs if p.a in kept and p.b in kept)
    return Pass(results, uncovered, restored, twins)
