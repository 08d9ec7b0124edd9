"""The review variant (``--variant``): blocked and detailed in one USD output, flipped by a variant set.

Each selection is checked against an independent oracle: the whole composed stage (every prim,
attribute value and time sample, relationship target) with ``detailed`` selected equals that of a
plain output, and with ``blocked`` selected that of the input, for the layer output and the
flattened one.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdShade

from pikupiku_usd import formats
from pikupiku_usd.errors import OutputError
from pikupiku_usd.formats import usd

from usd_builders import AnimSpec, build_stage, new_validation_errors, simple_animation, validation_errors, write_stage

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_assets" / "blocked_emotions.usda"
PROVENANCE = {"tool": "pikupiku-usd", "version": "0.0-test"}
#: (flatten, output name) of every kind of USD output
OUTPUTS = [(False, "out.usda"), (False, "out.usdc"), (True, "flat.usda"), (True, "flat.usdz")]


def detailed(anims):
    return [dataclasses.replace(a, weights=np.clip(np.array(a.weights) * 0.5 + 0.125, 0, 1)) for a in anims]


def write_both(tmp_path: Path, source: Path, name: str, flatten: bool) -> tuple[Path, Path, list]:
    """The variant output and the plain output of the same detailed animations."""
    new = detailed(usd.read(source))
    out, plain = tmp_path / name, tmp_path / f"plain_{name}"
    usd.write(out, new, source=source, provenance=PROVENANCE, flatten=flatten, variant=True)
    usd.write(plain, new, source=source, provenance=PROVENANCE, flatten=flatten)
    return out, plain, new


def composed(stage: Usd.Stage) -> dict:
    """Every prim of the composed stage: type, specifier, attributes (default, time samples) and targets."""
    prims = {}
    for prim in stage.Traverse(Usd.PrimAllPrimsPredicate):
        props = {}
        for attr in prim.GetAttributes():
            times = tuple(attr.GetTimeSamples())
            props[attr.GetName()] = (str(attr.GetTypeName()), repr(attr.Get()), times, [repr(attr.Get(t)) for t in times],
                                     [str(c) for c in attr.GetConnections()])
        for rel in prim.GetRelationships():
            props[rel.GetName()] = [str(t) for t in rel.GetTargets()]
        prims[str(prim.GetPath())] = (str(prim.GetTypeName()), str(prim.GetSpecifier()), props)
    return prims


def selected(path: Path, variant: str) -> Usd.Stage:
    """``path`` opened with ``variant`` selected on every root prim that has the review variant set."""
    stage = Usd.Stage.Open(str(path))
    stage.SetEditTarget(stage.GetSessionLayer())  # the file is not changed
    for prim in stage.GetPseudoRoot().GetAllChildren():
        sets = prim.GetVariantSets()
        if sets.HasVariantSet("pikupiku"):
            assert sets.GetVariantSet("pikupiku").SetVariantSelection(variant)
    return stage


def holders(path: Path) -> dict[str, tuple[list[str], str]]:
    """Root prim -> (variants of its ``pikupiku`` set, selection), for the prims that have one."""
    stage = Usd.Stage.Open(str(path))
    found = {}
    for prim in stage.Traverse(Usd.PrimAllPrimsPredicate):
        if prim.GetVariantSets().HasVariantSet("pikupiku"):
            vset = prim.GetVariantSets().GetVariantSet("pikupiku")
            found[str(prim.GetPath())] = (vset.GetVariantNames(), vset.GetVariantSelection())
    return found


def weights(stage: Usd.Stage) -> dict:
    """Every SkelAnimation's ``blendShapeWeights``: {prim path: {time code: values}}."""
    found = {}
    for prim in stage.Traverse():
        if prim.GetTypeName() == "SkelAnimation":
            attr = prim.GetAttribute("blendShapeWeights")
            found[str(prim.GetPath())] = {t: list(attr.Get(t)) for t in attr.GetTimeSamples()}
    return found


