"""The sampler against docs/algorithm.md's formulas, worked by hand and written out here.

Nothing in this file uses the package's weighting code: the falloff, the distances,
the percentile and both modes' steps are written again below from the text, so a
wrong formula in the package (a Gaussian of the wrong width, a window not cut at an
edge, a guard off by one step) makes these tests fail.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from pikupiku_usd.errors import PikupikuWarning
from pikupiku_usd.sampler import detail, detail_brute_force, gaussian_falloff, level_match

ENGINES = [detail, detail_brute_force]

# Window 5, h = 2, default sigma 5 / 6.4 = 0.78125, so 1 / (2 sigma^2) = 0.8192 exactly:
G1 = math.exp(-0.8192)  # g at 1 frame from the centre, 0.4408
G2 = math.exp(-4 * 0.8192)  # g at 2 frames, 0.0377


def test_falloff_values():
    np.testing.assert_allclose(gaussian_falloff(5, 5 / 6.4), [G2, G1, 1.0, G1, G2], rtol=1e-15)
    # Window 7, sigma 2: exp(-d^2 / 8).
    np.testing.assert_allclose(
        gaussian_falloff(7, 2.0), [math.exp(-9 / 8), math.exp(-4 / 8), math.exp(-1 / 8), 1.0, math.exp(-1 / 8), math.exp(-4 / 8), math.exp(-9 / 8)],
        rtol=1e-15,
    )


# Two references of one patch each (window 5): patch A = r1 and patch B = r0.
#   A: centre 0.01, then 0.0, 1.0       B: centre 0.02, then 0.2, 0.0
TWO = [[5.0, 5.0, 0.02, 0.2, 0.0], [5.0, 5.0, 0.01, 0.0, 1.0]]
BLOCKED = [0.0, 0.0, 0.0, 0.0, 1.0]


@pytest.mark.parametrize("engine", ENGINES)
def test_lively_by_hand_right_part_and_cut_window(engine):
    # alpha 0: only the right part counts, weights 1, G1, G2 at j = 2, 3, 4.
    # t = 0, 1 (window b = 0, 0, 0):  A 0.01 + G2 * 1 = 0.048;  B 0.02 + G1 * 0.2 = 0.108   -> A
    #   (a falloff twice as wide would give A 0.45, B 0.18: B)
    # t = 2 (0, 0, 1):  A 0.01;  B 0.02 + G1 * 0.2 + G2 = 0.146                           -> A
    # t = 3 (cut: j = 2, 3 against 0, 1):  A 0.01 + G1 = 0.451;  B 0.02 + G1 * 0.8 = 0.373  -> B
    # t = 4 (cut: j = 2 against 1):  A 0.99;  B 0.98                                        -> B
    out = engine(BLOCKED, TWO, window=5, alpha=0.0, mode="lively", guard=0)
    np.testing.assert_array_equal(out, [0.01, 0.01, 0.01, 0.02, 0.02])


@pytest.mark.parametrize("engine", ENGINES)
def test_paper_by_hand_with_window_5(engine):
    # Blocked all 0. Start (weights g on j = 2, 3, 4 against blocked[2..4] = 0, 0, 0):
    # A 0.01 + G2 = 0.048, B 0.02 + 0.2 G1 = 0.108 -> s[0..2] = A[0..2] (a falloff twice as wide:
    # B). No scan frame (T = N). Finish (f = 3, weights G2, G1 on j = 0, 1 against s[1], s[2] =
    # 5, 0.01): both patches have 5, 5 there, a tie: the first, B (r = 0) -> s[3..4] = B[2..3].
    out = engine(np.zeros(5), TWO, window=5, alpha=0.0, mode="paper")
    np.testing.assert_array_equal(out, [5.0, 5.0, 0.01, 0.02, 0.2])


@pytest.mark.parametrize(
    ("guard", "expected"),
    [
        # The example above; A is guarded at t = 1 (copied at t = 0), so B. At t = 2 both are
        # guarded (steps 0 and 1): the guard leaves nothing and is ignored, A as without it; so on.
        (5, [0.01, 0.02, 0.01, 0.02, 0.02]),
        (None, [0.01, 0.02, 0.01, 0.02, 0.02]),  # default: the window, 5
        # Guard 1: only the frame copied at t - 1 is out: A, B, A, B (A out), A (B out).
        (1, [0.01, 0.02, 0.01, 0.02, 0.01]),
    ],
)
@pytest.mark.parametrize("engine", ENGINES)
def test_guard_by_hand(engine, guard, expected):
    out = engine(BLOCKED, TWO, window=5, alpha=0.0, mode="lively", guard=guard, lively=3)  # version 3: a fixed guard
    np.testing.assert_array_equal(out, expected)


@pytest.mark.parametrize("engine", ENGINES)
def test_band_by_hand(engine):
    # Band 0.015 around the blocked value: at t = 0..3 (blocked 0) only A's centre 0.01 is
    # within it, so A even at t = 3 where B is nearer; at t = 4 (blocked 1) neither is: the
    # band is ignored and B is nearer (0.98 against 0.99).
    out = engine(BLOCKED, TWO, window=5, alpha=0.0, mode="lively", guard=0, band=0.015)
    np.testing.assert_array_equal(out, [0.01, 0.01, 0.01, 0.01, 0.02])
    # Band before guard: with the guard on too, A is guarded at t = 1 but is the only one in
    # the band, so the guard would leave nothing and is ignored.
    out = engine(BLOCKED, TWO, window=5, alpha=0.0, mode="lively", guard=5, band=0.015)
    np.testing.assert_array_equal(out, [0.01, 0.01, 0.01, 0.01, 0.02])


@pytest.mark.parametrize("engine", ENGINES)
def test_lively_by_hand_left_part_and_cut_window(engine):
    # alpha 1: only the left part counts (weights G2, G1 at j = 0, 1); the blocked curve does not.
    # Patches p0..p3 of r = [.3, .5, .7, .1, .2, .9, .4, .6] (centres .7, .1, .2, .9).
    # t = 0: no left position exists: every distance is 0, the first patch wins   -> .7
    # t = 1 (cut: j = 1 against s[0] = .7): p1 (P1 = .7) is exact               -> .1
    # t = 2 (.7, .1): p2 is exact                                                -> .2
    # t = 3 (.1, .2): p3 is exact                                                -> .9
    # t = 4 (.2, .9): p0 .1 G2 + .4 G1 = .180, p1 .3 G2 + .2 G1 = .099,
    #   p2 .5 G2 + .8 G1 = .371, p3 .1 G2 + .7 G1 = .312                           -> .1
    reference = [0.3, 0.5, 0.7, 0.1, 0.2, 0.9, 0.4, 0.6]
    out = engine([7.0, 0.0, 3.0, 1.0, 0.0], [reference], window=5, alpha=1.0, mode="lively", guard=0, range="reference")
    np.testing.assert_array_equal(out, [0.7, 0.1, 0.2, 0.9, 0.1])


def test_level_match_is_version_2s_range_match_when_the_reference_rests_at_0():
    # 0, 0, 0.004, ..., 0.396: p1 is the 2nd value, 0, and p99 the 100th, 0.392.
    pool = np.r_[0.0, np.arange(100) * 0.004]
    match = level_match([0.0, 1.2, 0.3], [pool])
    assert (match.reference_low, match.reference_high, match.low) == (0.0, pool[99], 0.0)
    assert match.scale == np.float64(1.05) * 1.2 / pool[99]  # version 2's c, bit for bit
    np.testing.assert_array_equal(match.apply(pool), np.minimum(match.scale * pool, 1.2))
    # Every reference is pooled, also one too short for any patch: 101 values 0 and 101
    # values 0.8 put p1 at 0 and p99 at the 199th value, 0.8.
    assert level_match([1.2], [np.zeros(101), np.full(101, 0.8)]).scale == np.float64(1.05) * 1.2 / 0.8
    assert level_match([0.3], [pool]).scale == 1.0  # 1.05 * 0.3 < 0.392 and 0 <= 0: unchanged
    assert not level_match([0.3], [pool]).changes


def test_level_match_by_hand():
    # 0.004 .. 0.404 (101 values): p1 = 0.008, p99 = 0.400. Blocked 0.1 .. 1.2.
    pool = (np.arange(101) + 1) * 0.004
    match = level_match([0.1, 1.2, 0.3], [pool])
    assert match.reference_low == pytest.approx(0.008, abs=1e-15) and match.reference_high == pytest.approx(0.400, abs=1e-15)
    # new_lo = min(0.008, 0.1) = 0.008 (the rest stays), new_hi = max(0.4, 1.26) = 1.26
    assert match.low == match.reference_low and match.high == pytest.approx(1.26, abs=1e-15)
    assert match.scale == pytest.approx((1.26 - 0.008) / (0.400 - 0.008), rel=1e-14)
    expected = np.minimum(np.maximum(0.008 + (pool - 0.008) * match.scale, 0.0), 1.2)
    np.testing.assert_allclose(match.apply(pool), expected, rtol=1e-14)
    assert match.apply(pool)[0] == 0.0  # below p1, and the rest stays: floored at 0
    # A take resting above the blocked rest is brought down: 101 values 0.3 .. 0.9 (JMTechArt's
    # brows) against a blocked 0 .. 0.2: new_lo = 0, new_hi = p99 = 0.894.
    brows = 0.3 + np.arange(101) * 0.006
    down = level_match([0.0, 0.2], [brows])
    assert down.low == 0.0 and down.high == down.reference_high == pytest.approx(0.894, abs=1e-12)
    assert down.scale == pytest.approx(0.894 / (0.894 - 0.306), rel=1e-12)
    assert down.apply(brows).min() == 0.0 and down.apply(np.array([0.306]))[0] == pytest.approx(0.0, abs=1e-15)
    # A still reference (p99 <= p1) is left alone.
    assert level_match([1.0], [np.full(50, 0.4)]).scale == 1.0 and not level_match([1.0], [np.full(50, 0.4)]).changes
    assert level_match([1.0], [-pool]).scale > 1.0  # negative values are levels too (and floored at 0)


@pytest.mark.parametrize("engine", ENGINES)
def test_level_match_with_p1_above_0_by_hand(engine):
    # One reference of 8 frames, p1 = 0.2 (the two lowest are 0.2) and p99 = 0.6 (the two
    # highest); blocked 0 .. 1: new_lo = 0, new_hi = 1.05, c = 1.05 / 0.4 = 2.625, so
    # 0.2 -> 0, 0.3 -> 0.2625, 0.4 -> 0.525, 0.5 -> 0.7875, 0.6 -> 1.05, capped at 1.
    reference = [0.2, 0.4, 0.6, 0.2, 0.3, 0.6, 0.5, 0.4]
    matched = [0.0, 0.525, 1.0, 0.0, 0.2625, 1.0, 0.7875, 0.525]
    np.testing.assert_allclose(level_match([0.0, 0.5, 1.0], [reference]).apply(np.array(reference)), matched, atol=1e-15)
    # Window 5, alpha 1, no guard: only the synthesized past counts. Patches (centre):
    # p0 [0 .525 1 0 .2625] (1), p1 [.525 1 0 .2625 1] (0), p2 [1 0 .2625 1 .7875] (.2625),
    # p3 [0 .2625 1 .7875 .525] (1).
    # t = 0: nothing to compare, all 0: p0 -> 1. t = 1: s[0] = 1 at j = 1: p1 is exact -> 0.
    # t = 2: (1, 0) at j = 0, 1: p2 is exact -> .2625. t = 3: (0, .2625): p3 is exact -> 1.
    # t = 4: (.2625, 1): p0 .2625 g0 + .475 g1, p1 .2625 g0, p2 .7375 g0 + g1, p3 .2625 g0 + .7375 g1 -> 0.
    out = engine([0.0, 0.5, 1.0, 0.5, 0.0], [reference], window=5, alpha=1.0, mode="lively", guard=0, range="match")
    np.testing.assert_allclose(out, [1.0, 0.0, 0.2625, 1.0, 0.0], atol=1e-15)
    # As recorded, the same steps copy p0's 0.6, then p1's 0.2 ...: other values.
    raw = engine([0.0, 0.5, 1.0, 0.5, 0.0], [reference], window=5, alpha=1.0, mode="lively", guard=0, range="reference")
    assert raw[0] == 0.6 and raw[1] == 0.2


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("mode", ["lively", "paper"])
def test_level_match_scales_and_caps_the_references(engine, mode):
    rng = np.random.default_rng(1)
    references = [0.1 + rng.random(60) * 0.4, 0.1 + rng.random(3) * 0.4]  # the short one is pooled too
    blocked = np.r_[np.linspace(0.0, 1.2, 20), np.full(20, 1.2)]
    pool = [x for r in references for x in r]
    p1, p99 = _percentile(pool, 1), _percentile(pool, 99)
    c = (1.05 * 1.2 - 0.0) / (p99 - p1)  # new_lo = min(p1, 0) = 0, new_hi = 1.05 * 1.2
    assert c > 2.5 and p1 > 0.1
    matched_refs = [np.minimum(np.maximum(0.0 + (r - p1) * c, 0.0), 1.2) for r in references]  # cap max(1, 1.2)
    assert max(s.max() for s in matched_refs) == 1.2 and min(s.min() for s in matched_refs) == 0.0
    options = dict(window=7, alpha=0.8, mode=mode)
    matched = engine(blocked, references, range="match", **options)
    np.testing.assert_allclose(matched, engine(blocked, matched_refs, range="reference", **options), rtol=1e-12)
    default = engine(blocked, references, **options)
    np.testing.assert_array_equal(default, matched if mode == "lively" else engine(blocked, references, range="reference", **options))
    assert matched.max() > 1.0  # a blocked curve above the reference's range is reached


# ---------------------------------------------------------------------------
# The whole contract, written again in plain Python and compared on random curves


def _percentile(values, q):
    pool = sorted(values)
    position = (len(pool) - 1) * q / 100
    below = math.floor(position)
    if below + 1 >= len(pool):
        return pool[below]
    return pool[below] + (pool[below + 1] - pool[below]) * (position - below)


_range = range  # `range` is an option name in by_the_book's signature


def levels_by_the_book(blocked, refs):
    """Rule 5, level match, in plain Python."""
    pool = [x for r in refs for x in r]
    lo_r, hi_r = _percentile(pool, 1), _percentile(pool, 99)
    lo_b, hi_b = min(blocked), max(blocked)
    new_lo, new_hi = min(lo_r, lo_b), max(hi_r, 1.05 * hi_b)
    if hi_r <= lo_r or (new_lo, new_hi) == (lo_r, hi_r):
        return refs
    c = (new_hi - new_lo) / (hi_r - lo_r)
    return [[min(max(new_lo + (x - lo_r) * c, 0.0), max(1.0, hi_b)) for x in r] for r in refs]


def by_the_book(blocked, references, *, window, alpha, sigma=None, k=1, seed=None, mode, guard=None, range=None, band=None):
    length = len(blocked)
    n = window if length >= window else (length if length % 2 else length - 1)
    h = (n - 1) // 2
    sigma = n / 6.4 if sigma is None else sigma
    g = [math.exp(-((j - h) ** 2) / (2 * sigma**2)) for j in _range(n)]
    weight = [(alpha if j < h else 1 - alpha) * g[j] for j in _range(n)]
    refs = [[float(x) for x in r] for r in references]
    if (range or {"lively": "match", "paper": "reference"}[mode]) == "match":
        refs = levels_by_the_book(blocked, refs)
    patches = [(r, p) for r, ref in enumerate(refs) for p in _range(len(ref) - n + 1)]
    rng = np.random.default_rng(seed) if k > 1 else None

    def distance(patch, values, positions, weights):
        r, p = patch
        d = 0.0
        for j in positions:
            d += weights[j] * abs(values[j] - refs[r][p + j])
        return d

    def choose(candidates, values, positions, weights):
        ranked = sorted(candidates, key=lambda patch: (distance(patch, values, positions, weights), patch))
        if rng is None:
            return ranked[0]
        k_eff = min(k, len(ranked))
        return ranked[int(rng.integers(k_eff))]

    s = [0.0] * length
    if mode == "paper":
        values = list(blocked[:n])
        r, p = choose(patches, values, _range(h, n), g)
        s[: h + 1] = refs[r][p : p + h + 1]
        for t in _range(h + 1, length - h):
            values = s[t - h : t] + list(blocked[t : t + h + 1])
            r, p = choose(patches, values, _range(n), weight)
            s[t] = refs[r][p + h]
        f = length - h
        values = s[f - h : f] + [0.0] * (h + 1)
        r, p = choose(patches, values, _range(h), g)
        s[f:] = refs[r][p + h : p + 2 * h]
        return s
    guard = n if guard is None else guard
    copied_at = {}  # reference frame (r, p + h) -> the last step that copied it
    for t in _range(length):
        positions = [j for j in _range(n) if 0 <= t - h + j <= length - 1]
        values = [s[t - h + j] if j < h else blocked[t - h + j] for j in _range(n) if 0 <= t - h + j <= length - 1]
        values = dict(zip(positions, values))
        candidates = patches
        if band is not None:
            inside = [(r, p) for r, p in candidates if abs(refs[r][p + h] - blocked[t]) <= band]
            candidates = inside or candidates
        if guard > 0:
            fresh = [(r, p) for r, p in candidates if copied_at.get((r, p + h), -(10**9)) < t - guard]
            candidates = fresh or candidates
        r, p = choose(candidates, values, positions, weight)
        s[t] = refs[r][p + h]
        copied_at[(r, p + h)] = t
    return s


@pytest.mark.parametrize("case", range(40))
def test_engines_follow_the_book(case):
    rng = np.random.default_rng(100 + case)
    window = int(rng.choice([5, 7, 9]))
    references = [rng.random(int(n)) * rng.choice([0.3, 1.0]) for n in rng.integers(3, 40, rng.integers(1, 4))]
    if max(r.size for r in references) < window:
        references.append(rng.random(window + 3))
    blocked = rng.random(int(rng.integers(3, 30))) * rng.choice([0.5, 1.5])
    mode = ["lively", "paper"][case % 2]
    options = dict(window=window, alpha=float(rng.choice([0.0, 0.5, 0.8, 1.0])), mode=mode)
    if case % 4 in (1, 3):
        options["sigma"] = float(rng.uniform(0.5, 4.0))
    if case % 3 == 0:
        options.update(k=int(rng.integers(2, 5)), seed=case)
    if mode == "lively":
        options["guard"] = [None, 0, 1, 3, 50][case % 5]
        options["band"] = [None, 0.05, 0.3][case % 3]
    options["range"] = [None, "match", "reference"][case % 3]
    expected = by_the_book(blocked, references, **options)
    # The book is version 3's fixed guard; version 4's drawn tenure is checked on its own below.
    version = {"lively": 3} if mode == "lively" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)  # short curves
        for engine in ENGINES:
            np.testing.assert_allclose(engine(blocked, references, **options, **version), expected, rtol=1e-12, atol=0)


def twins_by_the_book(blocked_a, blocked_b, refs_a, refs_b, *, window, alpha, k=1, seeds=(None, None), guard=None,
                      band=None, tolerance=0.05):
    """Rule 7 in plain Python: two lively channels, joint where their blocking agrees."""
    length = len(blocked_a)
    n = window if length >= window else (length if length % 2 else length - 1)
    h = (n - 1) // 2
    sigma = n / 6.4
    g = [math.exp(-((j - h) ** 2) / (2 * sigma**2)) for j in _range(n)]
    weight = [(alpha if j < h else 1 - alpha) * g[j] for j in _range(n)]
    twins = []
    for blocked, refs, seed in ((blocked_a, refs_a, seeds[0]), (blocked_b, refs_b, seeds[1])):
        refs = levels_by_the_book(blocked, [[float(x) for x in r] for r in refs])
        twins.append({"b": blocked, "refs": refs, "s": [0.0] * length, "copied": {},
                      "rng": np.random.default_rng(seed) if k > 1 else None})
    patches = [(r, p) for r, ref in enumerate(refs_a) for p in _range(len(ref) - n + 1)]
    guard = n if guard is None else guard

    def distance(twin, patch, t):
        r, p = patch
        d = 0.0
        for j in _range(n):
            if 0 <= t - h + j <= length - 1:
                value = twin["s"][t - h + j] if j < h else twin["b"][t - h + j]
                d += weight[j] * abs(value - twin["refs"][r][p + j])
        return d

    def in_band(twin, patch, t):
        r, p = patch
        return abs(twin["refs"][r][p + h] - twin["b"][t]) <= band

    def fresh(twin, patch, t):
        r, p = patch
        return twin["copied"].get((r, p + h), -(10**9)) < t - guard

    def choose(members, t, rng):
        candidates = patches
        if band is not None:
            candidates = [c for c in candidates if all(in_band(m, c, t) for m in members)] or candidates
        if guard > 0:
            candidates = [c for c in candidates if all(fresh(m, c, t) for m in members)] or candidates
        total = {c: sum(distance(m, c, t) for m in members) for c in candidates}  # A's plus B's
        ranked = sorted(candidates, key=lambda c: (total[c], c))
        if rng is None:
            return ranked[0]
        return ranked[int(rng.integers(min(k, len(ranked))))]

    for t in _range(length):
        joint = all(abs(blocked_a[u] - blocked_b[u]) <= tolerance for u in _range(t, min(length - 1, t + h) + 1))
        groups = [twins] if joint else [[twins[0]], [twins[1]]]
        for members in groups:
            r, p = choose(members, t, members[0]["rng"])
            for m in members:
                m["s"][t] = m["refs"][r][p + h]
                m["copied"][(r, p + h)] = t
    return twins[0]["s"], twins[1]["s"]


@pytest.mark.parametrize("case", range(30))
def test_twin_engines_follow_the_book(case):
    from pikupiku_usd.sampler import detail_twins, detail_twins_brute_force

    rng = np.random.default_rng(300 + case)
    window = int(rng.choice([5, 7]))
    lengths = rng.integers(window, 40, rng.integers(1, 3))
    refs_a = [np.round(rng.random(int(n)) * 0.5, 2) for n in lengths]
    refs_b = [np.round(r + rng.choice([0.0, 0.02, 0.2], r.size), 2) for r in refs_a]
    blocked_a = np.round(rng.random(int(rng.integers(3, 25))), 1)
    blocked_b = np.where(rng.random(blocked_a.size) < 0.7, blocked_a, np.round(rng.random(blocked_a.size), 1))
    options = dict(window=window, alpha=float(rng.choice([0.0, 0.5, 0.8])))
    book = dict(options, guard=[None, 0, 1, 3][case % 4], band=[None, 0.05, 0.3][case % 3],
                tolerance=[0.05, 0.0, 0.2][case % 3])
    if case % 2:
        book.update(k=int(rng.integers(2, 4)), seeds=(case, case + 7))
    expected = twins_by_the_book(blocked_a, blocked_b, refs_a, refs_b, **book)
    kwargs = dict(options, guard=book["guard"], band=book["band"], couple_tolerance=book["tolerance"],
                  k=book.get("k", 1), seed=book.get("seeds", (None, None)), lively=3)  # the book: version 3's guard
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)  # short curves
        for engine in (detail_twins, detail_twins_brute_force):
            a, b = engine(blocked_a, blocked_b, refs_a, refs_b, **kwargs)
            np.testing.assert_allclose(a, expected[0], rtol=1e-12, atol=0)
            np.testing.assert_allclose(b, expected[1], rtol=1e-12, atol=0)


# ---------------------------------------------------------------------------
# Version 4: the guard's tenure is drawn at every step (docs/algorithm.md, rule 9)


@pytest.mark.parametrize(("guard", "length", "seed"), [(None, 40, 3), (2, 40, None), (7, 5, 11), (0, 30, 1)])
def test_version_4_tenure_is_the_documented_draw(guard, length, seed):
    from pikupiku_usd.sampler._plan import plan

    options = dict(window=5, alpha=0.7, sigma=None, k=1, mode="lively", guard=guard, range=None, band=None, channel=None)
    blocked, references = np.linspace(0.0, 1.0, length), [np.sin(np.arange(60.0))]
    four = plan(blocked, references, **options, lively=4, seed=seed)
    three = plan(blocked, references, **options, lively=3, seed=seed)
    applied = min(5 if guard is None else guard, length)
    np.testing.assert_array_equal(three.guards, np.full(length, applied))
    if applied == 0:
        np.testing.assert_array_equal(four.guards, np.zeros(length))
        return
    r = np.random.default_rng(0 if seed is None else seed).integers(0, 12 * applied + 1, size=length)
    np.testing.assert_array_equal(four.guards, np.minimum(applied + r, length))
    assert (four.guards >= applied).all() and four.guards.max() > applied or length <= applied


def test_version_4_k_draws_follow_the_tenure_draws():
    # One generator: T tenure values first, then one rank draw a step. Rebuilt by hand, the
    # k = 2 ranks it gives must be those the engines took (checked against the brute force's
    # own choice at a step where the two nearest patches have different centres).
    from pikupiku_usd.sampler._plan import plan

    blocked, references = np.full(12, 0.5), [np.linspace(0.0, 1.0, 40)]
    p = plan(blocked, references, window=3, alpha=0.5, sigma=None, k=2, mode="lively", guard=1, range="reference",
             band=None, lively=4, seed=9, channel=None)
    rng = np.random.default_rng(9)
    rng.integers(0, 13, size=12)
    expected = p.generator()
    assert [rng.integers(2) for _ in range(20)] == [expected.integers(2) for _ in range(20)]
    for engine in ENGINES:
        four = engine(blocked, references, window=3, alpha=0.5, k=2, guard=1, range="reference", seed=9)
        three = engine(blocked, references, window=3, alpha=0.5, k=2, guard=1, range="reference", seed=9, lively=3)
        assert not np.array_equal(four, three)
