"""The review variant (``--variant``): one output in which a reviewer flips between the blocked and the detailed weights.

Each root prim that holds a detailed ``SkelAnimation`` gets a variant set :data:`VARIANT_SET`
with the variants :data:`BLOCKED` (the input's weights) and :data:`DETAILED` (those a
plain run writes), :data:`DETAILED` selected. Opinions on the animations under it are
authored inside the variants, as ``over`` prims down to each ``SkelAnimation``.

Why not a variant over the sublayered input
-------------------------------------------
A plain output sublayers the input, which makes every opinion of the input local (the L
of LIVRPS), and a local opinion beats any variant (V): a ``blocked``/``detailed`` switch
sitting over a sublayered input would change nothing. So:

layer output
    The new root layer does not sublayer the input: it authors an ``over`` per root prim of
    the input that *references* the same prim of the input (the same relative path a
    sublayer would take). The input's opinions are then R, weaker than the variant set on
    the same prim: ``blocked`` is empty and lets the input show through, ``detailed`` holds
    the new weights at the time codes a plain run writes. A reference keeps the input's
    inherits of root classes and its internal references (they resolve in the input), but
    not a relationship target or attribute connection from one root prim to another
    (USD ignores it, "outside the scope of the reference"): those properties are restated
    with their composed targets in the new layer (:func:`reference_roots`), and where they
    cannot be (inside an instance) the input is refused, with ``--flatten`` as the way out
    (:func:`check_referenceable`).
flattened output
    Everything is in one layer and local, so each side's weights go inside its variant:
    the ``blendShapeWeights`` spec of the plain flattened output moves into ``detailed``,
    that of the flattened input into ``blocked``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from ..errors import OutputError
from ._usd_stage import Sdf, Usd, UsdSkel

#: name of the variant set, on each root prim that holds a detailed animation
VARIANT_SET = "pikupiku"
#: the input's weights
BLOCKED = "blocked"
#: the detailed weights (selected in the output)
DETAILED = "detailed"
#: problems named in one error message (the rest are counted)
_SHOWN = 3


def holder(prim_path: str | Sdf.Path) -> Sdf.Path:
    """The prim whose variant set switches the animation at ``prim_path``: its root prim."""
    return Sdf.Path(str(prim_path)).GetPrefixes()[0]


def variant_path(prim_path: str | Sdf.Path, variant: str) -> Sdf.Path:
    """``prim_path`` inside ``variant`` of its root prim's variant set (``/Root{pikupiku=detailed}Skel/Anim``)."""
    path = Sdf.Path(str(prim_path))
    root = holder(path)
    return path.ReplacePrefix(root, root.AppendVariantSelection(VARIANT_SET, variant))


def _crossing(stage: Usd.Stage) -> list[tuple[Usd.Property, list[Sdf.Path]]]:
    """Relationships and attribute connections with a target under another root prim, and their targets."""
    found = []
    for prim in stage.Traverse(Usd.TraverseInstanceProxies(Usd.PrimAllPrimsPredicate)):
        root = holder(prim.GetPath())
        for prop in prim.GetProperties():
            targets = prop.GetTargets() if isinstance(prop, Usd.Relationship) else prop.GetConnections()
            if any(holder(t) != root for t in targets):
                found.append((prop, list(targets)))
    return found