def assert_flips(source: Path, out: Path, plain: Path, *, flatten: bool = False) -> None:
    """Detailed (the default) composes as the plain output, blocked as the input, and the two differ.

    A flattened output's blocked side composes as the flattened input (flattening gives schema
    attributes their schema type and turns instance prototypes into prims); its weights are
    compared with the input's own as well.
    """
    as_detailed, as_plain = composed(Usd.Stage.Open(str(out))), composed(Usd.Stage.Open(str(plain)))
    assert as_detailed == as_plain
    input_stage = Usd.Stage.Open(str(source))
    expected = input_stage
    if flatten:  # through a file, as the output went (a uint[] value authored as int[] reads back as int[])
        flattened = out.with_name(f"{out.stem}_flattened_input.usda")
        assert input_stage.Flatten(addSourceFileComment=False).Export(str(flattened))
        expected = Usd.Stage.Open(str(flattened))
    as_blocked = composed(selected(out, "blocked"))
    assert as_blocked == composed(expected)
    assert weights(selected(out, "blocked")) == weights(input_stage)
    assert as_detailed != as_blocked  # the weights differ: the comparison can fail
    assert composed(selected(out, "detailed")) == as_plain


def two_roots(path: Path) -> Path:
    """Two animations under /Root (one bound to a mesh) and one under a second root prim, /Other."""
    return write_stage(
        path, mesh=True, time_codes_per_second=30,
        animations=[simple_animation(6), simple_animation(6, path="/Root/Skel2/Anim", channels=("browInnerUp",)),
                    simple_animation(4, start=2, path="/Other/Skel/Anim", channels=("jawOpen",))],
    )


@pytest.mark.parametrize("flatten, name", OUTPUTS)
def test_each_selection_composes_as_the_plain_output_or_the_input(tmp_path, flatten, name):
    src = two_roots(tmp_path / "in.usda")
    out, plain, new = write_both(tmp_path, src, name, flatten)
    assert holders(out) == {"/Root": (["blocked", "detailed"], "detailed"), "/Other": (["blocked", "detailed"], "detailed")}
    assert_flips(src, out, plain, flatten=flatten)
    for anim, back in zip(new, usd.read(out)):  # the reader sees the selected variant
        assert back.name == anim.name
        np.testing.assert_allclose(back.weights, anim.weights, rtol=0, atol=1e-6)


@pytest.mark.parametrize("flatten, name", OUTPUTS)
def test_the_variant_output_validates_in_both_selections(tmp_path, flatten, name):
    src = write_stage(tmp_path / "in.usda", animations=[dataclasses.replace(simple_animation(6), joints=("jaw",))], mesh=True,
                      time_codes_per_second=30)
    assert validation_errors(src) == {}
    out, _, _ = write_both(tmp_path, src, name, flatten)
    assert validation_errors(out) == {}
    assert new_validation_errors(src, selected(out, "blocked")) == []


@pytest.mark.parametrize("flatten", [False, True])
def test_the_sample_keeps_its_root_class_and_internal_references(tmp_path, flatten):
    # /Faces/*/Face reference the root class /FacePrototype: in a reference they resolve in the input
    out, plain, _ = write_both(tmp_path, SAMPLE, "out.usda", flatten)
    assert holders(out) == {"/Faces": (["blocked", "detailed"], "detailed")}
    assert_flips(SAMPLE, out, plain, flatten=flatten)
    assert Usd.Stage.Open(str(out)).GetPrimAtPath("/FacePrototype").GetSpecifier() == Sdf.SpecifierClass


def test_the_layer_references_the_input_instead_of_sublayering_it(tmp_path):
    src = two_roots(tmp_path / "in.usda")
    out, _, _ = write_both(tmp_path, src, "out.usda", False)
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert list(layer.subLayerPaths) == []
    assert [p.name for p in layer.rootPrims] == ["Root", "Other"]  # the input's root prims, in its order
    for prim in layer.rootPrims:
        assert prim.specifier == Sdf.SpecifierOver
        assert list(prim.referenceList.prependedItems) == [Sdf.Reference("in.usda", f"/{prim.name}")]
    # nothing of the input is copied: outside the variants the layer holds only the overs
    assert layer.GetPrimAtPath("/Root/Skel") is None and layer.GetPrimAtPath("/Root/Mesh") is None
    assert layer.GetPrimAtPath("/Root{pikupiku=detailed}Skel/Anim").attributes["blendShapeWeights"] is not None
    assert not layer.GetPrimAtPath("/Root{pikupiku=blocked}").nameChildren


