"""Coupled twins (docs/algorithm.md rule 7): the compiled path equals the exhaustive twin, hand-worked steps, errors."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pikupiku_usd.errors import SamplerError
from pikupiku_usd.options import SamplerOptions
from pikupiku_usd.sampler import (
    ChannelJob,
    detail,
    detail_brute_force,
    detail_many,
    detail_twins,
    detail_twins_brute_force,
    joint_steps,
)

from test_sampler import curves, run_engines


def run_both(*arguments, **kwargs):
    """:func:`test_sampler.run_engines` of the twin functions."""
    return run_engines((detail_twins, detail_twins_brute_force), *arguments, **kwargs)


def assert_same(fast, brute):
    if isinstance(brute, SamplerError):
        assert isinstance(fast, SamplerError) and str(fast) == str(brute)
        return
    assert isinstance(fast, tuple) and len(fast) == 2
    for f, b in zip(fast, brute):
        assert f.dtype == np.float64
        np.testing.assert_array_equal(f, b)


def _twin(rng, curve, how):
    """B's curve from A's: the same, a little off, far off in places, or unrelated."""
    if how == "same":
        return curve.copy()
    if how == "near":
        return curve + rng.choice([0.0, 0.0, 0.01, -0.02, 0.04], curve.size)
    if how == "apart":
        return np.where(rng.random(curve.size) < 0.3, curve * 0.4, curve)
    return rng.permutation(curve)


# ---------------------------------------------------------------------------
# Fast path == brute force


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    blocked=curves(min_size=1, max_size=60),
    references=st.lists(curves(min_size=0, max_size=80), min_size=1, max_size=3),
    how_blocked=st.sampled_from(["same", "near", "apart", "other"]),
    how_references=st.sampled_from(["same", "near", "apart", "other"]),
    window=st.integers(1, 8).map(lambda i: 2 * i + 1),
    alpha=st.one_of(st.sampled_from([0.0, 1.0, 0.7]), st.floats(0.0, 1.0)),
    guard=st.one_of(st.none(), st.sampled_from([0, 1, 3]), st.integers(0, 60)),
    band=st.one_of(st.none(), st.sampled_from([0.001, 0.05, 0.3]), st.floats(1e-6, 2.0)),
    range_=st.sampled_from([None, "match", "reference"]),
    tolerance=st.sampled_from([0.0, 0.01, 0.05, 0.3, 5.0]),
    k=st.sampled_from([1, 1, 2, 4]),
    seeds=st.tuples(st.integers(0, 2**32), st.integers(0, 2**32)),
    version=st.sampled_from([None, 4, 3]),
    data=st.data(),
)
def test_twins_fast_equals_brute_force(blocked, references, how_blocked, how_references, window, alpha, guard, band,
                                       range_, tolerance, k, seeds, version, data):
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32)))
    blocked_b = _twin(rng, blocked, how_blocked)
    references_b = [_twin(rng, r, how_references) for r in references]
    fast, brute, fast_warn, brute_warn = run_both(
        blocked, blocked_b, references, references_b, window=window, alpha=alpha, guard=guard, band=band,
        range=range_, couple_tolerance=tolerance, k=k, seed=seeds, lively=version, channel=("smile_L", "smile_R"),
    )
    assert_same(fast, brute)
    assert fast_warn == brute_warn


def _structured(rng, size):
    """A reference-like curve: quantised random walk with holds (many equal patches)."""
    walk = np.clip(np.round(np.cumsum(rng.normal(0.0, 0.01, size)), 3), 0.0, None)
    still = np.repeat(rng.random(size // 40 + 1) < 0.4, 40)[:size]
    return np.where(still, np.round(walk[0], 2), walk)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    window=st.sampled_from([5, 15]),
    options=st.sampled_from([{}, {"lively": 3}, {"guard": 40, "band": 0.05}, {"k": 3}, {"k": 3, "lively": 3},
                             {"guard": 0, "band": 0.01}, {"couple_tolerance": 0.0}]),
)
def test_twins_fast_equals_brute_force_on_long_references(seed, window, options):
    # Thousands of patches, so the coarse and fine blocks and the value band of the joint search run.
    rng = np.random.default_rng(seed)
    lengths = rng.integers(300, 1500, rng.integers(1, 3))
    references_a = [_structured(rng, int(n)) for n in lengths]
    references_b = [np.clip(r + np.round(rng.normal(0, 0.004, r.size), 3), 0, None) for r in references_a]
    keys = np.sort(rng.integers(0, 150, 8))
    blocked_a = np.interp(np.arange(150), keys, rng.choice(np.concatenate(references_a), keys.size))
    blocked_b = np.where(np.arange(150) < 90, blocked_a, blocked_a * 0.5)  # joint at first, then apart
    fast, brute, _, _ = run_both(blocked_a, blocked_b, references_a, references_b, window=window, alpha=0.7,
                                 seed=(seed, seed + 1), **options)
    assert_same(fast, brute)


def test_tolerance_is_inclusive_at_its_edge():
    # Dyadic values: |a - b| is exactly 0.125 at the edge, exactly representable.
    a = np.array([0.0, 0.25, 0.5, 0.5, 0.5, 0.25, 0.0, 0.0])
    b = a + np.array([0.0, 0.125, 0.125, 0.25, 0.0, 0.0, 0.0, 0.125])
    np.testing.assert_array_equal(
        joint_steps(a, b, 3, 0.125),  # h = 1: frames t and t + 1 (the last frame: t only)
        [True, True, False, False, True, True, True, True],
    )
    np.testing.assert_array_equal(joint_steps(a, b, 3, 0.0), [False] * 3 + [False, True, True, False, False])
    rng = np.random.default_rng(3)
    references = [rng.integers(0, 9, 200) * 0.125]
    for tolerance in (0.0, 0.125, 0.25):
        fast, brute, _, _ = run_both(a, b, references, [np.roll(references[0], 3)], window=3, couple_tolerance=tolerance)
        assert_same(fast, brute)


@settings(max_examples=60, deadline=None)
@given(length=st.integers(1, 14), references=st.lists(curves(min_size=3, max_size=40), min_size=1, max_size=2),
       k=st.sampled_from([1, 3]))
def test_short_twins_fast_equals_brute_force(length, references, k):
    blocked = np.linspace(0.0, 1.0, length)
    fast, brute, fast_warn, brute_warn = run_both(
        blocked, blocked[::-1].copy(), references, [r[::-1].copy() for r in references], window=15, k=k, seed=1,
        channel=("eyeBlinkLeft", "eyeBlinkRight"),
    )
    assert_same(fast, brute)
    assert fast_warn == brute_warn
    if not isinstance(brute, SamplerError):
        assert len(fast_warn) == 2 and "'eyeBlinkLeft'" in fast_warn[0] and "'eyeBlinkRight'" in fast_warn[1]


# ---------------------------------------------------------------------------
# By hand (window 5, sigma 0.1: only the centre term counts, the others weigh ~e^-50)

# Three patches (window 5 over 7 frames); their centres are frames 2, 3 and 4.
REF_A = [0.9, 0.9, 0.50, 0.45, 0.20, 0.9, 0.9]
REF_B = [0.9, 0.9, 0.20, 0.45, 0.50, 0.9, 0.9]
HAND = dict(window=5, alpha=0.5, sigma=0.1, guard=0, range="reference")


@pytest.mark.parametrize("engine", [detail_twins, detail_twins_brute_force])
def test_a_joint_step_chooses_one_position_for_both_by_hand(engine):
    # Blocked 0.5 for both, so every step is joint. Alone, A takes patch 0 (centre 0.50,
    # distance 0) and B patch 2 (centre 0.50). Jointly: patch 0 costs 0 + 0.3, patch 1
    # 0.05 + 0.05, patch 2 0.3 + 0 (times 1 - alpha): patch 1, where both hold 0.45.
    blocked = np.full(5, 0.5)
    a, b = engine(blocked, blocked, [REF_A], [REF_B], **HAND)
    np.testing.assert_array_equal(a, np.full(5, 0.45))
    np.testing.assert_array_equal(b, np.full(5, 0.45))
    single = detail_brute_force if engine is detail_twins_brute_force else detail
    np.testing.assert_array_equal(single(blocked, [REF_A], **HAND), np.full(5, 0.50))
    np.testing.assert_array_equal(single(blocked, [REF_B], **HAND), np.full(5, 0.50))


@pytest.mark.parametrize("engine", [detail_twins, detail_twins_brute_force])
def test_steps_that_are_not_joint_are_each_twins_own_by_hand(engine):
    # B's last blocked frame is 0.2, 0.3 from A's 0.5: the steps whose right part
    # (t .. t + 2) reaches frame 4 (t = 2, 3, 4) are not joint. t = 0, 1: joint, patch 1
    # (0.45 both). t = 2, 3: alone, A patch 0 (0.50), B patch 2 (0.50). t = 4: A patch 0,
    # B the centre nearest 0.2, patch 0 (0.20).
    blocked_a = np.full(5, 0.5)
    blocked_b = np.array([0.5, 0.5, 0.5, 0.5, 0.2])
    np.testing.assert_array_equal(joint_steps(blocked_a, blocked_b, 5, 0.05), [True, True, False, False, False])
    a, b = engine(blocked_a, blocked_b, [REF_A], [REF_B], **HAND)
    np.testing.assert_array_equal(a, [0.45, 0.45, 0.50, 0.50, 0.50])
    np.testing.assert_array_equal(b, [0.45, 0.45, 0.50, 0.50, 0.20])


@pytest.mark.parametrize("engine", [detail_twins, detail_twins_brute_force])
def test_joint_guard_holds_what_either_twin_copied_by_hand(engine):
    # guard 1: a joint step may not take the position either twin copied one step before.
    # t = 0: patch 1 (0.45). t = 1: patch 1 is guarded; patch 0 and 2 cost the same
    # (0.3 each), the lower index wins: patch 0 (A 0.50, B 0.20). t = 2: patch 0 is
    # guarded, patch 1 is not: 0.45 again.
    blocked = np.full(3, 0.5)
    a, b = engine(blocked, blocked, [REF_A[1:6]], [REF_B[1:6]], **{**HAND, "window": 3, "guard": 1, "lively": 3})  # rule 2's fixed guard
    # window 3 over 5 frames: patches 0, 1, 2 have centres at frames 1, 2, 3 of the cut
    # references, that is REF[2], REF[3], REF[4].
    np.testing.assert_array_equal(a, [0.45, 0.50, 0.45])
    np.testing.assert_array_equal(b, [0.45, 0.20, 0.45])


# ---------------------------------------------------------------------------
# Errors, and detail_many


def test_twins_are_lively_only():
    for engine in (detail_twins, detail_twins_brute_force):
        with pytest.raises(SamplerError, match=r"twins are coupled in lively mode only.*mode='paper'"):
            engine(np.zeros(9), np.zeros(9), [np.arange(20.0)], [np.arange(20.0)], mode="paper")


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(couple_tolerance=-0.1), r"couple_tolerance=-0.1; expected a finite number >= 0"),
        (dict(couple_tolerance=float("nan")), r"couple_tolerance=nan"),
        (dict(blocked_b=np.zeros(8)), r"blocked curves have 9 and 8 frames"),
        (dict(references_b=[np.arange(21.0)]), r"references have lengths \[20\] and \[21\]; expected the same recording segments"),
        (dict(references_b=[np.arange(20.0), np.arange(5.0)]), r"references have lengths \[20\] and \[20, 5\]"),
        (dict(seed=(1, 2, 3)), r"seed is a tuple of 3"),
    ],
)
def test_twin_arguments_are_checked(change, message):
    arguments = dict(blocked_a=np.zeros(9), blocked_b=np.zeros(9), references_a=[np.arange(20.0)], references_b=[np.arange(20.0)])
    arguments.update({k: v for k, v in change.items() if k in arguments})
    options = {k: v for k, v in change.items() if k not in arguments}
    for engine in (detail_twins, detail_twins_brute_force):
        with pytest.raises(SamplerError, match=message):
            engine(arguments["blocked_a"], arguments["blocked_b"], arguments["references_a"], arguments["references_b"],
                   channel=("browDown_L", "browDown_R"), **options)


def _jobs(rng):
    references = (rng.random(300), rng.random(90))
    twin_references = tuple(r * 0.9 for r in references)
    blocked = np.round(rng.random(200), 1)
    options = SamplerOptions(window=7, k=2, band=0.3)
    return [
        ChannelJob("jawOpen", rng.random(200), (rng.random(400),), SamplerOptions()),
        ChannelJob("mouthSmileLeft", blocked, references, dataclasses.replace(options, seed=3)),
        ChannelJob("eyeBlinkLeft", rng.random(150), (rng.random(250),), SamplerOptions(window=5)),
        ChannelJob("mouthSmileRight", blocked + 0.01, twin_references, dataclasses.replace(options, seed=4)),
    ]


@pytest.mark.parametrize("workers", [1, 2])
def test_detail_many_couples_the_pairs_it_is_given(workers):
    jobs = _jobs(np.random.default_rng(5))
    done = []
    results = detail_many(jobs, pairs=[(1, 3)], workers=workers, progress=lambda d, t: done.append((d, t)))
    a, b = detail_twins_brute_force(
        jobs[1].blocked, jobs[3].blocked, jobs[1].references, jobs[3].references,
        **jobs[1].options.twin_kwargs() | {"seed": (3, 4)},
    )
    np.testing.assert_array_equal(results[1], a)
    np.testing.assert_array_equal(results[3], b)
    for i in (0, 2):
        np.testing.assert_array_equal(results[i], detail_brute_force(jobs[i].blocked, jobs[i].references, **jobs[i].options.as_kwargs()))
    assert sorted(done)[-1] == (4, 4) and len(done) == 3  # two channels, then the pair (or the other way)
    # Alone, the smile twins are detailed otherwise.
    alone = detail_many(jobs, workers=workers)
    assert not np.array_equal(alone[1], results[1])


@pytest.mark.parametrize(
    "pairs, message",
    [
        ([(1, 1)], r"pairs\[0\] = \(1, 1\); expected two different job indices"),
        ([(1, 9)], r"pairs\[0\] = \(1, 9\)"),
        ([(1, 3), (3, 2)], r"pairs\[1\] = \(3, 2\): a job may be in one pair only"),
        ([(0, 2)], r"twins 'jawOpen' and 'eyeBlinkLeft' have different options"),
        (["ab"], r"pairs\[0\] = 'ab'"),
    ],
)
def test_detail_many_checks_its_pairs(pairs, message):
    with pytest.raises(SamplerError, match=message):
        detail_many(_jobs(np.random.default_rng(5)), pairs=pairs)
