"""Install the Piku Piku extension and run its operator on a mesh keyed by hand; dump what happened as JSON.

Run with the Python that has PyPI's ``bpy``, with BLENDER_USER_RESOURCES set to an empty
folder (the extension is installed there) and the pikupiku-usd command on PATH:

    python addon_detail.py EXTENSION.zip OUT_DIR MAP REFERENCE

Writes OUT_DIR/blocked.glb (the face exported by this script, not by the add-on) and
OUT_DIR/addon.json: the installation, each error path's message and what it left, the
actions of a run with options, of a run from the scene's settings, of a second run, undo
and redo, and unregistering while a command runs. Several checks share one Blender start.
"""

import glob
import importlib
import json
import os
import sys
import tempfile
import time
import types
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parent))
from author_blocked import keyed_face  # noqa: E402

MODULE = "bl_ext.user_default.pikupiku_usd"
#: the options of the run with options: (operator property, value) and the command line flags
OPTIONS = {"window": 9, "alpha": 0.8, "strength": 0.7, "seed": 3}


def fcurves(action, slot=None):
    """data path -> [[frame, value, interpolation], ...] of the action's F-curves (for its slot, or all)."""
    out = {}
    for layer in action.layers:
        for strip in layer.strips:
            for s in action.slots:
                if slot is not None and s.identifier != slot:
                    continue
                bag = strip.channelbag(s)
                for curve in bag.fcurves if bag is not None else ():
                    out[curve.data_path] = [[k.co[0], k.co[1], k.interpolation] for k in curve.keyframe_points]
    return out


def state():
    """The actions and what the face's shape keys play."""
    face = bpy.data.objects.get("Face")
    data = face.data.shape_keys.animation_data if face is not None and face.data.shape_keys else None
    return {
        "actions": sorted(a.name for a in bpy.data.actions),
        "active": data.action.name if data is not None and data.action else None,
        "temporary_folders": len(glob.glob(os.path.join(tempfile.gettempdir(), "pikupiku-blender-*"))),
    }


def operator(**properties):
    """Run the operator; (its result or None, the error message or None)."""
    try:
        return sorted(bpy.ops.pikupiku.detail(**properties)), None
    except RuntimeError as exc:
        return None, str(exc)


def preference(value):
    bpy.context.preferences.addons[MODULE].preferences.executable = value


def select(obj):
    for o in bpy.context.scene.objects:
        o.select_set(False)
    if obj is not None:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


def errors(map_path: str, out_dir: Path):
    """Each way the operator refuses, with the scene it leaves."""
    found = {}

    def attempt(name, **properties):
        before = state()
        result, message = operator(**properties)
        found[name] = {"result": result, "message": message, "before": before, "after": state()}

    face = bpy.data.objects["Face"]
    select(None)
    attempt("no active object", map_path=map_path)
    empty = bpy.data.objects.new("Empty", None)
    bpy.context.collection.objects.link(empty)
    select(empty)
    attempt("not a mesh", map_path=map_path)
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    attempt("no shape keys", map_path=map_path)
    cube.shape_key_add(name="Basis")
    cube.shape_key_add(name="jawOpen")
    attempt("no shape-key animation", map_path=map_path)
    select(face)
    attempt("no map")
    preference(str(out_dir / "missing" / "pikupiku-usd"))
    attempt("executable missing", map_path=map_path)
    preference("no-such-pikupiku-usd")
    attempt("executable not on PATH", map_path=map_path)
    preference(str(map_path))  # a file that is not a program
    attempt("executable cannot start", map_path=map_path)
    preference("pikupiku-usd")
    attempt("command fails", map_path=map_path, reference_paths=[{"name": str(out_dir / "missing.csv")}])
    for obj in (empty, cube):
        bpy.data.objects.remove(obj)
    bpy.context.view_layer.update()
    select(face)
    return found


def modal_path(map_path: str):
    """The button's path, as far as bpy goes headless (it runs no event loop and invokes no modal operator):
    the operator's own ``modal`` is called with TIMER and ESC events, on a stand-in for the operator
    instance holding a real :class:`Run` and a real window-manager timer."""
    module = importlib.import_module(f"{MODULE}.operator")
    cls = module.PIKUPIKU_OT_detail
    wm = bpy.context.window_manager
    found = {}
    for case, events in (("timer", ["TIMER"] * 100000), ("esc", ["TIMER", "ESC"])):
        before = state()
        reports = []
        properties = types.SimpleNamespace(map_path=map_path, reference_paths=[], mode="lively", window=15, alpha=0.9,
                                           strength=1.0, seed=0)
        fake = types.SimpleNamespace(report=lambda kind, text: reports.append([sorted(kind), text]))
        for name in ("_end", "_done", "_status", "cancel"):
            setattr(fake, name, types.MethodType(getattr(cls, name), fake))
        fake.run = module.Run(properties, bpy.context)
        fake.timer = wm.event_timer_add(0.2, window=bpy.context.window)
        wm.progress_begin(0, 100)
        process, folder = fake.run.job.process, fake.run.job.folder
        returned = []
        for kind in events:
            result = cls.modal(fake, bpy.context, types.SimpleNamespace(type=kind))
            returned.append(sorted(result))
            if result != {"RUNNING_MODAL"}:
                break
            time.sleep(0.05)
        found[case] = {"last": returned[-1], "polls": len(returned), "reports": reports, "before": before, "after": state(),
                       "exit_status": process.poll(), "folder_left": folder.exists()}
    return found