def test_an_animation_that_is_a_root_prim_holds_its_own_variant_set(tmp_path):
    src = write_stage(tmp_path / "in.usda", animations=[simple_animation(5, path="/Anim")], default_prim="Anim")
    for flatten in (False, True):
        out, plain, _ = write_both(tmp_path, src, f"out{flatten}.usda", flatten)
        assert holders(out) == {"/Anim": (["blocked", "detailed"], "detailed")}
        assert_flips(src, out, plain, flatten=flatten)


def test_a_rescaled_sublayer_of_the_input_is_referenced_in_stage_time(tmp_path):
    write_stage(tmp_path / "inner.usda", animations=[simple_animation(7, step=2)], time_codes_per_second=60)
    root = Sdf.Layer.CreateNew(str(tmp_path / "in.usda"))
    root.timeCodesPerSecond = root.framesPerSecond = 30
    root.subLayerPaths.append("inner.usda")
    root.Save()
    src = tmp_path / "in.usda"
    for flatten in (False, True):
        out, plain, new = write_both(tmp_path, src, f"out{flatten}.usda", flatten)
        assert_flips(src, out, plain, flatten=flatten)
        (back,) = usd.read(out)
        np.testing.assert_allclose(back.weights, new[0].weights, rtol=0, atol=1e-6)
        np.testing.assert_array_equal(back.times, usd.read(src)[0].times)


def bound_to_another_root(path: Path) -> Path:
    """The mesh under /Root bound to a material under /Looks, which reaches back into /Root."""
    stage = build_stage(path, animations=[simple_animation(5)], mesh=True)
    material = UsdShade.Material.Define(stage, "/Looks/Mat")
    mesh = stage.GetPrimAtPath("/Root/Mesh")
    UsdShade.MaterialBindingAPI.Apply(mesh).Bind(material)
    material.GetPrim().CreateRelationship("pikupiku:test", custom=True).SetTargets(["/Root/Mesh", "/Looks"])
    shader = UsdShade.Shader.Define(stage, "/Looks/Mat/Surface")
    mesh.CreateAttribute("primvars:tint", Sdf.ValueTypeNames.Float).AddConnection("/Looks/Mat/Surface.outputs:out")
    shader.CreateOutput("out", Sdf.ValueTypeNames.Float)
    stage.GetRootLayer().Save()
    return Path(path)


@pytest.mark.parametrize("flatten", [False, True])
def test_targets_from_one_root_prim_to_another_are_kept(tmp_path, flatten):
    src = bound_to_another_root(tmp_path / "in.usda")
    out, plain, _ = write_both(tmp_path, src, "out.usda", flatten)
    assert_flips(src, out, plain, flatten=flatten)  # the targets compare too
    stage = Usd.Stage.Open(str(out))
    assert [str(t) for t in stage.GetPrimAtPath("/Root/Mesh").GetRelationship("material:binding").GetTargets()] == ["/Looks/Mat"]
    if not flatten:  # restated in the layer, the only properties it authors outside the variants
        layer = Sdf.Layer.FindOrOpen(str(out))
        assert set(layer.GetPrimAtPath("/Root/Mesh").properties.keys()) == {"material:binding", "primvars:tint"}
        assert set(layer.GetPrimAtPath("/Looks/Mat").properties.keys()) == {"pikupiku:test"}
        assert new_validation_errors(src, out) == []


def test_a_target_in_an_instance_that_leads_to_another_root_prim_is_refused_without_flatten(tmp_path):
    stage = build_stage(tmp_path / "in.usda", animations=[simple_animation(5)])
    stage.DefinePrim("/Root/Proto", "Xform")
    child = stage.DefinePrim("/Root/Proto/Child", "Xform")
    child.CreateRelationship("pikupiku:look", custom=True).SetTargets(["/Looks"])
    stage.DefinePrim("/Looks", "Scope")
    inst = stage.DefinePrim("/Root/Inst", "Xform")
    inst.GetReferences().AddInternalReference("/Root/Proto")
    inst.SetInstanceable(True)
    stage.GetRootLayer().Save()
    src = tmp_path / "in.usda"
    new = detailed(usd.read(src))
    with pytest.raises(OutputError) as info:
        usd.write(tmp_path / "out.usda", new, source=src, provenance=PROVENANCE, variant=True)
    message = str(info.value)
    assert "</Root/Inst/Child.pikupiku:look> -> </Looks>" in message and "--flatten" in message and "\n" not in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda"]  # nothing written
    usd.write(tmp_path / "flat.usda", new, source=src, provenance=PROVENANCE, variant=True, flatten=True)
    usd.write(tmp_path / "plain.usda", new, source=src, provenance=PROVENANCE, flatten=True)
    assert_flips(src, tmp_path / "flat.usda", tmp_path / "plain.usda", flatten=True)


