"""The suite's own failure messages stay cheap: long bytes or text compared with ``==`` fail in one line."""

from __future__ import annotations

from pathlib import Path

import pytest

CONFTEST = Path(__file__).with_name("conftest.py")


@pytest.mark.parametrize("kind", ["bytes", "str"])
def test_two_long_files_that_differ_fail_with_one_line_naming_the_first_difference(pytester, kind):
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makepyfile(f"""
        def test_files():
            a = {kind}(20_000 * ("x" if {kind!r} == "str" else b"x"))
            b = a[:12_345] + ("y" if {kind!r} == "str" else b"y") + a[12_346:]
            assert a == b
        """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(failed=1)
    output = result.stdout.str()
    assert f"long {kind} differ: 20000 against 20000 items, first difference at 12345" in output
    assert "Full diff" not in output and "Use -v to get" not in output  # pytest's own diff was not built


def test_short_operands_keep_pytests_own_message(pytester):
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makepyfile("""
        def test_short():
            assert b"abc" == b"abd"
        """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(failed=1)
    assert "long bytes differ" not in result.stdout.str() and "At index 2 diff" in result.stdout.str()
