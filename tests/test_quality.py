"""Tests of pikupiku_usd.quality: each metric on small hand-computed cases, and the edges."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pikupiku_usd import quality
from pikupiku_usd.quality import (
    ChannelQuality,
    channel_quality,
    frozen_frames,
    hold_frames,
    hold_runs,
    in_level_band,
    ks_distance,
    periodicity,
    summarize,
    third_differences,
)

FPS = 30.0


def alternating(level: float, amplitude: float, frames: int) -> np.ndarray:
    """``level + amplitude * (-1)^t``: every third difference is ``+-8 * amplitude``."""
    return level + amplitude * (-1.0) ** np.arange(frames)


# ---------------------------------------------------------------------------
# Building blocks


def test_hold_frames_need_a_still_blocked_curve_on_both_sides_above_the_floor():
    # slopes per second: 3, 0, 0, 3, 0  -> only frame 2 is still on both sides;
    # the last frame has one side only
    blocked = np.array([0.0, 0.1, 0.1, 0.1, 0.2, 0.2])
    assert hold_frames(blocked, FPS).tolist() == [False, False, True, False, False, False]
    # the value must be above 0.05
    assert not hold_frames(np.full(5, 0.05), FPS).any()
    assert hold_frames(np.full(5, 0.0625), FPS).tolist() == [False, True, True, True, False]


def test_hold_slope_is_per_second_so_fps_counts():
    blocked = 0.5 + 0.001 * np.arange(6)  # 0.001 a frame
    assert hold_frames(blocked, 30.0)[1:-1].all()  # 0.03 per second: still
    assert not hold_frames(blocked, 60.0).any()  # 0.06 per second: moving


def test_frozen_frames_are_steps_below_1e_4_and_frame_0_never():
    curve = np.array([0.5, 0.5, 0.50005, 0.5002, 0.5002])
    assert frozen_frames(curve).tolist() == [False, True, True, False, True]


def test_third_difference_of_a_cubic_is_6():
    x = np.arange(6, dtype=float) ** 3
    assert third_differences(x).tolist() == [6.0, 6.0, 6.0]


def test_third_differences_only_over_runs_of_4_masked_frames():
    x = np.array([0.0, 1.0, 8.0, 27.0, 64.0, 0.0, 0.0, 0.0, 5.0])
    mask = np.array([True, True, True, True, True, False, True, True, True])
    # runs ending at 3 and 4 only; frames 6..8 are three, not four
    assert third_differences(x, mask).tolist() == [6.0, 6.0]
    # a hand-worked non-polynomial case: 5 - 3*2 + 3*(-1) - 4 = -8
    assert third_differences(np.array([4.0, -1.0, 2.0, 5.0])).tolist() == [-8.0]


def test_level_band_is_within_the_band_of_any_level():
    values = np.array([0.375, 0.625, 0.75, 0.25, 0.0, 1.0])
    assert in_level_band(values, np.array([0.5, 0.5]), 0.125).tolist() == [True, True, False, False, False, False]
    assert in_level_band(values, np.array([0.5, 1.0]), 0.125).tolist() == [True, True, False, False, False, True]
    assert not in_level_band(values, np.array([])).any()


def test_ks_distance_of_two_tiny_samples():
    # ECDFs: at 3, F_a = 1 and F_b = 2/4
    assert ks_distance([1.0, 2.0, 3.0], [2.0, 3.0, 4.0, 5.0]) == pytest.approx(0.5)
    assert ks_distance([1.0, 2.0], [3.0, 4.0]) == pytest.approx(1.0)
    assert ks_distance([1.0, 2.0], [2.0, 1.0]) == pytest.approx(0.0)
    assert ks_distance([], [1.0]) is None


# ---------------------------------------------------------------------------
# channel_quality


def test_trace_jumps_and_range():
    blocked = np.array([0.0, 0.5, 1.0, 0.5])
    detailed = np.array([0.1, 0.5, 0.7, 0.5])
    q = channel_quality(blocked, detailed, [np.linspace(0.0, 0.5, 20)], fps=FPS)
    assert q.trace_rms == pytest.approx(math.sqrt((0.01 + 0.09) / 4))
    assert q.trace_max == pytest.approx(0.3)
    assert q.blocked_range == 1.0
    assert q.trace_rms_over_range == pytest.approx(math.sqrt(0.025))
    assert q.start_jump == pytest.approx(0.1)
    assert q.end_jump == 0.0
    assert q.frames == 4


def test_reference_coverage_and_range_scale():
    blocked = np.array([0.2, 0.6, 1.0])
    refs = [np.array([0.0, 0.4]), np.array([0.3, 0.8, 0.5])]
    q = channel_quality(blocked, blocked, refs, fps=FPS, range_scale=1.3125)
    assert q.reference_frames == 5
    assert (q.reference_min, q.reference_max) == (0.0, 0.8)
    assert q.reference_coverage == pytest.approx(0.6 / 0.8)  # [0.2, 1.0] within [0, 0.8]
    assert q.range_scale == 1.3125
    const = channel_quality(np.full(3, 0.9), np.full(3, 0.9), refs, fps=FPS)
    assert const.reference_coverage == 0.0 and const.trace_rms_over_range is None
    assert channel_quality(np.full(3, 0.5), np.full(3, 0.5), refs, fps=FPS).reference_coverage == 1.0


def test_frozen_hold_fraction_counts_only_hold_frames():
    # blocked: a ramp (frames 0..3) then a hold at 0.5 (frames 4..11; frames 5..10 are hold)
    blocked = np.concatenate([np.linspace(0.0, 0.5, 5)[:-1], np.full(8, 0.5)])
    detailed = blocked.copy()
    detailed[7] += 0.01  # frames 7 and 8 move; 5, 6, 9, 10 are frozen
    q = channel_quality(blocked, detailed, [], fps=FPS)
    assert q.hold_frames == 6
    assert q.frozen_hold_fraction == pytest.approx(4 / 6)
    # the ramp's frames do not count, frozen or not
    flat_ramp = detailed.copy()
    flat_ramp[:4] = 0.0
    assert channel_quality(blocked, flat_ramp, [], fps=FPS).frozen_hold_fraction == pytest.approx(4 / 6)


def test_hold_jerk_ratio_against_the_reference_at_the_hold_levels():
    blocked = np.full(12, 0.5)  # hold frames 1..10: 7 runs of 4
    detailed = alternating(0.5, 0.01, 12)  # third differences +-0.08
    near = alternating(0.5, 0.02, 33)  # 30 runs, third differences +-0.16
    far = alternating(0.9, 0.2, 50)  # outside the 0.1 band: ignored
    q = channel_quality(blocked, detailed, [near, far], fps=FPS)
    assert q.hold_jerk == pytest.approx(0.08)
    assert q.reference_jerk == pytest.approx(0.16)
    assert q.reference_jerk_runs == 30
    assert q.hold_jerk_ratio == pytest.approx(0.5)


def test_hold_jerk_ratio_undefined_below_30_reference_runs():
    blocked = np.full(12, 0.5)
    q = channel_quality(blocked, alternating(0.5, 0.01, 12), [alternating(0.5, 0.02, 32)], fps=FPS)
    assert q.reference_jerk_runs == 29
    assert q.reference_jerk == pytest.approx(0.16)
    assert q.hold_jerk_ratio is None


def test_reference_runs_do_not_cross_references_or_leave_the_band():
    blocked = np.full(12, 0.5)
    # two references of 20 frames: 17 runs each, none across them
    refs = [alternating(0.5, 0.02, 20), alternating(0.5, 0.02, 20)]
    assert channel_quality(blocked, blocked, refs, fps=FPS).reference_jerk_runs == 34
    # a value out of the band breaks the runs through it: 40 frames, frame 20 out -> 17 + 16
    ref = alternating(0.5, 0.02, 40)
    ref[20] = 0.75
    assert channel_quality(blocked, blocked, [ref], fps=FPS).reference_jerk_runs == 33


def test_realism_ks_and_its_split_half_floor():
    blocked = np.full(6, 0.5)  # hold frames 1..4
    detailed = np.array([0.5, 0.5, 0.5, 0.5625, 0.5625, 0.5])  # hold steps 0, 0, 1/16, 0
    # reference steps (all in the band): 0, 0, 0, 1/16, 1/16, 1/16
    ref = np.array([0.5, 0.5, 0.5, 0.5, 0.5625, 0.5, 0.5625])
    q = channel_quality(blocked, detailed, [ref], fps=FPS)
    assert (q.hold_steps, q.reference_steps) == (4, 6)
    # ECDFs at 0: 3/4 vs 3/6
    assert q.realism_ks == pytest.approx(0.25)
    assert q.realism_floor == pytest.approx(1.0)  # halves {0, 0, 0} and {1/16, 1/16, 1/16}
    assert q.reference_frozen_fraction == pytest.approx(0.5)


def test_reference_steps_need_both_frames_in_the_band():
    blocked = np.full(6, 0.5)
    ref = np.array([0.5, 0.5, 0.75, 0.75, 0.5, 0.5])  # 0.75 is out of the band of 0.5
    q = channel_quality(blocked, blocked, [ref], fps=FPS)
    assert q.reference_steps == 2  # 0.5 -> 0.5 twice
    assert q.reference_frozen_fraction == 1.0


# ---------------------------------------------------------------------------
# Edges: defined where they can be, None (never NaN) where not, no warnings


def _json(q: ChannelQuality) -> dict:
    return json.loads(json.dumps(q.as_dict(), allow_nan=False))


def test_no_hold_frames():
    ramp = np.linspace(0.0, 1.0, 30)
    q = channel_quality(ramp, ramp + 0.01, [np.linspace(0.0, 1.0, 50)], fps=FPS)
    assert q.hold_frames == 0
    assert q.frozen_hold_fraction is None and q.hold_jerk is None and q.hold_jerk_ratio is None
    assert q.realism_ks is None and q.realism_floor is None and q.reference_frozen_fraction is None
    assert _json(q)["trace_rms"] == pytest.approx(0.01)
    assert summarize([("ramp", q)]).text() == "Holds: no hold frames in the blocked curves (nothing held still above 0.05)."


def test_empty_references():
    blocked = np.full(8, 0.5)
    q = channel_quality(blocked, blocked, [], fps=FPS)
    d = _json(q)
    assert d["reference_frames"] == 0 and d["reference_coverage"] is None and d["reference_min"] is None
    assert d["frozen_hold_fraction"] == 1.0 and d["realism_ks"] is None and d["hold_jerk_ratio"] is None
    q2 = channel_quality(blocked, blocked, [np.zeros(0), np.array([0.5])], fps=FPS)
    assert q2.reference_steps == 0 and q2.reference_jerk_runs == 0 and q2.reference_frames == 1


def test_constant_curves_and_a_still_reference():
    blocked = np.full(40, 0.5)
    q = channel_quality(blocked, blocked, [np.full(40, 0.5)], fps=FPS)
    assert q.hold_jerk == 0.0 and q.reference_jerk == 0.0
    assert q.hold_jerk_ratio is None  # 0 / 0
    assert q.realism_ks == 0.0 and q.realism_floor == 0.0
    assert q.trace_rms == 0.0 and q.trace_rms_over_range is None
    assert all(v is None or math.isfinite(v) for k, v in _json(q).items() if k != "periodicity_runs")


def test_one_frame():
    q = channel_quality([0.5], [0.6], [[0.5]], fps=FPS)
    assert q.hold_frames == 0 and q.start_jump == pytest.approx(0.1) and q.end_jump == pytest.approx(0.1)
    _json(q)


@pytest.mark.parametrize(
    "blocked, detailed, refs, fps",
    [
        ([0.5, 0.5], [0.5], [], FPS),
        ([], [], [], FPS),
        ([[0.5]], [[0.5]], [], FPS),
        ([0.5, float("nan")], [0.5, 0.5], [], FPS),
        ([0.5, 0.5], [0.5, 0.5], [[0.5, float("inf")]], FPS),
        ([0.5, 0.5], [0.5, 0.5], [], 0.0),
        ([0.5, 0.5], [0.5, 0.5], [], float("nan")),
    ],
)
def test_bad_arguments_are_refused(blocked, detailed, refs, fps):
    with pytest.raises(ValueError, match="^quality: "):
        channel_quality(blocked, detailed, refs, fps=fps)


# ---------------------------------------------------------------------------
# summarize


def _q(**changes) -> ChannelQuality:
    base = channel_quality(np.full(8, 0.5), np.full(8, 0.5), [], fps=FPS)
    return quality.ChannelQuality(**{**base.__dict__, **changes})


def test_summary_means_medians_and_worst_with_its_channel():
    qs = [
        ("a", _q(frozen_hold_fraction=0.1, hold_jerk_ratio=0.8, start_jump=0.02, reference_frozen_fraction=0.05)),
        ("b", _q(frozen_hold_fraction=0.4, hold_jerk_ratio=0.3, start_jump=0.01, reference_frozen_fraction=0.07)),
        ("c", _q(frozen_hold_fraction=None, hold_jerk_ratio=None, start_jump=0.06, reference_frozen_fraction=None)),
        ("d", _q(frozen_hold_fraction=0.1, hold_jerk_ratio=1.1, start_jump=0.0, reference_frozen_fraction=0.06)),
    ]
    s = summarize(qs)
    assert s.channels == 4
    frozen = s["frozen_hold_fraction"]
    assert (frozen.count, frozen.mean, frozen.median, frozen.worst, frozen.worst_channel) == (
        3, pytest.approx(0.2), pytest.approx(0.1), 0.4, "b",
    )
    jerk = s["hold_jerk_ratio"]  # less motion is worse
    assert (jerk.median, jerk.worst, jerk.worst_channel) == (pytest.approx(0.8), 0.3, "b")
    start = s["start_jump"]
    assert (start.mean, start.worst, start.worst_channel) == (pytest.approx(0.0225), 0.06, "c")
    assert s.text() == (
        "Holds: 20% of hold frames frozen (reference 6%); hold jerk 0.80x the reference's (median); "
        "least alive: b (40% frozen); loops: no moving hold of 60 frames or more"
    )
    d = json.loads(json.dumps(s.as_dict(), allow_nan=False))
    assert d["metrics"]["frozen_hold_fraction"]["worst_channel"] == "b"
    assert d["metrics"]["realism_ks"] == {"count": 0, "mean": None, "median": None, "worst": None, "worst_channel": None}


def test_summary_text_without_a_comparable_reference():
    s = summarize([("x", _q(frozen_hold_fraction=0.5, hold_jerk_ratio=None, reference_frozen_fraction=None))])
    assert s.text() == (
        "Holds: 50% of hold frames frozen; hold jerk not comparable (too little reference at the hold levels); "
        "least alive: x (50% frozen); loops: no moving hold of 60 frames or more"
    )


def test_summary_of_nothing():
    s = summarize([])
    assert s.channels == 0 and s["trace_max"].mean is None
    assert s.text().startswith("Holds: no hold frames")


# ---------------------------------------------------------------------------
# periodicity


def _periodicity_by_the_definition(detail: np.ndarray) -> float:
    """The issue's definition, one lag at a time in plain Python."""
    n = detail.size
    t = np.arange(n, dtype=np.float64)
    a, b = np.polyfit(t, detail, 1)
    d = [float(x - (a * i + b)) for i, x in enumerate(detail)]
    best = -math.inf
    for lag in range(8, n // 2 + 1):
        num = sum(d[i] * d[i + lag] for i in range(n - lag))
        den = math.sqrt(sum(d[i] ** 2 for i in range(n - lag)) * sum(d[i + lag] ** 2 for i in range(n - lag)))
        best = max(best, num / den if den > 0 else 0.0)
    return best


def test_periodicity_matches_the_definition_lag_by_lag():
    rng = np.random.default_rng(4)
    for n in (16, 17, 60, 123):
        detail = np.cumsum(rng.normal(0.0, 0.01, n)) + 0.002 * np.arange(n)
        assert periodicity(detail) == pytest.approx(_periodicity_by_the_definition(detail), abs=1e-12)


def test_a_replayed_stretch_scores_near_1_and_noise_low():
    rng = np.random.default_rng(7)
    stretch = rng.normal(0.0, 0.01, 23)
    replayed = np.tile(stretch, 8)[:180]  # the same 23 frames again and again
    assert periodicity(replayed) > 0.95
    half = rng.normal(0.0, 0.01, 90)
    assert periodicity(np.concatenate([half, half])) > 0.95  # the longest lag, half the run, counts
    assert periodicity(np.concatenate([half, half, [0.02]])) > 0.95
    assert periodicity(rng.normal(0.0, 0.01, 300)) < 0.3


def test_periodicity_ignores_the_line_and_is_undefined_when_nothing_moves():
    rng = np.random.default_rng(1)
    noise = rng.normal(0.0, 0.01, 120)
    ramp = 0.3 * np.arange(120) / 119.0
    assert periodicity(noise + ramp) == pytest.approx(periodicity(noise), abs=1e-9)
    assert periodicity(ramp) is None and periodicity(np.zeros(100)) is None
    assert periodicity(noise[:15]) is None  # half of 15 frames is below the shortest lag, 8
    assert periodicity(noise[:16]) is not None


def test_hold_runs_are_maximal_runs_of_hold_frames_of_60_or_more():
    blocked = np.concatenate([np.full(70, 0.5), np.linspace(0.5, 0.9, 10), np.full(59, 0.9), np.linspace(0.9, 0.2, 10), np.full(80, 0.2)])
    mask = hold_frames(blocked, FPS)
    runs = hold_runs(blocked, FPS)
    assert runs == [(1, 70), (149, 228)]  # the hold at 0.9 has 59 hold frames (80 .. 138): too short
    for start, stop in runs:
        assert mask[start:stop].all() and not mask[start - 1] and (stop == mask.size or not mask[stop])
    assert hold_runs(blocked, FPS, min_frames=50) == [(1, 70), (80, 139), (149, 228)]
    assert hold_runs(np.full(70, 0.03), FPS) == []  # still, but at the neutral face


def test_channel_periodicity_mean_and_worst_over_its_runs():
    rng = np.random.default_rng(3)
    blocked = np.concatenate([np.full(100, 0.4), np.linspace(0.4, 0.8, 20), np.full(120, 0.8)])
    stretch = rng.normal(0.0, 0.01, 19)
    detail = rng.normal(0.0, 0.01, blocked.size)
    detail[120:239] = np.tile(stretch, 7)[:119]  # the second hold loops
    q = channel_quality(blocked, blocked + detail, [], fps=FPS)
    first, second = q.periodicity_runs
    assert (first.start, first.frames, second.start, second.frames) == (1, 99, 120, 119)
    assert first.periodicity == pytest.approx(periodicity(detail[1:100]))
    assert first.periodicity < 0.4 < 0.95 < second.periodicity
    assert q.periodicity == pytest.approx((first.periodicity + second.periodicity) / 2)
    assert q.periodicity_worst == second.periodicity
    d = _json(q)
    assert d["periodicity_runs"][1] == {"start": 120, "frames": 119, "periodicity": pytest.approx(second.periodicity)}
    assert d["periodicity_worst"] == pytest.approx(second.periodicity)

    s = summarize([("loop", q), ("calm", channel_quality(blocked, blocked + detail * 0.5 * (np.arange(blocked.size) < 120), [], fps=FPS))])
    runs = s["periodicity"]
    assert runs.count == 3  # over runs: two of "loop", one of "calm" (its second hold does not move)
    assert runs.mean == pytest.approx((first.periodicity * 2 + second.periodicity) / 3)
    assert (runs.worst, runs.worst_channel) == (second.periodicity, "loop")
    assert s.text().endswith(f"; loops: mean {runs.mean:.2f}, worst {second.periodicity:.2f} (loop)")


def test_a_channel_without_a_long_hold_has_no_periodicity():
    rng = np.random.default_rng(5)
    short = np.concatenate([np.full(50, 0.5), np.linspace(0.5, 0.1, 30), np.full(50, 0.6)])
    q = channel_quality(short, short + rng.normal(0.0, 0.01, short.size), [], fps=FPS)
    assert q.hold_frames > 0 and q.periodicity_runs == ()
    assert q.periodicity is None and q.periodicity_worst is None
    d = _json(q)
    assert d["periodicity"] is None and d["periodicity_runs"] == []
    still = np.full(100, 0.5)
    q = channel_quality(still, still, [], fps=FPS)  # left as blocked: a run, but no detail to score
    assert [(r.start, r.frames, r.periodicity) for r in q.periodicity_runs] == [(1, 98, None)]
    assert q.periodicity is None
    assert summarize([("still", q)])["periodicity"].count == 0
