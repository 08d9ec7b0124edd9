"""Tests of pikupiku_usd.sampler: the contract of docs/algorithm.md, fast == brute force."""

from __future__ import annotations

import csv
import inspect
import math
import os
import subprocess
import sys
import textwrap
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pikupiku_usd import options
from pikupiku_usd.errors import PikupikuWarning, SamplerError
from pikupiku_usd.options import SamplerOptions
from pikupiku_usd.sampler import ChannelJob, detail, detail_brute_force, detail_many

# ---------------------------------------------------------------------------
# Strategies


@st.composite
def curves(draw, min_size=0, max_size=60):
    """Random curves of three kinds: continuous, quantised, and plateau-heavy (ties)."""
    size = draw(st.integers(min_size, max_size))
    kind = draw(st.sampled_from(["continuous", "quantised", "plateau"]))
    if kind == "continuous":
        values = draw(st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=size, max_size=size))
        return np.array(values, dtype=float)
    if kind == "quantised":
        # OpenFace writes two decimals and we divide by 5: steps of 0.002.
        steps = draw(st.lists(st.integers(0, 20), min_size=size, max_size=size))
        return np.array(steps, dtype=float) * 0.002
    levels = draw(st.lists(st.sampled_from([0.0, 0.0, 0.1, 0.25, 1.0]), min_size=1, max_size=6))
    runs = draw(st.lists(st.integers(1, 15), min_size=len(levels), max_size=len(levels)))
    return np.repeat(levels, runs)[:size] if sum(runs) >= size else np.resize(np.repeat(levels, runs), size)


windows = st.integers(1, 20).map(lambda i: 2 * i + 1)  # 3 .. 41, odd
alphas = st.one_of(st.sampled_from([0.0, 1.0, 0.5, 0.9]), st.floats(0.0, 1.0))
# 0.01 and 1e-200: the falloff of the left part underflows to 0 (all-zero finish weights).
sigmas = st.one_of(st.none(), st.floats(0.2, 12.0), st.sampled_from([0.01, 1e-200]))
guards = st.one_of(st.none(), st.sampled_from([0, 1, 2, 5]), st.integers(0, 80))
bands = st.one_of(st.none(), st.sampled_from([1e-9, 0.001, 0.05, 0.3]), st.floats(1e-6, 3.0))
ranges = st.sampled_from([None, "match", "reference"])
# Lively mode's versions: None (the default, 4), 4 and 3.
versions = st.sampled_from([None, 4, 3])
# Both modes, with every lively option (docs/algorithm.md, "Lively mode"; version 4's tenure).
modes = st.one_of(
    st.fixed_dictionaries({"mode": st.just("paper"), "range": ranges}),
    st.fixed_dictionaries({"mode": st.just("lively"), "guard": guards, "band": bands, "range": ranges, "lively": versions}),
)


def run_engines(engines, *arguments, **kwargs):
    """(fast, brute, fast warnings, brute warnings) of two engines; errors must match too."""
    results = []
    for function in engines:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                out = function(*arguments, **kwargs)
            except SamplerError as exc:
                out = exc
        results.append((out, [str(w.message) for w in caught]))
    (fast, fast_warn), (brute, brute_warn) = results
    return fast, brute, fast_warn, brute_warn


def run_both(blocked, references, **kwargs):
    """:func:`run_engines` of ``detail`` and ``detail_brute_force``."""
    return run_engines((detail, detail_brute_force), blocked, references, **kwargs)


def assert_same(fast, brute):
    if isinstance(brute, SamplerError):
        assert isinstance(fast, SamplerError) and str(fast) == str(brute)
    else:
        assert isinstance(fast, np.ndarray) and fast.dtype == np.float64
        np.testing.assert_array_equal(fast, brute)


# ---------------------------------------------------------------------------
# Fast path == brute force


