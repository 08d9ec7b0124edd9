"""The Blender extension in Blender: installed from the zip the CLI writes, its operator run on a mesh keyed by hand.

One Blender process (``tests/blender/addon_detail.py``) installs the extension with
``bpy.ops.extensions.package_install_files`` into a user folder of the test's own, runs
every check and dumps the result; these tests compare it with what the CLI writes for
the same face, exported by that script, not by the add-on.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from blender_run import ROOT, blender_python, run_blender
from pikupiku_usd import __version__, formats, options
from pikupiku_usd.cli import main

pytestmark = pytest.mark.blender

SAMPLES = ROOT / "sample_assets"
MAP = SAMPLES / "facs_map.yaml"
REFERENCE = SAMPLES / "reference" / "llf_alexdjulin_alex_rom_3.csv"
FLAGS = ["--window", "9", "--alpha", "0.8", "--strength", "0.7", "--seed", "3"]  # tests/blender/addon_detail.py's OPTIONS
#: Blender keeps float32 F-curve values
TOLERANCE = 1e-4
KEYS = ("jawOpen", "mouthSmileLeft", "browInnerUp")


def _command_folder() -> Path:
    """The folder of the pikupiku-usd the add-on runs: the Blender venv's, else this one's."""
    own = blender_python().parent / "pikupiku-usd"
    if own.is_file():
        return own.parent
    found = shutil.which("pikupiku-usd")
    assert found, "no pikupiku-usd command to run from Blender; install the project (pip install -e .)"
    return Path(found).parent


@pytest.fixture(scope="module")
def addon(tmp_path_factory):
    blender_python()
    out = tmp_path_factory.mktemp("addon")
    zip_path = out / "pikupiku_usd.zip"
    assert main(["blender-addon", str(zip_path), "--quiet"]) == 0
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(out / "blender-user"))
    env["PATH"] = f"{_command_folder()}{os.pathsep}{env.get('PATH', '')}"
    completed = run_blender("addon_detail.py", zip_path, out, MAP, REFERENCE, env=env)
    report = json.loads((out / "addon.json").read_text())
    return {"report": report, "out": out, "stdout": completed.stdout}


def cli_weights(tmp_path: Path, blocked: Path, *flags: str) -> dict[str, np.ndarray]:
    """What the CLI writes for ``blocked`` with the add-on's command line: channel -> weights; and the frames."""
    out = tmp_path / "cli.glb"
    assert main([str(blocked), str(out), "--map", str(MAP), "--fps", "30.0", "--quiet", *flags]) == 0
    (anim,) = formats.read(out)
    return {"frames": anim.times * 30.0, **{c: anim.channel(c) for c in anim.channels}}


#: an F-curve of the artist's action that is not a shape key's value: copied as it is
SLIDER = 'key_blocks["mouthSmileLeft"].slider_max'


def assert_fcurves_equal_cli(fcurves: dict, expected: dict) -> float:
    """Every animated shape key's F-curve keys every frame, LINEAR, at the CLI's weights; the largest difference."""
    assert sorted(fcurves) == sorted([SLIDER, *(f'key_blocks["{k}"].value' for k in KEYS)])
    worst = 0.0
    for key in KEYS:
        points = fcurves[f'key_blocks["{key}"].value']
        frames = np.array([p[0] for p in points])
        values = np.array([p[1] for p in points])
        assert {p[2] for p in points} == {"LINEAR"}, key
        np.testing.assert_allclose(frames, expected["frames"], atol=1e-3, err_msg=key)
        np.testing.assert_array_equal(frames, np.arange(0, 61))  # every frame of the action, 0..60
        worst = max(worst, float(np.abs(values - expected[key]).max()))
    assert worst <= TOLERANCE
    return worst


