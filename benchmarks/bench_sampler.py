"""Benchmark: the default sampler path against the NumPy brute-force reference, in both modes.

Two workloads, each run in lively mode (the default) and in paper mode, measured in
one run on the same inputs:

* W1: 52 channels x 1800 frames (60 s at 30 fps) of blocked curves (keyframed
  holds and ramps), each against about 8,000 reference frames: the channel's
  OpenFace ``AUxx_r / 5`` curve from every recording, read with the product's
  reader (tracking failures dropped, each segment resampled to 30 fps).
* W2: the same blocked curves, each against 60,000 reference frames: AU curves of
  every recording, the channel's own AU first, then the other AUs, as separate
  segments, cut at 60,000 frames.

The reference recordings are read from ``$PIKUPIKU_REFDATA/openface`` (or
``../shared/refdata/openface`` beside the repository); when absent, a synthetic
stand-in of the same size is used (quantised to 0.002 with still stretches, like
OpenFace / 5), and the output says so.

The brute force is timed on the first ``--brute-channels`` channels (it is slow;
the per-channel mean is extrapolated to all channels). The default path
(``detail_many``, one thread per core) is timed on all channels, and ``detail``
one channel at a time on one thread too, each the best of ``--repeat`` runs (the
machine may be shared with other work). The CPU time of the brute force and of
``detail`` on one thread is reported too: other work on the machine disturbs it less
than wall time. Outputs of both on the brute-forced
channels are checked to be identical (``numpy.array_equal``).

Then, unless ``--quick``: the growth of the cost with the reference's size (1x .. 32x W1's), and
the library growth of two workloads at 8x (:func:`library_growth`: seven time-warped and scaled
'takes' of every recording added, or seven noisy copies; ``--library-growth`` runs only that).

Run: ``python benchmarks/bench_sampler.py`` (a few minutes), or ``--quick``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pikupiku_usd.errors import PikupikuWarning  # noqa: E402
from pikupiku_usd.options import SamplerOptions  # noqa: E402
from pikupiku_usd import sampler  # noqa: E402
from pikupiku_usd.reference import load_reference  # noqa: E402
from pikupiku_usd.sampler import (  # noqa: E402
    ChannelJob,
    detail,
    detail_brute_force,
    detail_many,
    detail_twins,
    detail_twins_brute_force,
)

FPS = 30.0
FRAMES = 1800
W2_FRAMES = 60_000
AUS = ("01", "02", "04", "05", "06", "07", "09", "10", "12", "14", "15", "17", "20", "23", "25", "26", "45")


# ---------------------------------------------------------------------------
# Inputs


def openface_folder() -> Path:
    env = os.environ.get("PIKUPIKU_REFDATA")
    return Path(env) / "openface" if env else REPO.parent / "shared" / "refdata" / "openface"


def read_openface(path: Path) -> list[dict[str, np.ndarray]]:
    """AU curves of one OpenFace CSV as the product reads them (``pikupiku_usd.reference``:
    AUxx_r / 5, tracking failures dropped, resampled to 30 fps), one dict per segment."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)  # dropped-frame notes are not news here
        curves = load_reference(path, fps=FPS)
    segments = len(curves[f"AU{AUS[0]}"])
    return [{au: curves[f"AU{au}"][i] for au in AUS} for i in range(segments)]


