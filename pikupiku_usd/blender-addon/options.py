"""The command line's options the add-on offers, as ``pikupiku-usd blender-addon`` wrote them.

``cli_options.json`` beside this file is written with the zip from ``pikupiku_usd.options``
(names, defaults, help, flags), so the add-on and the command it drives define them once.
An option left at its package default is not passed: the map's own ``defaults:`` then
apply, as on the command line without the flag.
"""

from __future__ import annotations

import json
from pathlib import Path

import bpy

#: what ``pikupiku-usd blender-addon`` wrote: {"version": ..., "options": {name: {...}}}
SPEC = json.loads((Path(__file__).with_name("cli_options.json")).read_text(encoding="utf-8"))
VERSION: str = SPEC["version"]
OPTIONS: dict = SPEC["options"]


def _property(name: str, spec: dict):
    help_text = f"{spec['help']} (at the package default {spec['default']!r} the map's own defaults apply)"
    label = name.capitalize()
    if "choices" in spec:
        items = [(c, c.capitalize(), "") for c in spec["choices"]]
        return bpy.props.EnumProperty(name=label, items=items, default=spec["default"], description=help_text)
    bounds = {k: spec[k] for k in ("min", "max") if k in spec}
    if isinstance(spec["default"], int):
        return bpy.props.IntProperty(name=label, default=spec["default"], description=help_text, **bounds)
    return bpy.props.FloatProperty(name=label, default=spec["default"], description=help_text, **bounds)


class PathItem(bpy.types.PropertyGroup):
    """One reference recording: its file path is the item's ``name`` (``reference_paths=[{"name": PATH}]``)."""


def annotations() -> dict:
    """The detail options as Blender properties: the map, the references and :data:`OPTIONS`."""
    props = {
        "map_path": bpy.props.StringProperty(
            name="Map", subtype="FILE_PATH", description="the blendshape -> action unit table (YAML) of pikupiku-usd"
        ),
        "reference_paths": bpy.props.CollectionProperty(
            type=PathItem, name="References", description="reference motion files (each item's name is the path), added to the map's references"
        ),
    }
    props.update({name: _property(name, spec) for name, spec in OPTIONS.items()})
    return props


def arguments(values) -> list[str]:
    """The command line flags of the options in ``values`` that differ from their package default.

    Blender keeps float properties in single precision: 0.9 reads back as 0.8999999761...,
    so floats are compared and written to 6 significant digits (what the UI shows).
    """
    argv = []
    for name, spec in OPTIONS.items():
        value = getattr(values, name)
        if isinstance(value, float):
            value = float(f"{value:.6g}")
        if value != spec["default"]:
            argv += [spec["flag"], f"{value:g}" if isinstance(value, float) else str(value)]
    return argv


class Settings(bpy.types.PropertyGroup):
    """The scene's Piku Piku settings, shown in the Shape Keys panel; the operator's defaults."""

    __annotations__ = annotations()
