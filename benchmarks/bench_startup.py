"""Benchmark: the first run after installing against a warm run, of the README's first command.

The README's first command (after ``pip install -e .``) details the sample twice: the USD
sample with a plot, then the glTF sample. This runs those two ``pikupiku-usd`` commands in
fresh processes, one after the other, and reports their wall time:

* cold: an empty numba cache (``NUMBA_CACHE_DIR`` a new, empty folder), a fresh process:
  what a newcomer, a CI run or a fresh container pays on its first run;
* warm: the same commands again, with the cache the cold run left.

Wall time is what a user waits; the CPU time of the runs (user + system, from the kernel's
accounting of the finished processes) is printed beside it, as on a shared machine the wall time
also measures the other jobs.

Each engine the installation has is measured, one cold and one warm run each, in this one
process tree: the compiled extension (built by ``pip install``; nothing to compile at run
time) and numba's (the fallback where no compiler was found, or with
``PIKUPIKU_SAMPLER_ENGINE=numba``). The outputs go to a temporary folder.

Run: ``python benchmarks/bench_startup.py`` (about a minute and a quarter on a 2-core machine:
numba's cold compile is most of it), or ``--engine c`` / ``--engine numba`` for one.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: The README's first command, after the install: the two ``pikupiku-usd`` runs (OUT is the output folder).
COMMANDS = (
    "sample_assets/blocked_emotions.usda {out}/detailed_emotions.usda --map sample_assets/facs_map.yaml "
    "--plot {out}/detail_plot.png",
    "sample_assets/blocked_emotions.glb {out}/detailed_emotions.glb --map sample_assets/facs_map.yaml",
)


def entry_point() -> list[str]:
    """The installed ``pikupiku-usd`` beside this Python (what the README runs), else ``python -m``."""
    script = Path(sys.executable).with_name("pikupiku-usd")
    return [str(script)] if script.exists() else [sys.executable, "-m", "pikupiku_usd.cli"]


def _children_cpu() -> float:
    """CPU time (user + system) of the finished child processes so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_command(env: dict, out: Path) -> tuple[float, float]:
    """(wall, CPU) time of the README's two runs, each a fresh process; fails loudly if one fails."""
    start, cpu = time.perf_counter(), _children_cpu()
    for command in COMMANDS:
        args = entry_point() + command.format(out=out).split()
        done = subprocess.run(args, cwd=REPO, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            sys.exit(f"bench_startup: {' '.join(args)} failed ({done.returncode}):\n{done.stderr}")
    return time.perf_counter() - start, _children_cpu() - cpu


def measure(engine: str) -> tuple[tuple[float, float], tuple[float, float], str]:
    """(cold, warm, engine the runs used), each (wall, CPU) seconds, with a cache of their own."""
    with tempfile.TemporaryDirectory(prefix="bench-startup-") as tmp:
        cache, out = Path(tmp) / "numba-cache", Path(tmp) / "out"
        cache.mkdir()
        out.mkdir()
        env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PIKUPIKU_SAMPLER_ENGINE=engine)
        used = subprocess.run(
            [sys.executable, "-c", "from pikupiku_usd.sampler import engine; print(engine())"],
            cwd=REPO, env=env, capture_output=True, text=True, check=True,
        ).stdout.strip()
        shutil.rmtree(cache)
        cache.mkdir()  # empty again: engine() does not compile, but be sure
        cold = run_command(env, out)
        warm = run_command(env, out)
    return cold, warm, used


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--engine", choices=("c", "numba", "both"), default="both")
    args = parser.parse_args()
    engines = ("c", "numba") if args.engine == "both" else (args.engine,)
    print(f"README's first command (the two pikupiku-usd runs), {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f} at the start, one run each; wall time (CPU time of the processes)")
    print()
    print("| engine | cold (empty cache, fresh process) | warm | cold / warm |")
    print("|---|---|---|---|")
    for engine in engines:
        (cold, cold_cpu), (warm, warm_cpu), used = measure(engine)
        label = used if used == engine else f"{engine} asked, {used} used (no extension built)"
        print(f"| {label} | {cold:.1f} s ({cold_cpu:.1f} s CPU) | {warm:.1f} s ({warm_cpu:.1f} s CPU) | "
              f"{cold / warm:.1f}x ({cold_cpu / warm_cpu:.1f}x CPU) |", flush=True)


if __name__ == "__main__":
    main()
