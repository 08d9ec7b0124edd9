"""docs/algorithm.md rule 6 in the pipeline: coverage (still, scale) and the trace guard, named everywhere."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pikupiku_usd import formats
from pikupiku_usd.cli import main
from pikupiku_usd.options import ChannelPolicy, SamplerOptions
from pikupiku_usd.pipeline.coverage import MAX_SCALE, STILL_SPREAD, coverage, strays, trace_error

from builders import MAP, blocked_stage, openface_csv

POLICY = ChannelPolicy()


# ---------------------------------------------------------------------------
# The rule, on arrays


def test_a_reference_that_does_not_move_is_still_and_checked_first():
    blocked = np.r_[np.zeros(10), np.full(30, 0.8), np.zeros(10)]
    flat = [np.full(200, 0.3)]  # p99 - p1 = 0: still (its scale would be 1 anyway)
    found = coverage(blocked, flat, SamplerOptions(), POLICY)
    assert (found.reason, found.scale) == ("still", 1.0)
    nearly = [np.r_[np.zeros(100), np.full(100, STILL_SPREAD / 2)]]  # scale would be huge: still wins
    assert coverage(blocked, nearly, SamplerOptions(), POLICY).reason == "still"
    moving = [np.r_[np.zeros(100), np.full(100, STILL_SPREAD * 2)]]
    assert coverage(blocked, moving, SamplerOptions(), POLICY).reason == "scale"
    # in paper mode too (rule 6 holds in both modes)
    assert coverage(blocked, flat, SamplerOptions(mode="paper"), POLICY).reason == "still"


def test_a_level_match_above_3x_is_scale_only_when_the_range_is_matched():
    blocked = np.r_[np.zeros(10), np.full(30, 0.9), np.zeros(10)]
    low = [np.tile(np.r_[np.zeros(20), np.full(20, 0.25)], 5)]  # new_hi 0.945 over p99 0.25: x3.78
    found = coverage(blocked, low, SamplerOptions(), POLICY)
    assert found.reason == "scale" and found.scale == pytest.approx(0.945 / 0.25)
    assert "x3.8 (more than x3)" in found.detail()
    assert coverage(blocked, low, SamplerOptions(range="reference"), POLICY).reason is None
    assert coverage(blocked, low, SamplerOptions(mode="paper"), POLICY).covered  # paper: range reference
    enough = [np.tile(np.r_[np.zeros(20), np.full(20, 0.945 / MAX_SCALE)], 5)]  # exactly 3x: covered
    assert coverage(blocked, enough, SamplerOptions(), POLICY).scale <= MAX_SCALE
    assert coverage(blocked, enough, SamplerOptions(), POLICY).covered


def test_coverage_detail_turns_the_check_off():
    blocked = np.r_[np.zeros(10), np.full(30, 0.9), np.zeros(10)]
    found = coverage(blocked, [np.full(200, 0.3)], SamplerOptions(), ChannelPolicy(coverage="detail"))
    assert found.covered


def test_trace_error_by_hand():
    blocked = np.array([0.0, 0.5, 0.5, 0.0])
    detailed = np.array([0.1, 0.5, 0.3, 0.0])  # RMS = sqrt((0.01 + 0.04) / 4) = 0.1118
    assert trace_error(blocked, detailed) == pytest.approx(np.sqrt(0.05 / 4) / 0.5)
    assert trace_error(np.full(4, 0.2), np.full(4, 0.25)) == pytest.approx(0.05 / 0.1)  # range floored at 0.1
    assert strays(blocked, detailed, ChannelPolicy(max_trace=0.2)) == pytest.approx(0.2236, abs=1e-4)
    assert strays(blocked, detailed, ChannelPolicy(max_trace=0.3)) is None
    assert strays(blocked, detailed, ChannelPolicy(max_trace=None)) is None


# ---------------------------------------------------------------------------
# Through the command line


@pytest.fixture
def scene(tmp_path):
    # AU12 (the smile) never moves in this take; AU26 (the jaw) does.
    lines = ["frame, face_id, timestamp, confidence, success, AU12_r, AU26_r"]
    moving = openface_csv(tmp_path / "moving.csv").read_text().splitlines()[1:]
    for row in moving:
        cells = row.split(", ")
        lines.append(", ".join(cells[:5] + ["1.50", cells[6]]))
    (tmp_path / "ref.csv").write_text("\n".join(lines) + "\n")
    blocked_stage(tmp_path / "blocked.usda")
    (tmp_path / "map.yaml").write_text(MAP)
    return tmp_path


def run(scene, *flags, name="out"):
    out, report = scene / f"{name}.usda", scene / f"{name}.json"
    code = main([str(scene / "blocked.usda"), str(out), "--map", str(scene / "map.yaml"), "--report", str(report), *flags])
    return code, out, json.loads(report.read_text()) if report.exists() else None


def test_a_channel_the_take_does_not_move_is_left_as_blocked_and_named(scene, capsys):
    code, out, report = run(scene, "--fallback", "none")  # rule 8 (the built-in take) off
    err = capsys.readouterr().err
    assert code == 0
    (blocked,), (detailed,) = formats.read(scene / "blocked.usda"), formats.read(out)
    smile = blocked.channels.index("mouthSmileLeft")
    np.testing.assert_array_equal(detailed.weights[:, smile], blocked.weights[:, smile])  # exactly as blocked
    assert "Left as blocked: 1 channel(s) the references do not move (Anim:mouthSmileLeft); add a take that moves them" in err
    assert [c["channel"] for c in report["channels"]] == ["jawOpen"]
    (left,) = [u for u in report["untouched"] if u["reason"] == "still"]
    assert left["channel"] == "mouthSmileLeft" and "do not move it" in left["detail"]
    record = report["provenance"]["left_as_blocked"]
    assert list(record) == ["/Root/Skel/Anim mouthSmileLeft"] and record["/Root/Skel/Anim mouthSmileLeft"]["reason"] == "still"
    # coverage: detail details it anyway (the trace guard off too, so it stays detailed)
    code, out, report = run(scene, "--coverage", "detail", "--max-trace", "none", "--fallback", "none", name="anyway")
    assert code == 0 and {c["channel"] for c in report["channels"]} == {"jawOpen", "mouthSmileLeft"}
    assert report["provenance"]["left_as_blocked"] == {}


def test_the_trace_guard_restores_a_channel_that_strays(scene, capsys):
    code, out, report = run(scene, "--max-trace", "0.001", "--coverage", "detail")
    err = capsys.readouterr().err
    assert code == 0 and report["channels"] == []
    assert {u["channel"]: u["reason"] for u in report["untouched"] if u["reason"] == "trace"} == {
        "jawOpen": "trace", "mouthSmileLeft": "trace"}
    assert "Left as blocked: 2 channel(s) whose detail strayed too far from the blocking (max_trace)" in err
    assert "raise --max-trace" in err
    (blocked,), (detailed,) = formats.read(scene / "blocked.usda"), formats.read(out)
    np.testing.assert_array_equal(detailed.weights, blocked.weights)
    detail = next(u["detail"] for u in report["untouched"] if u["channel"] == "jawOpen")
    assert "> max_trace 0.001" in detail and "restored to the blocked curve" in detail


def test_max_trace_in_the_map_per_channel(scene):
    text = MAP.replace("defaults: {", "defaults: {coverage: detail, ").replace("jawOpen: AU26", "jawOpen: {au: AU26, max_trace: 0.001}")
    (scene / "map.yaml").write_text(text.replace("mouthSmile_L: {au: AU12,", "mouthSmile_L: {au: AU12, max_trace: none,"))
    code, _, report = run(scene)
    assert code == 0
    assert [c["channel"] for c in report["channels"]] == ["mouthSmileLeft"]
    assert report["channels"][0]["policy"]["max_trace"] is None and report["channels"][0]["policy"]["coverage"] == "detail"
    assert [u["channel"] for u in report["untouched"] if u["reason"] == "trace"] == ["jawOpen"]


@pytest.mark.parametrize(
    "flags, message",
    [
        (("--max-trace", "0"), "argument --max-trace: expected a positive number or 'none', got '0'"),
        (("--max-trace", "nan"), "argument --max-trace: expected a positive number or 'none'"),
        (("--coverage", "sometimes"), "argument --coverage: invalid choice: 'sometimes'"),
    ],
)
def test_coverage_flags_are_checked(scene, capsys, flags, message):
    code, out, _ = run(scene, *flags)
    assert code == 2 and message in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize(
    "entry, message",
    [
        ("{au: AU26, max_trace: -1}", r"channels.jawOpen.max_trace: .*use a positive number"),
        ("{au: AU26, max_trace: off}", r"channels.jawOpen.max_trace: .*'none' to turn the check off"),
        ("{au: AU26, coverage: maybe}", r"channels.jawOpen.coverage: .*use 'skip' or 'detail'"),
    ],
)
def test_coverage_options_in_the_map_are_checked(scene, capsys, entry, message):
    (scene / "map.yaml").write_text(MAP.replace("jawOpen: AU26", f"jawOpen: {entry}"))
    code, out, _ = run(scene)
    err = capsys.readouterr().err
    assert code == 1 and not out.exists()
    assert len(err.strip().splitlines()) == 1
    import re

    assert re.search(message, err), err
