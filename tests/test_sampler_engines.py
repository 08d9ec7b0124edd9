"""The sampler's two engines: the C extension and numba's kernels, each equal to the exhaustive twin.

``pip install`` builds the C extension (``pikupiku_usd/sampler/_ckernel.c``) and a run uses it;
numba's kernels are the fallback where it was not built, and ``PIKUPIKU_SAMPLER_ENGINE=numba``
chooses them. Both must give the brute force's frames bit for bit, and the C engine must
draw numpy's own numbers from the channel's generator. The other sampler tests run the
engine a run uses (the C one when it was built); these run both on the same cases.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pikupiku_usd.errors import SamplerError
from pikupiku_usd.sampler import _choice, _engine, _index
from pikupiku_usd.sampler import detail, detail_brute_force, detail_twins, detail_twins_brute_force

from test_sampler import _openface_curves, _structured, curves, modes, run_engines
from test_sampler_twins import _twin

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ckernel():
    """The built C extension; a test of it fails where it was not built (unless numba's engine was asked for)."""
    module = _engine._c_extension()
    if module is None:
        if os.environ.get(_engine.ENGINE_VARIABLE, "").strip().lower() == "numba":
            pytest.skip("PIKUPIKU_SAMPLER_ENGINE=numba: the C engine is not under test")
        pytest.fail("the C extension pikupiku_usd.sampler._ckernel was not built: `pip install -e .` with a C compiler")
    return module


@contextlib.contextmanager
def using(name):
    """Runs inside use engine ``name`` (the environment variable, as a user sets it)."""
    before = os.environ.get(_engine.ENGINE_VARIABLE)
    os.environ[_engine.ENGINE_VARIABLE] = name
    try:
        assert _engine.engine() == name
        yield
    finally:
        if before is None:
            del os.environ[_engine.ENGINE_VARIABLE]
        else:
            os.environ[_engine.ENGINE_VARIABLE] = before


def _curves(out):
    """A result's curves: one, or a twin pair's two."""
    return list(out) if isinstance(out, tuple) else [out]


def assert_all_equal(function, brute, *arguments, **kwargs):
    """``function`` under each engine gives ``brute``'s frames (or its error), and the same warnings."""
    for name in _engine.ENGINES:
        with using(name):
            fast, want, fast_warn, want_warn = run_engines((function, brute), *arguments, **kwargs)
        assert fast_warn == want_warn
        if isinstance(want, SamplerError):
            assert isinstance(fast, SamplerError) and str(fast) == str(want)
            continue
        assert len(_curves(fast)) == len(_curves(want))
        for got, expected in zip(_curves(fast), _curves(want)):
            assert got.dtype == np.float64
            np.testing.assert_array_equal(got, expected)


# ---------------------------------------------------------------------------
# The draws: numpy's numbers, numpy's state after


@pytest.mark.parametrize("high", [1, 2, 3, 5, 7, 16, 100, 2**31 - 1, 2**31 + 1, 2**32 - 1, 2**32, 2**32 + 1, 3 * 2**40 + 7, 2**62])
@pytest.mark.parametrize("bit_generator", ["PCG64", "MT19937", "Philox"])
def test_c_draws_are_numpy_s_integers_and_leave_the_same_state(ckernel, high, bit_generator):
    # Interleaved with numpy's own draws on the same generator, so the bit generator's
    # buffered half-word (next_uint32 of a 64-bit generator) is shared as numpy shares it.
    make = lambda: np.random.Generator(getattr(np.random, bit_generator)(12345))  # noqa: E731
    ours, theirs = make(), make()
    for round_ in range(4):
        got = ckernel.integers(ours, high, 25)
        want = np.array([theirs.integers(0, high) for _ in range(25)], dtype=np.int64)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_equal(ours.bit_generator.state, theirs.bit_generator.state)
        if round_ % 2:  # a numpy draw of 32 bits in between: the buffered half
            assert ours.integers(0, 7, dtype=np.uint32) == theirs.integers(0, 7, dtype=np.uint32)
    if high == 1:  # nothing drawn, as numpy draws nothing
        fresh = make()
        np.testing.assert_array_equal(ckernel.integers(fresh, 1, 10), np.zeros(10, np.int64))
        np.testing.assert_equal(fresh.bit_generator.state, make().bit_generator.state)


# ---------------------------------------------------------------------------
# Both engines == brute force


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    blocked=curves(min_size=1, max_size=60),
    references=st.lists(curves(min_size=0, max_size=80), min_size=1, max_size=3),
    window=st.integers(1, 8).map(lambda i: 2 * i + 1),
    alpha=st.sampled_from([0.0, 0.5, 0.9, 1.0]),
    k=st.sampled_from([1, 2, 5]),
    seed=st.integers(0, 2**32),
    mode=modes,
)
def test_both_engines_equal_brute_force(blocked, references, window, alpha, k, seed, mode):
    assert_all_equal(detail, detail_brute_force, blocked, references, window=window, alpha=alpha, k=k, seed=seed, **mode)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    blocked=curves(min_size=1, max_size=50),
    references=st.lists(curves(min_size=3, max_size=70), min_size=1, max_size=3),
    how_blocked=st.sampled_from(["same", "near", "apart", "unrelated"]),
    how_references=st.sampled_from(["same", "near", "apart"]),
    window=st.sampled_from([3, 5, 9]),
    guard=st.sampled_from([None, 0, 3]),
    band=st.sampled_from([None, 0.05, 0.5]),
    k=st.sampled_from([1, 3]),
    lively=st.sampled_from([None, 4, 3]),
    seed=st.integers(0, 2**32),
)
def test_both_engines_equal_brute_force_twins(blocked, references, how_blocked, how_references, window, guard, band, k, lively,
                                              seed):
    rng = np.random.default_rng(seed)
    other = _twin(rng, blocked, how_blocked)
    references_b = [_twin(rng, r, how_references) for r in references]
    assert_all_equal(detail_twins, detail_twins_brute_force, blocked, other, references, references_b, window=window,
                     guard=guard, band=band, k=k, lively=lively, seed=seed)


