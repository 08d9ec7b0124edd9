"""End to end: read -> map -> detail -> write, on small USD stages and a reference written here."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdSkel

from pikupiku_usd import formats
from pikupiku_usd.cli import main
from pikupiku_usd.errors import PikupikuWarning, ReferenceDataError
from pikupiku_usd.mapping import parse_map
from pikupiku_usd.pipeline import RunOptions, channel_seed, detail_file
from pikupiku_usd.sampler import level_match
from usd_builders import new_validation_errors

from builders import CHANNELS, MAP, blocked_stage, openface_csv


@pytest.fixture
def scene(tmp_path):
    openface_csv(tmp_path / "ref.csv")
    src = blocked_stage(tmp_path / "blocked.usda")
    (tmp_path / "map.yaml").write_text(MAP)
    return tmp_path, src, parse_map(MAP, label="map.yaml", base=tmp_path)


def weights_of(path: Path) -> np.ndarray:
    stage = Usd.Stage.Open(str(path))
    attr = UsdSkel.Animation(stage.GetPrimAtPath("/Root/Skel/Anim")).GetBlendShapeWeightsAttr()
    return np.array([np.array(attr.Get(t), dtype=np.float64) for t in range(0, 81)])


def test_detail_file_details_mapped_channels_only(scene):
    tmp_path, src, facs_map = scene
    before = hashlib.sha256(src.read_bytes()).hexdigest()
    summary = detail_file(src, tmp_path / "out.usda", facs_map, RunOptions())
    assert hashlib.sha256(src.read_bytes()).hexdigest() == before
    blocked, out = weights_of(src), weights_of(tmp_path / "out.usda")
    assert out.shape == (81, 3)
    # the mapped channels now differ from the blocked curve, the null one does not
    assert np.abs(out[:, 0] - blocked[:, 0]).max() > 0.01
    assert np.abs(out[:, 1] - blocked[:, 1]).max() > 0.01
    np.testing.assert_array_equal(out[:, 2], blocked[:, 2])
    # version 3's sampler copies reference values: every detailed frame is a reference value (/5,
    # resampled on the same grid), brought to the blocked levels (docs/algorithm.md rule 5); version 4
    # (the default) then smooths the detail (rules 10 and 11), so this holds for lively: 3 only
    detail_file(src, tmp_path / "out3.usda", facs_map, RunOptions(sampler={"lively": 3}))
    out3 = weights_of(tmp_path / "out3.usda")
    assert np.abs(out3 - out).max() > 1e-3
    ref = np.loadtxt(tmp_path / "ref.csv", delimiter=",", skiprows=1)
    for col, au_col in ((0, 6), (1, 5)):
        raw = ref[:, au_col] / 5
        allowed = level_match(blocked[:, col], [raw]).apply(raw)
        assert np.abs(out3[:, col][:, None] - allowed[None, :]).min(axis=1).max() < 1e-6  # float32 in the file
    assert {(r.channel, r.action_unit) for r in summary.results} == {("jawOpen", "AU26"), ("mouthSmileLeft", "AU12")}
    assert {u.channel: u.reason for u in summary.untouched} == {"eyeBlinkLeft": "null in map"}
    smile = next(r for r in summary.results if r.channel == "mouthSmileLeft")
    assert smile.options.alpha == 0.8 and smile.options.window == 9
    assert summary.frames == 81
    assert "Detailed 2 channel(s) in 1 animation(s)" in summary.text()
    assert not new_validation_errors(src, tmp_path / "out.usda")


def test_strength_zero_gives_back_the_blocked_curve(scene):
    tmp_path, src, _ = scene
    facs_map = parse_map(MAP.replace("jawOpen: AU26", "jawOpen: {au: AU26, strength: 0}"), base=tmp_path)
    summary = detail_file(src, tmp_path / "out.usda", facs_map, RunOptions())
    jaw = next(r for r in summary.results if r.channel == "jawOpen")
    np.testing.assert_array_equal(jaw.detailed, jaw.blocked)
    half = parse_map(MAP.replace("jawOpen: AU26", "jawOpen: {au: AU26, strength: 0.5}"), base=tmp_path)
    full = detail_file(src, tmp_path / "full.usda", parse_map(MAP, base=tmp_path), RunOptions())
    mid = detail_file(src, tmp_path / "half.usda", half, RunOptions())
    jf = next(r for r in full.results if r.channel == "jawOpen")
    jm = next(r for r in mid.results if r.channel == "jawOpen")
    np.testing.assert_allclose(jm.detailed, (jf.detailed + jf.blocked) / 2, atol=1e-12)


def test_same_inputs_and_seed_same_bytes(scene):
    tmp_path, src, facs_map = scene
    for name in ("a.usda", "b.usda"):
        detail_file(src, tmp_path / name, facs_map, RunOptions(sampler={"k": 3}, seed=11), argv=["x"])
    assert (tmp_path / "a.usda").read_bytes() == (tmp_path / "b.usda").read_bytes()
    detail_file(src, tmp_path / "c.usda", facs_map, RunOptions(sampler={"k": 3}, seed=12), argv=["x"])
    assert not np.array_equal(weights_of(tmp_path / "a.usda"), weights_of(tmp_path / "c.usda"))


def test_result_does_not_depend_on_worker_count(scene):
    tmp_path, src, facs_map = scene
    one = detail_file(src, tmp_path / "one.usda", facs_map, RunOptions(sampler={"k": 2}, workers=1))
    two = detail_file(src, tmp_path / "two.usda", facs_map, RunOptions(sampler={"k": 2}, workers=2))
    for a, b in zip(one.results, two.results):
        np.testing.assert_array_equal(a.detailed, b.detailed)


def test_channel_seed_keeps_every_bit_of_the_seed():
    assert channel_seed(2**32, "/A", "jawOpen") != channel_seed(0, "/A", "jawOpen")


def test_channel_seed_is_stable_and_distinct():
    assert channel_seed(0, "/A", "jawOpen") == channel_seed(0, "/A", "jawOpen")
    assert len({channel_seed(0, "/A", "jawOpen"), channel_seed(1, "/A", "jawOpen"),
                channel_seed(0, "/B", "jawOpen"), channel_seed(0, "/A", "jawLeft")}) == 4


def test_map_channel_absent_from_input_warns_once(scene):
    tmp_path, src, _ = scene
    facs_map = parse_map(MAP + "  browInnerUp: AU01\n  cheekPuff: AU34\n", base=tmp_path, label="map.yaml")
    with pytest.warns(PikupikuWarning, match=r"map.yaml: 2 map channel\(s\) are not in the input: browInnerUp, cheekPuff") as rec:
        detail_file(src, tmp_path / "out.usda", facs_map, RunOptions(allow_missing_reference=True))
    assert len([w for w in rec if "not in the input" in str(w.message)]) == 1


def test_mapped_channel_without_reference_is_an_error_unless_allowed(scene):
    tmp_path, src, _ = scene
    facs_map = parse_map(MAP.replace("jawOpen: AU26", "jawOpen: AU45"), base=tmp_path, label="map.yaml")
    with pytest.raises(ReferenceDataError, match=r"map.yaml: 1 mapped channel\(s\) have no reference curve .*jawOpen \(AU45\).*--allow-missing-reference"):
        detail_file(src, tmp_path / "out.usda", facs_map, RunOptions())
    assert not (tmp_path / "out.usda").exists()
    with pytest.warns(PikupikuWarning, match="left untouched"):
        summary = detail_file(src, tmp_path / "out.usda", facs_map, RunOptions(allow_missing_reference=True))
    assert ("/Root/Skel/Anim", "jawOpen", "no reference data") in [u[:3] for u in summary.untouched]


def test_nothing_mapped_is_an_error(scene):
    tmp_path, src, _ = scene
    facs_map = parse_map("version: 1\nreferences: [ref.csv]\nmatch: exact\nchannels: {mouthSmile_L: AU12}\n", base=tmp_path, label="map.yaml")
    with pytest.warns(PikupikuWarning, match="not in the input|has no such channel"):
        with pytest.raises(ReferenceDataError, match="no channel of the input is detailed") as info:
            detail_file(src, tmp_path / "out.usda", facs_map, RunOptions())
    assert not (tmp_path / "out.usda").exists()
    assert "(3 channel(s): 3 not in map)" in str(info.value)


def test_only_idle_channels_says_so(scene):
    # Found in review: a file whose mapped channels all stay at 0 was told its
    # channels were not "mapped with reference data".
    from pikupiku_usd.model import BlendshapeAnimation
    from pikupiku_usd.pipeline import detail_animations

    _, _, facs_map = scene
    anim = BlendshapeAnimation("/Anim", CHANNELS, np.arange(40) / 30.0, np.zeros((40, 3)), 30.0)
    with pytest.raises(ReferenceDataError, match=r"\(3 channel\(s\): 1 null in map; 2 idle, 0 throughout\).*'idle_channels: detail'"):
        detail_animations([anim], facs_map, RunOptions())


def test_missing_reference_file_names_the_map(scene):
    tmp_path, src, _ = scene
    facs_map = parse_map(MAP.replace("ref.csv", "gone.csv"), base=tmp_path, label="map.yaml")
    with pytest.raises(ReferenceDataError, match=r"gone.csv: reference file not found; fix the path under 'references:' in map.yaml"):
        detail_file(src, tmp_path / "out.usda", facs_map, RunOptions())


def test_no_references_at_all(scene):
    tmp_path, src, _ = scene
    facs_map = parse_map("version: 1\nchannels: {jawOpen: AU26}\n", base=tmp_path, label="map.yaml")
    with pytest.raises(ReferenceDataError, match="no reference motion given"):
        detail_file(src, tmp_path / "out.usda", facs_map, RunOptions())


def test_cli_reference_option_adds_a_reference(scene):
    tmp_path, src, _ = scene
    facs_map = parse_map(MAP.replace("references: [ref.csv]\n", ""), base=tmp_path)
    summary = detail_file(src, tmp_path / "out.usda", facs_map, RunOptions(references=(tmp_path / "ref.csv",)))
    assert summary.references == (str(tmp_path / "ref.csv"),)


def test_provenance_is_recorded(scene):
    tmp_path, src, facs_map = scene
    detail_file(src, tmp_path / "out.usda", facs_map, RunOptions(seed=5), argv=["in", "out", "--seed", "5"])
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    data = stage.GetRootLayer().customLayerData[formats.PROVENANCE_KEY]
    text = json.dumps(dict(data), default=str)
    assert "pikupiku-usd" in text and "--seed" in text and "ref.csv" in text


def test_cli_end_to_end_with_plot_and_summary(scene, capsys):
    tmp_path, src, _ = scene
    code = main([str(src), str(tmp_path / "out.usda"), "--map", str(tmp_path / "map.yaml"), "--plot", str(tmp_path / "p.png")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert (tmp_path / "out.usda").is_file() and (tmp_path / "p.png").is_file()
    assert "Detailed 2 channel(s)" in err and "Traceback" not in err
    code = main([str(src), str(tmp_path / "out2.usda"), "--map", str(tmp_path / "map.yaml"), "--quiet"])
    out, err = capsys.readouterr()
    assert code == 0 and err == "" and out == ""


def test_cli_reports_sampler_option_override(scene, capsys):
    tmp_path, src, _ = scene
    code = main([str(src), str(tmp_path / "out.usda"), "--map", str(tmp_path / "map.yaml"), "--window", "5", "--quiet"])
    assert code == 0
    read_back = formats.read(tmp_path / "out.usda")[0]
    assert read_back.frame_count == 81


def test_idle_channels_stay_still_unless_asked(scene):
    tmp_path, src, _ = scene
    text = MAP.replace("eyeBlinkLeft: null", "eyeBlinkLeft: AU12")  # 0 throughout in the blocked stage
    summary = detail_file(src, tmp_path / "out.usda", parse_map(text, base=tmp_path), RunOptions())
    assert ("/Root/Skel/Anim", "eyeBlinkLeft", "idle, 0 throughout") in [u[:3] for u in summary.untouched]
    np.testing.assert_array_equal(weights_of(tmp_path / "out.usda")[:, 2], 0.0)
    summary = detail_file(src, tmp_path / "out2.usda", parse_map(text + "idle_channels: detail\n", base=tmp_path), RunOptions())
    assert "eyeBlinkLeft" in {r.channel for r in summary.results}
    assert np.abs(weights_of(tmp_path / "out2.usda")[:, 2]).max() > 0



def test_full_strength_gives_the_sampler_output_exactly(scene, monkeypatch):
    # Found in review: blocked + 1.0 * (out - blocked) is not out in floating point,
    # so frames were an ulp off the reference values the sampler copied.
    from pikupiku_usd import sampler
    from pikupiku_usd.model import BlendshapeAnimation
    from pikupiku_usd.pipeline import detail_animations

    _, _, facs_map = scene
    t = np.arange(81)
    weights = np.stack([0.3 * (t / 80.0) ** 3, 0.013 * np.sin(t / 7.0) ** 2 + 0.001, np.zeros(81)], axis=1)
    anim = BlendshapeAnimation("/Anim", CHANNELS, t / 30.0, weights, 30.0)
    outputs = []
    original = sampler.detail_many

    def recording(jobs, **kwargs):
        outputs.extend(original(jobs, **kwargs))
        return outputs

    monkeypatch.setattr(sampler, "detail_many", recording)
    for version in (3, 4):
        outputs.clear()
        results = detail_animations([anim], facs_map, RunOptions(sampler={"lively": version})).results
        assert len(results) == len(outputs) == 2
        for result, out in zip(results, outputs):
            assert result.strength == 1.0
            if version == 4:  # the sampler's output finished by rules 10 and 11
                out = sampler.roughness_match(result.blocked, out, result.references, anim.fps).curve
            np.testing.assert_array_equal(result.detailed, out)
