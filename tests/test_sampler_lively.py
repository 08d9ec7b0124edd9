"""Lively mode (docs/algorithm.md, "Lively mode"): its rules at their limits, both engines.

The property tests that the compiled engine equals the exhaustive one in both modes
are in test_sampler.py.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pikupiku_usd.errors import PikupikuWarning, SamplerError
from pikupiku_usd.options import SamplerOptions
from pikupiku_usd.sampler import ChannelJob, detail, detail_brute_force, detail_many, level_match

@pytest.mark.parametrize("k", [1, 2, 4])
@pytest.mark.parametrize("engine", [detail, detail_brute_force])
def test_guard_that_would_leave_nothing_is_ignored(engine, k):
    # One reference of 7 frames and window 5: 3 patches, guard 10: from the fourth frame on
    # every patch is guarded, so the guard is ignored there, and the output is as without it.
    reference = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    blocked = np.full(12, 0.3)
    out = engine(blocked, [reference], window=5, alpha=0.0, mode="lively", guard=10, k=k, seed=3, range="reference")
    np.testing.assert_array_equal(out, detail_brute_force(blocked, [reference], window=5, alpha=0.0, mode="lively", guard=10, k=k, seed=3, range="reference"))
    if k == 1:
        # Patches' centres .2, .3, .4 against blocked 0.3 (weights 1, G1, G2 on the right part):
        # .3 (0.05), then .3 guarded: .2 (0.10) before .4 (0.20), then .4 alone; from t = 3 on
        # all three are guarded (copied at steps 0, 1, 2, guard 10), so the guard is ignored.
        assert list(out[:3]) == [0.3, 0.2, 0.4]
        without = engine(blocked, [reference], window=5, alpha=0.0, mode="lively", guard=0, range="reference")
        np.testing.assert_array_equal(out[3:], without[3:])


@pytest.mark.parametrize("engine", [detail, detail_brute_force])
def test_band_that_excludes_everything_is_ignored(engine):
    rng = np.random.default_rng(4)
    references = [rng.random(300) * 0.5]
    blocked = np.full(40, 3.0)  # far above every centre
    options = dict(window=7, mode="lively", range="reference")
    np.testing.assert_array_equal(engine(blocked, references, band=0.1, **options), engine(blocked, references, **options))


@pytest.mark.parametrize(
    ("lengths", "guard", "band"),
    [
        (range(9, 39), 60, None),  # 465 patches, more than the guard
        ((12, 20, 15), 500, None),  # 22 patches, far fewer than the guard
        ((12, 20, 15), 500, 0.2),
    ],
)
@pytest.mark.parametrize("k", [1, 3])
def test_references_shorter_than_the_guard(lengths, guard, band, k):
    rng = np.random.default_rng(5)
    references = [rng.random(n) for n in lengths]
    blocked = rng.random(700)
    options = dict(window=9, mode="lively", guard=guard, band=band, k=k, seed=2)
    np.testing.assert_array_equal(detail(blocked, references, **options), detail_brute_force(blocked, references, **options))


def test_guard_stops_re_copying_a_frame():
    # A held expression over a reference whose values are all different (so a value names
    # its frame): without the guard a few patches are chosen over and over; with it, no
    # frame is copied again within the guard (the window, 15 frames).
    rng = np.random.default_rng(6)
    reference = np.r_[rng.random(500) * 0.6, 0.3 + rng.normal(0, 0.002, 30), rng.random(500) * 0.6]
    assert np.unique(reference).size == reference.size
    blocked = np.full(300, 0.3)

    def repeats(s, within):
        return sum(s[t] in s[max(0, t - within) : t] for t in range(s.size))

    looping = detail(blocked, [reference], mode="lively", guard=0, range="reference")
    guarded = detail(blocked, [reference], mode="lively", range="reference")
    assert repeats(looping, 15) > 100
    assert repeats(guarded, 15) == 0 and repeats(guarded, 40) > 0
    np.testing.assert_array_equal(guarded, detail_brute_force(blocked, [reference], mode="lively", range="reference"))


def test_huge_guard_is_the_whole_curve():
    rng = np.random.default_rng(7)
    references, blocked = [rng.random(400)], rng.random(50)
    np.testing.assert_array_equal(
        detail(blocked, references, mode="lively", guard=10**30), detail(blocked, references, mode="lively", guard=50)
    )


def test_level_scale_that_would_be_infinite_is_an_error():
    references = [np.r_[np.zeros(100), np.full(100, 5e-324)]]  # p1 = 0, p99 = 5e-324
    assert level_match([2.0], references).scale == np.inf
    for engine in (detail, detail_brute_force):
        with pytest.raises(SamplerError, match=r"channel 'AU09'.*infinite factor.*range='reference'"):
            engine(np.full(30, 2.0), references, mode="lively", channel="AU09")
    # range='reference' takes the references as they are.
    detail(np.full(30, 2.0), references, mode="lively", range="reference", channel="AU09")


def test_detail_many_lively():
    rng = np.random.default_rng(8)
    jobs = [
        ChannelJob("jawOpen", rng.random(200) * 2, (rng.random(300), rng.random(90)), SamplerOptions(mode="lively")),
        ChannelJob("eyeBlink_L", rng.random(120), (rng.random(250),), SamplerOptions(mode="lively", window=7, k=3, seed=4, band=0.2)),
        ChannelJob("browInnerUp", rng.random(9), (rng.random(100),), SamplerOptions(mode="lively", guard=3)),
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)
        results = detail_many(jobs, workers=2)
        for job, result in zip(jobs, results):
            np.testing.assert_array_equal(result, detail_brute_force(job.blocked, job.references, **job.options.as_kwargs()))
