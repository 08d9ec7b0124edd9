"""Blender reads what the tool writes: its own glTF and USD importers, and a round trip from Blender.

The scripts in ``tests/blender/`` run in the Python named by ``PIKUPIKU_BLENDER_PYTHON`` (a Python
3.13 virtual environment with PyPI's ``bpy``, Blender as a module, and this project installed;
``.ci/run`` makes it). They import a file and dump the shape-key actions Blender made as JSON,
which these tests compare with what :func:`pikupiku_usd.formats.read` reads from the same file.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from blender_run import ROOT, blender_python, run_blender
from pikupiku_usd import formats
from pikupiku_usd.cli import main

pytestmark = pytest.mark.blender

SAMPLES = ROOT / "sample_assets"
MAP = SAMPLES / "facs_map.yaml"
#: the tool writes float32 weights; Blender keeps float32 F-curve values
TOLERANCE = 1e-4


def blender_import(path: Path, tmp_path: Path, fps: float) -> dict:
    """What Blender's importer made of ``path`` (see tests/blender/read_shape_keys.py)."""
    out = tmp_path / f"{path.name}.blender.json"
    run_blender("read_shape_keys.py", path, out, str(int(round(fps))))
    report = json.loads(out.read_text())
    assert report["result"] == ["FINISHED"]
    assert report["blender"].startswith("5.2"), report["blender"]
    return report


def _object_for(report: dict, animation) -> dict:
    """The Blender object an animation drives: the glTF node's name, or the mesh under the USD SkelRoot."""
    if animation.source.endswith((".glb", ".gltf")):
        node = animation.name.rsplit("(", 1)[-1].rstrip(")")
        matches = [o for o in report["objects"] if o["name"] == node]
    else:
        root = animation.name.rsplit("/", 2)[-2]  # the SkelAnimation's parent: /Faces/Happy/happy -> Happy
        matches = [o for o in report["objects"] if root in o["parents"]]
    assert len(matches) == 1, f"{animation.name}: {[(o['name'], o['parents']) for o in report['objects']]}"
    return matches[0]


def _gltf_animation_name(animation) -> str:
    return animation.name.split("(", 1)[1].split(")", 1)[0]  # /animations/0(happy)/nodes/0(Happy) -> happy


def _action_for(obj: dict, animation) -> dict:
    """The glTF importer names each action after its glTF animation; the USD importer makes one per mesh."""
    if animation.source.endswith((".glb", ".gltf")):
        return obj["actions"][_gltf_animation_name(animation)]
    (action,) = obj["actions"].values()
    return action


def check_fcurves(report: dict, animations, fps: float) -> int:
    """Every channel's F-curve holds the tool's weight at every frame; the action spans the animation."""
    checked = 0
    for anim in animations:
        obj = _object_for(report, anim)
        action = _action_for(obj, anim)
        frames = anim.times * fps
        assert action["frame_range"] == pytest.approx([frames[0], frames[-1]], abs=1e-3)
        for c, channel in enumerate(anim.channels):
            keys = np.array(action["fcurves"][f'key_blocks["{channel}"].value'])
            assert keys.shape == (anim.frame_count, 2), channel
            np.testing.assert_allclose(keys[:, 0], frames, atol=1e-3, err_msg=channel)
            np.testing.assert_allclose(keys[:, 1], anim.weights[:, c], atol=TOLERANCE, rtol=0, err_msg=channel)
            checked += 1
    return checked


def check_evaluated(obj: dict, anim, fps: float) -> None:
    """The shape keys Blender evaluates at each frame carry the tool's weights."""
    for f, t in enumerate(anim.times):
        values = obj["evaluated"][str(int(round(t * fps)))]
        for c, channel in enumerate(anim.channels):
            assert abs(values[channel] - anim.weights[f, c]) <= TOLERANCE, (channel, f)


@pytest.fixture(scope="module")
def detailed_samples(tmp_path_factory) -> dict[str, Path]:
    blender_python()
    out = tmp_path_factory.mktemp("detailed")
    paths = {}
    for suffix in (".glb", ".usda"):
        paths[suffix] = out / f"detailed_emotions{suffix}"
        assert main([str(SAMPLES / f"blocked_emotions{suffix}"), str(paths[suffix]), "--map", str(MAP), "--quiet"]) == 0
    return paths


