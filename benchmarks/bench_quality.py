"""Benchmark: does the detail trace the blocking, look alive and move the face as one face, with any take?

The sample animations (``sample_assets/blocked_emotions.usda``) are detailed by the pipeline
(:func:`pikupiku_usd.pipeline.detail_animations`, the sample map ``sample_assets/facs_map.yaml``
with its ``defaults:`` and per-channel entries) against several references, each in place of the
map's ``references:``:

* the sample's own Live Link Face take, every other Live Link Face take in
  ``$PIKUPIKU_REFDATA/arkit_csv`` alone, the pool of those other takes, and the OpenFace CSVs of
  ``$PIKUPIKU_REFDATA/openface``;

and prints four tables:

1. **Takes** (docs/algorithm.md, versions 3 and 4, rule 8): per reference, with the defaults
   (version 4 and the fallback to the built-in take), with ``lively: 3`` (version 3 and the
   fallback), with ``fallback: none`` (version 4) and with version 3's safety off (``lively: 3``,
   ``couple: none``, ``coverage: detail``, ``max_trace: none``: version 2 but for the level match
   where a take's p1 > 0), the channels detailed from the take / from the built-in take /
   left as blocked, the trace error ``RMS(s - b) / max(range, 0.1)`` mean and worst over every
   channel considered (a channel left as blocked counts 0), the channels off by more than 0.3, the
   frozen hold frames (mean over the detailed channels; the reference's own beside it), the hold
   jerk against the reference's (median over the channels), the periodicity of the hold runs
   (:mod:`pikupiku_usd.quality`: mean and worst over every hold run of 60 frames or more, and how
   many runs score above 0.7), the twins' step correlation (mean over the pairs both detailed,
   from one source or two; the reference's own beside it, where the pair has one) and the channels
   rule 12 drew more than once (``re-drawn``).
2. **Long holds**: the same columns, with the defaults (version 4) and with ``lively: 3``, on a shot built here
   (:func:`long_hold_shot`: 30 seconds, every channel holding 9 seconds at a low, a middle and a
   high level in turn, two left/right twin pairs), where the sampler must reuse its material;
   then each reference's own periodicity (:func:`own_loops`), for comparison.
3. **Modes**: paper mode, lively mode and a parametric baseline, the equivalent of Blender's
   F-Curve "Noise" modifier (the blocked curve plus fractal value noise, seeded per channel, scaled
   to lively mode's RMS deviation on the same channel), on the sample take and the OpenFace set,
   every channel detailed (coverage and the trace guard off, so the three cover the same channels).
4. With ``--sweep``: lively mode over windows x alphas, and the noise's realism by its scale.

Every channel is measured with :mod:`pikupiku_usd.quality` against its references as loaded.
Run: ``PIKUPIKU_REFDATA=../shared/refdata python benchmarks/bench_quality.py [--figure PATH] [--sweep]``
(well under a minute once the sampler is compiled). The output is deterministic (``k = 1`` or per-channel seeds, fixed noise seeds).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
import zlib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pikupiku_usd import formats  # noqa: E402
from pikupiku_usd.errors import PikupikuWarning  # noqa: E402
from pikupiku_usd.mapping import ReferenceSpec, load_map  # noqa: E402
from pikupiku_usd.model import BlendshapeAnimation, short_name  # noqa: E402
from pikupiku_usd.pipeline import RunOptions, detail_animations  # noqa: E402
from pikupiku_usd.pipeline.coverage import trace_error  # noqa: E402
from pikupiku_usd.quality import ChannelQuality, channel_quality, periodicity, summarize, summarize_twins  # noqa: E402
from pikupiku_usd.results import LEFT_AS_BLOCKED  # noqa: E402

SAMPLE = REPO / "sample_assets" / "blocked_emotions.usda"
MAP = REPO / "sample_assets" / "facs_map.yaml"
SAMPLE_TAKE = "llf_alexdjulin_alex_rom_3.csv"

#: Version 3 exactly (docs/algorithm.md, version 4 is the default).
VERSION_3 = {"lively": 3}
#: No fallback to the built-in take (docs/algorithm.md rule 8).
NO_FALLBACK = {"fallback": "none"}
#: Version 3's safety off: every channel detailed, each alone, never restored (so nothing to fall back for).
SAFETY_OFF = {"couple": "none", "coverage": "detail", "max_trace": "none", "fallback": "none"}
#: Every channel detailed (the modes table), twins as the mode has them.
EVERY_CHANNEL = {"coverage": "detail", "max_trace": "none"}
#: A channel whose trace error is above this is "off".
OFF = 0.3
#: A hold run whose periodicity is above this counts as a loop in the tables.
LOOP = 0.7
#: The references' own periodicity is taken over consecutive windows of this many frames.
OWN_WINDOW = 90

#: The long-hold shot: frame rate, frames at rest at each end, frames of each ramp, of each hold.
LONG_FPS = 30.0
LONG_REST = 15
LONG_RAMP = 18
LONG_HOLD = 270  # 9 s
#: Its channels, each with the levels of its three holds in turn (low, middle, high in some order);
#: a left/right pair is blocked alike, so the twins rule couples it.
LONG_LEVELS = {
    "mouthSmileLeft": (0.25, 0.55, 0.85),
    "mouthSmileRight": (0.25, 0.55, 0.85),
    "eyeSquintLeft": (0.85, 0.30, 0.55),
    "eyeSquintRight": (0.85, 0.30, 0.55),
    "browInnerUp": (0.55, 0.85, 0.20),
    "jawOpen": (0.20, 0.50, 0.80),
    "noseSneerLeft": (0.40, 0.15, 0.70),
    "cheekSquintLeft": (0.30, 0.75, 0.50),
}

#: The noise baseline: lattice spacing of the first octave in frames, octaves, gain per octave.
NOISE_SCALE = 10.0
NOISE_OCTAVES = 4
NOISE_GAIN = 0.5
#: Lively mode's window and alpha that --sweep sets on every channel; the noise's scales it compares.
SWEEP_WINDOWS = (13, 15, 17)
SWEEP_ALPHAS = (0.6, 0.7, 0.8, 0.9)
NOISE_SWEEP = (1.0, 2.0, 5.0, 10.0, 20.0)


# ---------------------------------------------------------------------------
# Inputs


def refdata() -> Path | None:
    root = os.environ.get("PIKUPIKU_REFDATA")
    return Path(root) if root else None


def references() -> list[tuple[str, list[Path] | None]]:
    """(label, files) of every reference the takes table runs; None: the map's own."""
    found: list[tuple[str, list[Path] | None]] = [("sample ROM take (the map's)", None)]
    root = refdata()
    if root is None:
        return found
    others = sorted(p for p in (root / "arkit_csv").glob("*.csv") if p.name != SAMPLE_TAKE)
    found += [(p.stem.replace("llf_", ""), [p]) for p in others]
    if len(others) > 1:
        found.append((f"pool of the {len(others)} other takes", others))
    openface = sorted((root / "openface").glob("*.csv"))
    if openface:
        found.append((f"OpenFace ({len(openface)} files)", openface))
    return found