def test_blender_s_own_validator_accepts_the_zip(tmp_path):
    validators = sorted(blender_python().parents[1].glob("lib/python*/site-packages/bpy/*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    assert validators, f"no bl_pkg/cli/blender_ext.py in the bpy of {blender_python()}"
    zip_path = tmp_path / "pikupiku_usd.zip"
    assert main(["blender-addon", str(zip_path), "--quiet"]) == 0
    completed = subprocess.run([str(blender_python()), str(validators[-1]), "validate", str(zip_path)],
                               capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0 and "Success" in completed.stdout, completed.stdout + completed.stderr


def test_the_zip_installs_and_registers_the_operator_and_its_buttons(addon):
    install = addon["report"]["install"]
    assert addon["report"]["blender"].startswith("5.2")
    assert install["result"] == ["FINISHED"]
    assert install["file"].startswith(str(addon["out"] / "blender-user"))  # the test's own user folder
    assert install["operator"] and install["label"] == "Detail with Piku Piku"
    assert install["in_shape_keys_panel"] and install["in_key_menu"]
    assert install["executable"] == "pikupiku-usd"
    expected = {name: options.DEFAULTS[name] for name in ("mode", "window", "alpha", "strength")}
    expected["seed"] = options.DEFAULT_SEED
    assert install["defaults"] == pytest.approx(expected)


def test_the_new_action_holds_what_the_cli_writes_and_the_original_is_kept(addon, tmp_path):
    run = addon["report"]["with_options"]
    assert run["result"] == ["FINISHED"] and run["message"] is None
    assert run["state"] == {"actions": ["blocked", "blocked_pikupiku"], "active": "blocked_pikupiku", "temporary_folders": 0}
    assert run["slot_in_action"]
    expected = cli_weights(tmp_path, addon["out"] / "blocked.glb", "--reference", str(REFERENCE), *FLAGS)
    assert_fcurves_equal_cli(run["fcurves"], expected)
    (blocked,) = formats.read(addon["out"] / "blocked.glb")  # the export, undetailed
    moved = max(np.abs(np.array([p[1] for p in run["fcurves"][f'key_blocks["{k}"].value']]) - blocked.channel(k)).max()
                for k in KEYS)
    assert moved > 1e-3, "the new action holds the blocked curves"
    # the artist's action: unchanged, kept with a fake user; its other F-curve copied as it is
    assert run["original_fcurves"] == run["original_before"] and run["original_fake_user"]
    assert run["fcurves"][SLIDER] == run["original_before"][SLIDER] == [[0.0, 1.0, "BEZIER"], [30.0, 1.5, "BEZIER"]]
    record = run["record"]
    assert record["source"] == "blocked" and record["version"] == __version__
    assert record["options"][-8:] == ["--alpha", "0.8", "--seed", "3", "--strength", "0.7", "--window", "9"]


def test_the_command_s_summary_is_reported(addon):
    run = addon["report"]["with_options"]
    summary = run["record"]["summary"]
    assert any(line.startswith("Detailed 3 channel(s) in 1 animation(s)") for line in summary)
    assert any(line.startswith("Holds: ") for line in summary)
    for line in summary:  # each shown in Blender's report (printed by a background Blender)
        assert line in addon["stdout"], line
    assert "Info: Piku Piku: 'blocked_pikupiku' made from 'blocked', which is kept" in addon["stdout"]


def test_the_scene_settings_drive_the_button_with_the_cli_defaults(addon, tmp_path):
    run = addon["report"]["from_settings"]
    assert run["result"] == ["FINISHED"], run["message"]
    assert run["record"]["options"] == ["--map", str(MAP), "--fps", "30.0"]  # defaults left out: the map's apply
    assert_fcurves_equal_cli(run["fcurves"], cli_weights(tmp_path, addon["out"] / "blocked.glb"))


def test_running_again_on_the_detailed_action_details_its_source(addon):
    second, first = addon["report"]["second"], addon["report"]["with_options"]
    assert second["result"] == ["FINISHED"] and second["source"] == "blocked"
    assert second["state"]["active"] == "blocked_pikupiku.001"
    assert second["fcurves"] == first["fcurves"]  # the same source, options and seed: the same curves


def test_undo_and_redo(addon):
    assert addon["report"]["undo_flag"]
    assert addon["report"]["undo"] == {"actions": ["blocked"], "active": "blocked", "temporary_folders": 0}
    assert addon["report"]["redo"]["actions"] == ["blocked", "blocked_pikupiku"]
    assert addon["report"]["redo"]["active"] == "blocked_pikupiku"


@pytest.mark.parametrize(
    "case, needles",
    [
        ("no active object", ["no active object", "select the face mesh"]),
        ("not a mesh", ["'Empty' is not a mesh"]),
        ("no shape keys", ["'Cube' has no shape keys"]),
        ("no shape-key animation", ["'Cube' has no shape-key animation"]),
        ("no map", ["no map", "Shape Keys panel"]),
        ("executable missing", ["does not exist", "Edit > Preferences > Add-ons > Piku Piku > Executable"]),
        ("executable not on PATH", ["'no-such-pikupiku-usd' is not on PATH", "Executable"]),
        ("executable cannot start", ["cannot start the pikupiku-usd command", "Permission denied", "Executable"]),
        ("command fails", ["pikupiku-usd failed (exit status 1)", "missing.csv: reference file not found"]),
    ],
)
def test_each_error_cancels_with_one_message_and_adds_nothing(addon, case, needles):
    found = addon["report"]["errors"][case]
    assert found["result"] is None  # bpy raises the operator's ERROR report
    message = found["message"]
    assert message.startswith("Error: Piku Piku: ") and message.count("\n") <= 1, message
    for needle in needles:
        assert needle in message, (needle, message)
    assert found["after"] == found["before"]  # no action added or assigned, no temporary folder left


def test_the_modal_path_polls_the_command_and_esc_stops_it(addon):
    timer, esc = addon["report"]["modal"]["timer"], addon["report"]["modal"]["esc"]
    assert timer["last"] == ["FINISHED"] and timer["polls"] > 1  # RUNNING_MODAL while the command ran
    assert timer["after"]["actions"] == [*timer["before"]["actions"], "blocked_pikupiku.003"]
    assert timer["after"]["active"] == "blocked_pikupiku.003" and timer["after"]["temporary_folders"] == 0
    assert any(text.startswith("Detailed 3 channel(s)") for _, text in timer["reports"])
    assert esc["last"] == ["CANCELLED"] and esc["after"] == esc["before"]  # nothing added, no folder left
    assert esc["exit_status"] is not None and not esc["folder_left"]  # the command was stopped
    assert esc["reports"] == [[["WARNING"], "Piku Piku: stopped; nothing was added"]]


def test_unregistering_stops_the_command_and_cleans_up(addon):
    assert addon["report"]["unregister"] == {"running_before": True, "exit_status": -15, "folder_left": False,
                                             "operator_left": False, "scene_settings_left": False}
