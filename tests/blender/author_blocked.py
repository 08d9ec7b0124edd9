"""Author a small blocked face animation in Blender and export it as glTF and USD.

Run with the Python that has PyPI's ``bpy``:  python author_blocked.py OUT_DIR
Writes OUT_DIR/blocked.glb, OUT_DIR/blocked.usda and OUT_DIR/authored.json (the keys set).
A UV sphere gets three ARKit-named shape keys, keyed pose to pose at 30 fps over frames 0..60.
"""

import json
import sys
from pathlib import Path

import bpy

#: shape key -> (frame, value) keys, blocked like the sample assets (neutral, pose, hold, neutral)
KEYS = {
    "jawOpen": [(0, 0.0), (12, 0.6), (40, 0.5), (60, 0.0)],
    "mouthSmileLeft": [(0, 0.0), (15, 0.8), (45, 0.7), (60, 0.0)],
    "browInnerUp": [(0, 0.0), (10, 0.5), (50, 0.45), (60, 0.0)],
}
FPS = 30
FRAME_START, FRAME_END = 0, 60


def keyed_face(name: str = "Face"):
    """A UV sphere with the shape keys of :data:`KEYS`, keyed by hand; its action is named ``blocked``."""
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    scene.frame_start, scene.frame_end = FRAME_START, FRAME_END
    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=0.1)
    face = bpy.context.active_object
    face.name = face.data.name = name
    face.shape_key_add(name="Basis", from_mix=False)
    for i, shape in enumerate(KEYS):
        key = face.shape_key_add(name=shape, from_mix=False)
        for point in key.data:  # each key moves one band of the sphere along one axis
            if (point.co.z > 0.03) == (i == 2) and (point.co.x > 0) == (i == 1):
                point.co[i % 3] += 0.02
    key_blocks = face.data.shape_keys.key_blocks
    for shape, keys in KEYS.items():
        for frame, value in keys:
            key_blocks[shape].value = value
            key_blocks[shape].keyframe_insert("value", frame=frame)
    face.data.shape_keys.animation_data.action.name = "blocked"
    return face


def main(out_dir: Path) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    keyed_face()
    out_dir.mkdir(parents=True, exist_ok=True)
    bpy.ops.export_scene.gltf(filepath=str(out_dir / "blocked.glb"), export_format="GLB", export_animations=True,
                              export_morph_animation=True, export_force_sampling=True)
    bpy.ops.wm.usd_export(filepath=str(out_dir / "blocked.usda"), export_animation=True, export_shapekeys=True)
    (out_dir / "authored.json").write_text(json.dumps({"keys": KEYS, "fps": FPS, "frames": [FRAME_START, FRAME_END],
                                                       "blender": bpy.app.version_string}))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