def check_referenceable(source: Path, target: Path, stage: Usd.Stage, prim_paths: Iterable[str]) -> None:
    """Refuse an input whose layer output with a variant would not compose as the input does.

    Raises
    ------
    OutputError
        A root prim that holds an animation already has a :data:`VARIANT_SET` variant set
        (its ``blocked`` would then show that set's ``blocked``, not the input), or a
        relationship or connection inside an instance targets another root prim (a reference
        drops it, and an instance cannot be overridden to restate it).
    """
    for root in dict.fromkeys(holder(p) for p in prim_paths):
        if stage.GetPrimAtPath(root).GetVariantSets().HasVariantSet(VARIANT_SET):
            raise OutputError(
                f"{target}: the input {source} already has a {VARIANT_SET!r} variant set on <{root}> (a --variant output?); "
                f"detail the file it was made from, or pass --flatten with --variant"
            )
    inside = [(p.GetPath(), t) for p, targets in _crossing(stage) if p.GetPrim().IsInstanceProxy() for t in targets]
    if inside:
        shown = "; ".join(f"<{p}> -> <{t}>" for p, t in inside[:_SHOWN])
        more = f" and {len(inside) - _SHOWN} more" if len(inside) > _SHOWN else ""
        raise OutputError(
            f"{target}: --variant references each root prim of {source}, which drops a target in an instance that leads "
            f"to another root prim: {shown}{more}; pass --flatten with --variant (one self-contained file)"
        )


def reference_roots(layer: Sdf.Layer, stage: Usd.Stage, asset_path: str) -> None:
    """Author in ``layer`` an ``over`` of every root prim of ``stage``, referencing that prim of ``asset_path``.

    A reference drops a relationship target or attribute connection that leads to another
    root prim: those properties get their composed targets restated, as an explicit list
    in ``layer`` (stronger than the reference), so the stage composes as the input does.
    """
    for prim in stage.GetPseudoRoot().GetAllChildren():
        spec = Sdf.CreatePrimInLayer(layer, prim.GetPath())
        spec.referenceList.Prepend(Sdf.Reference(asset_path, prim.GetPath()))
    for prop, targets in _crossing(stage):
        owner = Sdf.CreatePrimInLayer(layer, prop.GetPrim().GetPath())
        if isinstance(prop, Usd.Relationship):
            Sdf.RelationshipSpec(owner, prop.GetName(), custom=prop.IsCustom()).targetPathList.explicitItems = targets
        else:
            spec = Sdf.AttributeSpec(owner, prop.GetName(), prop.GetTypeName(), prop.GetVariability(), prop.IsCustom())
            spec.connectionPathList.explicitItems = targets


def add_variant_sets(layer: Sdf.Layer, prim_paths: Iterable[str]) -> None:
    """Give the root prim of each of ``prim_paths`` the variant set, both variants, :data:`DETAILED` selected."""
    for root in dict.fromkeys(holder(p) for p in prim_paths):
        spec = Sdf.CreatePrimInLayer(layer, root)
        variant_set = spec.variantSets.get(VARIANT_SET) or Sdf.VariantSetSpec(spec, VARIANT_SET)
        for name in (BLOCKED, DETAILED):
            if name not in variant_set.variants:
                Sdf.VariantSpec(variant_set, name)
        spec.variantSetNameList.prependedItems = [VARIANT_SET]
        spec.variantSelections[VARIANT_SET] = DETAILED


def move_weights_into_variants(layer: Sdf.Layer, blocked: Sdf.Layer, prim_paths: Iterable[str]) -> None:
    """In a flattened ``layer``, move each animation's weights into :data:`DETAILED` and ``blocked``'s into :data:`BLOCKED`.

    ``blocked`` is the flattened input: each side keeps the whole attribute spec a plain
    flatten writes (type, metadata, default, time samples).
    """
    name = UsdSkel.Tokens.blendShapeWeights
    for prim_path in prim_paths:
        attr_path = Sdf.Path(str(prim_path)).AppendProperty(name)
        for variant, source in ((DETAILED, layer), (BLOCKED, blocked)):
            inside = variant_path(prim_path, variant)
            Sdf.CreatePrimInLayer(layer, inside)
            if not Sdf.CopySpec(source, attr_path, layer, inside.AppendProperty(name)):
                raise OutputError(f"cannot copy <{attr_path}> into the {variant!r} variant; this is a bug, please report it")
        spec = layer.GetPrimAtPath(attr_path.GetPrimPath())
        spec.RemoveProperty(spec.properties[name])
    add_variant_sets(layer, prim_paths)