def synthetic_recordings(lengths: list[int]) -> list[dict[str, np.ndarray]]:
    """Stand-in for OpenFace: smooth bursts and still stretches, quantised to 0.002."""
    rng = np.random.default_rng(7)
    recordings = []
    for length in lengths:
        curves = {}
        for au in AUS:
            walk = np.cumsum(rng.normal(0, 0.01, length))
            still = rng.random(length // 60 + 1) < 0.4
            walk = np.where(np.repeat(still, 60)[:length], walk[0], walk)
            curves[au] = np.round(np.clip(walk - walk.min(), 0, 1) / 0.002) * 0.002
        recordings.append(curves)
    return recordings


def load_recordings() -> tuple[list[dict[str, np.ndarray]], str]:
    folder = openface_folder()
    if folder.is_dir():
        recordings = [segment for p in sorted(folder.glob("*.csv")) for segment in read_openface(p)]
        if recordings:
            return recordings, f"real OpenFace recordings from {folder} ({len(recordings)} segments)"
    return synthetic_recordings([2400, 1900, 1000, 850, 600, 560, 160, 130, 120]), "SYNTHETIC stand-in (no OpenFace folder)"


def blocked_curve(channel: int) -> np.ndarray:
    """Keyframed holds and ramps, like happy / sad / angry blocking (deterministic per channel)."""
    rng = np.random.default_rng(1000 + channel)
    keys_t, keys_v = [0], [0.0]
    t = 0
    while t < FRAMES:
        t += int(rng.integers(6, 25))  # ramp to the next expression
        value = 0.0 if rng.random() < 0.3 else float(rng.uniform(0.05, 0.7))
        keys_t.append(t)
        keys_v.append(value)
        t += int(rng.integers(20, 150))  # hold it
        keys_t.append(t)
        keys_v.append(value)
    return np.interp(np.arange(FRAMES), keys_t, keys_v)


def workloads(recordings, n_channels: int, options: SamplerOptions):
    w1, w2 = [], []
    for c in range(n_channels):
        au = AUS[c % len(AUS)]
        blocked = blocked_curve(c)
        w1.append(ChannelJob(f"W1/ch{c:02d}/AU{au}", blocked, tuple(r[au] for r in recordings), options))
        segments, total = [], 0
        rotation = AUS[c % len(AUS) :] + AUS[: c % len(AUS)]
        while total < W2_FRAMES:
            for a in rotation:
                for r in recordings:
                    take = min(r[a].size, W2_FRAMES - total)
                    if take > 0:
                        segments.append(r[a][:take])
                        total += take
        w2.append(ChannelJob(f"W2/ch{c:02d}/AU{au}", blocked, tuple(segments), options))
    return w1, w2


def as_twins(jobs: list[ChannelJob], offset: float = 0.0) -> tuple[list[ChannelJob], list[tuple[int, int]]]:
    """Channel pairs (2i, 2i + 1) made twins, as OpenFace twins are (one AU curve for both sides):
    B draws on A's references; B's blocking is A's (mirrored keys) give or take ``offset`` for the
    first two thirds (joint steps) and A's at 0.4x for the rest (independent steps)."""
    jobs = list(jobs[: len(jobs) - len(jobs) % 2])
    third = 2 * FRAMES // 3
    for a in range(0, len(jobs), 2):
        blocked = jobs[a].blocked
        twin = np.r_[np.clip(blocked[:third] + offset * np.sin(np.arange(third) * 0.05), 0, 1), 0.4 * blocked[third:]]
        jobs[a + 1] = replace(jobs[a], name=jobs[a].name + "/B", blocked=twin)
    return jobs, [(a, a + 1) for a in range(0, len(jobs), 2)]


def growth_jobs(recordings, n_channels: int, factor: int, options: SamplerOptions) -> list[ChannelJob]:
    """The W1 blocked curves against ``factor`` times W1's reference frames: the channel's AU in
    every recording first, then the other AUs (real OpenFace frames, as W2), then, past what
    exists, copies of them jittered by a quantised +-0.002 (seeded)."""
    rng = np.random.default_rng(factor)
    jobs = []
    for c in range(n_channels):
        rotation = AUS[c % len(AUS) :] + AUS[: c % len(AUS)]
        real = [r[a] for a in rotation for r in recordings]
        target = factor * sum(r[AUS[c % len(AUS)]].size for r in recordings)
        segments, total, copy = [], 0, 0
        while total < target:
            for curve in real:
                take = min(curve.size, target - total)
                if take <= 0:
                    break
                piece = curve[:take] if copy == 0 else np.clip(curve[:take] + 0.002 * rng.integers(-1, 2, take), 0, 1)
                segments.append(piece)
                total += take
            copy += 1
        jobs.append(ChannelJob(f"{factor}x/ch{c:02d}", blocked_curve(c), tuple(segments), options))
    return jobs


def kd_tree_peer(job: ChannelJob) -> np.ndarray:
    """The exact k-d tree peer: paper mode's scan with scipy's cKDTree (p=1) over weight-scaled
    patches, one query per frame (the start and finish taken from the blocked curve: for timing)."""
    from scipy.spatial import cKDTree

    from pikupiku_usd.sampler._plan import plan as make_plan

    plan = make_plan(job.blocked, job.references, channel=job.name, **replace(job.options, mode="paper").as_kwargs())
    n, h = plan.window, plan.half
    patches = np.concatenate([np.lib.stride_tricks.sliding_window_view(r, n) for r in plan.references])
    tree = cKDTree(patches * plan.weights)
    s = plan.blocked.copy()
    for t in range(h + 1, s.size - h):
        window = np.concatenate([s[t - h : t], plan.blocked[t : t + h + 1]])
        _, i = tree.query(window * plan.weights, k=1, p=1)
        s[t] = patches[i, h]
    return s


def growth(recordings, n_channels: int, repeat: int, factors=(1, 2, 4, 8, 32)) -> list[str]:
    """Time per frame against references of ``factors`` x W1's size: both modes, twins, the
    exhaustive search (one channel, up to 8x) and the k-d tree peer (paper mode's scan).

    The compiled paths of every size are timed in turns, ``repeat`` rounds, each keeping its
    best CPU time: a busy moment of the shared machine then spoils one round of every size,
    not every round of one size (the table is about the ratios between sizes)."""
    warm = growth_jobs(recordings, 1, 1, SamplerOptions(mode="paper"))[0]
    kd_tree_peer(replace(warm, blocked=warm.blocked[:60]))  # scipy's import and first call, not timed
    functions, frames, cells = {}, {}, {factor: {} for factor in factors}
    for factor in factors:
        for mode in ("lively", "paper"):
            jobs = growth_jobs(recordings, n_channels, factor, SamplerOptions(mode=mode))
            functions[factor, mode] = lambda jobs=jobs: [detail(j.blocked, j.references, **j.options.as_kwargs()) for j in jobs]
            frames[factor, mode] = sum(j.blocked.size for j in jobs)
            if factor <= 8:
                j = jobs[0]
                c = time.process_time()
                detail_brute_force(j.blocked, j.references, **j.options.as_kwargs())
                cells[factor][f"brute {mode}"] = (time.process_time() - c) / j.blocked.size * 1e6
        twins, pairs = as_twins(growth_jobs(recordings, n_channels, factor, SamplerOptions(mode="lively")), 0.02)
        functions[factor, "twins"] = lambda twins=twins, pairs=pairs: detail_many(twins, pairs=pairs, workers=1)
        frames[factor, "twins"] = len(pairs) * FRAMES
        peer_jobs = growth_jobs(recordings, 1, factor, SamplerOptions(mode="paper"))
        c = time.process_time()
        kd_tree_peer(peer_jobs[0])
        cells[factor]["k-d tree peer"] = (time.process_time() - c) / FRAMES * 1e6
        cells[factor]["frames"] = sum(r.size for r in peer_jobs[0].references)
    for (factor, what), (_, cpu, _) in best_of(repeat, functions).items():
        cells[factor][what] = cpu / frames[factor, what] * 1e6  # CPU time, one thread
    rows = []
    for factor in factors:
        frames_ref = cells[factor].pop("frames")
        rows.append((factor, frames_ref, cells[factor]))
        print(f"  {factor:>2}x ({frames_ref} reference frames): " + ", ".join(f"{k} {v:.1f} us" for k, v in cells[factor].items()))
    table = ["| reference size | lively | paper | twins (a pair) | brute force lively / paper | k-d tree peer (paper scan) |",
             "|---|---|---|---|---|---|"]
    base = rows[0][2]
    for factor, frames_ref, cells in rows:
        rel = lambda key: f"{cells[key]:.1f} us ({cells[key] / base[key]:.1f}x)"  # noqa: E731
        brute = (f"{cells['brute lively']:.0f} / {cells['brute paper']:.0f} us" if "brute lively" in cells else "-")
        table.append(f"| {factor}x W1 ({frames_ref:,} frames) | {rel('lively')} | {rel('paper')} | {rel('twins')} "
                     f"| {brute} | {rel('k-d tree peer')} |")
    return table


#: The library growth workloads (issue 26): 6 channels x 1800 frames, alpha 0.8, W1's references
#: alone (1x) and with seven variants of each recording added (8x).
LIBRARY_CHANNELS, LIBRARY_ALPHA, LIBRARY_VARIANTS = 6, 0.8, 7


def library_variants(curve: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    """One added 'take' of a recording's AU curve: ``"takes"``, time-warped by a uniform 0.8-1.2x
    (linear interpolation) and scaled by a uniform 0.9-1.1, so the same kind of motion but never the
    same patches; or ``"noisy"``, the same frames plus Gaussian noise of 0.002 (continuous values:
    no exact ties left). Clipped to 0 .. 1, as AU / 5 is."""
    if kind == "takes":
        warp, scale = rng.uniform(0.8, 1.2), rng.uniform(0.9, 1.1)
        size = max(2, int(round(curve.size * warp)))
        out = np.interp(np.linspace(0.0, curve.size - 1.0, size), np.arange(curve.size), curve) * scale
    else:
        out = curve + rng.normal(0.0, 0.002, curve.size)
    return np.clip(out, 0.0, 1.0)


def library_jobs(recordings, kind: str, factor: int, mode: str) -> list[ChannelJob]:
    """The growth workload ``kind`` at 1x (W1's references) or 8x (and 7 variants of each), seeded."""
    options = SamplerOptions(mode=mode, alpha=LIBRARY_ALPHA)
    jobs = []
    for c in range(LIBRARY_CHANNELS):
        au = AUS[c % len(AUS)]
        real = [r[au] for r in recordings]
        rng = np.random.default_rng(26 + c)
        added = [library_variants(curve, kind, rng) for _ in range(factor - 1) for curve in real]
        jobs.append(ChannelJob(f"{kind}/{factor}x/ch{c:02d}", blocked_curve(c), tuple(real + added), options))
    return jobs


def library_growth(recordings, repeat: int) -> list[str]:
    """CPU time per frame, one thread, of both modes and twins within 0.02 at 1x and 8x W1's
    references, on both library workloads; the sizes timed in turns, as in :func:`growth`."""
    functions, frames = {}, {}
    for kind in ("takes", "noisy"):
        for factor in (1, 1 + LIBRARY_VARIANTS):
            for mode in ("lively", "paper"):
                jobs = library_jobs(recordings, kind, factor, mode)
                functions[kind, factor, mode] = lambda jobs=jobs: [detail(j.blocked, j.references, **j.options.as_kwargs()) for j in jobs]
                frames[kind, factor, mode] = sum(j.blocked.size for j in jobs)
            twins, pairs = as_twins(library_jobs(recordings, kind, factor, "lively"), 0.02)
            functions[kind, factor, "twins"] = lambda twins=twins, pairs=pairs: detail_many(twins, pairs=pairs, workers=1)
            frames[kind, factor, "twins"] = len(pairs) * FRAMES
    cells = {key: cpu / frames[key] * 1e6 for key, (_, cpu, _) in best_of(repeat, functions).items()}
    table = ["| workload (8x W1's references) | lively | paper | twins within 0.02 (a pair) |", "|---|---|---|---|"]
    big = 1 + LIBRARY_VARIANTS
    for kind, label in (("takes", "7 takes added (time-warped 0.8-1.2x, scaled 0.9-1.1)"), ("noisy", "7 noisy copies added (noise 0.002)")):
        row = [f"{cells[kind, 1, m]:.1f} -> {cells[kind, big, m]:.1f} us (x{cells[kind, big, m] / cells[kind, 1, m]:.1f})"
               for m in ("lively", "paper", "twins")]
        table.append(f"| {label} | " + " | ".join(row) + " |")
    return table


# ---------------------------------------------------------------------------
# Measurement


def cold_compile_seconds() -> float:
    """First-call time of the kernels in a fresh process with an empty numba cache."""
    code = (
        "import time; t = time.perf_counter(); from pikupiku_usd import sampler; "
        "sampler.compile_kernels(); print(time.perf_counter() - t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(REPO))
        out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True)
    return float(out.stdout.strip())


def numba_engine(function):
    """``function()`` with numba's kernels (``PIKUPIKU_SAMPLER_ENGINE=numba``), whatever the engine was."""
    before = os.environ.get("PIKUPIKU_SAMPLER_ENGINE")
    os.environ["PIKUPIKU_SAMPLER_ENGINE"] = "numba"
    try:
        return function()
    finally:
        if before is None:
            del os.environ["PIKUPIKU_SAMPLER_ENGINE"]
        else:
            os.environ["PIKUPIKU_SAMPLER_ENGINE"] = before


def best_of(repeat: int, functions: dict) -> dict:
    """Best wall time of ``repeat`` runs of each function, interleaved (the machine
    may be shared: each gets several chances at a quiet moment), its best CPU time
    (of the process), and its last result."""
    best = {name: (np.inf, np.inf, None) for name in functions}
    for _ in range(repeat):
        for name, function in functions.items():
            t, c = time.perf_counter(), time.process_time()
            result = function()
            wall, cpu = time.perf_counter() - t, time.process_time() - c
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu), result)
    return best