def sample_shot() -> list[BlendshapeAnimation]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)  # readers' notes
        return formats.read(SAMPLE)


def long_hold_shot() -> list[BlendshapeAnimation]:
    """One animation of ``LONG_LEVELS``' channels: rest, then for each level a smoothstep ramp of
    ``LONG_RAMP`` frames to it and a hold of ``LONG_HOLD`` frames, then a ramp back to 0 and rest."""
    pieces = []

    def ramp(a: float, b: float) -> np.ndarray:
        u = np.arange(1, LONG_RAMP + 1) / LONG_RAMP
        return a + (b - a) * u * u * (3.0 - 2.0 * u)

    for levels in LONG_LEVELS.values():
        curve, last = [np.zeros(LONG_REST)], 0.0
        for level in levels:
            curve += [ramp(last, level), np.full(LONG_HOLD, level)]
            last = level
        curve += [ramp(last, 0.0), np.zeros(LONG_REST)]
        pieces.append(np.concatenate(curve))
    weights = np.stack(pieces, axis=1)
    times = np.arange(weights.shape[0]) / LONG_FPS
    return [BlendshapeAnimation("/Shots/LongHolds/holds", tuple(LONG_LEVELS), times, weights, LONG_FPS)]


@dataclass(frozen=True)
class Outcome:
    """One pipeline run on the sample: every channel considered, its output and its fate."""

    names: tuple[str, ...]  # "happy:mouthSmileLeft", every channel with reference data
    blocked: dict
    final: dict  # the output (the blocked curve where left as blocked)
    left: dict  # name -> reason (rule 6)
    sources: dict  # name -> "references" | "built-in", the detailed channels
    qualities: tuple[tuple[str, ChannelQuality], ...]  # the detailed channels
    twins: tuple
    fps: float
    redrawn: int = 0  # channels drawn more than once (rule 12)


