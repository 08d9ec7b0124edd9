"""Run command lines under a file-size limit (RLIMIT_FSIZE, as ``ulimit -f`` sets it), in one process.

Used by test_write_faults_real.py: ``python fault_driver.py LIMIT_BYTES CASES.json``. CASES.json is
a list of ``{"argv": [...], "sigxfsz": "default" | null}``; each case runs ``cli.main(argv)`` with
file descriptor 2 captured (what Python, usd-core and ffmpeg print), after setting SIGXFSZ to its
default action when asked (as an application embedding Python may leave it). Prints one JSON list
of ``{"status": N, "stderr": TEXT}`` on stdout, a pipe, which the limit does not apply to.

What the first run writes besides its outputs (numba's cache of the sampler, matplotlib's font
list) is made before the limit is set, so that only the outputs meet it.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import sys
import threading


def _warm_up() -> None:
    from matplotlib.figure import Figure

    Figure().savefig(os.devnull, format="png")  # matplotlib's font cache
    from pikupiku_usd.pipeline.task import warm_up

    warm_up()  # both format adapters and the sampler's kernels (numba's cache)


#: written after a case's output, so the reader knows it has it all (a child the case started,
#: such as multiprocessing's resource tracker, may hold the pipe open: no end of file to wait for)
_END = b"\n--fault-driver: end of case--\n"


def _captured(run):
    """``run()``'s result and what was written on file descriptor 2 meanwhile."""
    sys.stderr.flush()
    read_end, write_end = os.pipe()
    saved = os.dup(2)
    os.dup2(write_end, 2)
    chunks = bytearray()

    def read() -> None:
        while not chunks.endswith(_END):
            chunk = os.read(read_end, 65536)
            if not chunk:
                break
            chunks.extend(chunk)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        result = run()
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        os.write(write_end, _END)
        os.close(write_end)
        reader.join()
    return result, bytes(chunks[: -len(_END)] if chunks.endswith(_END) else chunks).decode("utf-8", "replace")


def main() -> None:
    limit, cases = int(sys.argv[1]), json.loads(open(sys.argv[2], encoding="utf-8").read())
    _warm_up()
    from pikupiku_usd.cli import main as cli

    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    results = []
    for case in cases:
        if case.get("sigxfsz") == "default":
            signal.signal(signal.SIGXFSZ, signal.SIG_DFL)
        status, stderr = _captured(lambda: cli(case["argv"]))
        results.append({"status": status, "stderr": stderr})
    sys.stdout.write(json.dumps(results))


if __name__ == "__main__":
    main()
