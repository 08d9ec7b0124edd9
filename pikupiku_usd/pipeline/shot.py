"""One shot: read an animation file, detail its mapped channels, write the new file."""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .. import formats, quality
from .._atomic import check_output_path, output_transaction
from ..errors import OutputError, PikupikuWarning, ReferenceDataError
from ..mapping import IDLE_REASON, ChannelPlan, FacsMap, skips_idle
from ..model import BlendshapeAnimation, short_name
from ..options import DEFAULT_SEED, OPTION_NAMES, SamplerOptions
from ..reference.library import ReferenceLibrary
from .provenance import provenance
from ..results import ChannelResult, RunSummary, Untouched, report, write_json

ProgressCallback = Callable[[int, int], None]


@dataclass(frozen=True, kw_only=True)
class RunOptions:
    """Options of one run, as the command line gives them.

    ``sampler`` holds the sampler options given for the whole run (names of
    :class:`~pikupiku_usd.options.SamplerOptions` fields): they override the map's
    ``defaults:`` but not a channel's own entry. ``seed`` is the run's base seed; each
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
class Extras:
    """Files a run writes besides its output, all or nothing with it."""

    plot: Path | None = None
    plot_channels: tuple[str, ...] | None = None
    plot_max: int = 12
    report: Path | None = None
    #: a blocked | detailed preview of the face (``.gif`` or ``.mp4``; one per animation)
    preview: Path | None = None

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
            stacklevel=3,
        )
    rest = [key for key in missing if key not in dict(typos)]
    if rest:
        warnings.warn(
            f"{facs_map.label}: {len(rest)} map channel(s) are not in the input: {_first(rest, 8)}",
            PikupikuWarning,
            stacklevel=3,
        )


#: A range scale above this says the reference barely covers the blocking.
RANGE_SCALE_WARNING = 2.0


@dataclass(frozen=True)
class DetailedAnimations:
    """What :func:`detail_animations` gives back."""

    animations: tuple[BlendshapeAnimation, ...]
    results: tuple[ChannelResult, ...]
    untouched: tuple[Untouched, ...]
    references: tuple[str, ...]


@dataclass(frozen=True)
class _Work:
    """One channel to detail, and where its result goes."""

    animation: int
    plan: ChannelPlan
    options: SamplerOptions
    blocked: np.ndarray
    references: tuple[np.ndarray, ...]
    range_scale: float


def _check_range_scales(work: Sequence[_Work], animations: Sequence[BlendshapeAnimation]) -> None:
    wide = [w for w in work if w.range_scale > RANGE_SCALE_WARNING]
    if wide:
        names = [f"{w.plan.channel} ({w.plan.action_unit or 'by name'}, x{w.range_scale:.1f})" for w in wide]
        warnings.warn(
            f"{len(wide)} channel(s) need their reference scaled by more than {RANGE_SCALE_WARNING:g} to reach the "
            f"blocking: {_first(names, 6)}; the reference barely covers them: add reference motion in which those "
            "action units reach the blocked levels",
            PikupikuWarning,
            stacklevel=3,
        )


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
    from .. import sampler

    library = library or ReferenceLibrary.for_run(facs_map, options.references)

    all_channels = [c for a in animations for c in a.channels]
    _warn_missing(facs_map, all_channels)

    work: list[_Work] = []
    untouched: list[Untouched] = []
    no_reference: list[str] = []
    for a_index, anim in enumerate(animations):
        plan = facs_map.plan(anim.channels, cli_options=options.sampler, animation=anim.name)
        untouched.extend(Untouched(anim.name, ch, why) for ch, why in plan.untouched)
        for ch_plan in plan.detailed:
            blocked = np.asarray(anim.channel(ch_plan.channel))
            if skips_idle(facs_map, blocked):
                untouched.append(Untouched(anim.name, ch_plan.channel, IDLE_REASON))
                continue
            refs = tuple(library.for_channel(ch_plan, anim.fps))
            if not refs:
                untouched.append(Untouched(anim.name, ch_plan.channel, "no reference data"))
                no_reference.append(f"{ch_plan.channel} ({ch_plan.action_unit or 'no AU'})")
                continue
            seeded = replace(ch_plan.options, seed=channel_seed(options.seed, anim.name, ch_plan.channel))
            effective = seeded.effective(blocked.size)
            # a curve under 3 frames is returned unchanged: no range match applies to it
            scale = sampler.level_match(blocked, refs).scale if effective.range == "match" and effective.window >= 3 else 1.0
            work.append(_Work(a_index, ch_plan, seeded, blocked, refs, float(scale)))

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

    if not work:
        reasons: dict[str, int] = {}
        for item in untouched:
            reasons[item.reason] = reasons.get(item.reason, 0) + 1
        counts = "; ".join(f"{n} {why}" for why, n in reasons.items())
        raise ReferenceDataError(
            f"{facs_map.label}: no channel of the input is detailed ({len(all_channels)} channel(s): {counts}); "
            f"check the channel names in the map against the input"
            + (", or set 'idle_channels: detail' in the map" if IDLE_REASON in reasons else "")
        )
    _check_range_scales(work, animations)

    jobs = [
        sampler.ChannelJob(
            name=f"{animations[w.animation].name}:{w.plan.channel}", blocked=w.blocked, references=w.references, options=w.options
        )
        for w in work
    ]
    outputs = sampler.detail_many(jobs, workers=options.workers, progress=progress)

    new_weights = [np.array(a.weights, copy=True) for a in animations]
    results: list[ChannelResult] = []
    for w, out in zip(work, outputs):
        anim = animations[w.animation]
        # This form gives strength 1 the sampler's output and 0 the blocked curve exactly
        # (blocked + s * (out - blocked) is off by an ulp at s = 1).
        strength = w.plan.strength
        final = (1.0 - strength) * w.blocked + strength * np.asarray(out, dtype=np.float64)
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
            )
        )
    return DetailedAnimations(
        animations=tuple(replace(a, weights=wt) for a, wt in zip(animations, new_weights)),
        results=tuple(results),
        untouched=tuple(untouched),
        references=library.labels,
    )


def run_record(facs_map: FacsMap, options: RunOptions) -> dict[str, Any]:
    """The run-wide options, as the provenance records them (all that changes the output but the files)."""
    return {
        "seed": options.seed,
        "fps": options.fps,
        "flatten": options.flatten,
        "variant": options.variant,
        "allow_missing_reference": options.allow_missing_reference,
        "allow_external_uris": options.allow_external_uris,
        "command_line": dict(options.sampler),
        "map_defaults": dict(facs_map.defaults),
    }


def detail_file(
    input_path: str | os.PathLike,
    output_path: str | os.PathLike,
    facs_map: FacsMap,
    options: RunOptions = RunOptions(),
    *,
    progress: ProgressCallback | None = None,
    argv: Sequence[str] | None = None,
    extras: Extras = Extras(),
    library: ReferenceLibrary | None = None,
) -> RunSummary:
    """Read ``input_path``, detail its mapped channels, write the new file ``output_path``.

    Parameters
    ----------
    input_path, output_path : path-like
        Animation files of one family (USD or glTF), chosen by extension.
    facs_map : FacsMap
        The loaded map table (:func:`pikupiku_usd.mapping.load_map`).
    options : RunOptions
    progress : callable(done, total), optional
        Called after each channel is detailed.
    argv : sequence of str, optional
        The command line, recorded in the output's provenance.
    extras : Extras, optional
        A plot and a report to write with the output: all the files or none.
    library : ReferenceLibrary, optional
        ``ReferenceLibrary.for_run(facs_map, options.references)``, loaded already.

    Returns
    -------
    RunSummary

    Raises
    ------
    PikupikuError
        On any bad input; nothing is written then.
    """
    started = time.perf_counter()
    input_path, output_path = Path(input_path), Path(output_path)
    formats.check_families(input_path, output_path)
    if options.variant:
        formats.check_variant(output_path)
    for path in (output_path, *extras.paths()):
        check_output_path(input_path, path)
    _check_extras(extras, output_path)
    animations = formats.read(input_path, fps=options.fps, allow_external_uris=options.allow_external_uris)
    done = detail_animations(animations, facs_map, options, progress=progress, library=library)
    record = provenance(
        input_path=input_path,
        facs_map=facs_map,
        reference_paths=done.references,
        run=run_record(facs_map, options),
        results=done.results,
        argv=argv,
    )
    summary = RunSummary(
        input=input_path,
        output=output_path,
        animations=tuple(a.name for a in animations),
        results=done.results,
        untouched=done.untouched,
        frames=sum(a.frame_count for a in animations),
        references=done.references,
        quality=quality.summarize([(f"{short_name(r.animation)}:{r.channel}", r.quality) for r in done.results]),
    )
    written: list[Path] = []
    with output_transaction():
        chosen = _plotted(extras, done.results)
        formats.write(
            output_path,
            done.animations,
            source=input_path,
            provenance=record,
            flatten=options.flatten,
            variant=options.variant,
            allow_external_uris=options.allow_external_uris,
        )
        if extras.plot is not None:
            from ..plot import plot_results

            plot_results(chosen, extras.plot)
            written.append(extras.plot)
        if extras.report is not None:
            write_json(extras.report, report(summary, record))
            written.append(extras.report)
        if extras.preview is not None:
            from ..preview import write_preview

            written += write_preview(
                input_path, done.animations, extras.preview, allow_external_uris=options.allow_external_uris
            )
    return replace(summary, extras=tuple(written), seconds=time.perf_counter() - started)


def _check_extras(extras: Extras, output_path: Path) -> None:
    """Refuse extras that cannot be written, before any work."""
    if extras.plot is not None and extras.plot.suffix.lower() != ".png":
        raise OutputError(f"{extras.plot}: --plot writes a PNG; give a file name ending in .png")
    if extras.report is not None and extras.report.suffix.lower() != ".json":
        raise OutputError(f"{extras.report}: --report writes JSON; give a file name ending in .json")
    if extras.preview is not None:
        from ..preview.encode import ENCODERS

        if extras.preview.suffix.lower() not in ENCODERS:
            raise OutputError(f"{extras.preview}: --preview writes {' or '.join(ENCODERS)}; give a file name ending in one of them")
    paths = [output_path, *extras.paths()]
    if len({p.resolve() for p in paths}) != len(paths):
        raise OutputError(f"{output_path}: the output, --plot and --report must be different files; give each its own name")


def _plotted(extras: Extras, results: Sequence[ChannelResult]) -> list[ChannelResult]:
    if extras.plot is None:
        return []
    from ..plot import choose_results

    return choose_results(results, channels=extras.plot_channels, max_panels=extras.plot_max)
