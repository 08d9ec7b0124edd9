"""The committed sample assets: reproducible from their generator, valid, and what they claim to be.

The expectations here come from the ARKit blend shape semantics (Apple's names), the paper's blocked
animations (neutral -> expression -> hold -> neutral, a handful of keys) and the formats' own rules;
none is copied from the generator's output.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import re
import sys
from pathlib import Path

import numpy as np
import pygltflib
import pytest
import yaml
from pxr import Usd, UsdGeom, UsdSkel, UsdValidation, Vt

REPO = Path(__file__).resolve().parents[1]
ASSETS = REPO / "sample_assets"
USDA = ASSETS / "blocked_emotions.usda"
GLB = ASSETS / "blocked_emotions.glb"
MAP = ASSETS / "facs_map.yaml"
REFERENCE = ASSETS / "reference" / "llf_alexdjulin_alex_rom_3.csv"
LICENSE = ASSETS / "reference" / "LICENSE-alexdjulin.txt"

# Apple's ARFaceAnchor.BlendShapeLocation names, written out here independently of the generator.
ARKIT_52 = frozenset("""
    eyeBlinkLeft eyeLookDownLeft eyeLookInLeft eyeLookOutLeft eyeLookUpLeft eyeSquintLeft eyeWideLeft
    eyeBlinkRight eyeLookDownRight eyeLookInRight eyeLookOutRight eyeLookUpRight eyeSquintRight
    eyeWideRight jawForward jawLeft jawRight jawOpen mouthClose mouthFunnel mouthPucker mouthLeft
    mouthRight mouthSmileLeft mouthSmileRight mouthFrownLeft mouthFrownRight mouthDimpleLeft
    mouthDimpleRight mouthStretchLeft mouthStretchRight mouthRollLower mouthRollUpper mouthShrugLower
    mouthShrugUpper mouthPressLeft mouthPressRight mouthLowerDownLeft mouthLowerDownRight
    mouthUpperUpLeft mouthUpperUpRight browDownLeft browDownRight browInnerUp browOuterUpLeft
    browOuterUpRight cheekPuff cheekSquintLeft cheekSquintRight noseSneerLeft noseSneerRight tongueOut