@settings(max_examples=800, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    blocked=curves(min_size=1, max_size=70),
    references=st.lists(curves(min_size=0, max_size=90), min_size=1, max_size=4),
    window=windows,
    alpha=alphas,
    sigma=sigmas,
    mode=modes,
)
def test_fast_equals_brute_force_k1(blocked, references, window, alpha, sigma, mode):
    fast, brute, fast_warn, brute_warn = run_both(blocked, references, window=window, alpha=alpha, sigma=sigma, **mode)
    assert_same(fast, brute)
    assert fast_warn == brute_warn
    matched = (mode["range"] or options.RANGE_BY_MODE[mode["mode"]]) == "match"
    if isinstance(brute, np.ndarray) and blocked.size >= 3 and not matched:
        # Values are copied from the references, never made up.
        assert np.isin(brute, np.concatenate(references)).all()


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    blocked=curves(min_size=1, max_size=50),
    references=st.lists(curves(min_size=0, max_size=70), min_size=1, max_size=3),
    window=st.integers(1, 6).map(lambda i: 2 * i + 1),
    alpha=alphas,
    k=st.integers(2, 8),
    seed=st.integers(0, 2**32),
    mode=modes,
)
def test_fast_equals_brute_force_k_nearest(blocked, references, window, alpha, k, seed, mode):
    # In lively mode, few patches against k + guard make k_eff change from frame to frame.
    fast, brute, _, _ = run_both(blocked, references, window=window, alpha=alpha, k=k, seed=seed, **mode)
    assert_same(fast, brute)


def _structured(rng, size, kind):
    """A reference-like curve: random walk quantised like OpenFace / 5, long holds, or mostly rest."""
    if kind == "walk":
        return np.clip(np.round(np.cumsum(rng.normal(0.0, 0.01, size)), 3), 0.0, None)
    if kind == "holds":
        levels = rng.choice([0.0, 0.0, 0.1, 0.25, 1.0], size // 8 + 1)
        return np.resize(np.repeat(levels, rng.integers(1, 60, levels.size)), size)
    return np.where(rng.random(size) < 0.85, 0.0, rng.integers(0, 4, size) * 0.25)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["walk", "holds", "rest"]),
    layout=st.sampled_from(["long", "many tiny"]),
    window=st.sampled_from([3, 9, 15]),
    alpha=alphas,
    sigma=sigmas,
    k=st.sampled_from([1, 1, 3]),
    scale=st.sampled_from([1.0, 1e-305, 1e300]),
    mode=st.sampled_from(
        [{"mode": "paper"}, {"mode": "lively"}, {"mode": "lively", "lively": 3}, {"mode": "lively", "guard": 40, "band": 0.05},
         {"mode": "lively", "guard": 40, "band": 0.05, "lively": 3}, {"mode": "lively", "guard": 0, "band": 0.01}]
    ),
)
def test_fast_equals_brute_force_on_long_and_many_tiny_references(seed, kind, layout, window, alpha, sigma, k, scale, mode):
    # Longer than the other property tests draw: thousands of patches, so the coarse
    # and fine blocks and the value band run as on real data; or dozens of references
    # of about one window each (a patch or none apiece). Added in review.
    rng = np.random.default_rng(seed)
    if layout == "long":
        lengths = rng.integers(257, 1600, rng.integers(1, 4))
    else:
        lengths = np.r_[rng.integers(window - 1, window + 3, 40), rng.integers(window, 600)]
    references = [_structured(rng, int(n), kind) * scale for n in lengths]
    pool = np.concatenate(references)
    blocked = rng.choice(pool, int(rng.integers(window, 120))) if rng.random() < 0.5 else _structured(rng, 100, kind) * scale
    if "band" in mode:
        mode = {**mode, "band": mode["band"] * scale}
    fast, brute, _, _ = run_both(blocked, references, window=window, alpha=alpha, sigma=sigma, k=k, seed=seed, **mode)
    assert_same(fast, brute)


