"""Stopping signals: SIGTERM, SIGHUP and SIGINT stop a run at any moment with nothing written.

The end-to-end tests run the command line in a subprocess (tests/signal_driver.py)
and stop it at chosen moments; every wait is bounded.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pikupiku_usd import _signals

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_assets" / "blocked_emotions.usda"
MAP = ROOT / "sample_assets" / "facs_map.yaml"
DRIVER = Path(__file__).with_name("signal_driver.py")
TIMEOUT = 300  # seconds; a first run compiles the sampler


@pytest.fixture
def restore_handlers():
    saved = {s: signal.getsignal(s) for s in _signals.SIGNALS}
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


# --- in process ------------------------------------------------------------------------------


def test_install_makes_the_stopping_signals_raise_interrupted(restore_handlers):
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _signals.install()
    for signum in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
        with pytest.raises(_signals.Interrupted) as caught:
            os.kill(os.getpid(), signum)
            time.sleep(5)  # the handler runs first
        assert caught.value.signum == signum and isinstance(caught.value, KeyboardInterrupt)
        assert str(caught.value) == f"interrupted by {signal.Signals(signum).name}"


def test_install_keeps_an_ignored_signal_ignored(restore_handlers):
    # nohup starts the process with SIGHUP ignored: it must stay so
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    _signals.install()
    assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    os.kill(os.getpid(), signal.SIGHUP)  # nothing happens


def test_deferred_delivers_the_signal_when_the_block_ends(restore_handlers):
    _signals.install()
    done = []
    with pytest.raises(_signals.Interrupted) as caught:
        with _signals.deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGHUP)  # only the first is delivered
            with _signals.deferred():
                time.sleep(0.01)
            assert _signals.pending() == signal.SIGTERM
            done.append("the block ran to its end")
    assert done and caught.value.signum == signal.SIGTERM
    assert _signals.pending() is None
    with _signals.deferred():
        pass  # nothing pending: nothing raised


def test_deferred_holds_python_default_handlers_too(restore_handlers):
    # Without install(): Ctrl-C is still a KeyboardInterrupt, only later.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    with pytest.raises(KeyboardInterrupt) as caught:
        with _signals.deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
    assert not isinstance(caught.value, _signals.Interrupted)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_deferred_without_handlers_gives_the_default_action_at_the_end():
    # SIGTERM with its default action (no install()): the process ends by the signal, after the block.
    code = (
        "import os, signal, sys\n"
        "from pikupiku_usd import _signals\n"
        "signal.signal(signal.SIGTERM, signal.SIG_DFL)\n"
        "with _signals.deferred():\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    print('the block ran to its end', flush=True)\n"
        "print('not reached', flush=True)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == -signal.SIGTERM and proc.stdout == "the block ran to its end\n", proc.stderr


# --- end to end --------------------------------------------------------------------------------


def _start(tmp_path: Path, moment: str, signame: str) -> tuple[subprocess.Popen, Path]:
    src = tmp_path / "in.usda"
    shutil.copyfile(SAMPLE, src)
    argv = [sys.executable, str(DRIVER), moment, signame, str(src), str(tmp_path / "out.usda"), "--map", str(MAP),
            "--plot", str(tmp_path / "plot.png"), "--report", str(tmp_path / "report.json"), "--quiet"]
    env = {**os.environ, "SIGNAL_DRIVER_READY": str(tmp_path.parent / f"{tmp_path.name}.ready")}
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    return proc, Path(env["SIGNAL_DRIVER_READY"])


def _wait_for(path: Path, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not path.exists():
        assert proc.poll() is None, f"the run ended before the moment came: {proc.communicate()}"
        assert time.monotonic() < deadline, "the run did not reach the moment in time"
        time.sleep(0.05)


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    return proc.returncode, err


def _assert_nothing_written(tmp_path: Path) -> None:
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda"]  # no output, plot, report, temporary file
    assert (tmp_path / "in.usda").read_bytes() == SAMPLE.read_bytes()


def _assert_stopped(code: int, err: str, signame: str) -> None:
    signum = getattr(signal, signame)
    assert code == 128 + signum, err
    assert re.fullmatch(rf"pikupiku-usd: interrupted by {signame}; nothing written\n", err), err


def test_a_run_without_a_signal_writes_everything(tmp_path):
    proc, _ = _start(tmp_path, "none", "SIGTERM")
    code, err = _finish(proc)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda", "out.usda", "plot.png", "report.json"]


@pytest.mark.parametrize("moment, signame", [
    ("pxr", "SIGTERM"), ("pxr", "SIGHUP"), ("pxr", "SIGINT"),
    ("write", "SIGTERM"), ("write", "SIGHUP"), ("write", "SIGINT"),
    ("commit", "SIGTERM"), ("commit", "SIGINT"),
])
def test_a_signal_stops_the_run_with_nothing_written(tmp_path, moment, signame):
    # pxr: usd-core swallowed the interrupt and the run went on to write; write: SIGTERM
    # left temporary files; commit: the output was renamed, the plot and report not.
    proc, _ = _start(tmp_path, moment, signame)
    code, err = _finish(proc)
    _assert_stopped(code, err, signame)
    _assert_nothing_written(tmp_path)


@pytest.mark.parametrize("moment", ["kernels", "plot"])
def test_a_signal_while_the_kernels_load_or_the_plot_is_drawn(tmp_path, moment):
    proc, _ = _start(tmp_path, moment, "SIGTERM")
    code, err = _finish(proc)
    _assert_stopped(code, err, "SIGTERM")
    _assert_nothing_written(tmp_path)


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP", "SIGINT"])
def test_a_signal_from_outside_while_detailing(tmp_path, signame):
    proc, ready = _start(tmp_path, "detail", signame)
    try:
        _wait_for(ready, proc)
        proc.send_signal(getattr(signal, signame))
        code, err = _finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    _assert_stopped(code, err, signame)
    _assert_nothing_written(tmp_path)


@pytest.mark.parametrize("signame, delay", [("SIGTERM", 0.0), ("SIGHUP", 0.2), ("SIGTERM", 0.6)])
def test_a_signal_from_outside_very_early(tmp_path, signame, delay):
    # Before the handlers are installed the signal's default action ends the process;
    # after, the run stops cleanly. Either way nothing is written.
    proc, _ = _start(tmp_path, "none", signame)
    time.sleep(delay)
    proc.send_signal(getattr(signal, signame))
    code, err = _finish(proc)
    signum = getattr(signal, signame)
    if code == -signum:
        assert err == ""
    else:
        _assert_stopped(code, err, signame)
    _assert_nothing_written(tmp_path)


# --- a signal inside code that wraps what it raises ------------------------------------------


class _RaisesOnSetName:
    """A descriptor whose ``__set_name__`` is where the signal lands (as in a library's import)."""

    def __set_name__(self, owner, name):
        raise _signals.Interrupted(signal.SIGTERM)


def _import_with_a_signal_in_it(args, argv):
    class Library:  # noqa: F841 - making the class runs __set_name__
        attribute = _RaisesOnSetName()

    return 0


def test_interruption_finds_a_signal_that_python_wrapped():
    try:
        _import_with_a_signal_in_it(None, None)
    except BaseException as exc:  # noqa: BLE001 - RuntimeError on Python 3.11, Interrupted on 3.12+
        caught = exc
    stop = _signals.interruption(caught)
    assert isinstance(stop, _signals.Interrupted) and stop.signum == signal.SIGTERM
    assert _signals.interruption(RuntimeError("unrelated")) is None
    try:
        raise ValueError("outer") from KeyError("inner")
    except ValueError as exc:
        assert _signals.interruption(exc) is None


def test_a_signal_python_wrapped_still_ends_the_run_as_interrupted(monkeypatch, capsys, restore_handlers):
    # Seen in CI: SIGTERM while scipy.stats was being imported came out as a RuntimeError
    # ("Error calling __set_name__ ...") and a traceback, exit 1.
    from pikupiku_usd import cli
    from pikupiku_usd.cli import detail as detail_command

    monkeypatch.setattr(detail_command, "run", _import_with_a_signal_in_it)
    code = cli.main(["in.usda", "out.usda", "--map", "map.yaml"])
    err = capsys.readouterr().err
    assert code == 128 + signal.SIGTERM
    assert err.strip() == "pikupiku-usd: interrupted by SIGTERM; nothing written"
