"""The preview: mesh readers (USD, glTF), the rasteriser, the GIF/MP4 encoders and write_preview."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from pxr import Gf, UsdGeom, Vt

from pikupiku_usd import formats
from pikupiku_usd.cli import main
from pikupiku_usd.errors import InputError, OutputError
from pikupiku_usd.formats.usd_mesh import fan_triangles
from pikupiku_usd.preview import preview_names, write_preview
from pikupiku_usd.preview._raster import new_canvas, rasterize
from pikupiku_usd.preview.encode import gif_durations, merge_repeats
from pikupiku_usd.preview.render import MeshFrames

from gltf_builders import WeightsTrack, morph_gltf, save
from usd_builders import build_stage, simple_animation

SAMPLES = Path(__file__).resolve().parents[1] / "sample_assets"
SMALL = (160, 90)


# --- mesh readers --------------------------------------------------------------------------


def test_usd_mesh_of_a_skel_root(tmp_path):
    path = tmp_path / "quad.usda"
    stage = build_stage(path, animations=[simple_animation()], mesh=True)
    UsdGeom.Xformable(stage.GetPrimAtPath("/Root")).AddTranslateOp().Set(Gf.Vec3d(5, 0, 0))
    stage.Save()
    (mesh,) = formats.read_meshes(path)
    assert mesh.name == "/Root/Mesh" and mesh.animations == ("/Root/Skel/Anim",)
    np.testing.assert_allclose(mesh.points, [[5, 0, 0], [6, 0, 0], [6, 1, 0], [5, 1, 0]])
    assert mesh.triangles.tolist() == [[0, 1, 2], [0, 2, 3]]
    # the builder's BlendShape k moves point k % 4 by 0.1 * (k + 1) along z
    assert mesh.shapes["mouthSmileLeft"].point_indices.tolist() == [1]
    moved = mesh.deformed({"jawOpen": 0.5, "mouthSmileLeft": 1.0, "unknown": 3.0})
    np.testing.assert_allclose(moved[:, 2], [0.05, 0.2, 0, 0], atol=1e-7)


def test_usd_z_up_stage_is_turned_y_up(tmp_path):
    path = tmp_path / "zup.usda"
    build_stage(path, animations=[simple_animation()], mesh=True, up_axis="Z")
    (mesh,) = formats.read_meshes(path)
    # (x, y, z) -> (x, z, -y): the quad's +Y edge goes to -Z, the shapes' +Z offsets to +Y
    np.testing.assert_allclose(mesh.points[2], [1, 0, -1], atol=1e-12)
    np.testing.assert_allclose(mesh.shapes["jawOpen"].offsets[0], [0, 0.1, 0], atol=1e-7)


def test_usd_display_color_and_bad_topology(tmp_path):
    path = tmp_path / "quad.usda"
    stage = build_stage(path, animations=[simple_animation()], mesh=True)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Root/Mesh"))
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(1, 0, 0)]))
    stage.Save()
    (read,) = formats.read_meshes(path)
    np.testing.assert_allclose(read.colors, [[1, 0, 0]] * 4)
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray([0, 1, 2, 9]))
    stage.Save()
    with pytest.raises(InputError, match=r"quad\.usda: /Root/Mesh\.faceVertexIndices: index 9 is not below the 4 points"):
        formats.read_meshes(path)


def test_fan_triangles_of_polygons():
    triangles = fan_triangles(np.array([3, 5]), np.array([0, 1, 2, 3, 4, 5, 6, 7]), 8, where="m")
    assert triangles.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 7]]
    with pytest.raises(InputError, match="add up to 8 but faceVertexIndices has 7"):
        fan_triangles(np.array([3, 5]), np.arange(7), 8, where="m")


def test_gltf_mesh_of_an_animated_node(tmp_path):
    asset = morph_gltf(2, [WeightsTrack(times=[0, 1], values=[[0, 0], [1, 0.5]], name="smile", node=1)],
                       target_names=["jawOpen", "mouthSmileLeft"], node_count=2, node_names=["A", "B"])
    asset.json["nodes"][1]["translation"] = [0, 0, 2]
    asset.json["nodes"][1]["scale"] = [2, 2, 2]
    path = save(asset, tmp_path / "tri.glb")
    (mesh,) = formats.read_meshes(path)
    assert mesh.name == "/nodes/1(B)" and mesh.animations == ("/animations/0(smile)/nodes/1(B)",)
    np.testing.assert_allclose(mesh.points, [[0, 0, 2], [2, 0, 2], [0, 2, 2]])
    # the builder's target t moves point t % 3 by 1 + t along z; the node scale doubles it
    assert mesh.shapes["mouthSmileLeft"].point_indices.tolist() == [1]
    np.testing.assert_allclose(mesh.shapes["mouthSmileLeft"].offsets, [[0, 0, 4]])
    assert mesh.triangles.tolist() == [[0, 1, 2]]


def test_sample_usd_and_gltf_meshes_agree():
    usd_meshes = formats.read_meshes(SAMPLES / "blocked_emotions.usda")
    gltf_meshes = formats.read_meshes(SAMPLES / "blocked_emotions.glb")  # sparse POSITION targets
    assert len(usd_meshes) == len(gltf_meshes) == 3
    for u, g in zip(usd_meshes, gltf_meshes):
        np.testing.assert_allclose(u.points, g.points, atol=1e-6)
        assert u.triangles.shape == g.triangles.shape == (2464, 3)
        assert set(u.shapes) == set(g.shapes) and len(u.shapes) == 52
        for name in u.shapes:
            weights = {name: 1.0}
            np.testing.assert_allclose(u.deformed(weights), g.deformed(weights), atol=1e-6, err_msg=name)


# --- rasteriser and encoders ---------------------------------------------------------------


def test_rasterize_covers_pixel_centres_and_keeps_the_nearest():
    image, zbuffer = new_canvas(8, 8, (0.0, 0.0, 0.0))
    square = np.array([[[0, 0], [4, 0], [0, 4]]], dtype=np.float64)
    red, green = np.full((1, 3, 3), (1.0, 0, 0)), np.full((1, 3, 3), (0, 1.0, 0))
    rasterize(square, np.full((1, 3), 1.0), red, image, zbuffer)  # near
    rasterize(square, np.full((1, 3), 0.0), green, image, zbuffer)  # farther: hidden
    inside = np.array([[x + y + 1 <= 4 for x in range(8)] for y in range(8)])  # centres (x+.5, y+.5)
    assert np.array_equal(image[..., 0] == 1.0, inside)
    assert not np.any(image[..., 1])
    reversed_winding = square[:, ::-1].copy()
    rasterize(reversed_winding, np.full((1, 3), 2.0), green, image, zbuffer)  # nearer still, either winding
    assert np.array_equal(image[..., 1] == 1.0, inside)


def test_merge_repeats_and_exact_gif_timing():
    a, b = np.zeros((2, 2, 3), np.uint8), np.ones((2, 2, 3), np.uint8)
    runs = merge_repeats([a, a, b, a, a, a])
    assert runs == [(0, 2), (2, 1), (3, 3)]
    durations = gif_durations(runs, 30.0)
    assert all(d % 10 == 0 for d in durations) and sum(durations) == 200  # 6 frames at 30 fps = 0.2 s
    assert sum(gif_durations([(i, 1) for i in range(151)], 30.0)) == 5030


# --- write_preview -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def detailed_glb(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("detailed") / "detailed.glb"
    assert main([str(SAMPLES / "blocked_emotions.glb"), str(out), "--map", str(SAMPLES / "facs_map.yaml"), "--quiet"]) == 0
    return out


def _gif_frames(path: Path) -> tuple[list[np.ndarray], list[int]]:
    frames, durations = [], []
    with Image.open(path) as gif:
        for i in range(gif.n_frames):
            gif.seek(i)
            frames.append(np.asarray(gif.convert("RGB")).copy())
            durations.append(gif.info["duration"])
    return frames, durations


def test_preview_of_one_animation(detailed_glb, tmp_path):
    out = tmp_path / "happy.gif"
    assert write_preview(SAMPLES / "blocked_emotions.glb", detailed_glb, out, animation="happy", size=SMALL, fps=10) == [out]
    frames, durations = _gif_frames(out)
    assert frames[0].shape == (SMALL[1], SMALL[0], 3)
    assert sum(durations) == 5100  # 0..5 s at 10 fps: 51 frames of 0.1 s
    # what the GIF shows is what the renderer drew, up to the palette
    blocked = formats.read(SAMPLES / "blocked_emotions.glb")[0]
    detailed = formats.read(detailed_glb)[0]
    renderer = MeshFrames(formats.read_meshes(SAMPLES / "blocked_emotions.glb")[:1], SMALL)
    drawn = renderer.frame(blocked.channels, blocked.weights[0], detailed.weights[0], "happy   frame 0/50   0.00 s   (10 fps)")
    assert np.abs(frames[0].astype(int) - drawn.astype(int)).mean() < 3
    # the face moves, and the detailed half differs from the blocked half during the hold
    half = SMALL[0] // 2
    assert np.abs(frames[0][:70].astype(int) - frames[15][:70].astype(int)).max() > 40
    with Image.open(out) as gif:
        gif.seek(len(frames) // 2)
        mid = np.asarray(gif.convert("RGB"))
    assert np.abs(mid[:70, :half].astype(int) - mid[:70, half : 2 * half].astype(int)).max() > 0


def test_preview_is_deterministic_and_names_each_animation(detailed_glb, tmp_path):
    out = tmp_path / "emotions.gif"
    written = write_preview(SAMPLES / "blocked_emotions.glb", detailed_glb, out, size=SMALL, fps=5)
    assert [p.name for p in written] == ["emotions_happy.gif", "emotions_sad.gif", "emotions_angry.gif"]
    first = [hashlib.sha256(p.read_bytes()).hexdigest() for p in written]
    write_preview(SAMPLES / "blocked_emotions.glb", detailed_glb, out, size=SMALL, fps=5)
    assert [hashlib.sha256(p.read_bytes()).hexdigest() for p in written] == first
    assert len(set(first)) == 3


def test_preview_names_are_distinct_for_nodes_of_one_animation():
    from pikupiku_usd.model import BlendshapeAnimation

    anims = [BlendshapeAnimation(name=n, channels=("a",), times=[0, 1], weights=[[0], [1]], fps=1)
             for n in ("/animations/0(Take)/nodes/2(Head)", "/animations/0(Take)/nodes/5(Teeth)", "/A/happy")]
    assert preview_names(anims) == ["Take-Head", "Take-Teeth", "happy"]


def test_missing_animation_in_detailed_writes_nothing(tmp_path):
    blocked = tmp_path / "two.usda"
    build_stage(blocked, animations=[simple_animation(), simple_animation(path="/Root/Skel2/Anim2")], mesh=True)
    other = tmp_path / "one.usda"
    build_stage(other, animations=[simple_animation()], mesh=True)
    with pytest.raises(InputError, match=r"one\.usda: has no animation '/Root/Skel2/Anim2' of .*two\.usda"):
        write_preview(blocked, other, tmp_path / "p.gif", size=SMALL)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.usda", "two.usda"]


def test_unknown_animation_lists_the_names(detailed_glb, tmp_path):
    with pytest.raises(InputError, match=r"no animation named 'joy'; --animation takes one of happy, sad, angry"):
        write_preview(SAMPLES / "blocked_emotions.glb", detailed_glb, tmp_path / "p.gif", animation="joy")


def test_no_mesh_is_an_error_unless_curves(tmp_path):
    path = tmp_path / "take.usda"
    build_stage(path, animations=[simple_animation(frames=12)])  # no mesh: a reference take, say
    out = tmp_path / "take.gif"
    with pytest.raises(InputError, match=r"take\.usda: /Root/Skel/Anim drives no mesh .*pass --curves"):
        write_preview(path, path.with_name("take.usda"), out, size=SMALL)
    assert not out.exists()
    assert write_preview(path, path, out, size=SMALL, curves=True) == [out]
    frames, _ = _gif_frames(out)
    assert len(frames) == 12  # the cursor moves every frame


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"size": (20, 10)}, r"--size 20x10: a preview is 64x48 to 3840x2160 pixels"),
        ({"fps": 500.0}, r"--fps 500.0: a preview's frame rate is above 0 and at most 100"),
    ],
)
def test_out_of_range_options(detailed_glb, tmp_path, kwargs, message):
    with pytest.raises(OutputError, match=message):
        write_preview(SAMPLES / "blocked_emotions.glb", detailed_glb, tmp_path / "p.gif", **kwargs)


def test_mp4_without_the_video_extra_names_it(detailed_glb, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails as if not installed
    out = tmp_path / "p.mp4"
    with pytest.raises(OutputError, match=r"p\.mp4: writing MP4 needs .*pip install 'pikupiku-usd\[video\]'"):
        write_preview(SAMPLES / "blocked_emotions.glb", detailed_glb, out, animation="sad", size=SMALL, fps=5)
    assert list(tmp_path.iterdir()) == []


def test_mp4_with_the_video_extra(detailed_glb, tmp_path):
    pytest.importorskip("imageio_ffmpeg", reason="the [video] extra is not installed (.ci/run installs it)")
    out = tmp_path / "p.mp4"
    write_preview(SAMPLES / "blocked_emotions.glb", detailed_glb, out, animation="sad", size=(161, 91), fps=5)
    data = out.read_bytes()
    assert data[4:8] == b"ftyp" and len(data) > 1000


def test_cli_preview(detailed_glb, tmp_path, capsys):
    out = tmp_path / "p.gif"
    args = ["preview", str(SAMPLES / "blocked_emotions.glb"), str(detailed_glb), str(out), "--animation", "angry",
            "--size", "160x90", "--fps", "5", "--quiet"]
    assert main(args) == 0 and out.is_file()
    assert main([*args[:3], str(tmp_path / "p.png"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"pikupiku-usd: error: {tmp_path / 'p.png'}: a preview is written as .gif or .mp4, not '.png'; give OUT.gif or OUT.mp4"]
    assert main([*args[:4], "--size", "big"]) == 2


#: A fresh render may differ from the committed README picture by floating-point accidents of the
#: machine (edge pixels of the shading): at most this share of pixels off by more than PICTURE_LEVELS.
PICTURE_SHARE = 0.01
PICTURE_LEVELS = 24


def _share_of_pixels_off(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape, f"{a.shape} against {b.shape}"
    return float(np.mean(np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=-1) > PICTURE_LEVELS))


def test_readme_picture_is_frame_112_of_the_sample_preview(tmp_path):
    """The README's picture is what the tool makes today (within the machine's rounding, not bit for bit)."""
    detailed = tmp_path / "detailed_emotions.usda"
    assert main([str(SAMPLES / "blocked_emotions.usda"), str(detailed), "--map", str(SAMPLES / "facs_map.yaml"), "--quiet"]) == 0
    out = tmp_path / "preview.gif"
    write_preview(SAMPLES / "blocked_emotions.usda", detailed, out, animation="happy")
    with Image.open(out) as gif:
        gif.seek(112)
        frame = np.asarray(gif.convert("RGB"))
        gif.seek(20)
        other = np.asarray(gif.convert("RGB"))
    with Image.open(SAMPLES / "preview_frame.png") as png:
        picture = np.asarray(png.convert("RGB"))
    assert _share_of_pixels_off(picture, frame) <= PICTURE_SHARE, \
        "sample_assets/preview_frame.png is stale: remake it (sample_assets/README.md says how)"
    assert _share_of_pixels_off(picture, other) > PICTURE_SHARE  # the check tells frames apart


def test_a_preview_too_long_to_hold_is_refused_before_rendering(tmp_path):
    asset = morph_gltf(1, [WeightsTrack(times=[0, 1000], values=[[0], [1]], name="long")], target_names=["jawOpen"])
    path = save(asset, tmp_path / "long.glb")
    with pytest.raises(OutputError, match=r"would have 30001 frames of 480x270 pixels, .*pass a lower --fps or a smaller --size"):
        write_preview(path, path, tmp_path / "long.gif")


def test_an_ambiguous_animation_name_is_refused(tmp_path):
    asset = morph_gltf(1, [WeightsTrack(times=[0, 1], values=[[0], [1]], name="Take", node=0)], target_names=["jawOpen"],
                       node_count=2, node_names=["Head", "Teeth"])
    asset.json["animations"][0]["channels"].append({"sampler": 0, "target": {"node": 1, "path": "weights"}})
    path = save(asset, tmp_path / "take.glb")
    with pytest.raises(InputError, match=r"--animation 'Take' names 2 animations; pick one of Take-Head, Take-Teeth"):
        write_preview(path, path, tmp_path / "p.gif", animation="Take")
    assert write_preview(path, path, tmp_path / "p.gif", animation="Take-Teeth", size=SMALL) == [tmp_path / "p.gif"]
