"""Running a script of ``tests/blender/`` in the Python named by ``PIKUPIKU_BLENDER_PYTHON`` (PyPI's bpy)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = Path(__file__).resolve().parent / "blender"


def blender_python() -> Path:
    """The Python with ``bpy``; skips the test when ``PIKUPIKU_BLENDER_PYTHON`` is unset or not a program."""
    value = os.environ.get("PIKUPIKU_BLENDER_PYTHON")
    if not value:
        pytest.skip("PIKUPIKU_BLENDER_PYTHON is not set (.ci/run sets it to a Python 3.13 venv with PyPI's bpy)")
    path = Path(value)
    if not (path.is_file() and os.access(path, os.X_OK)):
        pytest.skip(f"PIKUPIKU_BLENDER_PYTHON={value} is not an executable Python")
    return path


def run_blender(script: str, *args: str | Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run ``tests/blender/SCRIPT ARGS...``; the test fails with its output when it fails."""
    completed = subprocess.run(
        [str(blender_python()), str(SCRIPTS / script), *map(str, args)],
        capture_output=True, text=True, timeout=600, cwd=ROOT, env=env,
    )
    assert completed.returncode == 0, f"{script} failed:\n{completed.stdout[-3000:]}\n{completed.stderr[-3000:]}"
    return completed