@settings(max_examples=24, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["walk", "holds", "rest"]),
    window=st.sampled_from([3, 9, 15]),
    k=st.sampled_from([1, 3]),
    mode=st.sampled_from([{"mode": "paper"}, {"mode": "lively"}, {"mode": "lively", "lively": 3},
                          {"mode": "lively", "guard": 40, "band": 0.05}, {"mode": "lively", "guard": 40, "band": 0.05, "lively": 3}]),
)
def test_both_engines_equal_brute_force_on_long_references(seed, kind, window, k, mode):
    # Thousands of patches: the coarse and fine blocks, the part sums band and the value band run.
    rng = np.random.default_rng(seed)
    references = [_structured(rng, int(n), kind) for n in rng.integers(300, 1500, 2)]
    blocked = _structured(rng, 120, kind)
    assert_all_equal(detail, detail_brute_force, blocked, references, window=window, k=k, seed=seed, **mode)
    if mode["mode"] == "lively":
        other = _twin(rng, blocked, "near")
        assert_all_equal(detail_twins, detail_twins_brute_force, blocked, other, references,
                         [_twin(rng, r, "near") for r in references], window=window, k=k, seed=seed,
                         **{key: value for key, value in mode.items() if key != "mode"})


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), copies=st.integers(2, 6), kind=st.sampled_from(["walk", "holds", "rest"]),
       mode=st.sampled_from([{"mode": "paper"}, {"mode": "lively"}, {"mode": "lively", "guard": 200},
                             {"mode": "lively", "guard": 40, "band": 0.05}]))
def test_both_engines_equal_brute_force_on_a_library_of_copies(seed, copies, kind, mode):
    # A library holding the same take several times: equal patches, each with earlier equals
    # the band skips it for, unless the guard or the band leaves those out. The blocked
    # curve is a stretch of the take a little off (the copies tie, at a distance > 0), or not.
    rng = np.random.default_rng(seed)
    take = _structured(rng, int(rng.integers(300, 800)), kind)
    references = [take] * copies + [_structured(rng, 200, kind)]
    start = int(rng.integers(0, take.size - 120))
    blocked = take[start : start + 120] + 0.013 if rng.random() < 0.7 else _structured(rng, 120, kind)
    assert_all_equal(detail, detail_brute_force, blocked, references, window=15, k=1, seed=seed, **mode)
    if mode["mode"] == "lively":
        assert_all_equal(detail_twins, detail_twins_brute_force, blocked, _twin(rng, blocked, "near"), references,
                         references, window=15, k=1, seed=seed,
                         **{key: value for key, value in mode.items() if key != "mode"})