@settings(max_examples=80, deadline=None)
@given(
    length=st.integers(1, 14),
    window=st.sampled_from([15, 21]),
    references=st.lists(curves(min_size=3, max_size=40), min_size=1, max_size=3),
    mode=modes,
    k=st.sampled_from([1, 3]),
)
def test_short_curves_fast_equals_brute_force(length, window, references, mode, k):
    blocked = np.linspace(0.0, 1.0, length)
    fast, brute, fast_warn, brute_warn = run_both(blocked, references, window=window, k=k, seed=1, channel="jawOpen", **mode)
    assert_same(fast, brute)
    assert fast_warn == brute_warn
    if not isinstance(brute, SamplerError):
        assert len(fast_warn) == 1 and "'jawOpen'" in fast_warn[0]


def _openface_curves(path, au):
    """One AU intensity curve of an OpenFace CSV, / 5, linearly resampled to 30 fps."""
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    header = [name.strip() for name in rows[0]]
    body = [row for row in rows[1:] if len(row) == len(header)]
    times = np.array([float(row[header.index("timestamp")]) for row in body])
    values = np.array([float(row[header.index(f"AU{au}_r")]) for row in body]) / 5.0
    grid = np.arange(times[0], times[-1], 1 / 30)
    return np.interp(grid, times, values)


@pytest.mark.refdata
@pytest.mark.parametrize("au", ["12", "45", "04"])
def test_real_openface_data_with_ties(refdata, au):
    folder = refdata / "openface"
    # Long still stretches and all-zero rows (success == 0) make many exact ties.
    references = [
        _openface_curves(folder / name, au)
        for name in ("ofunity_SMYLE_AD_GGLM_GG_1_test.csv", "rldd_trial_truth_025.csv", "emoinfer_default.csv")
    ]
    rng = np.random.default_rng(int(au))
    keys = np.sort(rng.choice(np.arange(1, 399), 10, replace=False))
    blocked = np.interp(np.arange(400), np.r_[0, keys, 399], np.round(rng.uniform(0, 0.6, keys.size + 2), 2))
    blocked[150:200] = 0.0  # a hold at rest, matching the zero stretches exactly
    for mode in ({"mode": "paper"}, {"mode": "lively"}, {"mode": "lively", "lively": 3}):
        for kwargs in ({}, {"window": 9, "alpha": 0.5}, {"k": 3, "seed": 5}):
            np.testing.assert_array_equal(
                detail(blocked, references, **kwargs, **mode), detail_brute_force(blocked, references, **kwargs, **mode)
            )


# ---------------------------------------------------------------------------
# The contract, checked by hand


@pytest.mark.parametrize("function", [detail, detail_brute_force])
def test_tiny_case_by_hand(function):
    # N = 3, h = 1, g = [g0, 1, g0], alpha = 0.5. Patches [0,0,1], [0,1,2], [1,2,3].
    # Start (right part, W = [., 0, 1]): [0,0,1] is exact        -> s[0:2] = [0, 0].
    # t = 2 (W = [0, 1, 1]): 0.5, 0.5*g0, 0.5 + 1.5*g0            -> s[2] = 1.
    # Finish (left part, W = [1, ., .]): g0, g0, 0                -> s[3] = P[1] = 2.
    out = function([0.0, 0.0, 1.0, 1.0], [[0.0, 0.0, 1.0, 2.0, 3.0]], window=3, alpha=0.5, mode="paper")
    np.testing.assert_array_equal(out, [0.0, 0.0, 1.0, 2.0])


@pytest.mark.parametrize("function", [detail, detail_brute_force])
def test_ties_go_to_the_lowest_reference_and_position(function):
    # The start step weighs only the right part, so tied patches can differ in
    # what is copied from their left part: the first in (r, p) order must win.
    assert function([1.0, 1.0, 1.0], [[9.0, 1.0, 1.0], [8.0, 1.0, 1.0]], window=3, mode="paper")[0] == 9.0
    assert function([1.0, 1.0, 1.0], [[8.0, 1.0, 1.0], [9.0, 1.0, 1.0]], window=3, mode="paper")[0] == 8.0
    # Within one reference: patches p = 0 ([7,1,1]) and p = 3 ([6,1,1]) tie.
    assert function([1.0, 1.0, 1.0], [[7.0, 1.0, 1.0, 6.0, 1.0, 1.0]], window=3, mode="paper")[0] == 7.0