def detail_sample(files: list[Path] | None, overrides: dict, shot=sample_shot) -> Outcome:
    """Detail ``shot()``'s animations (the sample's by default) with the sample map and ``files``."""
    facs_map = load_map(MAP)
    if files is not None:
        facs_map = replace(facs_map, references=tuple(ReferenceSpec(path=p) for p in files))
    animations = shot()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)  # readers' notes, barely covered channels
        done = detail_animations(animations, facs_map, RunOptions(sampler=overrides, allow_missing_reference=True))
    name = lambda animation, channel: f"{short_name(animation)}:{channel}"  # noqa: E731
    by_anim = {a.name: a for a in animations}
    out_anim = {a.name: a for a in done.animations}
    left = {name(u.animation, u.channel): u.reason for u in done.untouched if u.reason in LEFT_AS_BLOCKED}
    considered = [(r.animation, r.channel) for r in done.results]
    considered += [(u.animation, u.channel) for u in done.untouched if u.reason in LEFT_AS_BLOCKED]
    blocked, final = {}, {}
    for animation, channel in considered:
        key = name(animation, channel)
        blocked[key] = np.asarray(by_anim[animation].channel(channel), dtype=np.float64)
        final[key] = np.asarray(out_anim[animation].channel(channel), dtype=np.float64)
    return Outcome(
        names=tuple(sorted(blocked)),
        blocked=blocked,
        final=final,
        left=left,
        sources={name(r.animation, r.channel): r.source for r in done.results},
        qualities=tuple((name(r.animation, r.channel), r.quality) for r in done.results),
        twins=done.twins,
        fps=animations[0].fps,
        redrawn=sum(r.draws > 1 for r in done.results),
    )


# ---------------------------------------------------------------------------
# Table 1: the takes


