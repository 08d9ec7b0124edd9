"""The ``pikupiku-usd`` child process: started, read, waited for or stopped. No ``bpy`` here.

Threads only read the child's output into lists; Blender's main thread polls
(:meth:`Job.poll`) from the operator's timer, or waits (:meth:`Job.wait`) when the
operator runs from a script. Every job's files live in a temporary folder of its own,
removed by :meth:`Job.close`; jobs not closed yet are in :data:`RUNNING`, so
unregistering the add-on can stop them (:func:`stop_all`).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

#: what the command prints before an error
ERROR_PREFIX = "pikupiku-usd: error: "
#: the preference's name, as the messages give it
PREFERENCE = "Edit > Preferences > Add-ons > Piku Piku > Executable"
#: jobs started and not closed
RUNNING: set["Job"] = set()


class CommandError(Exception):
    """The command cannot be found or started, or it failed: one line to show the artist."""


def resolve(executable: str) -> str:
    """The program to run for the preference ``executable`` (a path, or a name looked up on PATH)."""
    if os.sep in executable or (os.altsep and os.altsep in executable):
        path = Path(executable).expanduser()
        if not path.is_file():
            raise CommandError(f"the pikupiku-usd command {executable!r} does not exist; set {PREFERENCE} to its full path")
        return str(path)
    found = shutil.which(executable)
    if found is None:
        raise CommandError(
            f"{executable!r} is not on PATH; install pikupiku-usd (pip install pikupiku-usd) or set {PREFERENCE} to its full path"
        )
    return found


def _environment() -> dict[str, str]:
    # Blender's own Python settings must not reach the tool's Python.
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME", "PYTHONPATH", "PYTHONSTARTUP")}


class Job:
    """One run of the command on files in a temporary folder (:attr:`folder`)."""

    def __init__(self) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix="pikupiku-blender-"))
        self.process: subprocess.Popen | None = None
        self.lines: list[str] = []  # stderr, as the reader thread gets it
        self.started = time.monotonic()
        self._readers: list[threading.Thread] = []
        RUNNING.add(self)

    def start(self, executable: str, arguments: list[str]) -> None:
        """Start ``executable arguments...``; :class:`CommandError` when it cannot start."""
        program = resolve(executable)
        try:
            self.process = subprocess.Popen(
                [program, *arguments], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                text=True, encoding="utf-8", errors="replace", env=_environment(), cwd=self.folder,
            )
        except OSError as exc:
            raise CommandError(
                f"cannot start the pikupiku-usd command {program!r} ({exc.strerror or exc}); set {PREFERENCE} to the installed command"
            ) from None
        self.started = time.monotonic()
        reader = threading.Thread(target=self._read, args=(self.process.stderr,), daemon=True)
        reader.start()
        self._readers.append(reader)

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line.rstrip("\n"))

    @property
    def seconds(self) -> float:
        return time.monotonic() - self.started

    def poll(self) -> int | None:
        """The exit status once the command has ended and its output is read, else None."""
        if self.process is None or self.process.poll() is None:
            return None
        for reader in self._readers:
            reader.join(timeout=5)
        return self.process.returncode

    def wait(self, interval: float = 0.05) -> int:
        """Wait for the command (a script's run of the operator: the same polling as the timer's)."""
        while (status := self.poll()) is None:
            time.sleep(interval)
        return status

    def check(self, status: int) -> list[str]:
        """The command's summary lines; :class:`CommandError` with its error line when it failed."""
        errors = [line[len(ERROR_PREFIX):] for line in self.lines if line.startswith(ERROR_PREFIX)]
        if status != 0:
            why = errors[-1] if errors else (self.lines[-1] if self.lines else "no message")
            raise CommandError(f"pikupiku-usd failed (exit status {status}): {why}")
        return [line for line in self.lines if line.strip()]

    def stop(self) -> None:
        """End the command if it still runs (terminate, then kill after a grace period)."""
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    def close(self) -> None:
        """Stop the command and remove the job's files."""
        self.stop()
        if self.process is not None and self.process.stderr is not None:
            for reader in self._readers:
                reader.join(timeout=5)
            self.process.stderr.close()
        shutil.rmtree(self.folder, ignore_errors=True)
        RUNNING.discard(self)


def stop_all() -> None:
    """Close every job not closed yet (unregistering the add-on)."""
    for job in list(RUNNING):
        job.close()