@pytest.mark.refdata
@pytest.mark.parametrize(
    "mode", [{"mode": "paper"}, {"mode": "lively"}, {"mode": "lively", "k": 3, "seed": 7}, {"mode": "lively", "lively": 3, "k": 3, "seed": 2}]
)
def test_both_engines_equal_brute_force_on_real_openface(refdata, mode):
    files = sorted((refdata / "openface").glob("*.csv"))[:2]
    assert files, "no OpenFace CSV under PIKUPIKU_REFDATA/openface"
    references = [_openface_curves(path, "12") for path in files]
    blocked = np.repeat([0.0, 0.6, 0.2, 0.0], 40)
    assert_all_equal(detail, detail_brute_force, blocked, references, window=9, **mode)
    if mode["mode"] == "lively":
        others = [_openface_curves(path, "14") for path in files]
        assert_all_equal(detail_twins, detail_twins_brute_force, blocked, blocked * 0.9, references, others, window=9,
                         **{key: value for key, value in mode.items() if key != "mode"})


@settings(max_examples=80, deadline=None)
@given(length=st.integers(3, 400), window=st.integers(1, 10).map(lambda i: 2 * i + 1), seed=st.integers(0, 2**32 - 1),
       scale=st.sampled_from([1.0, 0.1, 1e-300]))
def test_the_index_s_kernels_agree(ckernel, length, window, seed, scale):
    # The index's loops on their own: both engines' arrays equal bit for bit.
    if window > length:
        window = length if length % 2 else length - 1
    rng = np.random.default_rng(seed)
    ref = rng.integers(-3, 4, (2, length)).astype(float) * scale + rng.choice([0.0, 1e-9]) * rng.random((2, length))
    n_starts = length - window + 1
    weights = rng.random(window)
    half = (window - 1) // 2
    np.testing.assert_array_equal(ckernel.part_sums(ref, n_starts, weights, half), _index.part_sums(ref, n_starts, weights, half))
    for span in (1, 3, 16):
        for got, want in zip(ckernel.block_envelopes(ref, n_starts, window, span), _index.block_envelopes(ref, n_starts, window, span)):
            np.testing.assert_array_equal(got, want)
    lo, hi = _index.block_envelopes(ref, n_starts, window, 2)
    for got, want in zip(ckernel.coarser_envelopes(lo, hi, 4), _index.coarser_envelopes(lo, hi, 4)):
        np.testing.assert_array_equal(got, want)
    among = np.flatnonzero(rng.random(length) < 0.7).astype(np.int64)
    if among.size:
        shift = max(1, int(among[-1]).bit_length())
        keys = ckernel.keys(ref[0], among, shift)
        np.testing.assert_array_equal(keys, _index._keys(ref[0], among, shift))
        keys.sort()
        outs = [(np.empty(among.size, np.int64), np.empty(among.size), np.empty(among.size)) for _ in range(2)]
        done = [f(keys, ref[0], ref[1], shift, *out, 8 * among.size) for f, out in zip((ckernel.unpack, _index._unpack), outs)]
        assert done[0] == done[1]
        for got, want in zip(*outs):
            np.testing.assert_array_equal(got, want)


# ---------------------------------------------------------------------------
# Which engine a run uses


def test_the_c_engine_is_used_when_built(ckernel, monkeypatch):
    monkeypatch.delenv(_engine.ENGINE_VARIABLE, raising=False)
    assert _engine.engine() == "c"
    assert _engine.kernels() is ckernel
    assert _engine.kernels_cached() is True  # nothing to compile: the CLI does not say it compiles
    monkeypatch.setenv(_engine.ENGINE_VARIABLE, "C")
    assert _engine.engine() == "c"
    monkeypatch.setenv(_engine.ENGINE_VARIABLE, "numba")
    assert _engine.engine() == "numba"
    assert _engine.kernels().paper is __import__("pikupiku_usd.sampler._kernel", fromlist=["_"]).paper


