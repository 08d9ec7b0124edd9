"""Run the command line in a subprocess and stop it with a signal at a chosen moment.

Used by test_signals.py: ``python signal_driver.py MOMENT SIGNAL CLI-ARGUMENTS...``.
MOMENT is where the signal comes:

``none``      no signal (the run as it is)
``pxr``       while usd-core is imported (sent by the process to itself when pxr.Ar loads,
              which usd-core imports from C++ under its own exception handling)
``kernels``   while the sampler's compiled kernels load (the C extension, or numba for its engine)
``detail``    while the sampler runs: the driver creates the file named by the environment
              variable SIGNAL_DRIVER_READY and waits (at most 60 s) for the test to send
              the signal from outside
``write``     after the USD writer finished the temporary file, before it is renamed
``plot``      after the plot is drawn (the output is staged by then, the report not yet)
``commit``    during the final renames, after the first one
"""

from __future__ import annotations

import importlib.abc
import inspect
import os
import signal
import sys
import time
from pathlib import Path


def _send(signum: int) -> None:
    os.kill(os.getpid(), signum)


class _OnImport(importlib.abc.MetaPathFinder):
    """Send the signal once, when the first of the modules ``names`` is first looked for."""

    def __init__(self, names: str | tuple[str, ...], signum: int) -> None:
        self.names = (names,) if isinstance(names, str) else names
        self.signum, self.sent = signum, False

    def find_spec(self, fullname, path, target=None):
        if fullname in self.names and not self.sent:
            self.sent = True
            _send(self.signum)
        return None


def _arm(moment: str, signum: int) -> None:
    if moment == "pxr":
        sys.meta_path.insert(0, _OnImport("pxr.Ar", signum))
    elif moment == "kernels":
        sys.meta_path.insert(0, _OnImport(("pikupiku_usd.sampler._ckernel", "numba"), signum))
    elif moment == "detail":
        from pikupiku_usd import sampler

        def wait_for_the_signal(*args, **kwargs):
            Path(os.environ["SIGNAL_DRIVER_READY"]).touch()
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                time.sleep(0.05)
            raise SystemExit("signal_driver: no signal came within 60 s")

        sampler.detail_many = wait_for_the_signal
    elif moment == "write":
        from pikupiku_usd.formats import _usd_write

        export = _usd_write._export

        def export_then_signal(layer, tmp, target):
            export(layer, tmp, target)
            _send(signum)

        _usd_write._export = export_then_signal
    elif moment == "plot":
        from matplotlib.figure import Figure

        savefig = Figure.savefig

        def savefig_then_signal(self, *args, **kwargs):
            savefig(self, *args, **kwargs)
            _send(signum)

        Figure.savefig = savefig_then_signal
    elif moment == "commit":
        replace, calls = os.replace, []

        def replace_then_signal(src, dst):
            replace(src, dst)
            calls.append(dst)
            if len(calls) == 1:
                _send(signum)

        os.replace = replace_then_signal
    elif moment != "none":
        raise SystemExit(f"signal_driver: unknown moment {moment!r}")


class _NotRaised(Exception):
    pass


def _run(argv: list[str]) -> int:
    from pikupiku_usd import _signals, cli

    if "Interrupted" in inspect.getsource(cli.main):  # cli.main installs the handlers and reports signals
        return cli.main(argv)
    # Until it does: the lines cli.main is to get, around it.
    _signals.install()
    cli.KeyboardInterrupt = _NotRaised  # let Interrupted through cli.main's generic Ctrl-C message
    try:
        return cli.main(argv)
    except _signals.Interrupted as exc:
        print(f"pikupiku-usd: interrupted by {exc.name}; nothing written", file=sys.stderr)
        return 128 + exc.signum


def main() -> int:
    moment, signame, *argv = sys.argv[1:]
    _arm(moment, getattr(signal, signame))
    return _run(argv)


if __name__ == "__main__":
    sys.exit(main())
