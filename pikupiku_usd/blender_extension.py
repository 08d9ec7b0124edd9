"""The Blender extension ``pikupiku_usd``: the add-on's source zipped with its manifest and the CLI's options.

The add-on's Python files are package data (``pikupiku_usd/blender-addon/``, a folder
no import can name: they import ``bpy``). :func:`write_extension` adds the
``blender_manifest.toml`` (Blender 4.2+ extension format, the tool's version) and
``cli_options.json`` (names, defaults, help and flags of the options the add-on offers,
from :mod:`pikupiku_usd.options`), so one version of the tool and its add-on travel
together. Same package, same bytes: members are sorted and time-stamped 1980-01-01.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from importlib import resources
from typing import Any

from . import __version__
from . import options as opts
from ._atomic import atomic_output, check_output_path
from .errors import OutputError

#: the extension's id (``bl_ext.<repository>.pikupiku_usd`` once installed)
EXTENSION_ID = "pikupiku_usd"
#: the package folder holding the add-on's source
ADDON_FOLDER = "blender-addon"
#: the slotted actions the add-on builds came with Blender 4.4
BLENDER_VERSION_MIN = "4.4.0"

MANIFEST = f"""\
schema_version = "1.0.0"

id = "{EXTENSION_ID}"
version = "{{version}}"
name = "Piku Piku"
tagline = "Detail blocked shape-key animation with real facial micro-motion"
maintainer = "pikupiku-usd maintainers"
type = "add-on"
tags = ["Animation"]
blender_version_min = "{BLENDER_VERSION_MIN}"
license = ["SPDX:Apache-2.0"]

[permissions]
files = "Write a temporary glTF of the mesh and read the detailed one"
"""

#: the options the add-on offers, with the bounds the CLI checks (it checks them again)
_BOUNDS: dict[str, dict[str, Any]] = {"mode": {}, "window": {"min": 3}, "alpha": {"min": 0.0, "max": 1.0},
                                      "strength": {"min": 0.0, "max": 1.0}}
_TIME_DATE = (1980, 1, 1, 0, 0, 0)


def cli_options() -> dict[str, Any]:
    """What ``cli_options.json`` holds: the tool's version and each offered option's default, help and flag."""
    offered: dict[str, Any] = {}
    for name, bounds in _BOUNDS.items():
        spec = {"default": opts.DEFAULTS[name], "help": opts.HELP[name], "flag": f"--{name.replace('_', '-')}", **bounds}
        if name == "mode":
            spec["choices"] = list(opts.MODES)
        offered[name] = spec
    offered["seed"] = {"default": opts.DEFAULT_SEED, "help": "base seed for k > 1 (each channel's seed derives from it)",
                       "flag": "--seed", "min": 0}
    return {"version": __version__, "options": offered}


def extension_files() -> dict[str, bytes]:
    """The extension's members: name -> bytes (the add-on's source, the manifest, the options)."""
    folder = resources.files("pikupiku_usd").joinpath(ADDON_FOLDER)
    files = {entry.name: entry.read_bytes() for entry in folder.iterdir() if entry.name.endswith(".py") and entry.is_file()}
    if "__init__.py" not in files:
        raise OutputError(f"the add-on's source is missing from the installed package ({folder}); reinstall pikupiku-usd")
    files["blender_manifest.toml"] = MANIFEST.replace("{version}", __version__).encode("utf-8")
    files["cli_options.json"] = (json.dumps(cli_options(), indent=2, sort_keys=True) + "\n").encode("utf-8")
    return files


def extension_bytes() -> bytes:
    """The extension zip (deterministic)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in sorted(extension_files().items()):
            info = zipfile.ZipInfo(name, date_time=_TIME_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, data)
    return buffer.getvalue()


def write_extension(path: str | os.PathLike) -> int:
    """Write the extension zip to ``path`` (atomically); its size in bytes.

    Raises
    ------
    OutputError
        ``path`` does not end in ``.zip``, its folder is missing or not writable, or writing fails.
    """
    target = check_output_path(os.devnull, path)  # no input the zip could overwrite: only the folder is checked
    if target.suffix.lower() != ".zip":
        raise OutputError(f"{target}: a Blender extension is a .zip file; give a file name ending in .zip")
    data = extension_bytes()
    with atomic_output(target) as tmp:
        try:
            tmp.write_bytes(data)
        except OSError as exc:
            raise OutputError(f"{target}: cannot write the extension ({exc.strerror or exc}); check the folder and free space") from None
    return len(data)