def run(name: str, jobs: list[ChannelJob], n_brute: int, repeat: int, pairs: list[tuple[int, int]] = ()) -> dict:
    """Brute force, ``detail`` (or ``detail_twins``) one task at a time and ``detail_many`` on the
    same jobs; ``pairs`` couples twins (each pair one task), ``n_brute`` counts tasks."""
    partner = dict(pairs)
    tasks = [(i, partner[i]) if i in partner else (i,) for i in range(len(jobs)) if i not in partner.values()]

    def one(task, twins, single):
        if len(task) == 1:
            j = jobs[task[0]]
            return (single(j.blocked, j.references, channel=j.name, **j.options.as_kwargs()),)
        a, b = (jobs[i] for i in task)
        kwargs = a.options.twin_kwargs() | {"seed": (a.options.seed, b.options.seed)}
        return twins(a.blocked, b.blocked, a.references, b.references, channel=(a.name, b.name), **kwargs)

    n_brute = min(n_brute, len(tasks))
    ref_frames = [sum(r.size for r in job.references) for job in jobs]
    what = f"{len(tasks)} twin pairs" if pairs else f"{len(jobs)} channels"
    print(
        f"\n{name}: {what} x {jobs[0].blocked.size} frames, "
        f"{min(ref_frames)}-{max(ref_frames)} reference frames per channel "
        f"in {min(len(j.references) for j in jobs)}-{max(len(j.references) for j in jobs)} segments"
    )

    t, c = time.perf_counter(), time.process_time()
    brute = [one(task, detail_twins_brute_force, detail_brute_force) for task in tasks[:n_brute]]
    brute_s, brute_cpu = time.perf_counter() - t, time.process_time() - c
    brute_per_task = brute_s / n_brute
    brute_all = brute_per_task * len(tasks)

    functions = {
        "single": lambda: [one(task, detail_twins, detail) for task in tasks],
        "many": lambda: detail_many(jobs, pairs=pairs),
    }
    if sampler.engine() == "c":  # numba's kernels too (the fallback engine), on the same tasks
        functions["numba"] = lambda: numba_engine(lambda: [one(task, detail_twins, detail) for task in tasks])
    timed = best_of(repeat, functions)
    (single_s, single_cpu, single), (many_s, _, many) = timed["single"], timed["many"]
    # CPU time, one thread each: what other work on a shared machine disturbs least.
    ratio_cpu = brute_cpu / n_brute * len(tasks) / single_cpu
    many_by_task = [tuple(many[i] for i in task) for task in tasks]
    identical = all(np.array_equal(x, y) for b, f in zip(brute, many_by_task) for x, y in zip(b, f)) and all(
        np.array_equal(x, y) for a, b in zip(single, many_by_task) for x, y in zip(a, b)
    )
    unit = "pair" if pairs else "channel"
    if n_brute < len(tasks):
        print(
            f"  brute force (NumPy, 1 thread)   : {brute_s:8.2f} s on {n_brute} {unit}s = "
            f"{brute_per_task:.3f} s/{unit} -> {brute_all:.2f} s for all {len(tasks)} (extrapolated)"
        )
    else:
        print(f"  brute force (NumPy, 1 thread)   : {brute_s:8.2f} s for all {len(tasks)} {unit}s ({brute_per_task:.3f} s/{unit})")
    fast = "detail_twins" if pairs else "detail"
    print(
        f"  {fast}, 1 thread, {unit} by {unit} : {single_s:7.3f} s = {single_s / len(tasks) * 1e3:5.1f} ms/{unit}"
        f"   speed-up {brute_all / single_s:6.1f}x"
    )
    print(
        f"  detail_many, {os.cpu_count()} threads (default)  : {many_s:7.3f} s = {many_s / len(tasks) * 1e3:5.1f} ms/{unit}"
        f"   speed-up {brute_all / many_s:6.1f}x   <- default path"
    )
    print(
        f"  CPU time, 1 thread: brute force {brute_cpu / n_brute:.3f} s/{unit}, {fast} "
        f"{single_cpu / len(tasks) * 1e3:.1f} ms/{unit}   speed-up {ratio_cpu:6.1f}x"
    )
    if "numba" in timed:
        numba_cpu, numba_out = timed["numba"][1], timed["numba"][2]
        identical = identical and all(np.array_equal(x, y) for a, b in zip(single, numba_out) for x, y in zip(a, b))
        print(f"  numba engine (the fallback), CPU time, 1 thread: {numba_cpu / len(tasks) * 1e3:.1f} ms/{unit}"
              f"   C engine {single_cpu / numba_cpu:.2f}x its time")
    print(f"  identical output on the {n_brute} brute-forced {unit}s (and {fast} == detail_many on all {len(tasks)}"
          f"{', == the numba engine' if 'numba' in timed else ''}): {identical}")
    return {"identical": identical, "ratio": brute_all / many_s, "ratio_1": brute_all / single_s, "ratio_cpu": ratio_cpu}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--channels", type=int, default=52, help="channels per workload (default 52)")
    parser.add_argument("--brute-channels", type=int, default=None,
                        help="channels to brute-force per workload (default: W1 all, W2 6)")
    parser.add_argument("--repeat", type=int, default=5, help="runs of the fast path; the best time counts (default 5)")
    parser.add_argument("--quick", action="store_true", help="8 channels, 2 brute-forced, no cold-compile run")
    parser.add_argument("--library-growth", action="store_true", help="only the library growth table (issue 26's workloads)")
    args = parser.parse_args(argv)
    n_channels = 8 if args.quick else args.channels
    brute_w1 = args.brute_channels or (2 if args.quick else n_channels)
    brute_w2 = args.brute_channels or (2 if args.quick else 6)

    recordings, source = load_recordings()
    print(f"reference data: {source}; {os.cpu_count()} CPU cores; load average {os.getloadavg()[0]:.2f}")
    if args.library_growth:
        print(f"library growth, {sampler.engine()} engine: CPU time per frame, one thread, {LIBRARY_CHANNELS} channels x "
              f"{FRAMES} frames, alpha {LIBRARY_ALPHA}, 1x -> 8x W1's references (target <= x3):")
        print("\n".join(library_growth(recordings, args.repeat)))
        return 0
    engine = sampler.engine()  # the C extension (built by pip install), else numba's kernels
    if not args.quick:
        print(f"{engine} engine: first call of every kernel in a fresh process, empty numba cache: {cold_compile_seconds():.2f} s")
    t = time.perf_counter()
    sampler.compile_kernels()
    print(f"{engine} engine: kernel load in this process: {time.perf_counter() - t:.2f} s")

    results = {}
    for mode in ("lively", "paper"):
        w1, w2 = workloads(recordings, n_channels, SamplerOptions(mode=mode))
        results[mode] = (run(f"W1, {mode} mode", w1, brute_w1, args.repeat), run(f"W2, {mode} mode", w2, brute_w2, args.repeat))
    for offset, label in ((0.0, "twins"), (0.02, "twins 0.02")):
        w1, w2 = workloads(recordings, n_channels, SamplerOptions(mode="lively"))
        (w1, pairs), (w2, _) = as_twins(w1, offset), as_twins(w2, offset)
        what = "blocked alike" if offset == 0 else f"blocked within {offset:g}"
        results[label] = (
            run(f"W1, twins {what} (lively)", w1, max(1, brute_w1 // 4), args.repeat, pairs),
            run(f"W2, twins {what} (lively)", w2, max(1, brute_w2 // 3), args.repeat, pairs),
        )
    print("\nspeed-up of the default path (target >= 50x):")
    for mode, (r1, r2) in results.items():
        print(
            f"  {mode:10s}: W1 {r1['ratio']:.1f}x, W2 {r2['ratio']:.1f}x; "
            f"one thread: W1 {r1['ratio_1']:.1f}x, W2 {r2['ratio_1']:.1f}x; "
            f"CPU time: W1 {r1['ratio_cpu']:.1f}x, W2 {r2['ratio_cpu']:.1f}x; identical: {r1['identical'] and r2['identical']}"
        )
    if not args.quick:
        print("\ngrowth: CPU time per frame, one thread, against references of 1x .. 32x W1's size:")
        print("\n".join(growth(recordings, 4, args.repeat)))
        print(f"\nlibrary growth: CPU time per frame, one thread, {LIBRARY_CHANNELS} channels x {FRAMES} frames, "
              f"alpha {LIBRARY_ALPHA}, 1x -> 8x W1's references (target <= x3):")
        print("\n".join(library_growth(recordings, args.repeat)))
    return 0 if all(r["identical"] for pair in results.values() for r in pair) else 1


if __name__ == "__main__":
    raise SystemExit(main())