@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("alpha", [0.5, 1.0])
def test_left_falloff_underflowing_to_zero(alpha, k):
    # Found in review (a segmentation fault): for sigma < ~0.026 the falloff of the
    # left part is exactly 0, so the finish (and, with alpha = 1, the scan) has no
    # non-zero weight and the compiled search read an empty array. Every distance is
    # 0 then, so the first patch wins.
    rng = np.random.default_rng(9)
    references = [rng.random(400), rng.random(300)]
    blocked = rng.random(60)
    fast = detail(blocked, references, sigma=0.01, alpha=alpha, k=k, seed=2, mode="paper")
    np.testing.assert_array_equal(fast, detail_brute_force(blocked, references, sigma=0.01, alpha=alpha, k=k, seed=2, mode="paper"))
    if k == 1:
        np.testing.assert_array_equal(fast[-7:], references[0][7:14])  # finish: P[h .. 2h-1] of patch 0
        if alpha == 1.0:
            np.testing.assert_array_equal(fast[8:-7], references[0][7])  # scan: the centre of patch 0


_BOUNDS_SCRIPT = """
import warnings
import numpy as np
from pikupiku_usd.sampler import detail, detail_brute_force
warnings.simplefilter("ignore")
rng = np.random.default_rng(0)
cases = 0
for window in (3, 9, 15):
    tiny = [np.round(rng.random(n), 1) for n in rng.integers(window - 1, window + 2, 30)] + [np.zeros(300)]
    for references in ([rng.random(700)], tiny):
        for sigma in (None, 0.01):
            for alpha in (0.0, 0.5, 1.0):
                for k in (1, 3):
                    for length in (window - 1, window, 60):
                        blocked = rng.random(length)
                        for lively in ({"mode": "paper"}, {"mode": "lively"}, {"mode": "lively", "band": 0.05, "guard": 40}):
                            options = dict(window=window, sigma=sigma, alpha=alpha, k=k, seed=1, **lively)
                            fast = detail(blocked, references, **options)
                            assert np.array_equal(fast, detail_brute_force(blocked, references, **options)), options
                            cases += 1
print(cases)
"""


@pytest.mark.slow
def test_kernel_stays_in_bounds(tmp_path):
    # Added in review: the kernel is compiled without bounds checks, so an index out
    # of range (as with sigma < ~0.026 before 7ccbb19) is a crash or garbage, not an
    # error. Recompiled with NUMBA_BOUNDSCHECK (in a fresh cache), every index is checked.
    repo = Path(__file__).resolve().parents[1]
    env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(repo))
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(_BOUNDS_SCRIPT)], env=env, cwd=repo, capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip() == str(3 * 2 * 2 * 3 * 2 * 3 * 3)


@pytest.mark.parametrize("function", [detail, detail_brute_force])
def test_sigma_so_small_that_its_square_underflows(function):
    # Found in review: 2 sigma^2 == 0 made the centre of the falloff 0/0 = nan (and a
    # RuntimeWarning). Every sigma below ~0.026 gives the same falloff: 1 at the
    # centre, 0 elsewhere.
    rng = np.random.default_rng(10)
    references = [rng.random(200)]
    blocked = rng.random(40)
    np.testing.assert_array_equal(
        function(blocked, references, sigma=1e-200, mode="paper"), function(blocked, references, sigma=0.01, mode="paper")
    )


def test_subnormal_distances():
    # Found by hypothesis: below the normal range rounding errors are absolute, so
    # the pruning margins must not be purely relative.
    references = [np.r_[np.zeros(15), 5e-324, 1.0, 0.0]]
    for alpha in (0.0, 0.5):
        np.testing.assert_array_equal(
            detail([0.0, 0.0, 1.0], references, window=3, alpha=alpha, mode="paper"),
            detail_brute_force([0.0, 0.0, 1.0], references, window=3, alpha=alpha, mode="paper"),
        )


