"""The add-on's preference: which ``pikupiku-usd`` command to run."""

from __future__ import annotations

import bpy

#: the preference's default: the command found on PATH
DEFAULT_EXECUTABLE = "pikupiku-usd"


class Preferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    executable: bpy.props.StringProperty(
        name="Executable",
        subtype="FILE_PATH",
        default=DEFAULT_EXECUTABLE,
        description="the pikupiku-usd command to run: a full path, or a name found on PATH",
    )

    def draw(self, context):
        self.layout.prop(self, "executable")
        self.layout.label(text="Blender's Python has no numba or usd-core: the add-on runs the installed command line.")


def executable(context) -> str:
    """The preference's value (the default when the add-on's preferences are not there)."""
    addon = context.preferences.addons.get(__package__)
    return addon.preferences.executable if addon is not None else DEFAULT_EXECUTABLE