@pytest.mark.parametrize("suffix", [".glb", ".usda"])
def test_blender_imports_the_detailed_sample(detailed_samples, tmp_path, suffix):
    path = detailed_samples[suffix]
    animations = formats.read(path)
    fps = animations[0].fps
    report = blender_import(path, tmp_path, fps)
    assert check_fcurves(report, animations, fps) == sum(len(a.channels) for a in animations)
    blocked = {a.name: a for a in formats.read(SAMPLES / f"blocked_emotions{suffix}")}
    moved = False
    for anim in animations:
        obj = _object_for(report, anim)
        if obj["evaluated"]:  # glTF: only the first animation's action is active; the others sit on NLA tracks
            check_evaluated(obj, anim, fps)
            moved |= bool(np.abs(anim.weights - blocked[anim.name].weights).max() > 1e-3)
    assert moved, "no evaluated animation differs from the blocked one: the check would pass on the input"
    if suffix == ".usda":  # the USD importer sets the scene's frame range from the stage
        assert [report["scene"]["frame_start"], report["scene"]["frame_end"]] == [0, 150]
    else:  # the glTF importer makes one action and one NLA track per glTF animation
        for anim in animations:
            obj = _object_for(report, anim)
            assert [track for track, _ in obj["nla"]] == [_gltf_animation_name(anim)]


@pytest.mark.parametrize("flatten", [False, True], ids=["layer", "flattened"])
def test_blender_imports_the_review_variant_as_detailed(tmp_path, flatten):
    """A --variant output opens in Blender's USD importer with its default selection, detailed."""
    blender_python()
    out = tmp_path / "review.usda"
    assert main([str(SAMPLES / "blocked_emotions.usda"), str(out), "--map", str(MAP), "--quiet", "--variant",
                 *(["--flatten"] if flatten else [])]) == 0
    animations = formats.read(out)
    fps = animations[0].fps
    report = blender_import(out, tmp_path, fps)
    assert check_fcurves(report, animations, fps) == sum(len(a.channels) for a in animations)
    blocked = {a.name: a for a in formats.read(SAMPLES / "blocked_emotions.usda")}
    for anim in animations:
        check_evaluated(_object_for(report, anim), anim, fps)
    assert max(np.abs(a.weights - blocked[a.name].weights).max() for a in animations) > 1e-3, "Blender shows the blocked side"


def _detail(blocked: Path, detailed: Path) -> None:
    """Detail with the CLI of the Blender venv when it has one (the project on Python 3.13), else in-process."""
    script = blender_python().parent / "pikupiku-usd"
    if script.is_file():
        completed = subprocess.run(
            [str(script), str(blocked), str(detailed), "--map", str(MAP), "--quiet"], capture_output=True, text=True, timeout=600
        )
        assert completed.returncode == 0, completed.stderr
    else:
        assert main([str(blocked), str(detailed), "--map", str(MAP), "--quiet"]) == 0


@pytest.fixture(scope="module")
def blender_round_trip(tmp_path_factory) -> Path:
    blender_python()
    out = tmp_path_factory.mktemp("roundtrip")
    run_blender("author_blocked.py", out)
    for suffix in (".glb", ".usda"):
        _detail(out / f"blocked{suffix}", out / f"detailed{suffix}")
    return out


@pytest.mark.parametrize("suffix", [".glb", ".usda"])
def test_blender_round_trip(blender_round_trip, tmp_path, suffix):
    authored = json.loads((blender_round_trip / "authored.json").read_text())
    blocked = formats.read(blender_round_trip / f"blocked{suffix}")
    (anim,) = formats.read(blender_round_trip / f"detailed{suffix}")
    # Blender exported its keys as the tool reads them: the blocked curves pass through the keys
    (block,) = blocked
    fps = authored["fps"]
    for channel, keys in authored["keys"].items():
        for frame, value in keys:
            f = int(np.argmin(np.abs(block.times * fps - frame)))
            assert block.channel(channel)[f] == pytest.approx(value, abs=TOLERANCE), (channel, frame)
    assert anim.frame_count == authored["frames"][1] - authored["frames"][0] + 1
    report = blender_import(blender_round_trip / f"detailed{suffix}", tmp_path, fps)
    assert check_fcurves(report, [anim], fps) == len(authored["keys"])
    obj = _object_for(report, anim)
    check_evaluated(obj, anim, fps)
    assert np.abs(anim.weights - block.weights).max() > 1e-3, "the detailed curves equal the blocked ones"