def test_a_variant_output_as_input(tmp_path):
    src = two_roots(tmp_path / "in.usda")
    first, _, _ = write_both(tmp_path, src, "first.usda", False)
    new = detailed(usd.read(first))
    with pytest.raises(OutputError, match=r"already has a 'pikupiku' variant set on <\/Root>.*--flatten"):
        usd.write(tmp_path / "again.usda", new, source=first, provenance=PROVENANCE, variant=True)
    assert not (tmp_path / "again.usda").exists()
    # flattened, the first output's selection is baked: blocked is what the input showed
    usd.write(tmp_path / "again.usda", new, source=first, provenance=PROVENANCE, variant=True, flatten=True)
    usd.write(tmp_path / "plain.usda", new, source=first, provenance=PROVENANCE, flatten=True)
    assert composed(Usd.Stage.Open(str(tmp_path / "again.usda"))) == composed(Usd.Stage.Open(str(tmp_path / "plain.usda")))
    assert composed(selected(tmp_path / "again.usda", "blocked")) == composed(Usd.Stage.Open(str(first)))


@pytest.mark.parametrize("flatten, name", OUTPUTS)
def test_same_inputs_give_the_same_bytes(tmp_path, flatten, name):
    src = two_roots(tmp_path / "in.usda")
    new = detailed(usd.read(src))
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for folder in ("a", "b"):
        usd.write(tmp_path / folder / name, new, source=src, provenance=PROVENANCE, flatten=flatten, variant=True)
    assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_the_reference_is_relative_and_survives_moving_both_files(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    src = two_roots(tmp_path / "a" / "in.usda")
    out, plain, new = write_both(tmp_path / "b", src, "out.usda", False)
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert layer.rootPrims[0].referenceList.prependedItems[0].assetPath == "../a/in.usda"
    del layer
    shutil.copytree(tmp_path, tmp_path.parent / f"{tmp_path.name}_moved")
    moved = tmp_path.parent / f"{tmp_path.name}_moved"
    shutil.rmtree(tmp_path / "a")
    assert_flips(moved / "a" / "in.usda", moved / "b" / "out.usda", moved / "b" / "plain_out.usda")


def test_glTF_has_no_variant(tmp_path):
    with pytest.raises(OutputError, match=r"out\.glb: --variant authors a USD variant set and a glTF file has none"):
        formats.check_variant(tmp_path / "out.glb")
    formats.check_variant(tmp_path / "out.usdc")  # no error
    glb = ROOT / "sample_assets" / "blocked_emotions.glb"
    with pytest.raises(OutputError, match="--variant"):
        formats.write(tmp_path / "out.glb", formats.read(glb), source=glb, provenance=PROVENANCE, variant=True)
    assert not (tmp_path / "out.glb").exists()


# --- the real files ----------------------------------------------------------------------------


@pytest.mark.refdata
@pytest.mark.parametrize("flatten", [False, True])
def test_real_files_flip_and_validate(refdata, tmp_path, flatten):
    files = sorted(p for p in (refdata / "usd").iterdir() if formats.ADAPTERS.get(p.suffix, ("",))[0] == "USD")
    assert len(files) == 5
    for src in files:
        folder = tmp_path / src.stem
        folder.mkdir()
        out, plain, _ = write_both(folder, src, "out.usdz" if flatten and src.suffix == ".usdz" else "out.usda", flatten)
        assert_flips(src, out, plain, flatten=flatten)
        assert new_validation_errors(src, out) == [], src.name
        assert new_validation_errors(src, selected(out, "blocked")) == [], src.name