@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.9])
def test_reference_equal_to_blocked_reproduces_it(alpha):
    values = np.random.default_rng(3).random(121)  # no two windows alike
    blocked = values[:120]
    # The finish window runs one frame past the end (its right part is unused), so
    # the patch that continues the curve needs the reference one frame longer.
    np.testing.assert_array_equal(detail(blocked, [values], alpha=alpha, mode="paper"), blocked)
    np.testing.assert_array_equal(detail(blocked, [values[:-1]], alpha=alpha, mode="paper")[:-7], blocked[:-7])


def test_alpha_one_copies_a_contiguous_stretch():
    # With alpha = 1 only the synthesized past counts in the scan, so the successor
    # of the previous patch (distance 0) is always chosen and the finish continues it.
    reference = np.random.default_rng(4).random(300)
    blocked = np.full(60, 5.0)
    blocked[7:15] = reference[7:15]  # the start (right part of frames 0..14) matches p = 0 exactly
    np.testing.assert_array_equal(detail(blocked, [reference], alpha=1.0, mode="paper"), reference[:60])


def _find(stretch, references):
    """(r, p) of the first place where ``stretch`` occurs in a reference, or None."""
    for r, ref in enumerate(references):
        for p in range(ref.size - stretch.size + 1):
            if np.array_equal(ref[p : p + stretch.size], stretch):
                return r, p
    return None


@pytest.mark.parametrize("seed", range(5))
def test_start_and_finish_copy_whole_runs_of_a_patch(seed):
    rng = np.random.default_rng(seed)
    references = [rng.random(n) for n in (40, 25, 60)]
    blocked = rng.random(50)
    window, h = 9, 4
    out = detail(blocked, references, window=window, mode="paper")
    start = _find(out[: h + 1], references)  # s[0..h] = P[0..h] of one patch
    finish = _find(out[-h:], references)  # s[f..T-1] = P[h..2h-1] of one patch
    assert start is not None and start[1] <= references[start[0]].size - window
    assert finish is not None and h <= finish[1] <= references[finish[0]].size - window + h


def test_short_curve_uses_the_largest_odd_window_that_fits():
    references = [np.random.default_rng(5).random(80)]
    blocked = np.linspace(0.0, 1.0, 10)
    with pytest.warns(PikupikuWarning, match=r"channel 'browInnerUp'.*10 frames.*window=9"):
        out = detail(blocked, references, window=15, channel="browInnerUp", mode="paper")
    # sigma=None follows the window actually used.
    np.testing.assert_array_equal(out, detail(blocked, references, window=9, sigma=9 / 6.4, mode="paper"))


@pytest.mark.parametrize("length", [1, 2])
def test_too_short_curve_is_returned_unchanged(length):
    blocked = np.arange(length, dtype=float)
    with pytest.warns(PikupikuWarning, match=r"channel 'eyeBlink_L'.*returned unchanged"):
        out = detail(blocked, [np.zeros(20)], channel="eyeBlink_L")
    np.testing.assert_array_equal(out, blocked)
    assert out is not blocked