def unregister_while_running():
    """A command still running when the add-on is disabled: stopped, its folder removed."""
    command = importlib.import_module(f"{MODULE}.command")
    job = command.Job()
    job.start(sys.executable, ["-c", "import time; time.sleep(60)"])
    folder, process = job.folder, job.process
    running = process.poll() is None
    bpy.ops.preferences.addon_disable(module=MODULE)
    return {"running_before": running, "exit_status": process.poll(), "folder_left": folder.exists(),
            "operator_left": hasattr(bpy.types, "PIKUPIKU_OT_detail"), "scene_settings_left": hasattr(bpy.types.Scene, "pikupiku")}


def main(zip_path: Path, out_dir: Path, map_path: Path, reference: Path) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    report = {"blender": bpy.app.version_string}
    result = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default", enable_on_install=True)
    package = importlib.import_module(MODULE)
    report["install"] = {
        "result": sorted(result),
        "file": package.__file__,
        "operator": hasattr(bpy.types, "PIKUPIKU_OT_detail"),
        "label": bpy.types.PIKUPIKU_OT_detail.bl_label,
        "in_shape_keys_panel": any(f.__module__.startswith(MODULE) for f in bpy.types.DATA_PT_shape_keys._dyn_ui_initialize()),
        "in_key_menu": any(f.__module__.startswith(MODULE) for f in bpy.types.DOPESHEET_MT_key._dyn_ui_initialize()),
        "executable": bpy.context.preferences.addons[MODULE].preferences.executable,
        "defaults": {p.identifier: p.default for p in bpy.ops.pikupiku.detail.get_rna_type().properties
                     if p.identifier in ("mode", "window", "alpha", "strength", "seed")},
    }
    face = keyed_face()
    select(face)
    slider = face.data.shape_keys.key_blocks["mouthSmileLeft"]  # another animated property of the shape keys
    for frame, value in ((0, 1.0), (30, 1.5)):
        slider.slider_max = value
        slider.keyframe_insert("slider_max", frame=frame)
    original = fcurves(bpy.data.actions["blocked"])
    # the test's own export of the face, as the CLI oracle's input
    bpy.ops.export_scene.gltf(
        filepath=str(out_dir / "blocked.glb"), export_format="GLB", use_selection=True, export_animations=True,
        export_animation_mode="ACTIVE_ACTIONS", export_morph_animation=True, export_force_sampling=True,
        export_frame_range=False, export_optimize_animation_size=False, export_materials="NONE", export_skins=False,
    )
    report["errors"] = errors(str(map_path), out_dir)

    bpy.ops.ed.undo_push(message="before Piku Piku")
    result, message = operator(map_path=str(map_path), reference_paths=[{"name": str(reference)}], **OPTIONS)
    detailed = bpy.data.actions.get("blocked_pikupiku")
    data = bpy.data.objects["Face"].data.shape_keys.animation_data
    report["with_options"] = {
        "result": result, "message": message, "state": state(),
        "slot": data.action_slot.identifier if data.action_slot else None,
        "slot_in_action": data.action_slot in list(detailed.slots) if detailed else False,
        "fcurves": fcurves(detailed) if detailed else {},
        "record": detailed["pikupiku_usd"].to_dict() if detailed else None,
        "original_fcurves": fcurves(bpy.data.actions["blocked"]),
        "original_fake_user": bpy.data.actions["blocked"].use_fake_user,
        "original_before": original,
    }
    # Headless, bpy pushes no undo step after an operator called from Python: push the one
    # Blender's window manager pushes after an operator with UNDO in bl_options, then undo it.
    report["undo_flag"] = "UNDO" in bpy.types.PIKUPIKU_OT_detail.bl_options
    bpy.ops.ed.undo_push(message="Detail with Piku Piku")
    bpy.ops.ed.undo()
    report["undo"] = state()
    bpy.ops.ed.redo()
    report["redo"] = state()

    # again, from the detailed action: the add-on details its source, 'blocked', again
    result, message = operator(map_path=str(map_path), reference_paths=[{"name": str(reference)}], **OPTIONS)
    again = bpy.data.actions.get("blocked_pikupiku.001")
    report["second"] = {"result": result, "message": message, "state": state(),
                        "fcurves": fcurves(again) if again else {}, "source": again["pikupiku_usd"]["source"] if again else None}

    # from the scene's settings (what the panel's button does), the options at their defaults
    data = bpy.data.objects["Face"].data.shape_keys.animation_data
    data.action = bpy.data.actions["blocked"]
    data.action_slot = bpy.data.actions["blocked"].slots[0]
    bpy.context.scene.pikupiku.map_path = str(map_path)
    result, message = operator()
    third = bpy.data.actions.get("blocked_pikupiku.002")
    report["from_settings"] = {"result": result, "message": message, "state": state(),
                               "fcurves": fcurves(third) if third else {},
                               "record": third["pikupiku_usd"].to_dict() if third else None}
    report["modal"] = modal_path(str(map_path))
    report["unregister"] = unregister_while_running()
    (out_dir / "addon.json").write_text(json.dumps(report))


if __name__ == "__main__":
    main(*map(Path, sys.argv[1:5]))
