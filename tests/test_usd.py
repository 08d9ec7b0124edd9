"""Tests of the USD adapter (pikupiku_usd.formats.usd) on built stages and the real files."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shutil
import struct
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pxr import Sdf, Tf, Usd, UsdUtils, Vt

from pikupiku_usd import formats
from pikupiku_usd._atomic import output_transaction
from pikupiku_usd.cli import main
from pikupiku_usd.errors import InputError, OutputError, PikupikuWarning
from pikupiku_usd.formats import PROVENANCE_KEY, _usd_write, usd
from pikupiku_usd.inspection import inspect_file

from usd_builders import (
    AnimSpec,
    build_stage,
    dense_samples,
    new_validation_errors,
    simple_animation,
    sparse_samples,
    validation_errors,
    write_stage,
    write_typed_animation,
)

F32 = dict(rtol=0, atol=1e-6)  # USD stores float32 weights
PROVENANCE = {"tool": "pikupiku-usd", "version": "0.0-test", "arguments": ["in.usda", "out.usda"], "options": {"window": 15}}


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def detailed(anims, fn=lambda w: np.clip(w * 0.5 + 0.125, 0, 1)):
    """The animations with new weights, as the pipeline hands them to ``write``."""
    return [dataclasses.replace(a, weights=fn(np.array(a.weights))) for a in anims]


def authored_samples(path, prim_path, attr="blendShapeWeights"):
    """{time code: weights} of the composed attribute, read straight from pxr."""
    stage = Usd.Stage.Open(str(path))
    a = stage.GetPrimAtPath(prim_path).GetAttribute(attr)
    return {t: np.asarray(a.Get(t), dtype=np.float64) for t in a.GetTimeSamples()}


def roundtrip(tmp_path, source, name="out.usda", **kw):
    anims = usd.read(source)
    new = detailed(anims)
    out = tmp_path / name
    usd.write(out, new, source=source, provenance=PROVENANCE, **kw)
    return anims, new, out


# --- reading ------------------------------------------------------------------------------


def test_read_dense_animation(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(5)], time_codes_per_second=24, frames_per_second=24)
    (anim,) = usd.read(src)
    assert anim.name == "/Root/Skel/Anim"
    assert anim.channels == ("jawOpen", "mouthSmileLeft")
    assert anim.fps == 24
    assert anim.source == str(src)
    np.testing.assert_array_equal(anim.times, np.arange(5) / 24)
    assert tuple(anim.location["time_codes"]) == (0.0, 1.0, 2.0, 3.0, 4.0)
    expected = [[(k + 1) / 10, (k + 1) / 20] for k in range(5)]
    np.testing.assert_allclose(anim.weights, expected, **F32)


def test_sparse_keys_become_a_dense_linear_curve(tmp_path):
    src = write_stage(tmp_path / "sparse.usda", animations=[AnimSpec(samples=sparse_samples({1: [0, 1], 5: [1, 0], 9: [0, 0]}))])
    (anim,) = usd.read(src)
    assert tuple(anim.location["time_codes"]) == tuple(float(t) for t in range(1, 10))
    np.testing.assert_array_equal(anim.times, np.arange(1, 10) / 24)
    # linear between the keys, worked out by hand
    jaw = [0, 0.25, 0.5, 0.75, 1, 0.75, 0.5, 0.25, 0]
    smile = [1, 0.75, 0.5, 0.25, 0, 0, 0, 0, 0]
    np.testing.assert_allclose(anim.weights, np.column_stack([jaw, smile]), **F32)


@pytest.mark.parametrize(
    "tcps, fps, expect_tcps, expect_fps",
    [
        (None, None, 24.0, 24.0),  # USD fallback for both
        (None, 30, 30.0, 30.0),  # tcps falls back to framesPerSecond
        (30, None, 30.0, 30.0),  # fps unauthored: one frame per time code
        (60, 60, 60.0, 60.0),
    ],
)
def test_frame_rate_fallbacks(tmp_path, tcps, fps, expect_tcps, expect_fps):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(4, start=10)], time_codes_per_second=tcps,
                      frames_per_second=fps)
    (anim,) = usd.read(src)
    assert anim.fps == expect_fps
    assert anim.location["time_codes_per_second"] == expect_tcps
    np.testing.assert_allclose(anim.times, np.arange(10, 14) / expect_tcps, rtol=0, atol=1e-12)


def test_tcps_differs_from_fps(tmp_path):
    # 60 time codes per second, 30 frames per second: one frame is two time codes
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(11)], time_codes_per_second=60, frames_per_second=30)
    # keys on every time code are keys between frames: the grid drops them, and says so
    with pytest.warns(PikupikuWarning, match="5 of 11 time samples between frames of the 30 fps grid"):
        (anim,) = usd.read(src)
    assert tuple(anim.location["time_codes"]) == (0.0, 2.0, 4.0, 6.0, 8.0, 10.0)
    np.testing.assert_allclose(anim.times, np.arange(6) / 30, rtol=0, atol=1e-12)
    np.testing.assert_allclose(anim.weights[:, 0], [(2 * k + 1) / 10 for k in range(6)], **F32)


def test_fps_argument_overrides_frames_per_second(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[AnimSpec(samples=sparse_samples({0: [0, 0], 2: [1, 0.5]}))],
                      time_codes_per_second=24, frames_per_second=24)
    (anim,) = usd.read(src, fps=48)
    assert anim.fps == 48
    assert tuple(anim.location["time_codes"]) == (0.0, 0.5, 1.0, 1.5, 2.0)
    np.testing.assert_allclose(anim.weights[:, 0], [0, 0.25, 0.5, 0.75, 1], **F32)


def test_fps_argument_is_a_real_number(tmp_path):
    # Regression: a string "48" was taken for a frame rate (the glTF reader refused it).
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    assert usd.read(src, fps=np.float32(48))[0].fps == 48.0
    for fps in ("48", True):
        with pytest.raises(InputError, match="positive number"):
            usd.read(src, fps=fps)


@pytest.mark.parametrize("fps", [0, -24, float("nan"), float("inf")])
def test_bad_fps_argument(tmp_path, fps):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    with pytest.raises(InputError, match="positive number"):
        usd.read(src, fps=fps)


def test_grid_longer_than_the_frame_limit_is_refused_before_it_is_built(tmp_path, monkeypatch):
    monkeypatch.setattr("pikupiku_usd._frames.MAX_FRAMES", 10)
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(10)], time_codes_per_second=24)
    assert usd.read(src)[0].frame_count == 10  # time codes 0..9: at the limit
    with pytest.raises(InputError, match=r"/Root/Skel/Anim\.blendShapeWeights: .* 48 fps would be 19 frames, more than the 10") as info:
        usd.read(src, fps=48)
    assert str(src) in str(info.value) and "lower fps" in str(info.value)


def test_huge_fps_is_refused_quickly(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(25)], time_codes_per_second=24)
    with pytest.raises(InputError, match="1 s at 1e\\+06 fps would be 1000001 frames"):
        usd.read(src, fps=1e6)
    with pytest.raises(InputError, match="1 s at 1e\\+308 fps would be 1e\\+308 frames"):
        usd.read(src, fps=1e308)


def test_tiny_fps_gives_one_frame_at_the_first_sample(tmp_path):
    # Regression: tcps / 5e-324 is inf, and the grid's first code 0 * inf was nan ("at time code nan").
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3, start=2)], time_codes_per_second=24)
    (anim,) = usd.read(src, fps=5e-324)
    assert tuple(anim.location["time_codes"]) == (2.0,)
    np.testing.assert_allclose(anim.weights, [[0.1, 0.05]], **F32)


def test_sub_frame_keys_warn_once_and_grid_covers_the_last_key(tmp_path):
    keys = {0: [0, 0], 1.5: [0.3, 0.6], 2.5: [1, 1]}
    src = write_stage(tmp_path / "sub.usda", animations=[AnimSpec(samples=sparse_samples(keys))])
    with pytest.warns(PikupikuWarning, match=r"2 of 3 time samples between frames.*first at time code 1\.5") as record:
        (anim,) = usd.read(src)
    assert len(record) == 1
    # grid 0, 1, 2, 3: frame 3 is past the last key, where USD holds its value
    assert tuple(anim.location["time_codes"]) == (0.0, 1.0, 2.0, 3.0)
    np.testing.assert_allclose(anim.weights[:, 0], [0, 0.2, 0.3 + 0.7 * 0.5, 1], **F32)


def test_mismatched_array_length(tmp_path):
    keys = {0: [0, 0], 1: [0.5, 0.5], 3: [1, 1, 1]}
    src = write_stage(tmp_path / "len.usda", animations=[AnimSpec(samples=sparse_samples(keys))])
    with pytest.raises(InputError, match=r"/Root/Skel/Anim\.blendShapeWeights at time code 3 has 3 weights but blendShapes has 2"):
        usd.read(src)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_weight_names_prim_time_and_channel(tmp_path, bad):
    keys = {0: [0, 0], 2: [0.5, bad], 4: [1, 1]}
    src = write_stage(tmp_path / "nan.usda", animations=[AnimSpec(samples=sparse_samples(keys))])
    with pytest.raises(InputError, match=r"/Root/Skel/Anim\.blendShapeWeights at time code 2 channel 'mouthSmileLeft'") as info:
        usd.read(src)
    assert str(src) in str(info.value)
    assert "\n" not in str(info.value)


def test_no_skel_animation(tmp_path):
    src = write_stage(tmp_path / "empty.usda")
    with pytest.raises(InputError, match=r"empty\.usda: no SkelAnimation.*prims found: none"):
        usd.read(src)


def test_skel_animations_without_blendshape_animation_are_listed(tmp_path):
    src = write_stage(
        tmp_path / "skip.usda",
        animations=[
            AnimSpec(path="/Root/A/Anim", blend_shapes=None, samples=None, joints=("jaw",)),
            AnimSpec(path="/Root/B/Anim", default=[0.2, 0.4]),
            AnimSpec(path="/Root/C/Anim", blend_shapes=("x",), samples=None),
        ],
    )
    with pytest.raises(InputError) as info:
        usd.read(src)
    message = str(info.value)
    assert "/Root/A/Anim (no blendShapes authored)" in message
    assert "/Root/B/Anim (blendShapeWeights has only a static default value" in message
    assert "/Root/C/Anim (no blendShapeWeights authored)" in message


def test_several_animations_skip_static_ones(tmp_path):
    src = write_stage(
        tmp_path / "multi.usda",
        animations=[
            simple_animation(3, path="/Root/Face/Anim"),
            AnimSpec(path="/Root/Body/Anim", blend_shapes=None, joints=("hip",), samples=None),
            AnimSpec(path="/Root/Static/Anim", default=[0.1, 0.2]),
            simple_animation(4, channels=("browInnerUp",), path="/Root/Brow/Anim", start=2),
        ],
    )
    anims = usd.read(src)
    assert [a.name for a in anims] == ["/Root/Face/Anim", "/Root/Brow/Anim"]
    assert anims[1].channels == ("browInnerUp",)
    assert tuple(anims[1].location["time_codes"]) == (2.0, 3.0, 4.0, 5.0)


def test_joint_animation_beside_blendshapes_is_ignored(tmp_path):
    spec = dataclasses.replace(simple_animation(4), joints=("jaw", "eye_L"))
    src = write_stage(tmp_path / "joints.usda", animations=[spec], mesh=True)
    (anim,) = usd.read(src)
    assert anim.channels == ("jawOpen", "mouthSmileLeft")
    assert anim.frame_count == 4


def test_duplicate_blend_shape_names(tmp_path):
    src = write_stage(tmp_path / "dup.usda", animations=[AnimSpec(blend_shapes=("a", "a"), samples=dense_samples([[0, 1]]))])
    with pytest.raises(InputError, match=r"blendShapes names \['a'\] more than once"):
        usd.read(src)


def test_single_sample_is_one_frame(tmp_path):
    src = write_stage(tmp_path / "one.usda", animations=[AnimSpec(samples={7.0: [0.25, 0.5]})])
    (anim,) = usd.read(src)
    assert tuple(anim.location["time_codes"]) == (7.0,)
    np.testing.assert_allclose(anim.weights, [[0.25, 0.5]], **F32)


def test_bad_time_codes_per_second(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)], time_codes_per_second=-24)
    with pytest.raises(InputError, match="timeCodesPerSecond is -24; author a positive"):
        usd.read(src)


def test_animation_from_a_reference_is_read_and_overridden(tmp_path):
    write_stage(tmp_path / "asset.usda", animations=[simple_animation(4)], time_codes_per_second=24)
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    shot.GetRootLayer().timeCodesPerSecond = 24
    shot.DefinePrim("/Shot/Char").GetReferences().AddReference("asset.usda")
    shot.GetRootLayer().defaultPrim = "Shot"
    shot.GetRootLayer().Save()
    del shot
    (anim,) = usd.read(tmp_path / "shot.usda")
    assert anim.name == "/Shot/Char/Skel/Anim"
    anims, new, out = roundtrip(tmp_path, tmp_path / "shot.usda")
    (back,) = usd.read(out)
    np.testing.assert_allclose(back.weights, new[0].weights, **F32)


def test_unreadable_files(tmp_path):
    broken = tmp_path / "broken.usda"
    broken.write_text("#usda 1.0\n( this is not usda\n")
    with pytest.raises(InputError, match=r"broken\.usda: cannot open as a USD stage"):
        usd.read(broken)
    with pytest.raises(InputError, match="no such file"):
        usd.read(tmp_path / "missing.usda")
    other = tmp_path / "anim.txt"
    other.write_text("x")
    with pytest.raises(InputError, match="not a USD file extension"):
        usd.read(other)


def test_unparsable_file_error_keeps_usd_messages_not_its_source_locations(tmp_path):
    broken = tmp_path / "broken.usda"
    broken.write_text('#usda 1.0\ndef Xform "A"\n{\n    float a =\n}\n')
    with pytest.raises(InputError) as info:
        usd.read(broken)
    message = str(info.value)
    assert f"({broken}:4:" in message  # the parser's file:line:column
    assert "pxrInternal" not in message and ".cpp" not in message and "\n" not in message


def test_usd_warnings_become_one_pikupiku_warning_and_stay_off_stderr(tmp_path, capfd):
    # Regression: USD printed "Warning: in _ReportErrors at line ... <0x5640de6c5c70>)" to stderr itself,
    # past --quiet, on every read and again on write.
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    layer = Sdf.Layer.FindOrOpen(str(src))
    layer.subLayerPaths.append("missing.usda")
    layer.Save()
    with pytest.warns(PikupikuWarning, match=r"in\.usda: USD reports: Could not load sublayer @missing\.usda@") as record:
        anims = usd.read(src)
    assert len(record) == 1 and "0x" not in str(record[0].message)
    usd.write(tmp_path / "out.usda", anims, source=src, provenance=PROVENANCE)  # no warning again (they are errors here)
    usd.write(tmp_path / "flat.usda", anims, source=src, provenance=PROVENANCE, flatten=True)
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("name", ["in.usdc", "in.usd", "in.usdz"])
def test_read_binary_and_package_inputs(tmp_path, name):
    src = write_stage(tmp_path / name, animations=[simple_animation(3)], time_codes_per_second=30)
    (anim,) = usd.read(src)
    assert anim.fps == 30
    np.testing.assert_allclose(anim.weights[:, 1], [0.05, 0.1, 0.15], **F32)


def test_sublayer_with_other_tcps_is_read_in_stage_time(tmp_path):
    """An input whose own sublayer has 60 tcps under a 24 tcps root: USD rescales the sublayer."""
    write_stage(tmp_path / "inner.usda", animations=[simple_animation(3, step=5)], time_codes_per_second=60)
    root = Sdf.Layer.CreateNew(str(tmp_path / "in.usda"))
    root.timeCodesPerSecond = 24
    root.subLayerPaths.append("inner.usda")
    root.Save()
    (anim,) = usd.read(tmp_path / "in.usda")
    # inner samples at 0, 5, 10 (of 1/60 s) land at stage time codes 0, 2, 4 (of 1/24 s)
    assert anim.location["time_codes_per_second"] == 24
    assert tuple(anim.location["time_codes"]) == (0.0, 1.0, 2.0, 3.0, 4.0)
    np.testing.assert_allclose(anim.times, np.arange(5) / 24, rtol=0, atol=1e-12)
    np.testing.assert_allclose(anim.weights[:, 0], [0.1, 0.15, 0.2, 0.25, 0.3], **F32)


# --- writing -------------------------------------------------------------------------------


def test_write_over_layer_roundtrip(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(6, start=1)], time_codes_per_second=24)
    before = sha256(src)
    anims, new, out = roundtrip(tmp_path, src)
    assert sha256(src) == before
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert list(layer.subLayerPaths) == ["in.usda"]
    assert layer.GetPrimAtPath("/Root").specifier == Sdf.SpecifierOver
    assert layer.GetPrimAtPath("/Root/Skel/Anim").specifier == Sdf.SpecifierOver
    assert layer.GetPrimAtPath("/Root/Mesh") is None  # nothing but the animation is authored
    (back,) = usd.read(out)
    assert back.name == anims[0].name and back.channels == anims[0].channels
    np.testing.assert_array_equal(back.times, anims[0].times)
    assert tuple(back.location["time_codes"]) == tuple(anims[0].location["time_codes"])
    np.testing.assert_allclose(back.weights, new[0].weights, **F32)
    assert not np.allclose(back.weights, anims[0].weights, **F32)


def test_sparse_input_gets_dense_output_and_untouched_channels_keep_input_values(tmp_path):
    keys = {1: [0, 1], 9: [1, 0], 17: [0, 0.5]}
    src = write_stage(tmp_path / "in.usda", animations=[AnimSpec(samples=sparse_samples(keys))])
    (anim,) = usd.read(src)
    changed = np.array(anim.weights)
    changed[:, 0] = 0.75  # only jawOpen is detailed
    out = tmp_path / "out.usda"
    usd.write(out, [dataclasses.replace(anim, weights=changed)], source=src, provenance=PROVENANCE)
    samples = authored_samples(out, "/Root/Skel/Anim")
    assert sorted(samples) == [float(t) for t in range(1, 18)]
    # smile falls linearly from 1 at frame 1 to 0 at frame 9, then rises to 0.5 at frame 17
    smile = [1 - (t - 1) / 8 if t <= 9 else 0.5 * (t - 9) / 8 for t in range(1, 18)]
    np.testing.assert_allclose([samples[float(t)][1] for t in range(1, 18)], smile, **F32)
    np.testing.assert_allclose([samples[float(t)][0] for t in range(1, 18)], 0.75, **F32)


@pytest.mark.parametrize(
    "tcps, fps",
    [(None, None), (None, 30), (60, None), (60, 30), (24, 12), (24, 30), (30, 24), (60, 29.97)],
)
@pytest.mark.parametrize("name", ["out.usda", "out.usdc"])
def test_output_samples_land_at_the_input_seconds(tmp_path, tcps, fps, name):
    # keys on the frame grid: one frame is (effective tcps) / (effective fps) time codes
    step = (tcps or fps or 24) / (fps or tcps or 24)
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(9, start=3, step=step)], time_codes_per_second=tcps,
                      frames_per_second=fps)
    anims, new, out = roundtrip(tmp_path, src, name=name)
    in_stage, out_stage = Usd.Stage.Open(str(src)), Usd.Stage.Open(str(out))
    assert out_stage.GetTimeCodesPerSecond() == in_stage.GetTimeCodesPerSecond()
    assert out_stage.GetFramesPerSecond() == in_stage.GetFramesPerSecond()
    layer = out_stage.GetRootLayer()
    assert layer.HasTimeCodesPerSecond() == (tcps is not None)  # authored values only
    assert layer.HasFramesPerSecond() == (fps is not None)
    (back,) = usd.read(out)
    np.testing.assert_array_equal(back.times, anims[0].times)
    samples = authored_samples(out, "/Root/Skel/Anim")
    assert tuple(samples) == tuple(anims[0].location["time_codes"])
    seconds = np.array(list(samples)) / out_stage.GetTimeCodesPerSecond()
    np.testing.assert_allclose(seconds, anims[0].times, rtol=0, atol=1e-12)


def test_output_over_a_rescaled_sublayer(tmp_path):
    write_stage(tmp_path / "inner.usda", animations=[simple_animation(7, step=2)], time_codes_per_second=60)
    root = Sdf.Layer.CreateNew(str(tmp_path / "in.usda"))
    root.timeCodesPerSecond = 30
    root.framesPerSecond = 30
    root.subLayerPaths.append("inner.usda")
    root.Save()
    anims, new, out = roundtrip(tmp_path, tmp_path / "in.usda")
    (back,) = usd.read(out)
    np.testing.assert_array_equal(back.times, anims[0].times)
    np.testing.assert_allclose(back.weights, new[0].weights, **F32)


def test_stage_metadata_is_copied(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3, start=1, step=2)], time_codes_per_second=48,
                      frames_per_second=24, start_time_code=1, end_time_code=5, up_axis="Z", meters_per_unit=0.01,
                      default_prim="Root")
    _, _, out = roundtrip(tmp_path, src)
    out_layer, src_layer = Sdf.Layer.FindOrOpen(str(out)), Sdf.Layer.FindOrOpen(str(src))
    got, want = out_layer.pseudoRoot, src_layer.pseudoRoot
    for key in ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode", "upAxis", "metersPerUnit", "defaultPrim"):
        assert got.HasInfo(key), key
        assert got.GetInfo(key) == want.GetInfo(key), key
    assert got.GetInfo("upAxis") == "Z" and got.GetInfo("metersPerUnit") == 0.01


def test_unauthored_metadata_stays_unauthored(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)], up_axis=None, meters_per_unit=None,
                      default_prim=None)
    _, _, out = roundtrip(tmp_path, src)
    layer = Sdf.Layer.FindOrOpen(str(out))
    root = layer.pseudoRoot
    for key in ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode", "upAxis", "metersPerUnit", "defaultPrim"):
        assert not root.HasInfo(key), key


def test_provenance_in_custom_layer_data(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    provenance = {
        "tool": "pikupiku-usd",
        "version": "1.2.3",
        "arguments": ["in.usda", "out.usda", "--map", "m.yaml"],
        "references": [],
        "options": {"window": 15, "alpha": 0.9, "sigma": None, "flatten": False, "grid": [1, 2.5]},
        "mixed": [1, "a"],
    }
    out = tmp_path / "out.usda"
    usd.write(out, usd.read(src), source=src, provenance=provenance)
    data = Sdf.Layer.FindOrOpen(str(out)).customLayerData[PROVENANCE_KEY]
    assert data["tool"] == "pikupiku-usd" and data["version"] == "1.2.3"
    assert list(data["arguments"]) == ["in.usda", "out.usda", "--map", "m.yaml"]
    assert list(data["references"]) == []
    assert data["options"]["window"] == 15 and data["options"]["alpha"] == 0.9
    assert data["options"]["sigma"] == "null"  # JSON text where USD has no value
    assert data["options"]["flatten"] is False
    assert list(data["options"]["grid"]) == [1.0, 2.5]
    assert data["mixed"] == '[1, "a"]'


def test_relative_sublayer_survives_moving_both_files(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b" / "c").mkdir(parents=True)
    src = write_stage(tmp_path / "a" / "in.usda", animations=[simple_animation(4)])
    anims = usd.read(src)
    out = tmp_path / "b" / "c" / "out.usda"
    usd.write(out, detailed(anims), source=src, provenance=PROVENANCE)
    assert list(Sdf.Layer.FindOrOpen(str(out)).subLayerPaths) == ["../../a/in.usda"]
    moved = tmp_path / "moved"
    shutil.copytree(tmp_path / "a", moved / "a")
    shutil.copytree(tmp_path / "b", moved / "b")
    (back,) = usd.read(moved / "b" / "c" / "out.usda")
    np.testing.assert_allclose(back.weights, detailed(anims)[0].weights, **F32)


def test_relative_sublayer_with_relative_paths(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    write_stage(tmp_path / "in.usda", animations=[simple_animation(4)])
    anims = usd.read("in.usda")
    usd.write("out/x.usda", detailed(anims), source="in.usda", provenance=PROVENANCE)
    assert list(Sdf.Layer.FindOrOpen(str(tmp_path / "out" / "x.usda")).subLayerPaths) == ["../in.usda"]
    (back,) = usd.read("out/x.usda")
    np.testing.assert_allclose(back.weights, detailed(anims)[0].weights, **F32)


@pytest.mark.parametrize("name", ["out.usdc", "out.usd"])
def test_binary_output(tmp_path, name):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(5)])
    anims, new, out = roundtrip(tmp_path, src, name=name)
    assert out.read_bytes()[:8] == b"PXR-USDC"
    (back,) = usd.read(out)
    np.testing.assert_allclose(back.weights, new[0].weights, **F32)
    assert list(Sdf.Layer.FindOrOpen(str(out)).subLayerPaths) == ["in.usda"]


def test_text_output_is_usda(tmp_path):
    src = write_stage(tmp_path / "in.usdc", animations=[simple_animation(5)])
    _, _, out = roundtrip(tmp_path, src, name="out.usda")
    assert out.read_text().startswith("#usda 1.0")


@pytest.mark.parametrize("name", ["flat.usda", "flat.usdc", "flat.usdz"])
def test_flatten_writes_a_self_contained_stage(tmp_path, name):
    (tmp_path / "src").mkdir()
    src = write_stage(tmp_path / "src" / "in.usda", animations=[simple_animation(5)], time_codes_per_second=30, mesh=True)
    stage = Usd.Stage.Open(str(src))
    stage.GetRootLayer().customLayerData = {"creator": "test builder"}
    stage.GetRootLayer().Save()
    del stage
    anims, new, out = roundtrip(tmp_path, src, name=name, flatten=True)
    shutil.rmtree(tmp_path / "src")  # self-contained: the input is not needed any more
    out_stage = Usd.Stage.Open(str(out))
    layer = out_stage.GetRootLayer()
    assert list(layer.subLayerPaths) == []
    assert [lay.identifier for lay in out_stage.GetUsedLayers() if not lay.anonymous] == [str(out)]
    assert layer.customLayerData["creator"] == "test builder"
    assert layer.customLayerData[PROVENANCE_KEY]["tool"] == "pikupiku-usd"
    assert out_stage.GetTimeCodesPerSecond() == 30
    assert out_stage.GetPrimAtPath("/Root/Mesh").IsA(Usd.Typed)
    (back,) = usd.read(out)
    np.testing.assert_array_equal(back.times, anims[0].times)
    np.testing.assert_allclose(back.weights, new[0].weights, **F32)


def test_usdz_output_packs_textures_deterministically(tmp_path):
    (tmp_path / "src").mkdir()
    src = write_stage(tmp_path / "src" / "in.usda", animations=[simple_animation(3)])
    texture = tmp_path / "src" / "tex.png"
    texture.write_bytes(bytes(range(256)))
    stage = Usd.Stage.Open(str(src))
    stage.GetPrimAtPath("/Root").CreateAttribute("texture", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath("./tex.png"))
    stage.GetRootLayer().Save()
    del stage
    anims = detailed(usd.read(src))
    usd.write(tmp_path / "one.usdz", anims, source=src, provenance=PROVENANCE, flatten=True)
    os.utime(texture, (1e9, 1e9))
    usd.write(tmp_path / "two.usdz", anims, source=src, provenance=PROVENANCE, flatten=True)
    with zipfile.ZipFile(tmp_path / "one.usdz") as archive:
        infos = archive.infolist()
        assert infos[0].filename == "one.usdc"
        assert [archive.read(i) for i in infos if i.filename.endswith("tex.png")] == [bytes(range(256))]
        assert all(i.compress_type == zipfile.ZIP_STORED and i.date_time == (1980, 1, 1, 0, 0, 0) for i in infos)
        assert archive.testzip() is None  # CRCs still right after the time stamps were patched
    one, two = (tmp_path / "one.usdz").read_bytes(), (tmp_path / "two.usdz").read_bytes()
    assert one.replace(b"one.usdc", b"two.usdc") == two
    (back,) = usd.read(tmp_path / "one.usdz")
    np.testing.assert_allclose(back.weights, anims[0].weights, **F32)
    assert new_validation_errors(src, tmp_path / "one.usdz") == []


def test_usdz_output_needs_flatten(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    with pytest.raises(OutputError, match=r"out\.usdz: a \.usdz package cannot sublayer.*--flatten"):
        usd.write(tmp_path / "out.usdz", usd.read(src), source=src, provenance=PROVENANCE)
    assert not (tmp_path / "out.usdz").exists()


@pytest.mark.parametrize(
    "name, flatten",
    [("out.usda", False), ("out.usdc", False), ("out.usda", True), ("out.usdc", True), ("out.usdz", True)],
)
def test_deterministic_bytes(tmp_path, name, flatten):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(20)], mesh=True)
    anims = detailed(usd.read(src))
    first = tmp_path / "one" / name
    second = tmp_path / "two" / name
    first.parent.mkdir()
    second.parent.mkdir()
    usd.write(first, anims, source=src, provenance=PROVENANCE, flatten=flatten)
    os.utime(src, (1e9, 1e9))  # a later run: the input's time stamp must not leak into the output
    usd.write(second, anims, source=src, provenance=PROVENANCE, flatten=flatten)
    assert first.read_bytes() == second.read_bytes()
    if name.endswith(".usdz"):  # the zip records a fixed time, not the time of writing
        assert {info.date_time for info in zipfile.ZipFile(first).infolist()} == {(1980, 1, 1, 0, 0, 0)}
    usd.write(first, anims, source=src, provenance=PROVENANCE, flatten=flatten)  # overwrite in place
    assert first.read_bytes() == second.read_bytes()


def test_output_equal_to_input_is_refused(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    before = sha256(src)
    anims = detailed(usd.read(src))
    with pytest.raises(OutputError, match="output path is the input"):
        usd.write(src, anims, source=src, provenance=PROVENANCE)
    link = tmp_path / "link.usda"
    link.symlink_to(src)
    with pytest.raises(OutputError, match="output path is the input"):
        usd.write(link, anims, source=src, provenance=PROVENANCE)
    assert sha256(src) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda", "link.usda"]


def test_output_in_missing_folder(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    with pytest.raises(OutputError, match="does not exist"):
        usd.write(tmp_path / "nope" / "out.usda", usd.read(src), source=src, provenance=PROVENANCE)
    assert not (tmp_path / "nope").exists()


@pytest.mark.parametrize("name, flatten", [("out.usda", False), ("out.usdc", False), ("out.usdz", True)])
def test_failure_mid_write_leaves_no_file(tmp_path, monkeypatch, name, flatten):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    anims = detailed(usd.read(src))
    target = tmp_path / name
    target.write_bytes(b"previous output")
    real_export = _usd_write._export

    def export_then_fail(layer, tmp, final):
        real_export(layer, tmp, final)  # a complete temporary file exists ...
        assert Path(tmp).stat().st_size > 0
        raise OutputError(f"{final}: simulated disk failure")  # ... and then the write fails

    monkeypatch.setattr(_usd_write, "_export", export_then_fail)
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(OutputError, match="simulated disk failure"):
        usd.write(target, anims, source=src, provenance=PROVENANCE, flatten=flatten)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no temp file or build folder left
    assert target.read_bytes() == b"previous output"


def test_animations_that_do_not_match_the_source(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    other = write_stage(tmp_path / "other.usda", animations=[simple_animation(3, channels=("x", "y"))])
    (anim,) = usd.read(src)
    out = tmp_path / "out.usda"
    with pytest.raises(OutputError, match="no animations to write"):
        usd.write(out, [], source=src, provenance=PROVENANCE)
    with pytest.raises(OutputError, match="not read by the USD adapter"):
        usd.write(out, [dataclasses.replace(anim, location={})], source=src, provenance=PROVENANCE)
    with pytest.raises(OutputError, match="was read from"):
        usd.write(out, [anim], source=other, provenance=PROVENANCE)
    with pytest.raises(OutputError, match="channels do not match"):
        usd.write(out, [dataclasses.replace(anim, source=str(other))], source=other, provenance=PROVENANCE)
    with pytest.raises(OutputError, match="has 2 frames but was read with 3"):
        usd.write(out, [dataclasses.replace(anim, times=anim.times[:2], weights=anim.weights[:2])], source=src,
                  provenance=PROVENANCE)
    moved = dict(anim.location, prim_path="/Root/Elsewhere")
    with pytest.raises(OutputError, match="no SkelAnimation at /Root/Elsewhere"):
        usd.write(out, [dataclasses.replace(anim, location=moved)], source=src, provenance=PROVENANCE)
    assert not out.exists()


@pytest.mark.parametrize(
    "attribute, type_name, values, found",
    [
        ("blendShapes", "Token", "ab", "blendShapes is authored as str 'ab'; expected uniform token\\[\\]"),
        ("blendShapes", "IntArray", [1, 2], "blendShapes is authored as IntArray"),
        ("blendShapeWeights", "StringArray", ["x", "y"], "blendShapeWeights at time code 0 is authored as StringArray; expected float\\[\\]"),
        ("blendShapeWeights", "TokenArray", ["1", "2"], "blendShapeWeights at time code 0 is authored as TokenArray"),
        ("blendShapeWeights", "Double3Array", [(1, 2, 3), (4, 5, 6)], "blendShapeWeights at time code 0 is authored as Vec3dArray"),
    ],
)
def test_attribute_authored_with_a_wrong_type_is_an_input_error(tmp_path, attribute, type_name, values, found):
    # Regression: a token "ab" was read as the two channels a and b, string weights raised a raw ValueError.
    if attribute == "blendShapes":
        src = write_typed_animation(tmp_path / "in.usda", blend_shapes=(type_name, values))
    else:
        src = write_typed_animation(tmp_path / "in.usda", weights=(type_name, {0: values, 2: values}))
    with pytest.raises(InputError, match=f"in\\.usda: /Anim\\.{found}"):
        usd.read(src)


def test_double_weights_are_written_as_the_schema_float_array(tmp_path):
    write_typed_animation(tmp_path / "in.usda", blend_shapes=("TokenArray", ["a"]),
                          weights=("DoubleArray", {0: Vt.DoubleArray([0.1]), 2: Vt.DoubleArray([0.3])}))
    (anim,) = usd.read(tmp_path / "in.usda")
    np.testing.assert_allclose(anim.weights[:, 0], [0.1, 0.2, 0.3], rtol=0, atol=1e-12)
    _, new, out = roundtrip(tmp_path, tmp_path / "in.usda")
    out_layer = Sdf.Layer.FindOrOpen(str(out))
    assert out_layer.GetAttributeAtPath("/Anim.blendShapeWeights").typeName == Sdf.ValueTypeNames.FloatArray
    (back,) = usd.read(out)
    np.testing.assert_allclose(back.weights, new[0].weights, **F32)


@settings(max_examples=25, deadline=None)
@given(
    rates=st.sampled_from([(24.0, 24.0), (60.0, 60.0), (60.0, 30.0), (24.0, 30.0), (30.0, 24.0), (48.0, 29.97)]),
    start=st.integers(-50, 50),
    weights=st.integers(1, 12).flatmap(
        lambda frames: st.lists(
            st.lists(st.floats(0, 1, width=32), min_size=3, max_size=3), min_size=frames, max_size=frames
        )
    ),
    ext=st.sampled_from([".usda", ".usdc"]),
)
def test_property_what_is_written_is_read_back(rates, start, weights, ext):
    tcps, fps = rates
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        spec = simple_animation(len(weights), channels=("a", "b", "c"), start=start, step=tcps / fps)
        src = write_stage(folder / "in.usda", animations=[spec], time_codes_per_second=tcps, frames_per_second=fps)
        (anim,) = usd.read(src)
        assert anim.frame_count == len(weights)
        meant = np.array(weights, dtype=np.float64)
        usd.write(folder / f"out{ext}", [dataclasses.replace(anim, weights=meant)], source=src, provenance=PROVENANCE)
        (back,) = usd.read(folder / f"out{ext}")
        np.testing.assert_array_equal(back.times, anim.times)
        np.testing.assert_array_equal(back.weights, meant)  # float32 values survive exactly


# --- validation --------------------------------------------------------------------------------


def test_validation_helper_sees_errors():
    clean = build_stage(animations=[simple_animation(3)], mesh=True)
    assert validation_errors(clean) == {}
    sloppy = build_stage(animations=[simple_animation(3)], up_axis=None, meters_per_unit=None)
    names = sorted(key[2] for key in validation_errors(sloppy))
    assert names == ["MissingMetersPerUnitMetadata", "MissingUpAxisMetadata"]


def test_validation_helper_compares_against_the_input(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)], up_axis=None, mesh=True)
    # an output with the input's own problem (no upAxis) and nothing new
    good = Sdf.Layer.CreateNew(str(tmp_path / "good.usda"))
    good.subLayerPaths.append("in.usda")
    good.defaultPrim = "Root"
    good.pseudoRoot.SetInfo("metersPerUnit", 1.0)
    good.Save()
    assert new_validation_errors(src, tmp_path / "good.usda") == []
    # an output that adds a problem: a skel binding without SkelBindingAPI
    bad = Sdf.Layer.CreateNew(str(tmp_path / "bad.usda"))
    bad.subLayerPaths.append("in.usda")
    bad.defaultPrim = "Root"
    bad.pseudoRoot.SetInfo("metersPerUnit", 1.0)
    mesh = Sdf.CreatePrimInLayer(bad, "/Root/Other")
    mesh.specifier = Sdf.SpecifierDef
    mesh.typeName = "Mesh"
    rel = Sdf.RelationshipSpec(mesh, "skel:skeleton")
    rel.targetPathList.explicitItems = [Sdf.Path("/Root/Skel")]
    bad.Save()
    found = new_validation_errors(src, tmp_path / "bad.usda")
    assert [key[2] for key in found] == ["MissingSkelBindingAPI"]


@pytest.mark.parametrize("flatten, name", [(False, "out.usda"), (False, "out.usdc"), (True, "out.usda"), (True, "out.usdz")])
def test_output_validates_like_built_input(tmp_path, flatten, name):
    spec = dataclasses.replace(simple_animation(6), joints=("jaw",))
    src = write_stage(tmp_path / "in.usda", animations=[spec], mesh=True, time_codes_per_second=30)
    assert validation_errors(src) == {}
    _, _, out = roundtrip(tmp_path, src, name=name, flatten=flatten)
    assert validation_errors(out) == {}


# --- the real files ----------------------------------------------------------------------------

REAL = {
    # file: (animation, channels, first channel, last channel, frames, tcps, fps, first/last time code, authored samples)
    "a2f_animation.usd_bsweight.usd": ("/World/anim_animation_usd", 52, "eyeBlinkLeft", "tongueOut", 699, 60, 60, 0, 698, 699),
    "openusd_bakeSkinning_blendshapes.usda": ("/TestPlane/Skel/Anim", 6, "targetA", "targetF", 131, 24, 24, 1, 131, 131),
    "openusd_bakeSkinning_blendshapesWithNormals.usda": ("/TestPlane/Skel/Anim", 4, "twirl_a", "twirl_d", 17, 24, 24, 1, 17, 9),
    "openusd_imagingGL_blendshapes.usda": ("/TestPlane/Skel/Anim", 6, "targetA", "targetF", 3, 24, 24, 1, 3, 3),
    "usdwg_AnimatedMorphCube.usdz": (
        "/AnimatedMorphCube/Animations/Square", 2, "AnimatedMorphCube:AnimatedMorphCube_0:blendShape0",
        "AnimatedMorphCube:AnimatedMorphCube_0:blendShape1", 127, 30, 30, 0, 126, 127,
    ),
}


@pytest.fixture(params=sorted(REAL))
def real_file(request, refdata):
    path = refdata / "usd" / request.param
    if not path.is_file():
        pytest.fail(f"{path} is missing from PIKUPIKU_REFDATA")
    return path


@pytest.mark.refdata
def test_every_real_usd_file_is_listed(refdata):
    assert sorted(p.name for p in (refdata / "usd").iterdir() if formats.ADAPTERS.get(p.suffix, ("",))[0] == "USD") == sorted(REAL)


@pytest.mark.refdata
def test_read_real_file(real_file):
    name, n_channels, first, last, frames, tcps, fps, t0, t1, n_samples = REAL[real_file.name]
    (anim,) = usd.read(real_file)
    assert anim.name == name
    assert len(anim.channels) == n_channels and anim.channels[0] == first and anim.channels[-1] == last
    assert anim.frame_count == frames and anim.fps == fps
    codes = np.array(anim.location["time_codes"])
    np.testing.assert_array_equal(codes, np.arange(t0, t1 + 1))
    np.testing.assert_allclose(anim.times, codes / tcps, rtol=0, atol=1e-12)
    keys = authored_samples(real_file, name)
    assert len(keys) == n_samples
    key_times = np.array(sorted(keys))
    key_rows = np.stack([keys[t] for t in key_times])
    # every grid frame equals linear interpolation of the authored keys, done here with numpy
    for c in range(n_channels):
        np.testing.assert_allclose(anim.weights[:, c], np.interp(codes, key_times, key_rows[:, c]), rtol=0, atol=1e-6)


@pytest.mark.refdata
@pytest.mark.parametrize("name, flatten", [("out.usda", False), ("out.usdc", False), ("flat.usda", True), ("flat.usdz", True)])
def test_write_real_file(real_file, tmp_path, name, flatten):
    before = sha256(real_file)
    anims, new, out = roundtrip(tmp_path, real_file, name=name, flatten=flatten)
    assert sha256(real_file) == before
    (back,) = usd.read(out)
    (anim,) = anims
    assert back.name == anim.name and back.channels == anim.channels
    np.testing.assert_array_equal(back.times, anim.times)
    assert tuple(back.location["time_codes"]) == tuple(anim.location["time_codes"])
    np.testing.assert_allclose(back.weights, new[0].weights, **F32)
    samples = authored_samples(out, anim.name)
    assert tuple(samples) == tuple(anim.location["time_codes"])  # dense, at exactly the input's time codes
    assert new_validation_errors(real_file, out) == []
    in_stage, out_stage = Usd.Stage.Open(str(real_file)), Usd.Stage.Open(str(out))
    assert out_stage.GetTimeCodesPerSecond() == in_stage.GetTimeCodesPerSecond()
    assert out_stage.GetStartTimeCode() == in_stage.GetStartTimeCode()
    assert out_stage.GetEndTimeCode() == in_stage.GetEndTimeCode()


@pytest.mark.refdata
def test_real_a2f_joints_and_custom_curves_untouched(refdata, tmp_path):
    src = refdata / "usd" / "a2f_animation.usd_bsweight.usd"
    _, _, out = roundtrip(tmp_path, src)
    prim = "/World/anim_animation_usd"
    in_stage, out_stage = Usd.Stage.Open(str(src)), Usd.Stage.Open(str(out))
    in_prim, out_prim = in_stage.GetPrimAtPath(prim), out_stage.GetPrimAtPath(prim)
    custom = [a.GetName() for a in in_prim.GetAttributes() if a.GetName() != "blendShapeWeights"]
    assert "rotations" in custom and any(n.startswith("custom:") or "mh_curve" in n for n in custom)
    for attr_name in custom:
        a, b = in_prim.GetAttribute(attr_name), out_prim.GetAttribute(attr_name)
        assert a.GetTimeSamples() == b.GetTimeSamples(), attr_name
        for t in a.GetTimeSamples()[:: max(1, len(a.GetTimeSamples()) // 7)] or [Usd.TimeCode.Default()]:
            assert a.Get(t) == b.Get(t), attr_name
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert layer.GetAttributeAtPath(f"{prim}.rotations") is None


# --- hostile and broken inputs ---------------------------------------------------------------

SAMPLE_MAP = Path(__file__).resolve().parent.parent / "sample_assets" / "facs_map.yaml"
MARKER = [0.1234567, 0.7654321]  # weights whose float32 bytes occur once in the file


def damaged_usdc(tmp_path, where, count):
    """A .usdc whose array at ``where`` ("weights" at time code 1, or "blendShapes") claims ``count`` elements."""
    names = ("jawOpen", "mouthSmileLeft", "mouthSmileRight", "browInnerUp", "eyeBlinkLeft")
    samples = {0.0: [0.25] * 5, 1.0: [*MARKER, 0.5, 0.5, 0.5], 2.0: [0.75] * 5}
    src = write_stage(tmp_path / "in.usdc", animations=[AnimSpec(blend_shapes=names, samples=samples)])
    data = bytearray(src.read_bytes())
    if where == "weights":  # crate arrays: a uint64 element count, then the elements
        at = data.find(np.asarray(MARKER, "<f4").tobytes()) - 8
    else:  # the token array: count 5, then five small token indices
        at = next(o for o in range(88, len(data) - 28) if data[o : o + 8] == struct.pack("<Q", 5)
                  and all(i < 1000 for i in struct.unpack_from("<5I", data, o + 8)))
    assert struct.unpack_from("<Q", data, at) == (5,)
    struct.pack_into("<Q", data, at, count)
    src.write_bytes(bytes(data))
    return src


@pytest.mark.parametrize(
    "where, count, names",
    [
        ("weights", 0xFF05, r"/Root/Skel/Anim\.blendShapeWeights at time code 1 \(Zero-copy data range out-of-bounds"),
        ("weights", 2**63, r"/Root/Skel/Anim\.blendShapeWeights at time code 1 \(Corrupt asset"),
        ("blendShapes", 2**40, r"/Root/Skel/Anim\.blendShapes \(Corrupt asset"),
    ],
)
def test_a_damaged_usdc_value_is_an_input_error_naming_the_attribute(tmp_path, capfd, where, count, names):
    src = damaged_usdc(tmp_path, where, count)
    assert Usd.Stage.Open(str(src))  # the damage is beyond what opening reads
    with pytest.raises(InputError, match=rf"in\.usdc: cannot read {names}.*the file is damaged, export it again"):
        usd.read(src)
    before = src.read_bytes()
    for argv in ([str(src), str(tmp_path / "out.usda"), "--map", str(SAMPLE_MAP)], ["inspect", str(src)]):
        assert main(argv) == 1
        err = capfd.readouterr().err
        assert err.count("\n") == 1 and err.startswith("pikupiku-usd: error: ") and "cannot read" in err
        assert "Traceback" not in err and "TypeError" not in err  # pxr's stray line is dropped
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usdc"] and src.read_bytes() == before


def test_a_value_damaged_after_reading_fails_the_flattened_write_cleanly(tmp_path):
    # Flattening reads every value of the input, also those the reader never looks at.
    src = write_stage(tmp_path / "in.usdc", animations=[simple_animation(3)])
    stage = Usd.Stage.Open(str(src))
    stage.GetPrimAtPath("/Root").CreateAttribute("extra", Sdf.ValueTypeNames.FloatArray).Set(Vt.FloatArray(MARKER))
    stage.Save()
    del stage
    anims = usd.read(src)
    data = bytearray(src.read_bytes())
    at = data.find(np.asarray(MARKER, "<f4").tobytes()) - 8
    struct.pack_into("<Q", data, at, 2**63)
    src.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"in\.usdc: cannot read the stage to flatten it \(Corrupt asset"):
        usd.write(tmp_path / "flat.usda", anims, source=src, provenance=PROVENANCE, flatten=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usdc"]


@pytest.mark.parametrize("name", ["in x", "in@x", "in@@@x", "in'x", 'in"x', "in#x[1]", "in:x", "iné😀x", "in\\x", "in\u200bx"])
@pytest.mark.parametrize("flatten", [False, True])
def test_odd_but_valid_file_names_are_read_and_sublayered(tmp_path, name, flatten):
    src = write_stage(tmp_path / f"{name}.usda", animations=[simple_animation(3)])
    anims = usd.read(src)
    out = tmp_path / f"{name} out.usda"
    usd.write(out, detailed(anims), source=src, provenance=PROVENANCE, flatten=flatten)
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert list(layer.subLayerPaths) == ([] if flatten else [src.name])
    (back,) = usd.read(out)  # composes through the sublayer
    np.testing.assert_allclose(back.weights, detailed(anims)[0].weights, **F32)


@pytest.mark.parametrize("name", ["in\nx", "in\tx", "in\x7fx"])
@pytest.mark.parametrize("flatten", [False, True])
def test_a_control_character_in_the_input_name_asks_to_rename_it(tmp_path, name, flatten):
    src = write_stage(tmp_path / "plain.usda", animations=[simple_animation(3)]).rename(tmp_path / f"{name}.usda")
    anims = usd.read(src)  # reading works: only an asset path cannot hold the name
    with pytest.raises(OutputError, match=r"USD cannot refer to the input .* control character .*; rename the input file") as info:
        usd.write(tmp_path / "out.usda", anims, source=src, provenance=PROVENANCE, flatten=flatten)
    assert "\n" not in str(info.value).replace(str(src), "")  # one line but for the name itself (shown as repr)
    assert sorted(p.name for p in tmp_path.iterdir()) == [src.name]


@pytest.mark.parametrize("name", ["out\nx.usda", "out\nx.usdz"])
def test_a_control_character_in_the_output_name_is_written(tmp_path, name):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    out = tmp_path / name
    usd.write(out, usd.read(src), source=src, provenance=PROVENANCE, flatten=name.endswith(".usdz"))
    assert len(usd.read(out)) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["in.usda", name])


@pytest.mark.skipif(os.name != "posix", reason="POSIX file names are bytes")
def test_a_file_name_that_is_not_utf8_asks_to_rename_it(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    odd = Path(os.fsdecode(os.fsencode(tmp_path) + b"/in\xff.usda"))
    try:
        shutil.copy(src, odd)
    except (OSError, UnicodeEncodeError):
        pytest.skip("this file system refuses names that are not UTF-8")
    with pytest.raises(InputError, match="input file name is not valid UTF-8.*rename the file"):
        usd.read(odd)
    with pytest.raises(OutputError, match="output file name is not valid UTF-8.*rename the file"):
        usd.write(Path(os.fsdecode(os.fsencode(tmp_path) + b"/out\xff.usda")), usd.read(src), source=src, provenance=PROVENANCE)
    assert usd.read_provenance(odd) is None


@pytest.mark.parametrize("value, shown", [(1e39, "1e+39"), (-3.5e38, "-3.5e+38"), (1.7976931348623157e308, "1.79769e+308")])
def test_double_weights_beyond_float_range_are_refused_when_read(tmp_path, capfd, value, shown):
    # The output's blendShapeWeights is float[]: such a value would be written as inf.
    src = write_typed_animation(tmp_path / "in.usda", blend_shapes=("TokenArray", ["a", "b"]),
                                weights=("DoubleArray", {0: Vt.DoubleArray([0.1, 0.2]), 2: Vt.DoubleArray([0.3, value])}))
    message = rf"in\.usda: /Anim\.blendShapeWeights at time code 2 channel 'b' is {re.escape(shown)}, beyond the range of float.*blendShapeWeights is float\[\]; fix the input"
    with pytest.raises(InputError, match=message):
        usd.read(src)
    with pytest.raises(InputError, match=message):
        inspect_file(src)  # inspect and a run agree
    assert main([str(src), str(tmp_path / "out.usda"), "--map", str(SAMPLE_MAP)]) == 1
    assert re.search(message, capfd.readouterr().err)
    assert not (tmp_path / "out.usda").exists()


def test_the_largest_float_is_accepted(tmp_path):
    big = float(np.finfo(np.float32).max)
    src = write_typed_animation(tmp_path / "in.usda", blend_shapes=("TokenArray", ["a"]),
                                weights=("DoubleArray", {0: Vt.DoubleArray([big]), 1: Vt.DoubleArray([-big])}))
    (anim,) = usd.read(src)
    assert anim.weights[:, 0].tolist() == [big, -big]


def _keep_state(tmp_path, target):
    target.write_bytes(b"previous output")
    return sorted(p.name for p in tmp_path.iterdir())


def _fail_export(kind):
    def export(self, *args, **kwargs):
        if kind == "raise":
            Tf.RaiseRuntimeError("simulated: disk on fire")
        return False
    return export


@pytest.mark.parametrize("kind, message", [("false", "cannot write the USD layer; check the output path and free space"),
                                           ("raise", r"cannot write the USD layer \(Python runtime error: simulated: disk on fire\)")])
@pytest.mark.parametrize("name, flatten", [("out.usda", False), ("out.usdc", False), ("out.usdz", True)])
def test_usd_export_failure_is_an_output_error_and_leaves_nothing(tmp_path, monkeypatch, kind, message, name, flatten):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    anims = usd.read(src)
    target = tmp_path / name
    before = _keep_state(tmp_path, target)
    monkeypatch.setattr(Sdf.Layer, "Export", _fail_export(kind))
    with pytest.raises(OutputError, match=rf"{name}: {message}"):
        usd.write(target, anims, source=src, provenance=PROVENANCE, flatten=flatten)
    assert sorted(p.name for p in tmp_path.iterdir()) == before and target.read_bytes() == b"previous output"


@pytest.mark.parametrize("kind, message", [
    ("false", "cannot write the USDZ package; check the output path and free space"),
    ("no file", "cannot write the USDZ package; check the output path and free space"),
    ("raise", r"cannot write the USDZ package \(Python runtime error: simulated: package failed\)"),
])
def test_usdz_package_failure_is_an_output_error_and_leaves_nothing(tmp_path, monkeypatch, kind, message):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    anims = usd.read(src)
    target = tmp_path / "out.usdz"
    before = _keep_state(tmp_path, target)

    def package(asset, out):
        if kind == "raise":
            Tf.RaiseRuntimeError("simulated: package failed")
        return kind == "no file"

    monkeypatch.setattr(UsdUtils, "CreateNewUsdzPackage", package)
    with pytest.raises(OutputError, match=rf"out\.usdz: {message}"):
        usd.write(target, anims, source=src, provenance=PROVENANCE, flatten=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == before and target.read_bytes() == b"previous output"


def test_a_failed_rename_is_an_output_error_and_leaves_nothing(tmp_path, monkeypatch):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    anims = usd.read(src)
    target = tmp_path / "out.usda"
    before = _keep_state(tmp_path, target)

    def replace(a, b):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OutputError, match=r"out\.usda: cannot replace the output file \(permission denied\); choose a writable folder"):
        usd.write(target, anims, source=src, provenance=PROVENANCE)
    assert sorted(p.name for p in tmp_path.iterdir()) == before and target.read_bytes() == b"previous output"


def test_in_a_transaction_the_layer_is_staged_beside_its_target(tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "out").mkdir()
    src = write_stage(tmp_path / "in" / "shot.usda", animations=[simple_animation(3)])
    anims = detailed(usd.read(src))
    out = tmp_path / "out" / "shot.usda"
    with output_transaction():
        usd.write(out, anims, source=src, provenance=PROVENANCE)
        assert not out.exists() and len(list((tmp_path / "out").iterdir())) == 1  # the staged temporary file
    assert list(Sdf.Layer.FindOrOpen(str(out)).subLayerPaths) == ["../in/shot.usda"]
    (back,) = usd.read(out)
    np.testing.assert_allclose(back.weights, anims[0].weights, **F32)


# --- provenance read back ----------------------------------------------------------------------

RECORD = {
    "tool": "pikupiku-usd",
    "version": "1.2.3",
    "arguments": ["in.usda", "out.usda", "--seed", "5", "null", "[1]"],
    "input": {"path": "in.usda", "sha256": "0123456789"},
    "map": {"path": "map.yaml", "sha256": None},
    "references": [],
    "run": {"seed": 5, "fps": None, "alpha": 0.9, "flatten": False, "grid": [1, 2.5], "huge": 2**70},
    "strings that read as JSON": {"null": "null", "number": "12", "list": "[1, 2]", "text": '"quoted"', "true": "true"},
    "mixed": [1, "a", None, {"k": [True]}],
    "channels": {"/Anim jawOpen": {"options": {"window": 15, "sigma": None}, "range_scale": 1.0}},
}


@pytest.mark.parametrize("name, flatten", [("out.usda", False), ("out.usdc", False), ("flat.usdz", True)])
def test_read_provenance_gives_back_the_record_written(tmp_path, name, flatten):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    out = tmp_path / name
    usd.write(out, usd.read(src), source=src, provenance=RECORD, flatten=flatten)
    assert usd.read_provenance(out) == json.loads(json.dumps(RECORD))
    assert formats.read_provenance(out) == usd.read_provenance(out)


def test_read_provenance_of_files_without_a_record(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(3)])
    garbage = tmp_path / "garbage.usdc"
    garbage.write_bytes(b"PXR-USDC not really")
    other = tmp_path / "other.usda"
    layer = Sdf.Layer.CreateNew(str(other))
    layer.customLayerData = {"someone_else": {"tool": "x"}, PROVENANCE_KEY: "not a record"}
    layer.Save()
    for path in (src, garbage, other, tmp_path / "missing.usda", tmp_path / "x.txt"):
        assert usd.read_provenance(path) is None
        assert formats.read_provenance(path) is None


def test_a_damaged_count_in_a_compressed_array_cannot_exhaust_memory(tmp_path, monkeypatch):
    # Crate compresses arrays of 16 or more values: a damaged count in a small file once
    # made USD allocate and fill gigabytes. Reads run under a memory cap; lowered here so
    # that a cap that did not hold shows as USD reading 60 million weights.
    monkeypatch.setattr("pikupiku_usd.formats._usd_stage.MIN_BUDGET", 64 << 20)
    names = tuple(f"c{i}" for i in range(40))
    key = [0.0] * 40
    key[0] = 0.5
    src = write_stage(tmp_path / "in.usdc", animations=[AnimSpec(blend_shapes=names, samples={0.0: [0.0] * 40, 1.0: key})])
    data = src.read_bytes()
    counts = [o for o in range(88, len(data) - 8) if data[o : o + 8] == struct.pack("<Q", 40)]
    messages = []
    for offset in counts:
        damaged = bytearray(data)
        struct.pack_into("<Q", damaged, offset, 60_000_000)
        path = tmp_path / f"damaged{offset}.usdc"
        path.write_bytes(bytes(damaged))
        with pytest.raises(InputError, match="the file is damaged") as info:
            usd.read(path)
        messages.append(str(info.value))
    assert any("blendShapeWeights at time code 1 (Corrupt asset" in m for m in messages), messages
    import resource
    assert resource.getrlimit(resource.RLIMIT_DATA)[0] == resource.RLIM_INFINITY  # the cap is lifted after reading
