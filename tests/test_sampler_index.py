"""The search's index (issue 21): its parts on their own, and the sampler on inputs built to stress it.

The index is what the compiled search knows of a reference beyond its samples: block
envelopes, the samples by value, and the part sums of every patch by value. Each part is
checked against a plain NumPy definition; the whole against the exhaustive search on
references where the index's shortcuts are most tempted: many equal patches, plateaus
whose sums differ by rounding only, a band that leaves out most patches, a guard that
bans the best patch at every step.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pikupiku_usd.sampler import detail, detail_brute_force, detail_twins, detail_twins_brute_force
from pikupiku_usd.sampler._index import block_envelopes, by_value, coarser_envelopes, part_sums


@settings(max_examples=200, deadline=None)
@given(
    length=st.integers(3, 300),
    window=st.integers(1, 12).map(lambda i: 2 * i + 1),
    span=st.sampled_from([1, 2, 3, 7, 16, 64, 256, 1000]),
    seed=st.integers(0, 2**32 - 1),
)
def test_block_envelopes_are_the_min_and_max_of_each_block(length, window, span, seed):
    if window > length:
        window = length if length % 2 else length - 1
    rng = np.random.default_rng(seed)
    values = rng.integers(0, 4, (2, length)).astype(float) * rng.choice([1.0, 0.1, 1e-300])
    n_starts = length - window + 1
    lo, hi = block_envelopes(values, n_starts, window, span)
    blocks = (n_starts + span - 1) // span
    assert lo.shape == hi.shape == (2, window, blocks)
    for c in range(2):
        for j in range(window):
            for m in range(blocks):
                run = values[c, m * span + j : m * span + j + span]
                assert lo[c, j, m] == run.min() and hi[c, j, m] == run.max()


@settings(max_examples=100, deadline=None)
@given(length=st.integers(20, 400), per=st.sampled_from([1, 2, 5, 16]), seed=st.integers(0, 2**32 - 1))
def test_coarser_envelopes_hold_every_patch_of_their_blocks(length, per, seed):
    rng = np.random.default_rng(seed)
    values = rng.random((1, length))
    window, span = 5, 4
    n_starts = length - window + 1
    lo, hi = coarser_envelopes(*block_envelopes(values, n_starts, window, span), per)
    for q in range(n_starts):
        m = q // (span * per)
        patch = values[0, q : q + window]
        assert (lo[0, :, m] <= patch).all() and (patch <= hi[0, :, m]).all()


@pytest.mark.parametrize(
    "values",
    [
        np.zeros(1),
        np.array([3.0, -0.0, 0.0, -0.0, 5e-324, -5e-324, 1e300, -1e300, 1.0, 1.0 + 2**-52]),
        np.where(np.random.default_rng(0).random(5000) < 0.7, 0.0, np.random.default_rng(1).random(5000)),
        1.0 + np.random.default_rng(2).integers(0, 50, 3000) * 2**-52,  # equal to within the keys' cut bits
        1.0 + np.random.default_rng(3).random(20000) * 1e-12,  # all of them: the shortcut gives up
        np.random.default_rng(4).normal(size=70000) * 1e39,
    ],
    ids=["one", "signed zeros and extremes", "rest", "near-equal", "all near-equal", "large"],
)
def test_by_value_is_a_stable_argsort(values):
    order, ordered = by_value(values)
    np.testing.assert_array_equal(order, np.argsort(values, kind="stable"))
    np.testing.assert_array_equal(ordered, values[order])
    among = np.flatnonzero(np.random.default_rng(7).random(values.size) < 0.6)
    order, ordered = by_value(values, among)
    np.testing.assert_array_equal(order, among[np.argsort(values[among], kind="stable")])
    np.testing.assert_array_equal(ordered, values[order])


def test_part_sums_are_the_weighted_sums_of_each_part():
    rng = np.random.default_rng(5)
    ref = rng.random((2, 40))
    weights = rng.random(7)
    sums = part_sums(ref, 34, weights, 3)
    patches = np.lib.stride_tricks.sliding_window_view(ref, 7, axis=1)
    assert sums.shape == (2, 2, 34)
    np.testing.assert_allclose(sums[:, 0], (patches[:, :, :3] * weights[:3]).sum(axis=2), rtol=1e-15)
    np.testing.assert_allclose(sums[:, 1], (patches[:, :, 3:] * weights[3:]).sum(axis=2), rtol=1e-15)


def test_part_sums_of_a_patch_equal_to_the_window_are_its_own_bit_for_bit():
    # The search's exact-tie path relies on it: the same products added in the same order.
    rng = np.random.default_rng(6)
    ref = np.round(rng.random((1, 500)), 3) * 0.37
    weights = rng.random(15)
    weights[[0, 14]] = 0.0
    sums = part_sums(ref, 486, weights, 7)
    for q in range(0, 486, 7):
        left = right = 0.0
        for j in range(15):
            if j < 7:
                left += weights[j] * ref[0, q + j]
            else:
                right += weights[j] * ref[0, q + j]
        assert sums[0, 0, q] == left and sums[0, 1, q] == right


def _stressed(rng, kind, size):
    """A reference of ``size`` samples that tempts the index's shortcuts."""
    if kind == "copies":  # a few motifs, each repeated many times: many equal patches
        motifs = [np.round(rng.random(int(rng.integers(3, 20))), 1) for _ in range(3)]
        return np.concatenate([motifs[i] for i in rng.integers(0, 3, size // 3 + 1)])[:size]  # motifs of >= 3: size
    if kind == "plateau ulps":  # plateaus whose sums differ by rounding only
        levels = rng.choice([0.0, 0.1, 0.3], size // 40 + 1)
        base = np.repeat(levels, 40)[:size]
        return base + rng.integers(0, 3, size) * np.spacing(np.maximum(base, 0.1))
    if kind == "rest":
        return np.where(rng.random(size) < 0.9, 0.0, rng.integers(1, 4, size) * 0.002)
    return np.clip(np.round(np.cumsum(rng.normal(0.0, 0.02, size)), 3), 0.0, 1.0)  # a quantised walk


_STRESS = dict(
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["copies", "plateau ulps", "rest", "walk"]),
    mode=st.sampled_from(
        [
            {"mode": "paper"},
            {"mode": "lively"},
            {"mode": "lively", "band": 0.004},  # leaves out most patches
            {"mode": "lively", "guard": 200},  # bans the best, again and again
            {"mode": "lively", "guard": 200, "band": 0.05},
            {"mode": "paper", "range": "match"},
        ]
    ),
    k=st.sampled_from([1, 1, 4]),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**_STRESS)
def test_stressed_index_equals_the_exhaustive_search(seed, kind, mode, k):
    rng = np.random.default_rng(seed)
    references = [_stressed(rng, kind, int(n)) for n in rng.integers(300, 3000, rng.integers(1, 3))]
    pool = np.concatenate(references)
    # The blocked curve: a stretch of the reference itself (the best patch is always
    # there to be banned), or its holds.
    start = int(rng.integers(0, pool.size - 150))
    blocked = pool[start : start + 150].copy() if rng.random() < 0.5 else np.repeat(pool[start : start + 15], 10)
    options = dict(window=15, k=k, seed=seed, **mode)
    np.testing.assert_array_equal(detail(blocked, references, **options), detail_brute_force(blocked, references, **options))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**_STRESS)
def test_stressed_index_equals_the_exhaustive_search_for_twins(seed, kind, mode, k):
    if mode["mode"] == "paper":
        mode = {"mode": "lively"}
    rng = np.random.default_rng(seed)
    size = int(rng.integers(300, 2000))
    ref_a = [_stressed(rng, kind, size)]
    ref_b = [np.roll(ref_a[0], int(rng.integers(0, 3)))]  # twins move nearly alike
    start = int(rng.integers(0, size - 120))
    a = ref_a[0][start : start + 120].copy()
    b = a + rng.choice([0.0, 0.01]) * (np.arange(a.size) > 60)
    options = dict(window=15, k=k, seed=seed, **mode)
    fast = detail_twins(a, b, ref_a, ref_b, **options)
    brute = detail_twins_brute_force(a, b, ref_a, ref_b, **options)
    np.testing.assert_array_equal(fast[0], brute[0])
    np.testing.assert_array_equal(fast[1], brute[1])