def test_numba_is_the_fallback_without_the_extension(monkeypatch):
    monkeypatch.setattr(_choice, "_extension", [None])  # as if the build found no compiler
    for asked in (None, "c"):
        if asked is None:
            monkeypatch.delenv(_engine.ENGINE_VARIABLE, raising=False)
        else:
            monkeypatch.setenv(_engine.ENGINE_VARIABLE, asked)
        assert _engine.engine() == "numba"
        blocked, references = np.repeat([0.0, 0.5, 0.1], 12), [np.sin(np.arange(90) / 4.0) ** 2]
        np.testing.assert_array_equal(detail(blocked, references, k=2, seed=3), detail_brute_force(blocked, references, k=2, seed=3))


def test_a_fresh_process_without_the_extension_runs_numba(tmp_path):
    # The import itself fails (a machine where the build had no compiler): numba's kernels run.
    code = (
        "import sys; sys.modules['pikupiku_usd.sampler._ckernel'] = None\n"
        "import numpy as np\n"
        "from pikupiku_usd.sampler import _engine, detail, detail_brute_force\n"
        "b, r = np.repeat([0.0, 0.5], 10), [np.cos(np.arange(60) / 3.0)]\n"
        "assert (detail(b, r) == detail_brute_force(b, r)).all()\n"
        "print(_engine.engine())\n"
    )
    assert _fresh_process(code) == "numba"


def test_a_bad_engine_name_is_a_one_line_error(monkeypatch):
    monkeypatch.setenv(_engine.ENGINE_VARIABLE, "rust")
    with pytest.raises(SamplerError, match=r"^PIKUPIKU_SAMPLER_ENGINE='rust': set it to 'c' or 'numba', or leave it unset$"):
        detail(np.zeros(40), [np.arange(60.0)])


def test_c_kernels_reject_arrays_they_would_write_but_cannot(ckernel):
    # Outputs are written in place: a read-only or mistyped one is an error, not a silent copy.
    values = np.arange(6.0)
    keys = np.sort(ckernel.keys(values, np.arange(6), 3))
    read_only = np.empty(6, np.int64)
    read_only.flags.writeable = False
    for order in (read_only, np.empty(6, np.int32)):
        with pytest.raises(TypeError, match="order must be a writable C-contiguous array"):
            ckernel.unpack(keys, values, values, 3, order, np.empty(6), np.empty(6), 48)
    order = np.empty(6, np.int64)
    assert ckernel.unpack(keys, values, values, 3, order, np.empty(6), np.empty(6), 48) is True
    np.testing.assert_array_equal(order, np.arange(6))


def test_the_c_engine_does_not_import_numba(ckernel):
    # numba's import (about 0.3 s a process) is start-up time the C engine does not need; numba's
    # engine, asked for in the same process, then gets its dispatchers in the kernel modules.
    code = (
        "import sys, os\n"
        "import numpy as np\n"
        "from pikupiku_usd.sampler import _engine, detail, detail_twins\n"
        "b, r = np.repeat([0.0, 0.5], 30), [np.cos(np.arange(120) / 3.0)]\n"
        "c = detail(b, r, k=3, seed=2), detail_twins(b, b * 0.9, r, r, k=3, seed=2), detail(b, r, mode='paper')\n"
        "assert _engine.engine() == 'c' and 'numba' not in sys.modules, sorted(m for m in sys.modules if 'numba' in m)\n"
        "os.environ[_engine.ENGINE_VARIABLE] = 'numba'\n"
        "n = detail(b, r, k=3, seed=2), detail_twins(b, b * 0.9, r, r, k=3, seed=2), detail(b, r, mode='paper')\n"
        "from pikupiku_usd.sampler import _kernel, _search\n"
        "assert type(_kernel.search).__name__ == type(_search.search).__name__ == 'CPUDispatcher'\n"
        "assert all((x == y).all() for x, y in zip([c[0], *c[1], c[2]], [n[0], *n[1], n[2]]))\n"
        "print('ok')\n"
    )
    assert _fresh_process(code) == "ok"


def _fresh_process(code: str) -> str:
    """What ``code`` prints, run in a fresh Python with no engine chosen by the environment."""
    env = {key: value for key, value in os.environ.items() if key != _engine.ENGINE_VARIABLE}
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()
