"""``pikupiku-usd blender-addon OUT.zip``: what the extension zip holds, its manifest, its options, its bytes.

The add-on itself runs in Blender in ``tests/test_blender_addon.py``; here, without
Blender: the zip's members, that the add-on's options are the CLI's (defined once, in
``pikupiku_usd.options``), that its source imports only what Blender's Python has, and
the command's errors.
"""

from __future__ import annotations

import ast
import io
import json
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from pikupiku_usd import __version__, options
from pikupiku_usd.blender_extension import EXTENSION_ID, extension_bytes
from pikupiku_usd.cli import main

ADDON = Path(__file__).resolve().parents[1] / "pikupiku_usd" / "blender-addon"


def members(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {info.filename: archive.read(info) for info in archive.infolist()}


def test_the_command_writes_the_extension(tmp_path, capsys):
    out = tmp_path / "pikupiku_usd.zip"
    assert main(["blender-addon", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.startswith(f"wrote {out} (") and "Install from Disk" in err
    files = members(out.read_bytes())
    sources = sorted(p.name for p in ADDON.glob("*.py"))
    assert sorted(files) == sorted([*sources, "blender_manifest.toml", "cli_options.json"])
    for name in sources:
        assert files[name] == (ADDON / name).read_bytes(), name
    with zipfile.ZipFile(out) as archive:
        assert {info.date_time for info in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    assert main(["blender-addon", str(tmp_path / "again.zip"), "-q"]) == 0
    assert (tmp_path / "again.zip").read_bytes() == out.read_bytes()  # same package, same bytes
    assert capsys.readouterr().err == ""


def test_the_manifest_names_the_extension_and_the_tool_s_version():
    manifest = tomllib.loads(members(extension_bytes())["blender_manifest.toml"].decode())
    assert manifest["schema_version"] == "1.0.0" and manifest["id"] == EXTENSION_ID == "pikupiku_usd"
    assert manifest["version"] == __version__ and manifest["type"] == "add-on"
    assert manifest["blender_version_min"] == "4.4.0"
    assert set(manifest["permissions"]) == {"files"}


def test_the_add_on_s_options_are_the_cli_s(capsys):
    spec = json.loads(members(extension_bytes())["cli_options.json"])
    assert spec["version"] == __version__
    offered = spec["options"]
    assert sorted(offered) == ["alpha", "mode", "seed", "strength", "window"]
    for name in ("mode", "window", "alpha", "strength"):
        assert offered[name]["default"] == options.DEFAULTS[name]
        assert offered[name]["help"] == options.HELP[name]
        assert offered[name]["flag"] == f"--{name}"
    assert offered["mode"]["choices"] == list(options.MODES)
    assert offered["seed"]["default"] == options.DEFAULT_SEED and offered["seed"]["flag"] == "--seed"
    # each flag is one the command line takes
    assert main(["detail", "--help"]) == 0
    help_text = capsys.readouterr().out
    for spec_ in offered.values():
        assert f"{spec_['flag']} " in help_text, spec_["flag"]


@pytest.mark.parametrize("path", sorted(ADDON.glob("*.py")), ids=lambda p: p.name)
def test_the_add_on_imports_only_what_blender_s_python_has(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level > 0:  # its own modules
                continue
            names = [node.module]
        else:
            continue
        for name in names:
            top = name.split(".")[0]
            assert top in ("bpy", "numpy", "__future__") or top in sys.stdlib_module_names, f"{path.name} imports {name}"
    assert len(path.read_text().splitlines()) < 500


@pytest.mark.parametrize(
    "name, needle",
    [("addon.txt", "a Blender extension is a .zip file"), ("missing/addon.zip", "does not exist")],
)
def test_a_bad_output_is_one_error_line_and_nothing_written(tmp_path, capsys, name, needle):
    assert main(["blender-addon", str(tmp_path / name)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pikupiku-usd: error: ") and needle in err
    assert list(tmp_path.rglob("*")) == []
