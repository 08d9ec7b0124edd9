"""Twins in the pipeline (docs/algorithm.md rule 7's conditions): which pairs are coupled, and the twin measure."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pikupiku_usd import formats
from pikupiku_usd.cli import main
from pikupiku_usd.options import ChannelPolicy, SamplerOptions
from pikupiku_usd.pipeline.twins import Candidate, pair_twins, side_of
from pikupiku_usd.quality import twin_quality
from pikupiku_usd.reference.library import Segment
from pikupiku_usd.sampler import joint_steps

from reference_builders import llf_lines, timecode, write
from usd_builders import AnimSpec, dense_samples, write_stage

TWINS = ChannelPolicy(couple="twins")


def candidate(name, options=SamplerOptions(), policy=TWINS, sources=((0, 0, 100),)):
    return Candidate(name, options, policy, tuple(Segment((f, s), np.zeros(n)) for f, s, n in sources))


@pytest.mark.parametrize(
    "name, expected",
    [
        ("mouthSmileLeft", ("mouthsmile", "left")),
        ("browDown_R", ("browdown", "right")),
        ("Face:eyeBlink_L", ("eyeblink", "left")),
        ("eyeBlink.L", ("eyeblink", "left")),
        ("jawOpen", None),
        ("mouthFunnel", None),
        ("Left", None),
    ],
)
def test_sides_by_normalised_name(name, expected):
    assert side_of(name) == expected


def test_twins_pair_by_normalised_names_left_first():
    names = ["jawOpen", "mouthSmile_R", "browDownLeft", "Face:mouthSmile_L", "browDownRight", "eyeBlinkLeft"]
    pairs = pair_twins([candidate(n) for n in names])
    assert [(names[p.a], names[p.b], p.coupled) for p in pairs] == [
        ("browDownLeft", "browDownRight", True), ("Face:mouthSmile_L", "mouthSmile_R", True)]


def test_two_spellings_on_one_side_pair_with_none():
    pairs = pair_twins([candidate(n) for n in ("browDown_L", "browDownLeft", "browDown_R")])
    assert pairs == []


@pytest.mark.parametrize(
    "right, note",
    [
        (candidate("smileRight", options=SamplerOptions(alpha=0.8)), "their sampler options differ (alpha 0.9 / 0.8)"),
        (candidate("smileRight", options=SamplerOptions(seed=5)), None),  # each twin has its own seed
        (candidate("smileRight", policy=ChannelPolicy(couple="none")), "smileRight has couple none"),
        (candidate("smileRight", sources=((0, 0, 99),)), "not the same recording segments"),
        (candidate("smileRight", sources=((1, 0, 100),)), "not the same recording segments"),
        (candidate("smileRight", sources=((0, 0, 100), (0, 1, 20))), "not the same recording segments"),
        (candidate("smileRight", policy=ChannelPolicy(couple="twins", strength=0.5)), None),
    ],
)
def test_a_pair_that_fails_a_condition_is_detailed_alone_with_a_note(right, note):
    (pair,) = pair_twins([candidate("smileLeft", options=SamplerOptions(seed=1)), right])
    assert (pair.a, pair.b) == (0, 1)
    if note is None:
        assert pair.coupled
    else:
        assert not pair.coupled and note in pair.note


def test_twin_quality_by_hand():
    t = np.arange(60)
    blocked = np.r_[np.linspace(0, 0.6, 10), np.full(50, 0.6)]
    wiggle = 0.01 * np.sin(t * 0.7)
    joint = joint_steps(blocked, blocked, 5, 0.05)
    q = twin_quality(blocked, blocked, blocked + wiggle, blocked + wiggle, [np.sin(t)], [np.sin(t)], fps=30,
                     joint=joint, coupled=True)
    assert q.step_correlation == pytest.approx(1.0) and q.reference_correlation == pytest.approx(1.0)
    assert q.joint_fraction == 1.0 and q.alike and q.hold_frames == 49  # frames 10 .. 58: still on both sides
    q = twin_quality(blocked, blocked, blocked + wiggle, blocked - wiggle, [np.sin(t)], [np.cos(t[:-1])], fps=30,
                     joint=np.zeros(60, bool), coupled=False)
    assert q.step_correlation == pytest.approx(-1.0) and q.reference_correlation is None  # not the same segments
    assert q.joint_fraction == 0.0 and not q.alike and not q.coupled
    # a twin that does not move over the holds: no correlation
    assert twin_quality(blocked, blocked, blocked, blocked + wiggle, [], [], fps=30, joint=joint, coupled=True).step_correlation is None


# ---------------------------------------------------------------------------
# Through the command line

CHANNELS = ("mouthSmileLeft", "mouthSmileRight", "browDown_L", "browDown_R", "jawOpen")
MAP = """\
version: 1
defaults: {window: 9, alpha: 0.7, k: 3}
references: [take.csv]
channels:
  mouthSmileLeft: {au: null}
  mouthSmileRight: {au: null}
  browDown_L: {au: null}
  browDown_R: {au: null}
  jawOpen: {au: null}
