"""The active mesh's shape-key action: found and checked, exported to glTF, and the detailed action built.

Nothing here changes Blender's data before the result is validated, except the
export's own brief selection change (put back at once) and, when the active action is
one this add-on made, the brief re-assignment of its source action for the export.
The new action is a Blender 5 layered action (a ``KEY`` slot, one layer, a keyframe
strip, a channel bag, one LINEAR F-curve per animated shape key with a key at every
frame); the artist's action is kept as it is, with a fake user.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import bpy

#: custom property of the actions this add-on makes: what made them
OWNER_KEY = "pikupiku_usd"
#: the new action's name: the source action's, with this added
SUFFIX = "_pikupiku"
#: the glTF export: only the object, every frame of its active actions keyed, the shape keys' weights
EXPORT_OPTIONS = dict(
    export_format="GLB", use_selection=True, export_animations=True, export_animation_mode="ACTIVE_ACTIONS",
    export_morph_animation=True, export_force_sampling=True, export_frame_range=False, export_frame_step=1,
    export_optimize_animation_size=False, export_anim_slide_to_zero=False, export_materials="NONE",
    export_morph_normal=False, export_morph_tangent=False, export_skins=False, export_texcoords=False,
    export_apply=False, export_extras=False, export_lights=False, export_cameras=False,
)


class TargetError(Exception):
    """The active object cannot be detailed: one line saying why and what to do."""


@dataclass
class Target:
    """The mesh object, its shape keys and the action to detail (with its slot and F-curves)."""

    obj: bpy.types.Object
    key: bpy.types.Key
    action: bpy.types.Action
    slot: bpy.types.ActionSlot
    fcurves: list  # the action's F-curves for this slot
    animated: list[str]  # shape keys whose value the action animates, in key order

    @property
    def fps(self) -> float:
        render = bpy.context.scene.render
        return render.fps / render.fps_base


def _channelbag(action, slot):
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            if bag is not None:
                return bag
    return None


def _source_of(action):
    """The artist's action an add-on action was made from (to detail it again), or None."""
    record = action.get(OWNER_KEY)
    if record is None:
        return None
    source = bpy.data.actions.get(record.get("source", ""))
    slot = next((s for s in source.slots if s.identifier == record.get("source_slot")), None) if source else None
    return (source, slot) if slot is not None else None


def find_target(context) -> Target:
    """The active mesh and its shape-key action; :class:`TargetError` when there is none."""
    obj = context.active_object
    if obj is None or obj.type != "MESH":
        what = "no active object" if obj is None else f"the active object {obj.name!r} is not a mesh (its type is {obj.type})"
        raise TargetError(f"{what}; select the face mesh whose shape keys are animated")
    key = obj.data.shape_keys
    if key is None or len(key.key_blocks) < 2:
        raise TargetError(f"{obj.name!r} has no shape keys; add shape keys and animate their values")
    data = key.animation_data
    if data is None or data.action is None or data.action_slot is None:
        raise TargetError(f"{obj.name!r} has no shape-key animation; key the shape keys' values (an action on the shape keys)")
    action, slot = _source_of(data.action) or (data.action, data.action_slot)
    bag = _channelbag(action, slot)
    fcurves = list(bag.fcurves) if bag is not None else []
    paths = {fc.data_path for fc in fcurves}
    animated = [kb.name for kb in key.key_blocks[1:] if kb.path_from_id("value") in paths]
    if not animated:
        raise TargetError(f"the action {action.name!r} of {obj.name!r} animates no shape key value; key the shape keys' values")
    return Target(obj=obj, key=key, action=action, slot=slot, fcurves=fcurves, animated=animated)


def export(context, target: Target, path: Path) -> None:
    """Export the target's object alone to ``path`` (GLB) with its source action active; the scene is put back."""
    layer = context.view_layer
    selected = [o for o in layer.objects if o.select_get()]
    active = layer.objects.active
    data = target.key.animation_data
    assigned = (data.action, data.action_slot)
    try:
        if assigned[0] != target.action:
            data.action = target.action
            data.action_slot = target.slot
        for o in selected:
            o.select_set(False)
        target.obj.select_set(True)
        layer.objects.active = target.obj
        result = bpy.ops.export_scene.gltf(filepath=str(path), **EXPORT_OPTIONS)
    except RuntimeError as exc:
        raise TargetError(f"cannot export {target.obj.name!r} to glTF ({str(exc).strip()})") from None
    finally:
        target.obj.select_set(target.obj in selected)
        for o in selected:
            o.select_set(True)
        layer.objects.active = active
        if data.action != assigned[0]:
            data.action = assigned[0]
            data.action_slot = assigned[1]
    if "FINISHED" not in result or not path.is_file():
        raise TargetError(f"cannot export {target.obj.name!r} to glTF (is it hidden, or not in the view layer?)")


def check(target: Target, values: dict) -> None:
    """Refuse a result that does not hold every animated shape key."""
    missing = [name for name in target.animated if name not in values]
    if missing:
        raise TargetError(f"the command's output has no weights for the shape key(s) {', '.join(missing)}; nothing was added")


def _copy(fcurve, into) -> None:
    """A copy of an F-curve the result does not replace (another property of the shape keys)."""
    new = into.fcurves.new(data_path=fcurve.data_path, index=fcurve.array_index)
    new.keyframe_points.add(len(fcurve.keyframe_points))
    for old, point in zip(fcurve.keyframe_points, new.keyframe_points):
        for name in ("co", "handle_left", "handle_right", "handle_left_type", "handle_right_type", "interpolation", "easing"):
            setattr(point, name, getattr(old, name))
    new.extrapolation = fcurve.extrapolation
    new.update()


def build_action(target: Target, frames, values: dict, record: dict) -> bpy.types.Action:
    """Make the detailed action, assign it to the shape keys, keep the source with a fake user."""
    action = bpy.data.actions.new(f"{target.action.name}{SUFFIX}")
    action[OWNER_KEY] = {**record, "source": target.action.name, "source_slot": target.slot.identifier}
    slot = action.slots.new(id_type="KEY", name=target.key.name)
    strip = action.layers.new("Piku Piku").strips.new(type="KEYFRAME")
    bag = strip.channelbag(slot, ensure=True)
    replaced = set()
    co = [0.0] * (2 * len(frames))
    co[0::2] = [float(f) for f in frames]
    for name in target.animated:
        path = target.key.key_blocks[name].path_from_id("value")
        replaced.add(path)
        fcurve = bag.fcurves.new(data_path=path)
        points = fcurve.keyframe_points
        points.add(len(frames))
        co[1::2] = [float(v) for v in values[name]]
        points.foreach_set("co", co)
        for point in points:
            point.interpolation = "LINEAR"
        fcurve.update()
    for fcurve in target.fcurves:
        if fcurve.data_path not in replaced:
            _copy(fcurve, bag)
    target.action.use_fake_user = True
    data = target.key.animation_data
    data.action = action
    data.action_slot = slot
    return action
