"""Shared test fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

#: Operands longer than this get a short failure message instead of pytest's own diff.
LONG_OPERAND = 4096


def first_difference(left, right) -> str:
    """Where two sequences first differ, in one line, with a little context either side."""
    first = next((i for i, (a, b) in enumerate(zip(left, right)) if a != b), min(len(left), len(right)))
    return (f"{len(left)} against {len(right)} items, first difference at {first}: "
            f"{left[max(0, first - 20):first + 20]!r} against {right[max(0, first - 20):first + 20]!r}")


def pytest_assertrepr_compare(op, left, right):
    """``a == b`` on long bytes or text fails with one line naming the first difference.

    pytest's own explanation of two long strings is a difflib diff, which for two files of a few
    hundred KB takes minutes to build (a failing run sat in one such test for a quarter of an hour).
    """
    if op == "==" and isinstance(left, (bytes, str)) and type(left) is type(right) \
            and max(len(left), len(right)) > LONG_OPERAND:
        return [f"long {type(left).__name__} differ: {first_difference(left, right)}"]
    return None


@pytest.fixture(scope="session")
def refdata() -> Path:
    """The folder of real public reference files, from PIKUPIKU_REFDATA; skips when unset."""
    folder = os.environ.get("PIKUPIKU_REFDATA")
    if not folder:
        pytest.skip("PIKUPIKU_REFDATA is not set (real reference files not available)")
    path = Path(folder)
    if not path.is_dir():
        pytest.fail(f"PIKUPIKU_REFDATA={folder} is not a folder")
    return path