def test_k_nearest_is_seeded_and_deterministic():
    rng = np.random.default_rng(6)
    references = [rng.random(200), rng.random(150)]
    blocked = rng.random(100)
    first = detail(blocked, references, k=4, seed=11, mode="paper")
    np.testing.assert_array_equal(first, detail(blocked, references, k=4, seed=11, mode="paper"))
    assert not np.array_equal(first, detail(blocked, references, k=4, seed=12, mode="paper"))
    assert not np.array_equal(first, detail(blocked, references, mode="paper"))
    # seed is unused with k == 1
    np.testing.assert_array_equal(detail(blocked, references, seed=1, mode="paper"), detail(blocked, references, seed=2, mode="paper"))


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("function", [detail, detail_brute_force])
def test_k_nearest_rule_by_hand(function, seed):
    # N = 3, T = 3: a start and a finish, one draw each from default_rng(seed).
    # Patches p0..p3 = [0,1,2], [1,2,3], [2,3,4], [3,4,5].
    # Start (weights [0, 1, g0] against [., 2.2, 3.2]): p1, p2 are the 2 nearest.
    # Finish (weights [g0, 0, 0] against s[1]): if s[1] = 2, p2 then p1 (p1 and p3
    # tie, the lower index first); if s[1] = 3, p3 then p2.
    rng = np.random.default_rng(seed)
    first, second = rng.integers(2), rng.integers(2)
    start = [[1.0, 2.0], [2.0, 3.0]][first]
    finish = [[3.0, 2.0], [4.0, 3.0]][first][second]
    out = function([9.0, 2.2, 3.2], [[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]], window=3, k=2, seed=seed, mode="paper")
    np.testing.assert_array_equal(out, start + [finish])


def test_k_larger_than_the_number_of_patches():
    references = [np.array([0.0, 0.1, 0.2, 0.3])]  # two patches of 3
    blocked = np.array([0.0, 0.2, 0.1, 0.3, 0.0])
    out = detail(blocked, references, window=3, k=10, seed=0, mode="paper")
    np.testing.assert_array_equal(out, detail_brute_force(blocked, references, window=3, k=10, seed=0, mode="paper"))
    # A huge k is fine too: it means "any of the patches".
    np.testing.assert_array_equal(out, detail(blocked, references, window=3, k=10**12, seed=0, mode="paper"))
    assert np.isin(out, references[0]).all()


def test_input_is_not_modified_and_lists_are_accepted():
    blocked = [0.0, 0.5, 0.25, 0.75, 0.5, 0.0, 0.1]
    reference = np.array([0.0, 0.2, 0.4, 0.6, 0.4, 0.2, 0.0, 0.1])
    kept = reference.copy()
    out = detail(blocked, (reference,), window=3, mode="paper")
    assert isinstance(out, np.ndarray) and out.shape == (7,) and out.dtype == np.float64
    np.testing.assert_array_equal(reference, kept)


def test_defaults_come_from_options():
    for function in (detail, detail_brute_force):
        parameters = inspect.signature(function).parameters
        assert parameters["window"].default == options.DEFAULTS['window']
        assert parameters["alpha"].default == options.DEFAULTS['alpha']
        assert parameters["sigma"].default == options.DEFAULTS['sigma']
        assert parameters["k"].default == options.DEFAULTS['k']
        for name in ("mode", "guard", "range", "band"):
            assert parameters[name].default == options.DEFAULTS[name]
    assert options.DEFAULTS["mode"] == "lively" and options.DEFAULTS["guard"] is None and options.DEFAULTS["band"] is None


# ---------------------------------------------------------------------------
# Errors

