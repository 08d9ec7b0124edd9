"""Benchmark: many shots, one process each vs one batch (local cores, Dask).

200 shots (by default): copies of the sample USD and glTF animations (half each) in a
temporary folder, detailed with the sample map and reference, four ways, one run each:

* ``single``: one ``pikupiku-usd IN OUT --map MAP`` process per shot, one after the other
  (what a farm script calling the single-file command does);
* ``batch --jobs 1`` and ``batch --jobs 2``: one ``pikupiku-usd batch`` process;
* ``dask``: ``pikupiku-usd batch --scheduler`` against a Dask ``LocalCluster`` of 2 worker
  processes (1 thread each, started with the worker preload before the clock starts; its
  start-up time is printed separately);
* ``batch --jobs 2 --review``: the same batch writing its review page (``index.html``, a plot
  and a thumbnail per shot); its time over ``batch --jobs 2``'s is printed (the goal: at most
  1.5x), and its outputs must be the bytes of the batch without it.

Every way starts from an empty output folder, with numba's cache already filled (as on any
machine after its first run). Each way must write every shot (exit status 0); the local
ways' outputs must be byte-identical to the single-file ones (Dask shots record absolute
paths, so their bytes differ by those; their weights are compared instead).

Run: ``python benchmarks/bench_batch.py`` (several minutes: the single-file runs dominate),
or ``--shots 40`` for a quicker look, or ``--review-only`` for the two ``--jobs 2`` batches
with and without ``--review``. The machine may be shared: the figures are one run.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pikupiku_usd import formats  # noqa: E402

SAMPLES = (REPO / "sample_assets" / "blocked_emotions.usda", REPO / "sample_assets" / "blocked_emotions.glb")
MAP = REPO / "sample_assets" / "facs_map.yaml"
SCRIPT = shutil.which("pikupiku-usd", path=str(Path(sys.executable).parent)) or "pikupiku-usd"


def make_shots(root: Path, count: int) -> list[Path]:
    """``count`` shots in ten sequence folders, USD and glTF alternating."""
    shots = []
    for i in range(count):
        sample = SAMPLES[i % 2]
        path = root / "shots" / f"seq{i % 10:02d}" / f"shot{i:03d}{sample.suffix}"
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(sample, path)
        shots.append(path)
    return shots


def timed(argv: list[str], cwd: Path) -> float:
    started = time.perf_counter()
    proc = subprocess.run(argv, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        sys.exit(f"failed ({proc.returncode}): {' '.join(argv)}\n{proc.stderr[-2000:]}")
    return time.perf_counter() - started


def outputs(folder: Path) -> dict[str, Path]:
    return {str(p.relative_to(folder)): p for p in sorted(folder.rglob("*")) if p.is_file()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shots", type=int, default=200, help="number of shots (default 200)")
    parser.add_argument("--no-dask", action="store_true", help="leave out the Dask LocalCluster")
    parser.add_argument("--review-only", action="store_true", help="only batch --jobs 2 without and with --review")
    parser.add_argument("--repeat", type=int, default=1, help="--review-only: each way this many times, in turns (best kept)")
    args = parser.parse_args()
    if args.review_only:
        return review_only(args.shots, args.repeat)

    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        root = Path(tmp)
        shots = make_shots(root, args.shots)
        common = ["--map", str(MAP), "-q"]
        # fill numba's cache (and the OS's file cache) before anything is timed
        timed([SCRIPT, str(shots[0]), str(root / f"warm{shots[0].suffix}"), *common], root)

        rows: list[tuple[str, float]] = []
        review_rows = review_cost(root, common)
        # output folders of one name length: the outputs record their paths, compared with those swapped
        (root / "out-single").mkdir()
        started = time.perf_counter()
        for shot in shots:
            out = root / "out-single" / shot.relative_to(root / "shots")
            out.parent.mkdir(parents=True, exist_ok=True)
            timed([SCRIPT, str(shot.relative_to(root)), str(out.relative_to(root)), *common], root)
        rows.append((f"{args.shots} single-file runs", time.perf_counter() - started))
        reference = outputs(root / "out-single")

        for jobs in (1, 2):
            folder = f"out-jobs-{jobs}"
            seconds = timed([SCRIPT, "batch", "shots", "--out-dir", folder, "--jobs", str(jobs), *common], root)
            rows.append((f"batch --jobs {jobs}", seconds))
            got = outputs(root / folder)
            if sorted(got) != sorted(reference):
                sys.exit(f"{folder}: wrote {len(got)} files, expected {len(reference)}")
            for rel, path in got.items():
                if path.read_bytes().replace(f"{folder}/".encode(), b"out-single/") != reference[rel].read_bytes():
                    sys.exit(f"{folder}/{rel}: bytes differ from the single-file command's")

        cluster_note = ""
        if not args.no_dask:
            from distributed import LocalCluster

            started = time.perf_counter()
            with LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                host="127.0.0.1", preload=["pikupiku_usd.dask_preload"],
            ) as cluster:
                from distributed import Client

                with Client(cluster) as client:
                    client.wait_for_workers(2, timeout=120)
                cluster_note = f"(LocalCluster of 2 workers started in {time.perf_counter() - started:.1f} s, not counted)"
                seconds = timed(
                    [SCRIPT, "batch", "shots", "--out-dir", "out-dask", "--scheduler", cluster.scheduler_address, *common], root
                )
            rows.append(("batch --scheduler (Dask, 2 workers)", seconds))
            got = outputs(root / "out-dask")
            if sorted(got) != sorted(reference):
                sys.exit(f"dask: wrote {len(got)} files, expected {len(reference)}")
            for rel, path in got.items():
                for a, b in zip(formats.read(path), formats.read(reference[rel])):
                    if not np.array_equal(a.weights, b.weights):
                        sys.exit(f"dask/{rel}: weights differ from the single-file command's")

    rows.extend(review_rows[1:])
    single = rows[0][1]
    jobs2 = rows[2][1]
    print(f"{args.shots} shots (half USD, half glTF copies of the samples), {os.cpu_count()} CPU cores, one run each")
    print()
    print(f"| {'way':<36} | {'seconds':>8} | {'shots/s':>8} | {'vs single':>9} | {'vs --jobs 2':>11} |")
    print(f"|{'-' * 38}|{'-' * 9}:|{'-' * 9}:|{'-' * 10}:|{'-' * 12}:|")
    for name, seconds in rows:
        print(
            f"| {name:<36} | {seconds:8.1f} | {args.shots / seconds:8.2f} | {single / seconds:8.1f}x | {seconds / jobs2:10.2f}x |"
        )
    if cluster_note:
        print()
        print(cluster_note)
    print("All outputs checked: the local batches' bytes equal the single-file runs'; Dask's weights do.")
    print_review_cost(review_rows)
    return 0


def review_cost(root: Path, common: list[str], repeat: int = 1) -> list[tuple[str, float]]:
    """``batch --jobs 2`` without and with ``--review``, in turns, the best of ``repeat`` each; outputs compared."""
    best: dict[str, float] = {}
    ways = (("batch --jobs 2 (no review)", []), ("batch --jobs 2 --review", ["--review", "review"]))
    for _ in range(repeat):
        for name, extra in ways:
            folder = "out-reviewed" if extra else "out-noreview"  # one length: the outputs record their paths
            shutil.rmtree(root / folder, ignore_errors=True)
            seconds = timed([SCRIPT, "batch", "shots", "--out-dir", folder, "--jobs", "2", *extra, *common], root)
            best[name] = min(best.get(name, seconds), seconds)
    rows = [(name, best[name]) for name, _ in ways]
    plain, reviewed = outputs(root / "out-noreview"), outputs(root / "out-reviewed")
    if sorted(plain) != sorted(reviewed):
        sys.exit(f"--review: wrote {len(reviewed)} outputs, expected {len(plain)}")
    for rel, path in reviewed.items():
        if path.read_bytes().replace(b"out-reviewed/", b"out-noreview/") != plain[rel].read_bytes():
            sys.exit(f"out-reviewed/{rel}: bytes differ from the batch without --review")
    if not (root / "review" / "index.html").is_file():
        sys.exit("--review: no index.html written")
    return rows


def print_review_cost(rows: list[tuple[str, float]]) -> None:
    (_, plain), (_, reviewed) = rows
    print(f"--review: {reviewed:.1f} s against {plain:.1f} s without it: {reviewed / plain:.2f}x (goal: at most 1.5x)")


def row_cost() -> tuple[float, float]:
    """In this process: the sample USD shot's time and its review row's (the SVG plot and thumbnail), best of 5."""
    import warnings

    from pikupiku_usd.mapping import load_map
    from pikupiku_usd.pipeline import Extras, Review, detail_file
    from pikupiku_usd.review import shot_review

    facs_map = load_map(MAP)
    with tempfile.TemporaryDirectory(prefix="bench-row-") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        shot, row = [], []
        for _ in range(5):
            started = time.perf_counter()
            summary = detail_file(SAMPLES[0], Path(tmp) / "out.usda", facs_map, extras=Extras(review=Review()))
            shot.append(time.perf_counter() - started)
            started = time.perf_counter()
            shot_review(summary)
            row.append(time.perf_counter() - started)
    return min(shot), min(row)


def review_only(count: int, repeat: int) -> int:
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        root = Path(tmp)
        shots = make_shots(root, count)
        common = ["--map", str(MAP), "-q"]
        timed([SCRIPT, str(shots[0]), str(root / f"warm{shots[0].suffix}"), *common], root)
        rows = review_cost(root, common, repeat)
        files = list((root / "review").iterdir())
        shot, row = row_cost()
        print(f"{count} shots (half USD, half glTF copies of the samples), {os.cpu_count()} CPU cores, "
              f"the two ways in turns, best of {repeat} each")
        print()
        for name, seconds in rows:
            print(f"| {name:<36} | {seconds:8.1f} s | {count / seconds:8.2f} shots/s |")
        print()
        print(f"The page: {len(files)} files, {sum(p.stat().st_size for p in files) / 1e6:.1f} MB")
        print(f"In one process: the sample USD shot {shot:.3f} s (its row included), its row {row * 1000:.1f} ms")
        print_review_cost(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
