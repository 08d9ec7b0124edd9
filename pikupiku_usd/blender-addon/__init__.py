"""Piku Piku for Blender: detail a mesh's blocked shape-key animation with the pikupiku-usd command.

Written out by ``pikupiku-usd blender-addon OUT.zip`` (a Blender extension, id
``pikupiku_usd``). Blender's Python has no numba or usd-core, so this add-on imports
only ``bpy`` and the standard library and drives the installed command line through
files: it exports the active mesh to glTF, runs ``pikupiku-usd`` in a child process and
reads the detailed glTF back into a new action.
"""

from __future__ import annotations

import bpy

from . import command, operator, options, preferences, ui

_CLASSES = (options.PathItem, options.Settings, preferences.Preferences, operator.PIKUPIKU_OT_detail, *ui.CLASSES)


def register() -> None:
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.pikupiku = bpy.props.PointerProperty(type=options.Settings)
    for owner, draw in ui.HOOKS:
        getattr(bpy.types, owner).append(draw)


def unregister() -> None:
    command.stop_all()  # a running command is stopped and its files removed
    for owner, draw in ui.HOOKS:
        getattr(bpy.types, owner).remove(draw)
    del bpy.types.Scene.pikupiku
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