GOOD = np.linspace(0.0, 1.0, 30)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"window": 4}, r"window=4; expected an odd integer >= 3"),
        ({"window": 1}, r"window=1; expected an odd integer >= 3"),
        ({"window": -3}, r"window=-3"),
        ({"window": 15.0}, r"window=15.0; expected an odd integer"),
        ({"window": True}, r"window=True"),
        ({"alpha": -0.1}, r"alpha=-0.1; expected a number in \[0, 1\]"),
        ({"alpha": 1.5}, r"alpha=1.5; expected a number in \[0, 1\]"),
        ({"alpha": math.nan}, r"alpha=nan"),
        ({"sigma": 0.0}, r"sigma=0.0; expected a finite number > 0"),
        ({"sigma": math.inf}, r"sigma=inf"),
        ({"sigma": 10**400}, r"sigma=10{400}; expected a finite number > 0"),  # found in review: OverflowError
        ({"k": 0}, r"k=0; expected an integer >= 1"),
        ({"k": 2.5}, r"k=2.5; expected an integer >= 1"),
        ({"seed": -1}, r"seed=-1 is not a valid seed"),
        # Found in review: a Generator was accepted and shared (consumed) across calls and threads.
        ({"seed": np.random.default_rng(0)}, r"seed=Generator\(PCG64\).*is not a valid seed"),
        ({"seed": 2.0}, r"seed=2.0 is not a valid seed"),
        ({"mode": "Lively"}, r"mode='Lively'; expected one of lively, paper"),
        ({"mode": None}, r"mode=None; expected one of lively, paper"),
        ({"mode": "paper", "guard": 3}, r"guard=3 given with mode='paper'; guard, band, lively belong to lively mode"),
        ({"mode": "paper", "lively": 3}, r"lively=3 given with mode='paper'"),
        ({"mode": "lively", "lively": 2}, r"lively=2; expected one of 3, 4 \(3: version 3's output exactly\)"),
        ({"mode": "lively", "lively": 4.0}, r"lively=4.0; expected one of 3, 4"),
        ({"mode": "lively", "lively": True}, r"lively=True; expected one of 3, 4"),
        ({"mode": "paper", "band": 0.1}, r"band=0.1 given with mode='paper'"),
        ({"mode": "paper", "guard": 0, "band": 0.1}, r"guard=0, band=0.1 given with mode='paper'"),
        ({"mode": "lively", "guard": -1}, r"guard=-1; expected an integer >= 0 \(frames; 0 turns it off\)"),
        ({"mode": "lively", "guard": 2.0}, r"guard=2.0; expected an integer >= 0"),
        ({"mode": "lively", "guard": True}, r"guard=True; expected an integer >= 0"),
        ({"mode": "lively", "band": 0}, r"band=0; expected a finite number > 0"),
        ({"mode": "lively", "band": -0.5}, r"band=-0.5; expected a finite number > 0"),
        ({"mode": "lively", "band": math.inf}, r"band=inf; expected a finite number > 0"),
        ({"mode": "lively", "band": math.nan}, r"band=nan; expected a finite number > 0"),
        ({"mode": "lively", "band": "0.1"}, r"band='0.1'; expected a finite number > 0"),
        ({"range": "matched"}, r"range='matched'; expected None or one of match, reference"),
        ({"range": 1}, r"range=1; expected None or one of match, reference"),
    ],
)
@pytest.mark.parametrize("function", [detail, detail_brute_force])
def test_bad_options(function, kwargs, match):
    with pytest.raises(SamplerError, match=r"channel 'AU12'.*" + match):
        function(GOOD, [GOOD], channel="AU12", **kwargs)


@pytest.mark.parametrize(
    ("blocked", "references", "match"),
    [
        ([], [GOOD], r"blocked is empty"),
        ([0.0, math.nan, 1.0], [GOOD], r"blocked has a non-finite value \(nan\) at index 1"),
        (GOOD, [GOOD, np.r_[0.0, 1.0, 2.0, math.inf]], r"references\[1\] has a non-finite value \(inf\) at index 3"),
        (GOOD, [], r"references is empty"),
        (GOOD, 5, r"references is a int; expected a sequence of 1-D curves"),
        (GOOD, "abc", r"references is a str"),
        (GOOD, GOOD, r"references\[0\] has shape \(\); expected a 1-D curve"),
        (GOOD, [np.zeros((4, 20))], r"references\[0\] has shape \(4, 20\)"),
        (np.zeros((30, 2)), [GOOD], r"blocked has shape \(30, 2\)"),
        (["a", "b", "c"], [GOOD], r"blocked is not an array of numbers"),
        ([0.0, 10**400, 1.0], [GOOD], r"blocked is not an array of numbers \(int too large"),  # found in review
        (GOOD, [np.zeros(14), np.zeros(3), []], r"no reference is long enough.*window=15.*lengths: 14, 3, 0"),
        # Found in review: distances overflowed to inf and the fast path chose other patches.
        (np.full(30, 1e308), [np.full(20, -1e308)], r"values range from -1e\+308 to 1e\+308, too wide for finite"),
    ],
)
@pytest.mark.parametrize("function", [detail, detail_brute_force])
def test_bad_curves(function, blocked, references, match):
    with pytest.raises(SamplerError, match=r"channel 'mouthSmile_L'.*" + match):
        function(blocked, references, channel="mouthSmile_L")