def _f(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


TAKES_HEADER = (
    "| reference | version | channels from the take / built-in / left | trace mean / worst | off by > 0.3 "
    "| frozen holds (reference) | hold jerk (median) | loops mean / worst (runs > 0.7) "
    "| twins (reference) | re-drawn |\n|---|---|---|---|---|---|---|---|---|---|"
)


def loops_text(qualities) -> str:
    """Periodicity over every hold run of the channels: mean / worst (runs above LOOP of all)."""
    loops = summarize(qualities)["periodicity"]
    if not loops.count:
        return "-"
    scores = [r.periodicity for _, q in qualities for r in q.periodicity_runs if r.periodicity is not None]
    return f"{_f(loops.mean, 2)} / {_f(loops.worst, 2)} ({sum(p > LOOP for p in scores)} of {loops.count})"


def takes_row(label: str, version: str, outcome: Outcome) -> str:
    errors = [trace_error(outcome.blocked[n], outcome.final[n]) for n in outcome.names]
    summary = summarize(outcome.qualities)
    frozen = summary["frozen_hold_fraction"].mean
    frozen_ref = summary["reference_frozen_fraction"].mean
    twins = summarize_twins([t.quality for t in outcome.twins])
    twin_text = "-" if twins.step_correlation is None else f"{twins.step_correlation:.2f} ({_f(twins.reference_correlation, 2)})"
    left = len(outcome.left)
    reasons = ", ".join(f"{sum(r == why for r in outcome.left.values())} {why}" for why in LEFT_AS_BLOCKED
                        if why in outcome.left.values())
    built_in = sum(source == "built-in" for source in outcome.sources.values())
    return (
        f"| {label} | {version} | {len(outcome.sources) - built_in} / {built_in} / {left}{f' ({reasons})' if reasons else ''} "
        f"| {_f(float(np.mean(errors)))} / {_f(float(np.max(errors)))} | {sum(e > OFF for e in errors)} "
        f"| {_f(frozen)} ({_f(frozen_ref)}) | {_f(summary['hold_jerk_ratio'].median, 2)} | {loops_text(outcome.qualities)} "
        f"| {twin_text} | {outcome.redrawn} |"
    )


def own_loops(files: list[Path] | None) -> str:
    """The periodicity of the reference itself: every curve the sample's channels draw on (each once),
    cut into consecutive windows of OWN_WINDOW frames from its first; mean / worst over the windows."""
    curves = {id(c): c for refs in reference_curves(files).values() for c in refs}
    scores = [
        p for c in curves.values() for start in range(0, c.size - OWN_WINDOW + 1, OWN_WINDOW)
        if (p := periodicity(c[start : start + OWN_WINDOW])) is not None
    ]
    if not scores:
        return "-"
    return f"{np.mean(scores):.2f} / {max(scores):.2f} ({sum(p > LOOP for p in scores)} of {len(scores)} windows)"


# ---------------------------------------------------------------------------
# Table 2: the modes, and the noise baseline


def fractal_noise(frames: int, seed: int, scale: float = NOISE_SCALE) -> np.ndarray:
    """Multi-octave value noise with unit RMS: octave ``o`` has random values on a lattice
    every ``scale / 2**o`` frames, joined by smoothstep, weighted ``NOISE_GAIN**o``."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames, dtype=np.float64)
    total = np.zeros(frames)
    for octave in range(NOISE_OCTAVES):
        spacing = scale / 2.0**octave
        x = t / spacing + rng.random()  # a random phase per octave
        lattice = rng.uniform(-1.0, 1.0, int(np.floor(x[-1])) + 2)
        i = np.floor(x).astype(int)
        f = x - i
        f = f * f * (3.0 - 2.0 * f)
        total += NOISE_GAIN**octave * (lattice[i] * (1.0 - f) + lattice[i + 1] * f)
    total -= total.mean()
    rms = float(np.sqrt(np.mean(total**2)))
    return total / rms if rms > 0 else total


def noise_baseline(name: str, blocked: np.ndarray, like: np.ndarray, scale: float = NOISE_SCALE) -> np.ndarray:
    """Blocked + fractal noise with the RMS deviation from the blocked curve of ``like`` (seeded by the name)."""
    target = float(np.sqrt(np.mean((like - blocked) ** 2)))
    return blocked + target * fractal_noise(blocked.size, zlib.crc32(name.encode()), scale)


def noise_qualities(outcome: Outcome, files: list[Path] | None, scale: float = NOISE_SCALE):
    """The noise baseline on every channel of a lively ``outcome``, measured against the same references."""
    refs = reference_curves(files)
    return [
        (n, channel_quality(outcome.blocked[n], noise_baseline(n, outcome.blocked[n], outcome.final[n], scale),
                            refs[n], fps=outcome.fps))
        for n, _ in outcome.qualities
    ]


def reference_curves(files: list[Path] | None) -> dict:
    """Each channel's reference curves as loaded (the qualities' references), by name."""
    from pikupiku_usd.reference.library import ReferenceLibrary

    facs_map = load_map(MAP)
    specs = list(facs_map.references) if files is None else [ReferenceSpec(path=p) for p in files]
    library = ReferenceLibrary(specs, facs_map)
    curves = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)
        for anim in formats.read(SAMPLE):
            for plan in facs_map.plan(anim.channels, animation=anim.name).detailed:
                curves[f"{short_name(anim.name)}:{plan.channel}"] = library.for_channel(plan, anim.fps)
    return curves


MODES_HEADER = (
    "| reference, mode | trace RMS / range | frozen hold frames | hold jerk / reference's (median) "
    "| start jump | end jump | realism KS, median (floor) | level scale (worst) | loops mean / worst (runs > 0.7) "
    "|\n|---|---|---|---|---|---|---|---|---|"
)


def modes_row(label: str, qualities) -> str:
    s = summarize(qualities)

    def mw(name: str, digits: int = 3) -> str:
        return f"{_f(s[name].mean, digits)} / {_f(s[name].worst, digits)}"

    return (
        f"| {label} ({len(qualities)} channels) | {mw('trace_rms_over_range')} | {mw('frozen_hold_fraction', 2)} "
        f"| {_f(s['hold_jerk_ratio'].median, 2)} | {mw('start_jump')} | {mw('end_jump')} "
        f"| {_f(s['realism_ks'].median, 2)} ({_f(s['realism_floor'].median, 2)}) | {_f(s['range_scale'].worst, 2)} "
        f"| {loops_text(qualities)} |"
    )


# ---------------------------------------------------------------------------
# The figure


FIGURE_CHANNELS = ("happy:mouthSmileLeft", "sad:browInnerUp", "angry:browDownLeft", "angry:mouthPressLeft")


def write_figure(path: Path, curves: dict[str, Outcome | dict], fps: float) -> None:
    """blocked / paper / lively / noise on 4 channels (Agg, no metadata: the same bytes each run)."""
    from matplotlib.figure import Figure

    lively = curves["lively"]
    chosen = [n for n in FIGURE_CHANNELS if n in lively.final] or list(lively.names[:4])
    fig = Figure(figsize=(9.0, 1.9 * len(chosen) + 0.4), dpi=80, layout="constrained")
    axes = fig.subplots(len(chosen), 1, squeeze=False, sharex=True)[:, 0]
    styles = {"paper": ("#3a6ea5", 1.0), "lively": ("#d1495b", 1.2), "noise": ("#e0a030", 0.9)}
    for ax, name in zip(axes, chosen):
        blocked = lively.blocked[name]
        t = np.arange(blocked.size) / fps
        ax.plot(t, blocked, color="#888888", linewidth=2.0, label="blocked")
        for mode, (color, width) in styles.items():
            series = curves[mode].final[name] if mode != "noise" else curves[mode][name]
            ax.plot(t, series, color=color, linewidth=width, label=mode)
        ax.set_title(name, fontsize=9, loc="left")
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.tick_params(labelsize=7)
        ax.set_ylabel("weight", fontsize=8)
    axes[-1].set_xlabel("time (s)", fontsize=8)
    fig.suptitle("sample animations, Live Link Face take, the map's defaults", fontsize=9, x=0.01, ha="left")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper right", ncols=len(labels), fontsize=8, frameon=False)
    fig.savefig(path, format="png", metadata={"Software": None})


# ---------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--figure", type=Path, help="write the figure (blocked / paper / lively / noise) to this PNG")
    parser.add_argument("--sweep", action="store_true", help="also sweep lively mode's window and alpha, and the noise's scale")
    args = parser.parse_args(argv)
    takes = references()
    if refdata() is None:
        print("PIKUPIKU_REFDATA not set: the sample's own take only")

    print("\nTakes: every channel with reference data (32 with a Live Link Face take), detailed from the take or from the")
    print("built-in take (rule 8), or left as blocked; trace error RMS / max(range, 0.1), a channel left as blocked counting")
    print("0; frozen holds: mean over the detailed channels; twins: the detail's hold steps correlated, mean over the pairs")
    print("both detailed (the reference's own in brackets, over the pairs detailed from one take); hold jerk: against the")
    print("reference's, median over the channels; loops: periodicity over every hold run of 60 frames or more")
    print(TAKES_HEADER)
    for label, files in takes:
        print(takes_row(label, "4 (default)", detail_sample(files, {})))
        print(takes_row(label, "3", detail_sample(files, VERSION_3)))
        print(takes_row(label, "4, fallback none", detail_sample(files, NO_FALLBACK)))
        print(takes_row(label, "3, safety off", detail_sample(files, {**SAFETY_OFF, **VERSION_3})))

    shot = long_hold_shot()[0]
    print(f"\nLong holds: {len(shot.channels)} channels over {shot.frame_count / shot.fps:.0f} s, each holding "
          f"{LONG_HOLD / LONG_FPS:.0f} s at three levels in turn (two twin pairs); version 4 (the default) and 3; "
          "columns as above")
    print(TAKES_HEADER)
    for label, files in takes:
        print(takes_row(label, "4 (default)", detail_sample(files, {}, shot=long_hold_shot)))
        print(takes_row(label, "3", detail_sample(files, VERSION_3, shot=long_hold_shot)))
    print(f"\nThe references' own loops: periodicity of {OWN_WINDOW}-frame windows of the curves the sample's channels "
          "draw on, mean / worst (windows > 0.7)")
    for label, files in takes:
        print(f"  {label}: {own_loops(files)}")

    print("\nModes: every channel detailed (coverage detail, max_trace none); mean / worst, hold jerk and realism the median")
    print(MODES_HEADER)
    figure = {}
    for label, files in [t for t in takes if t[1] is None or t[0].startswith("OpenFace")]:
        outcomes = {mode: detail_sample(files, {**EVERY_CHANNEL, "mode": mode}) for mode in ("paper", "lively")}
        noise = noise_qualities(outcomes["lively"], files)
        for mode, outcome in outcomes.items():
            print(modes_row(f"{label}, {mode}", outcome.qualities))
        print(modes_row(f"{label}, noise", noise))
        if files is None:
            lively = outcomes["lively"]
            figure = {**outcomes, "noise": {n: noise_baseline(n, lively.blocked[n], lively.final[n]) for n in lively.names}}

    if args.sweep:
        print("\nLively mode, window x alpha (set on every channel, every channel detailed):")
        print(MODES_HEADER)
        for label, files in [t for t in takes if t[1] is None or t[0].startswith("OpenFace")]:
            for window in SWEEP_WINDOWS:
                for alpha in SWEEP_ALPHAS:
                    outcome = detail_sample(files, {**EVERY_CHANNEL, "window": window, "alpha": alpha})
                    print(modes_row(f"{label}, N={window}, alpha={alpha}", outcome.qualities))
        print("\nRealism KS (median) of the noise baseline by its first octave's scale, against lively mode's:")
        for label, files in [t for t in takes if t[1] is None or t[0].startswith("OpenFace")]:
            lively = detail_sample(files, EVERY_CHANNEL)
            parts = [f"lively {_f(summarize(lively.qualities)['realism_ks'].median)}"]
            for scale in NOISE_SWEEP:
                parts.append(f"noise {scale:g} frames {_f(summarize(noise_qualities(lively, files, scale))['realism_ks'].median)}")
            print(f"  {label}: " + ", ".join(parts))

    if args.figure and figure:
        write_figure(args.figure, figure, figure["lively"].fps)
        print(f"\nwrote {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