"""


@pytest.fixture
def scene(tmp_path):
    rng = np.random.default_rng(2)
    frames = 120
    keys = np.interp(np.arange(frames), [0, 15, 90, 110, 119], [0, 0.7, 0.7, 0.1, 0.1])
    weights = np.stack([keys, keys, keys * 0.9, keys * 0.3, keys * 0.5], axis=1)  # brows: the right side at 0.3x
    write_stage(tmp_path / "blocked.usda", animations=[AnimSpec(blend_shapes=CHANNELS, samples=dense_samples(weights))],
                time_codes_per_second=30, frames_per_second=30)
    # A Live Link Face take (60 fps rows) whose twins move together, with a little independent noise.
    n = 900
    base = np.clip(np.interp(np.arange(n), np.sort(rng.integers(0, n, 40)), rng.random(40)), 0, 1)
    take = np.stack([np.clip(base + rng.normal(0, 0.002, n), 0, 1) for _ in range(4)] + [base[::-1]], axis=1)
    names = ("MouthSmileLeft", "MouthSmileRight", "BrowDownLeft", "BrowDownRight", "JawOpen")
    write(tmp_path / "take.csv", llf_lines([timecode(i / 60) for i in range(n)], take, names=names))
    (tmp_path / "map.yaml").write_text(MAP)
    return tmp_path


def run(scene, *flags, name="out"):
    out, report = scene / f"{name}.usda", scene / f"{name}.json"
    code = main([str(scene / "blocked.usda"), str(out), "--map", str(scene / "map.yaml"), "--report", str(report),
                 "--max-trace", "none", *flags])
    weights = formats.read(out)[0] if code == 0 else None
    return code, weights, json.loads(report.read_text()) if code == 0 else None


def test_twins_blocked_alike_move_together(scene, capsys):
    code, out, report = run(scene)
    err = capsys.readouterr().err
    assert code == 0
    smile_l, smile_r = (out.weights[:, out.channels.index(c)] for c in ("mouthSmileLeft", "mouthSmileRight"))
    pairs = {(t["a"], t["b"]): t for t in report["twins"]}
    assert set(pairs) == {("mouthSmileLeft", "mouthSmileRight"), ("browDown_L", "browDown_R")}
    smiles, brows = pairs[("mouthSmileLeft", "mouthSmileRight")], pairs[("browDown_L", "browDown_R")]
    assert smiles["coupled"] and smiles["joint_fraction"] == 1.0 and smiles["note"] is None
    assert brows["coupled"] and brows["joint_fraction"] < 0.3  # the right brow is blocked at 0.3x: mostly alone
    # every frame joint: one position for both at every frame, so the steps are the take's own twins'
    assert smiles["step_correlation"] > 0.9 and smiles["reference_correlation"] > 0.9
    channels = {c["channel"]: c for c in report["channels"]}
    assert channels["mouthSmileLeft"]["twin"] == "mouthSmileRight" and channels["jawOpen"]["twin"] is None
    assert report["provenance"]["channels"]["/Root/Skel/Anim mouthSmileRight"]["twin"] == "mouthSmileLeft"
    assert "Twins: detail steps correlate" in err and "over 2 pair(s); " in err
    # Alone (couple none), each twin draws with its own generator (k = 3): they twitch apart.
    code, alone, report = run(scene, "--couple", "none", name="alone")
    assert code == 0 and all(not t["coupled"] and t["note"] == f"{t['a']} has couple none" for t in report["twins"])
    a, b = (alone.weights[:, alone.channels.index(c)] for c in ("mouthSmileLeft", "mouthSmileRight"))
    together = {(t["a"]): t["step_correlation"] for t in report["twins"]}
    assert together["mouthSmileLeft"] < smiles["step_correlation"]
    assert np.abs(a - b).max() > np.abs(smile_l - smile_r).max()


def test_a_tolerance_of_0_couples_only_equal_blocking(scene):
    code, _, report = run(scene, "--couple-tolerance", "0")
    pairs = {t["a"]: t for t in report["twins"]}
    assert pairs["mouthSmileLeft"]["joint_fraction"] == 1.0 and pairs["browDown_L"]["joint_fraction"] < 0.1
    code, _, report = run(scene, "--couple-tolerance", "5", name="wide")
    assert all(t["joint_fraction"] == 1.0 for t in report["twins"])
    assert all(c["options"]["couple_tolerance"] == 5.0 for c in report["channels"])


def test_twins_with_other_options_are_detailed_alone_with_a_note(scene):
    (scene / "map.yaml").write_text(MAP.replace("mouthSmileRight: {au: null}", "mouthSmileRight: {au: null, alpha: 0.8}"))
    code, _, report = run(scene)
    smiles = next(t for t in report["twins"] if t["a"] == "mouthSmileLeft")
    assert code == 0 and not smiles["coupled"] and "their sampler options differ (alpha 0.7 / 0.8)" in smiles["note"]


def test_paper_mode_details_each_channel_alone(scene, capsys):
    code, _, report = run(scene, "--mode", "paper")
    assert code == 0 and all(not t["coupled"] for t in report["twins"])
    assert all(c["policy"]["couple"] == "none" for c in report["channels"])
    code, _, _ = run(scene, "--mode", "paper", "--couple", "twins", name="refused")
    err = capsys.readouterr().err
    assert code == 1 and "couple twins given with mode paper" in err and "use mode lively" in err
    assert not (scene / "refused.usda").exists()