def test_error_without_channel_is_still_one_line():
    with pytest.raises(SamplerError) as info:
        detail(GOOD, [GOOD], window=2)
    assert str(info.value).startswith("sampler: window=2") and "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


def test_short_curve_still_needs_a_reference_for_the_smaller_window():
    with pytest.raises(SamplerError, match=r"window=5 frames \(reference lengths: 4\)"):
        detail(np.zeros(6), [np.zeros(4)], window=15, channel="c")


# ---------------------------------------------------------------------------
# detail_many


def _jobs():
    rng = np.random.default_rng(8)
    return [
        ChannelJob("jawOpen", rng.random(200), (rng.random(300), rng.random(90)), SamplerOptions()),
        ChannelJob("eyeBlink_L", rng.random(120), (rng.random(250),), SamplerOptions(window=7, alpha=0.5, k=3, seed=4)),
        ChannelJob("browInnerUp", rng.random(9), (rng.random(100),), SamplerOptions(window=15)),  # short: warns
        ChannelJob("mouthSmile_R", np.round(rng.random(150), 1), (np.round(rng.random(200), 1),), SamplerOptions(sigma=1.0)),
        ChannelJob("cheekPuff", rng.random(2), (rng.random(50),), SamplerOptions()),  # too short: unchanged
    ]


@pytest.mark.parametrize("workers", [None, 1, 2, 3])
def test_detail_many_equals_detail_and_reports_progress(workers):
    jobs = _jobs()
    calls = []
    caller = threading.get_ident()
    with pytest.warns(PikupikuWarning) as caught:
        results = detail_many(jobs, workers=workers, progress=lambda done, total: calls.append((done, total, threading.get_ident())))
    messages = [str(w.message) for w in caught]
    assert len(messages) == 2
    assert "'browInnerUp'" in messages[0] and "window=9" in messages[0]
    assert "'cheekPuff'" in messages[1] and "unchanged" in messages[1]
    assert calls == [(i, len(jobs), caller) for i in range(1, len(jobs) + 1)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)
        for job, result in zip(jobs, results):
            np.testing.assert_array_equal(result, detail(job.blocked, job.references, **job.options.as_kwargs()))
            np.testing.assert_array_equal(
                result, detail_brute_force(job.blocked, job.references, **job.options.as_kwargs())
            )


def test_detail_many_checks_every_job_before_running_any():
    jobs = _jobs()[:2] + [ChannelJob("AU45", np.zeros(30), (np.zeros(5),), SamplerOptions())]
    calls = []
    with pytest.raises(SamplerError, match=r"channel 'AU45'.*no reference is long enough.*lengths: 5"):
        detail_many(jobs, progress=lambda done, total: calls.append(done))
    assert calls == []


def test_detail_many_bad_arguments():
    assert detail_many([]) == []
    with pytest.raises(SamplerError, match=r"workers=0; expected an integer >= 1"):
        detail_many(_jobs()[:1], workers=0)
    with pytest.raises(SamplerError, match=r"jobs\[0\] is a tuple; expected a ChannelJob"):
        detail_many([("a", GOOD, (GOOD,))])
    with pytest.raises(SamplerError, match=r"channel 'x'\): options is a dict; expected a SamplerOptions"):
        detail_many([ChannelJob("x", GOOD, (GOOD,), {"window": 3})])
    with pytest.raises(SamplerError, match=r"channel 'x'.*window=4"):
        detail_many([ChannelJob("x", GOOD, (GOOD,), SamplerOptions(window=4))])
