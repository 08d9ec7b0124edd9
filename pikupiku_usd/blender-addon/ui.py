"""Where the button is: a Piku Piku box in the Shape Keys panel, and an item in the Dope Sheet's Key menu."""

from __future__ import annotations

import os

import bpy

from . import options


class PIKUPIKU_OT_reference_add(bpy.types.Operator):
    """Add reference recordings (OpenFace or Live Link Face CSV, MediaPipe .npy, USD, glTF) to the scene's Piku Piku settings"""

    bl_idname = "pikupiku.reference_add"
    bl_label = "Add Reference"
    bl_options = {"UNDO", "INTERNAL"}

    directory: bpy.props.StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE"})
    files: bpy.props.CollectionProperty(type=bpy.types.OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"})

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        references = context.scene.pikupiku.reference_paths
        for item in self.files:
            if item.name:
                references.add().name = os.path.join(self.directory, item.name)
        return {"FINISHED"}


class PIKUPIKU_OT_reference_remove(bpy.types.Operator):
    """Remove this reference recording from the scene's Piku Piku settings"""

    bl_idname = "pikupiku.reference_remove"
    bl_label = "Remove Reference"
    bl_options = {"UNDO", "INTERNAL"}

    index: bpy.props.IntProperty(min=0)

    def execute(self, context):
        references = context.scene.pikupiku.reference_paths
        if self.index < len(references):
            references.remove(self.index)
        return {"FINISHED"}


def draw_shape_keys(self, context) -> None:
    """Appended to the Shape Keys panel: the settings and the button."""
    if context.object is None or context.object.data.shape_keys is None:
        return
    settings = context.scene.pikupiku
    box = self.layout.box()
    box.label(text="Piku Piku", icon="SHAPEKEY_DATA")
    box.prop(settings, "map_path")
    for i, item in enumerate(settings.reference_paths):
        row = box.row(align=True)
        row.prop(item, "name", text="Reference")
        row.operator(PIKUPIKU_OT_reference_remove.bl_idname, text="", icon="X").index = i
    box.operator(PIKUPIKU_OT_reference_add.bl_idname, icon="FILEBROWSER")
    column = box.column(align=True)
    for name in options.OPTIONS:
        column.prop(settings, name)
    box.operator("pikupiku.detail", icon="SHAPEKEY_DATA")


def draw_key_menu(self, context) -> None:
    """Appended to the Dope Sheet's Key menu."""
    self.layout.separator()
    self.layout.operator("pikupiku.detail", icon="SHAPEKEY_DATA")


#: (menu or panel, draw function) pairs the add-on appends to and removes from
HOOKS = (("DATA_PT_shape_keys", draw_shape_keys), ("DOPESHEET_MT_key", draw_key_menu))
CLASSES = (PIKUPIKU_OT_reference_add, PIKUPIKU_OT_reference_remove)