""".split())

EMOTION_ROOTS = {"happy": "/Faces/Happy", "sad": "/Faces/Sad", "angry": "/Faces/Angry"}
# The channels that define each expression (FACS prototypes: happy AU6+12, sad AU1+15, angry AU4+7).
DEFINING_CHANNELS = {
    "happy": {"mouthSmileLeft", "mouthSmileRight", "cheekSquintLeft", "cheekSquintRight"},
    "sad": {"browInnerUp", "mouthFrownLeft", "mouthFrownRight"},
    "angry": {"browDownLeft", "browDownRight", "eyeSquintLeft", "eyeSquintRight"},
}
MAX_BLOCKED_KEYS = 8

# SHA-256 of anim/alex_rom_3.csv at alexdjulin/LiveLinkFace-CSV-Retarget-For-Motionbuilder@6492a4a
# (3280843 bytes), as listed in the shared reference data.
REFERENCE_SHA256 = "424bf902b436ee7bcb6dc5ef722e13348cd995e7f6d2e510abdebedfcf1b74f6"


def load_generator():
    """Import sample_assets/make_assets.py (a script, not part of the package)."""
    name = "pikupiku_sample_assets_make_assets"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ASSETS / "make_assets.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up while the class is built
    spec.loader.exec_module(module)
    return module


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def stage() -> Usd.Stage:
    return Usd.Stage.Open(str(USDA))


@pytest.fixture(scope="module")
def glb() -> pygltflib.GLTF2:
    return pygltflib.GLTF2.load(str(GLB))


def usd_blend_shapes(stage: Usd.Stage, mesh_path: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """ARKit name -> (point indices, offsets) of the BlendShape prims bound to one mesh."""
    binding = UsdSkel.BindingAPI(stage.GetPrimAtPath(mesh_path))
    names = list(binding.GetBlendShapesAttr().Get())
    targets = binding.GetBlendShapeTargetsRel().GetTargets()
    shapes = {}
    for name, target in zip(names, targets):
        shape = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
        shapes[name] = (np.array(shape.GetPointIndicesAttr().Get()), np.array(shape.GetOffsetsAttr().Get()))
    return shapes


def read_accessor(gltf: pygltflib.GLTF2, index: int) -> np.ndarray:
    """Values of one float or unsigned-int accessor, sparse substitution applied (test oracle)."""
    blob = gltf.binary_blob()
    accessor = gltf.accessors[index]
    width = {"SCALAR": 1, "VEC3": 3}[accessor.type]
    dtypes = {pygltflib.FLOAT: np.float32, pygltflib.UNSIGNED_SHORT: np.uint16,
              pygltflib.UNSIGNED_INT: np.uint32}

    def view(view_index: int, offset: int, dtype, count: int) -> np.ndarray:
        bv = gltf.bufferViews[view_index]
        assert bv.byteStride in (None, 0), "test oracle reads tightly packed views only"
        start = bv.byteOffset + (offset or 0)
        return np.frombuffer(blob, dtype=dtype, count=count, offset=start)

    if accessor.bufferView is None:
        values = np.zeros((accessor.count, width), dtype=dtypes[accessor.componentType])
    else:
        values = view(accessor.bufferView, accessor.byteOffset, dtypes[accessor.componentType],
                      accessor.count * width).reshape(accessor.count, width).copy()
    if accessor.sparse is not None:
        sparse = accessor.sparse
        where = view(sparse.indices.bufferView, sparse.indices.byteOffset,
                     dtypes[sparse.indices.componentType], sparse.count)
        values[where] = view(sparse.values.bufferView, sparse.values.byteOffset,
                             dtypes[accessor.componentType], sparse.count * width).reshape(-1, width)
    return values if width > 1 else values[:, 0]


# --- reproducibility -------------------------------------------------------------------------


# What the generator rounds to a grid (sample_assets/make_assets.py): positions and offsets to 1e-4,
# normals to 1e-3 and then re-normalised. A value that sits on a rounding edge can land on either side
# on another CPU or NumPy build (trimesh's normals are sums whose last bits vary), so these compare
# within one step of their grid; everything else (paths, names, topology, keys, weights) exactly.
POSITION_TOLERANCE = 1e-4 * 1.01
NORMAL_TOLERANCE = 1e-3 * 1.01
USD_TOLERANCES = {"points": POSITION_TOLERANCE, "extent": POSITION_TOLERANCE, "offsets": POSITION_TOLERANCE,
                  "normals": NORMAL_TOLERANCE}


def _close_or_equal(actual, expected, tolerance: float | None, where: str) -> None:
    if tolerance is None or actual is None or expected is None:
        if isinstance(actual, np.ndarray):
            assert actual.shape == expected.shape and np.array_equal(actual, expected), \
                f"{where}: {np.count_nonzero(actual != expected) if actual.shape == expected.shape else 'shape'} values differ"
        else:
            assert actual == expected, f"{where}: {actual!r} != {expected!r}"
        return
    actual, expected = np.asarray(actual, dtype=np.float64), np.asarray(expected, dtype=np.float64)
    assert actual.shape == expected.shape, f"{where}: shape {actual.shape} != {expected.shape}"
    worst = float(np.abs(actual - expected).max(initial=0.0))
    assert worst <= tolerance, f"{where}: off by {worst:.3g}, more than the generator's rounding ({tolerance:.3g})"


def _usd_value(value):
    return np.array(value) if hasattr(value, "__len__") and not isinstance(value, str) and len(value) and \
        not isinstance(value[0], str) else value


def assert_same_usd(actual: Path, expected: Path) -> None:
    """Two USD files hold the same prims, metadata, attributes and samples (rounded values within their grid)."""
    a, e = Usd.Stage.Open(str(actual)), Usd.Stage.Open(str(expected))
    for getter in ("GetStartTimeCode", "GetEndTimeCode", "GetTimeCodesPerSecond", "GetFramesPerSecond"):
        assert getattr(a, getter)() == getattr(e, getter)(), getter
    assert a.GetRootLayer().documentation == e.GetRootLayer().documentation
    assert a.GetDefaultPrim().GetPath() == e.GetDefaultPrim().GetPath()
    prims_a = [p for p in a.TraverseAll()] + list(a.GetPseudoRoot().GetAllChildren())
    paths_a = sorted({str(p.GetPath()) for p in prims_a})
    paths_e = sorted({str(p.GetPath()) for p in list(e.TraverseAll()) + list(e.GetPseudoRoot().GetAllChildren())})
    assert paths_a == paths_e, "prim paths differ"
    for path in paths_a:
        pa, pe = a.GetPrimAtPath(path), e.GetPrimAtPath(path)
        assert (pa.GetTypeName(), pa.GetSpecifier(), list(pa.GetAppliedSchemas())) == \
            (pe.GetTypeName(), pe.GetSpecifier(), list(pe.GetAppliedSchemas())), path
        assert [r.GetName() for r in pa.GetRelationships()] == [r.GetName() for r in pe.GetRelationships()], path
        for rel in pa.GetRelationships():
            assert rel.GetTargets() == pe.GetRelationship(rel.GetName()).GetTargets(), f"{path}.{rel.GetName()}"
        names = [x.GetName() for x in pa.GetAttributes()]
        assert names == [x.GetName() for x in pe.GetAttributes()], path
        for name in names:
            attr_a, attr_e = pa.GetAttribute(name), pe.GetAttribute(name)
            where = f"{path}.{name}"
            assert str(attr_a.GetTypeName()) == str(attr_e.GetTypeName()), where
            assert attr_a.GetMetadata("interpolation") == attr_e.GetMetadata("interpolation"), where
            times = attr_a.GetTimeSamples()
            assert times == attr_e.GetTimeSamples(), where
            for time in [Usd.TimeCode.Default(), *times]:
                _close_or_equal(_usd_value(attr_a.Get(time)), _usd_value(attr_e.Get(time)),
                                USD_TOLERANCES.get(name), f"{where} at {time}")


def assert_same_glb(actual: Path, expected: Path) -> None:
    """Two GLB files hold the same JSON and accessor values (positions and normals within their grid)."""
    a, e = pygltflib.GLTF2.load(str(actual)), pygltflib.GLTF2.load(str(expected))
    json_a, json_e = json.loads(a.to_json()), json.loads(e.to_json())
    for accessor_a, accessor_e in zip(json_a["accessors"], json_e["accessors"]):
        for bound in ("min", "max"):
            if bound in accessor_a or bound in accessor_e:
                _close_or_equal(accessor_a.pop(bound, None), accessor_e.pop(bound, None), POSITION_TOLERANCE,
                                f"accessor {bound}")
    assert json_a == json_e, "the glTF JSON differs"
    tolerance = {}
    for mesh in a.meshes:
        for primitive in mesh.primitives:
            tolerance[primitive.attributes.POSITION] = POSITION_TOLERANCE
            tolerance[primitive.attributes.NORMAL] = NORMAL_TOLERANCE
            for target in primitive.targets:
                tolerance[target["POSITION"]] = POSITION_TOLERANCE
    assert len(a.binary_blob()) == len(e.binary_blob())
    for index in range(len(a.accessors)):
        _close_or_equal(read_accessor(a, index), read_accessor(e, index), tolerance.get(index), f"accessor {index}")


def test_generator_is_deterministic(tmp_path):
    """Two runs on one machine write the same bytes."""
    first = load_generator().generate(_folder(tmp_path / "first"))
    second = load_generator().generate(_folder(tmp_path / "second"))
    assert [p.name for p in first] == [p.name for p in second] == ["blocked_emotions.usda", "blocked_emotions.glb"]
    for a, b in zip(first, second):
        assert a.read_bytes() == b.read_bytes(), f"two runs of make_assets.py ({a.name})"


def test_generator_reproduces_the_committed_files(tmp_path):
    """What make_assets.py writes is the committed sample, but for floating-point accidents of the machine.

    A failure here means the committed files are stale: rerun ``python sample_assets/make_assets.py``
    and commit the result.
    """
    written = load_generator().generate(tmp_path)
    assert sorted(p.name for p in written) == ["blocked_emotions.glb", "blocked_emotions.usda"]
    assert_same_usd(tmp_path / "blocked_emotions.usda", USDA)
    assert_same_glb(tmp_path / "blocked_emotions.glb", GLB)


@pytest.mark.parametrize("change", ["a normal", "a weight", "a name"])
def test_the_committed_file_check_sees_a_real_change(tmp_path, change):
    """The comparison above fails on what is not a rounding accident (so it can fail)."""
    written = load_generator().generate(tmp_path)
    stage = Usd.Stage.Open(str(written[0]))
    if change == "a normal":
        attr = UsdGeom.Mesh(stage.GetPrimAtPath("/FacePrototype")).GetNormalsAttr()
        normals = np.array(attr.Get())
        normals[7] = -normals[7]
        attr.Set(Vt.Vec3fArray.FromNumpy(normals))
    elif change == "a weight":
        attr = UsdSkel.Animation(stage.GetPrimAtPath("/Faces/Happy/happy")).GetBlendShapeWeightsAttr()
        time = attr.GetTimeSamples()[1]
        weights = np.array(attr.Get(time))
        weights[0] += 1e-6
        attr.Set(Vt.FloatArray.FromNumpy(weights), time)
    else:
        anim = UsdSkel.Animation(stage.GetPrimAtPath("/Faces/Happy/happy"))
        names = list(anim.GetBlendShapesAttr().Get())
        anim.GetBlendShapesAttr().Set(Vt.TokenArray(names[1:] + names[:1]))
    stage.GetRootLayer().Save()
    with pytest.raises(AssertionError):
        assert_same_usd(written[0], USDA)
    # a normal moved within its rounding step is not a difference
    if change == "a normal":
        stage = Usd.Stage.Open(str(load_generator().generate(_folder(tmp_path / "again"))[0]))
        attr = UsdGeom.Mesh(stage.GetPrimAtPath("/FacePrototype")).GetNormalsAttr()
        normals = np.array(attr.Get())
        normals[7, 0] += 1e-3
        attr.Set(Vt.Vec3fArray.FromNumpy(normals))
        stage.GetRootLayer().Save()
        assert_same_usd(tmp_path / "again" / "blocked_emotions.usda", USDA)


def _folder(path: Path) -> Path:
    path.mkdir()
    return path


def test_sample_assets_stay_small():
    generated = [USDA, GLB, MAP, ASSETS / "make_assets.py", ASSETS / "README.md"]
    assert sum(p.stat().st_size for p in generated) < 1_000_000


# --- USD -------------------------------------------------------------------------------------


def test_usd_stage_metadata(stage):
    assert stage.GetTimeCodesPerSecond() == 30
    assert stage.GetFramesPerSecond() == 30
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, 150)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == "/Faces"


def test_usd_passes_every_registered_validator(stage):
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    assert [e.GetErrorAsString() for e in errors] == []


def test_usd_has_three_sparse_blocked_animations_on_arkit_names(stage):
    animations = {str(p.GetPath()): UsdSkel.Animation(p) for p in stage.Traverse()
                  if p.IsA(UsdSkel.Animation)}
    assert len(animations) == 3
    for emotion, root in EMOTION_ROOTS.items():
        (path, anim), = [(p, a) for p, a in animations.items() if p.startswith(root + "/")]
        assert anim.GetPrim().GetName() == emotion, "same animation names as in the glb"
        names = list(anim.GetBlendShapesAttr().Get())
        assert len(names) == len(set(names)) and set(names) <= ARKIT_52
        assert DEFINING_CHANNELS[emotion] <= set(names), path
        attr = anim.GetBlendShapeWeightsAttr()
        times = attr.GetTimeSamples()
        assert 4 <= len(times) <= MAX_BLOCKED_KEYS, f"{path}: a blocked animation has a handful of keys"
        weights = np.array([np.array(attr.Get(t)) for t in times])
        assert weights.shape == (len(times), len(names))
        assert np.all((weights >= 0) & (weights <= 1))
        # neutral -> expression -> hold -> neutral
        assert times[0] == 0 and times[-1] <= 150
        assert np.all(weights[0] == 0) and np.all(weights[-1] == 0)
        defining = [names.index(n) for n in DEFINING_CHANNELS[emotion]]
        peak = int(np.argmax(weights[:, defining].sum(axis=1)))
        assert 0 < peak < len(times) - 1 and times[peak] <= 30, "expression reached within ~1 s"
        held = weights[:, defining].min(axis=1) > 0
        assert (times[np.flatnonzero(held)[-1]] - times[peak]) / 30 >= 2.0, "expression held >= 2 s"


def test_usd_skinning_sees_52_blend_shapes_on_every_face(stage):
    cache = UsdSkel.Cache()
    for emotion, root_path in EMOTION_ROOTS.items():
        root = UsdSkel.Root(stage.GetPrimAtPath(root_path))
        assert root, root_path
        cache.Populate(root, Usd.PrimDefaultPredicate)
        (binding,) = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
        skel_query = cache.GetSkelQuery(binding.GetSkeleton())
        anim_query = skel_query.GetAnimQuery()
        assert anim_query.GetPrim().GetPath().HasPrefix(root_path)
        (target,) = binding.GetSkinningTargets()
        assert target.HasBlendShapes()
        assert set(target.GetBlendShapeOrder()) == ARKIT_52
        shape_query = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(target.GetPrim()))
        assert shape_query.GetNumBlendShapes() == 52

        rest = UsdGeom.Mesh(target.GetPrim()).GetPointsAttr().Get()
        moved = {}
        for time in anim_query.GetBlendShapeWeightTimeSamples():
            weights = target.GetBlendShapeMapper().Remap(anim_query.ComputeBlendShapeWeights(time))
            sub_weights, shape_indices, sub_indices = shape_query.ComputeSubShapeWeights(weights)
            points = Vt.Vec3fArray(rest)
            assert shape_query.ComputeDeformedPoints(
                sub_weights, shape_indices, sub_indices, shape_query.ComputeBlendShapePointIndices(),
                shape_query.ComputeSubShapePointOffsets(), points)
            moved[time] = float(np.abs(np.array(points) - np.array(rest)).max())
        first, *_, last = sorted(moved)
        assert moved[first] == 0 and moved[last] == 0
        assert max(moved.values()) > 0.002, f"{emotion}: the expression moves the face by millimetres"


def test_the_three_faces_stand_side_by_side(stage):
    xs = []
    for root in EMOTION_ROOTS.values():
        bound = UsdGeom.BBoxCache(Usd.TimeCode.Default(), ["default"]).ComputeWorldBound(
            stage.GetPrimAtPath(root + "/Face")).ComputeAlignedRange()
        xs.append((bound.GetMin()[0], bound.GetMax()[0]))
    xs.sort()
    assert all(left[1] < right[0] for left, right in zip(xs, xs[1:])), xs


# Expected motion of each shape from its ARKit meaning (+Y up, +Z out of the face, character's
# left = +X): axis and sign of the offset-weighted mean displacement.
DIRECTIONS = {
    "browDown": ("y", -1), "browInnerUp": ("y", 1), "browOuterUp": ("y", 1),
    "eyeBlink": ("y", -1), "eyeWide": ("y", 1), "eyeSquint": ("y", 1),
    "jawOpen": ("y", -1), "jawForward": ("z", 1), "jawLeft": ("x", 1), "jawRight": ("x", -1),
    "mouthFunnel": ("z", 1), "mouthPucker": ("z", 1), "mouthLeft": ("x", 1), "mouthRight": ("x", -1),
    "mouthSmile": ("y", 1), "mouthFrown": ("y", -1), "mouthDimple": ("z", -1),
    "mouthRollLower": ("z", -1), "mouthRollUpper": ("z", -1), "mouthShrugLower": ("y", 1),
    "mouthShrugUpper": ("y", 1), "mouthPress": ("z", -1), "mouthLowerDown": ("y", -1),
    "mouthUpperUp": ("y", 1), "cheekSquint": ("y", 1), "noseSneer": ("y", 1), "tongueOut": ("z", 1),
}
# Where each shape acts, as a range of rest height (metres; the head spans -0.1..0.1, eyes at 0.02).
REGIONS = {"brow": (0.03, 0.06), "eye": (0.0, 0.04), "cheek": (-0.04, 0.01), "nose": (-0.01, 0.025),
           "mouth": (-0.07, -0.02), "jaw": (-0.1, -0.02), "tongue": (-0.06, -0.03)}
GAZE = {"eyeLookUp": ("y", 1), "eyeLookDown": ("y", -1)}


def test_every_blend_shape_moves_its_region_the_way_its_name_says(stage):
    rest = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/Faces/Happy/Face")).GetPointsAttr().Get())
    shapes = usd_blend_shapes(stage, "/Faces/Happy/Face")
    assert set(shapes) == ARKIT_52
    axis = {"x": 0, "y": 1, "z": 2}
    for name, (indices, offsets) in shapes.items():
        assert len(indices) == len(offsets) > 0, name
        assert np.all(np.diff(indices) > 0), f"{name}: pointIndices increase"
        assert len(indices) < 0.3 * len(rest), f"{name}: offsets are sparse"
        magnitude = np.linalg.norm(offsets, axis=1)
        assert magnitude.max() < 0.04, f"{name}: displacement within a few centimetres"
        where = rest[indices]
        centroid = (where * magnitude[:, None]).sum(axis=0) / magnitude.sum()
        region = re.match(r"[a-z]+", name).group()
        low, high = REGIONS[region]
        assert low <= centroid[1] <= high, f"{name} acts at height {centroid[1]:.3f}, not on the {region}"
        sideways = name in ("mouthLeft", "mouthRight", "jawLeft", "jawRight")
        if sideways:
            assert abs(centroid[0]) < 0.005, f"{name} shifts the whole (symmetric) mouth or jaw"
        elif name.endswith("Left"):
            assert centroid[0] > 0.005, f"{name} acts on the character's left (+X)"
        elif name.endswith("Right"):
            assert centroid[0] < -0.005, f"{name} acts on the character's right (-X)"
        else:
            assert abs(centroid[0]) < 0.005, f"{name} is symmetric"
        stem = re.sub(r"(Left|Right)$", "", name)
        if stem in DIRECTIONS or name in DIRECTIONS:
            ax, sign = DIRECTIONS.get(name, DIRECTIONS.get(stem))
            mean = offsets[:, axis[ax]].mean()
            assert sign * mean > 0, f"{name} should move {'+-'[sign < 0]}{ax}, mean offset {mean:.4f}"
        if stem.startswith("eyeLook"):
            # A gaze shape turns the eyeball: its front point moves the named way.
            front = np.argmax(where[:, 2])
            delta = offsets[front]
            side = 1 if name.endswith("Left") else -1
            expected = {"eyeLookUp": (1, 1), "eyeLookDown": (1, -1),
                        "eyeLookIn": (0, -side), "eyeLookOut": (0, side)}[stem]
            assert expected[1] * delta[expected[0]] > 0, f"{name}: front of the eye moves wrongly"
            assert np.allclose(np.linalg.norm(where + offsets - where.mean(axis=0), axis=1),
                               np.linalg.norm(where - where.mean(axis=0), axis=1), atol=2e-4), \
                f"{name} is a rotation of the eyeball"
    puff_indices, puff = shapes["cheekPuff"]
    assert np.mean(np.sign(rest[puff_indices, 0]) * puff[:, 0]) > 0, "cheekPuff pushes the cheeks out"


# --- glTF ------------------------------------------------------------------------------------


def test_glb_has_one_face_mesh_with_52_named_morph_targets(glb):
    (mesh,) = glb.meshes
    names = mesh.extras["targetNames"]
    assert set(names) == ARKIT_52 and len(names) == 52
    (primitive,) = mesh.primitives
    assert len(primitive.targets) == 52
    assert all(isinstance(t["POSITION"], int) for t in primitive.targets)
    assert [n.mesh for n in glb.nodes] == [0, 0, 0]
    xs = sorted(n.translation[0] for n in glb.nodes)
    assert xs[1] - xs[0] > 0.15 and xs[2] - xs[1] > 0.15, "three faces side by side, not overlapping"


def test_glb_has_three_blocked_weights_animations(glb):
    assert [a.name for a in glb.animations] == ["happy", "sad", "angry"]
    nodes = set()
    for animation in glb.animations:
        (channel,) = animation.channels
        assert channel.target.path == "weights"
        nodes.add(channel.target.node)
        sampler = animation.samplers[channel.sampler]
        assert sampler.interpolation == "LINEAR"
        times = read_accessor(glb, sampler.input)
        assert 4 <= len(times) <= MAX_BLOCKED_KEYS
        assert np.all(np.diff(times) > 0)
        weights = read_accessor(glb, sampler.output)
        assert len(weights) == len(times) * 52
    assert nodes == {0, 1, 2}


def test_glb_carries_the_same_shapes_and_keys_as_the_usd(glb, stage):
    (mesh,) = glb.meshes
    names = mesh.extras["targetNames"]
    (primitive,) = mesh.primitives
    points = read_accessor(glb, primitive.attributes.POSITION)
    usd_points = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/Faces/Happy/Face")).GetPointsAttr().Get())
    np.testing.assert_array_equal(points, usd_points)
    shapes = usd_blend_shapes(stage, "/Faces/Happy/Face")
    for name, target in zip(names, primitive.targets):
        delta = read_accessor(glb, target["POSITION"])
        expected = np.zeros_like(points)
        indices, offsets = shapes[name]
        expected[indices] = offsets
        np.testing.assert_array_equal(delta, expected, err_msg=name)

    for animation in glb.animations:
        sampler = animation.samplers[animation.channels[0].sampler]
        times = read_accessor(glb, sampler.input)
        weights = read_accessor(glb, sampler.output).reshape(len(times), 52)
        anim = UsdSkel.Animation(stage.GetPrimAtPath(f"{EMOTION_ROOTS[animation.name]}/{animation.name}"))
        attr = anim.GetBlendShapeWeightsAttr()
        usd_times = attr.GetTimeSamples()
        np.testing.assert_allclose(times, np.array(usd_times) / stage.GetTimeCodesPerSecond(), atol=1e-6)
        usd_names = list(anim.GetBlendShapesAttr().Get())
        for k, t in enumerate(usd_times):
            by_name = dict(zip(usd_names, attr.Get(t)))
            np.testing.assert_allclose(weights[k], [by_name.get(n, 0.0) for n in names], atol=1e-7)


def test_glb_passes_the_khronos_validator():
    import gltf_validator

    report = gltf_validator.validate(GLB)
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"]
    assert report["issues"]["numWarnings"] == 0, report["issues"]["messages"]


# --- map -------------------------------------------------------------------------------------


def test_map_lists_all_52_arkit_names_with_valid_action_units():
    data = yaml.safe_load(MAP.read_text(encoding="utf-8"))
    assert data["version"] == 1
    assert data["defaults"] == {"window": 15, "alpha": 0.7}
    assert data["unmapped"] == "keep"
    assert [(MAP.parent / r).resolve() for r in data["references"]] == [REFERENCE.resolve()]
    channels = data["channels"]
    assert set(channels) == ARKIT_52
    untouched = {name for name, au in channels.items() if au is None}
    # Gaze, jaw-side and tongue shapes are left untouched (issue 2); so is the sideways mouth shift.
    gaze = {n for n in ARKIT_52 if n.startswith("eyeLook")}
    assert untouched == gaze | {"jawLeft", "jawRight", "tongueOut", "mouthLeft", "mouthRight"}
    for name, au in channels.items():
        if au is not None:
            au = au["au"] if isinstance(au, dict) else au
            assert re.fullmatch(r"AU\d\d", au), f"{name}: {au!r}"
    # The undisputed public correspondences.
    for name, au in {"browInnerUp": "AU01", "browOuterUpLeft": "AU02", "browDownRight": "AU04",
                     "eyeWideLeft": "AU05", "cheekSquintRight": "AU06", "eyeSquintLeft": "AU07",
                     "noseSneerLeft": "AU09", "mouthUpperUpRight": "AU10", "mouthSmileLeft": "AU12",
                     "mouthDimpleRight": "AU14", "mouthFrownLeft": "AU15", "mouthShrugLower": "AU17",
                     "mouthStretchRight": "AU20", "mouthPressLeft": "AU24", "jawOpen": "AU26",
                     "mouthRollUpper": "AU28", "eyeBlinkRight": "AU45"}.items():
        assert channels[name] == au, name


def test_map_loads_with_the_package_loader():
    from pikupiku_usd import mapping

    facs_map = mapping.load_map(MAP)
    assert set(facs_map.channels) == ARKIT_52


def test_every_animated_channel_is_in_the_map(stage):
    channels = yaml.safe_load(MAP.read_text(encoding="utf-8"))["channels"]
    for prim in stage.Traverse():
        if prim.IsA(UsdSkel.Animation):
            assert set(UsdSkel.Animation(prim).GetBlendShapesAttr().Get()) <= set(channels)


# --- reference -------------------------------------------------------------------------------


def test_reference_is_the_mit_live_link_face_take_with_its_licence():
    assert REFERENCE.stat().st_size == 3280843
    assert sha256(REFERENCE) == REFERENCE_SHA256
    licence = LICENSE.read_text(encoding="utf-8")
    assert "MIT License" in licence
    assert "Copyright (c) 2021 Alexandre Donciu-Julin" in licence
    assert "The above copyright notice and this permission notice shall be included" in licence
    assert "6492a4a14721ed2c080ae739f453dc667d580f16" in licence


@pytest.mark.refdata
def test_reference_is_byte_identical_to_the_shared_copy(refdata):
    assert REFERENCE.read_bytes() == (refdata / "arkit_csv" / REFERENCE.name).read_bytes()


@pytest.mark.refdata
def test_no_restricted_reference_file_was_copied(refdata):
    restricted = set()
    for line in (refdata / "SOURCES.md").read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.split("|")]
        if len(cells) > 4 and "⚠" in cells[4]:
            restricted.update(refdata.rglob(cells[1].split(" ")[0]))
    assert len(restricted) >= 10, "SOURCES.md lists the restricted files in its tables"
    restricted_hashes = {sha256(p) for p in restricted if p.is_file()}
    for path in ASSETS.rglob("*"):
        if path.is_file():
            assert sha256(path) not in restricted_hashes, f"{path} is a restricted reference file"


# --- the README's main job on the sample assets ---------------------------------------------


@pytest.mark.parametrize("source", [USDA, GLB], ids=["usda", "glb"])
def test_readme_job_details_the_samples_into_valid_files(tmp_path, capsys, source):
    import gltf_validator
    from usd_builders import new_validation_errors

    from pikupiku_usd import formats
    from pikupiku_usd.cli import main

    before = source.read_bytes()
    out = tmp_path / f"detailed{source.suffix}"
    args = [str(source), str(out), "--map", str(MAP)]
    if source.suffix == ".usda":
        args += ["--plot", str(tmp_path / "plot.png")]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 0, err
    assert "Detailed 32 channel(s) in 3 animation(s)" in err
    assert source.read_bytes() == before
    blocked = {a.name: a for a in formats.read(source)}
    detailed = formats.read(out)
    assert [a.name for a in detailed] == list(blocked)
    for anim in detailed:
        moved = [c for c in anim.channels if np.any(blocked[anim.name].channel(c))]
        changed = [c for c in moved if np.abs(anim.channel(c) - blocked[anim.name].channel(c)).max() > 1e-3]
        assert changed, anim.name  # every emotion got detail
    if source.suffix == ".usda":
        assert not new_validation_errors(source, out)
        assert (tmp_path / "plot.png").is_file()
    else:
        issues = gltf_validator.validate(out)["issues"]
        assert (issues["numErrors"], issues["numWarnings"]) == (0, 0), issues["messages"]
