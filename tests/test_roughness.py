"""Lively version 4's finish (docs/algorithm.md rules 10 and 11): the Gaussian smoothing, drift removal
and the roughness match, against their definitions written out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pikupiku_usd.quality import channel_quality
from pikupiku_usd.sampler import DRIFT_WIDTH, ROUGHNESS_LADDER, ROUGHNESS_TARGET, roughness_match, smooth


def smooth_by_hand(x: np.ndarray, w: float) -> np.ndarray:
    reach = math.ceil(4 * w)
    out = np.empty(x.size)
    for t in range(x.size):
        num = den = 0.0
        for i in range(-reach, reach + 1):
            if 0 <= t + i < x.size:
                tap = math.exp(-i * i / (2 * w * w))
                num += tap * x[t + i]
                den += tap
        out[t] = num / den
    return out


@pytest.mark.parametrize("w", [0.6, 1.0, 1.5, 10.0])
@pytest.mark.parametrize("size", [1, 5, 40, 200])
def test_smooth_is_the_renormalised_gaussian(w, size):
    x = np.random.default_rng(size).normal(size=size)
    np.testing.assert_allclose(smooth(x, w), smooth_by_hand(x, w), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(smooth(np.full(size, 0.3), w), 0.3, rtol=1e-12)  # the ends renormalised
    np.testing.assert_array_equal(smooth(x, 0.0), x)


def _shot(rng, frames=300, fps=30.0):
    """A blocked curve with a long hold, and a reference that moves at its level."""
    b = np.interp(np.arange(frames), [0, 20, 280, 299], [0.0, 0.5, 0.5, 0.0])
    reference = 0.5 + np.cumsum(rng.normal(0, 0.004, 2000)) * 0.2
    return b, [np.clip(reference, 0, 1)], fps


def _in_range(curve: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The rule's clip: a weight's range, or the wider one the blocking or the sampled curve use."""
    return np.minimum(np.maximum(curve, min(0.0, b.min(), s.min())), max(1.0, b.max(), s.max()))


def test_undefined_ratio_leaves_the_detail_but_its_drift():
    rng = np.random.default_rng(1)
    b, _, fps = _shot(rng)
    s = b + rng.normal(0, 0.02, b.size) + 0.05 * np.sin(np.arange(b.size) / 40.0)
    found = roughness_match(b, s, [], fps)  # no reference: no ratio
    assert found.ratio is None and found.width == 0.0
    d = s - b
    np.testing.assert_allclose(found.curve, _in_range(b + d - smooth(d, DRIFT_WIDTH), b, s), rtol=0, atol=1e-15)


def test_a_rough_detail_gets_the_least_width_that_reaches_the_target():
    rng = np.random.default_rng(2)
    b, refs, fps = _shot(rng)
    # stretches of 20 frames of the reference's own motion, with a seam between each: rougher than it
    r = refs[0] - refs[0].mean()
    starts = rng.integers(0, r.size - 20, b.size // 20 + 1)
    s = b + np.concatenate([r[p : p + 20] for p in starts])[: b.size]
    found = roughness_match(b, s, refs, fps)
    d1 = (s - b) - smooth(s - b, DRIFT_WIDTH)
    ratio = lambda curve: channel_quality(b, curve, refs, fps=fps).hold_jerk_ratio  # noqa: E731
    assert found.ratio == pytest.approx(ratio(_in_range(b + d1, b, s))) and found.ratio > ROUGHNESS_TARGET
    assert found.width in ROUGHNESS_LADDER and 0 < found.width < ROUGHNESS_LADDER[-1]
    np.testing.assert_allclose(found.curve, _in_range(b + smooth(d1, found.width), b, s), rtol=0, atol=1e-15)
    assert ratio(found.curve) <= ROUGHNESS_TARGET
    narrower = [w for w in ROUGHNESS_LADDER if 0 < w < found.width]
    assert all(ratio(_in_range(b + smooth(d1, w), b, s)) > ROUGHNESS_TARGET for w in narrower)


def test_a_smooth_enough_detail_is_not_smoothed():
    rng = np.random.default_rng(3)
    b, refs, fps = _shot(rng)
    s = b + smooth(rng.normal(0, 0.002, b.size), 3.0)
    found = roughness_match(b, s, refs, fps)
    assert found.width == 0.0 and found.ratio is not None and found.ratio <= ROUGHNESS_TARGET


def test_the_finish_keeps_a_weight_in_0_to_1():
    # A curve that rests at 0 at its ends, detailed with take values that never go below 0: drift
    # removal alone would dip it below 0 (a weight Blender clamps, a rig may invert); the rule clips.
    rng = np.random.default_rng(4)
    _, refs, fps = _shot(rng)
    b = np.interp(np.arange(300), [0, 20, 250, 270, 299], [0.0, 0.5, 0.5, 0.0, 0.0])
    s = b + smooth(rng.normal(0, 0.01, b.size), 2.0)
    s[255:270] += 0.04  # the take sits above the blocking as it relaxes, then rests at 0 with it
    s = np.clip(s, 0.0, 1.0)
    s[270:] = 0.0
    d = s - b
    unclipped = b + d - smooth(d, DRIFT_WIDTH)
    assert unclipped.min() < 0.0  # the case this test is about
    found = roughness_match(b, s, refs, fps)
    assert found.curve.min() >= 0.0 and found.curve.max() <= 1.0
    assert np.count_nonzero(found.curve != unclipped) < b.size  # only the frames out of range move
