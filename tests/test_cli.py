"""The command line, in-process through main(argv) and once as the installed script."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from pikupiku_usd import __version__
from pikupiku_usd.cli import main

MAP = "version: 1\nreferences: []\nchannels: {jawOpen: AU26}\n"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(err: str, *needles: str):
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("pikupiku-usd: error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


@pytest.fixture
def map_file(tmp_path):
    path = tmp_path / "map.yaml"
    path.write_text(MAP)
    return path


@pytest.fixture
def src(tmp_path):
    """A stand-in input: the checks under test happen before it is parsed."""
    path = tmp_path / "face.usda"
    path.write_text("#usda 1.0\n")
    return path


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"pikupiku-usd {__version__}"


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["a.usda"],
        ["a.usda", "b.usda"],  # --map is required
        ["a.usda", "b.usda", "--map", "m.yaml", "--window", "4"],
        ["a.usda", "b.usda", "--map", "m.yaml", "--window", "1"],
        ["a.usda", "b.usda", "--map", "m.yaml", "--alpha", "1.5"],
        ["a.usda", "b.usda", "--map", "m.yaml", "--k", "0"],
        ["a.usda", "b.usda", "--map", "m.yaml", "--fps", "-3"],
        ["a.usda", "b.usda", "--map", "m.yaml", "--seed", "-1"],
        ["a.usda", "b.usda", "--map", "m.yaml", "--bogus"],
    ],
)
def test_bad_usage_exits_2(capsys, argv):
    code, _, err = run(capsys, *argv)
    assert code == 2 and "usage:" in err


def test_missing_input(capsys, tmp_path, map_file):
    code, _, err = run(capsys, tmp_path / "nope.usda", tmp_path / "out.usda", "--map", map_file)
    assert code == 1
    assert_one_line_error(err, "nope.usda", "no such file")
    assert not (tmp_path / "out.usda").exists()


def test_unknown_input_extension_lists_supported(capsys, tmp_path, map_file):
    src = tmp_path / "face.fbx"
    src.write_bytes(b"not really")
    code, _, err = run(capsys, src, tmp_path / "out.fbx", "--map", map_file)
    assert code == 1
    assert_one_line_error(err, "face.fbx", "unknown file extension '.fbx'", ".usda", ".glb")
    assert src.read_bytes() == b"not really"


def test_cross_family_output_is_refused(capsys, tmp_path, map_file, src):
    code, _, err = run(capsys, src, tmp_path / "out.glb", "--map", map_file)
    assert code == 1
    assert_one_line_error(err, "out.glb", "cannot write a glTF file from the USD input")
    assert not (tmp_path / "out.glb").exists()


def test_output_equal_to_input_is_refused(capsys, tmp_path, map_file, src):
    code, _, err = run(capsys, src, src, "--map", map_file)
    assert code == 1
    assert_one_line_error(err, "output path is the input file")
    assert src.read_text() == "#usda 1.0\n"


def test_output_via_symlink_to_input_is_refused(capsys, tmp_path, map_file, src):
    (tmp_path / "link.usda").symlink_to(src)
    code, _, err = run(capsys, src, tmp_path / "link.usda", "--map", map_file)
    assert code == 1
    assert_one_line_error(err, "output path is the input file")


def test_missing_output_folder(capsys, tmp_path, map_file, src):
    code, _, err = run(capsys, src, tmp_path / "nowhere" / "out.usda", "--map", map_file)
    assert code == 1
    assert_one_line_error(err, "output folder", "does not exist")


def test_unwritable_output_folder(capsys, tmp_path, map_file, src, monkeypatch):
    # Tests run as root here, and root may write into a 0o500 folder, so the
    # permission answer is simulated for that one folder.
    import os

    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if Path(p) == locked else real_access(p, mode))
    code, _, err = run(capsys, src, locked / "out.usda", "--map", map_file)
    assert code == 1
    assert_one_line_error(err, "locked", "not writable")
    assert list(locked.iterdir()) == []


@pytest.mark.parametrize(
    "text, needles",
    [
        ("version: 1\nchannels: [\n", ("bad.yaml:", "invalid YAML")),  # invalid YAML
        ("version: 1\nchannels:\n  jawOpen: {au: AU26, alpha: 3}\n", ("bad.yaml:3: channels.jawOpen.alpha", "from 0 to 1")),
    ],
    ids=["invalid-yaml", "schema-violation"],
)
def test_bad_map(capsys, tmp_path, src, text, needles):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    code, _, err = run(capsys, src, tmp_path / "out.usda", "--map", bad)
    assert code == 1
    assert_one_line_error(err, *needles)
    assert not (tmp_path / "out.usda").exists()


def test_plot_must_be_png(capsys, tmp_path, map_file, src):
    code, _, err = run(capsys, src, tmp_path / "out.usda", "--map", map_file, "--plot", tmp_path / "p.jpg")
    assert code == 1
    assert_one_line_error(err, "p.jpg", "PNG")


def test_a_failed_plot_writes_nothing(capsys, tmp_path):
    # The plot is part of the run: an unknown --plot-channels name fails it before
    # anything is written (it once failed after the output was written).
    from builders import MAP as PIPELINE_MAP, blocked_stage, openface_csv

    openface_csv(tmp_path / "ref.csv")
    (tmp_path / "map.yaml").write_text(PIPELINE_MAP)
    src = blocked_stage(tmp_path / "blocked.usda")
    out = tmp_path / "out.usda"
    code, _, err = run(capsys, src, out, "--map", tmp_path / "map.yaml", "-q", "--plot", tmp_path / "p.png", "--plot-channels", "zz")
    assert code == 1
    assert_one_line_error(err, "zz not among the detailed channels")
    assert not out.exists() and not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("name", ["out.glb", "out.gltf"])
def test_variant_with_a_gltf_output_is_a_usage_error(capsys, tmp_path, map_file, name):
    src = Path(__file__).resolve().parents[1] / "sample_assets" / "blocked_emotions.glb"
    code, _, err = run(capsys, src, tmp_path / name, "--map", map_file, "--variant")
    assert code == 2 and err.startswith("usage: pikupiku-usd detail ")
    assert f"pikupiku-usd detail: error: --variant is for USD outputs (a USD variant set); {tmp_path / name} is glTF" in err
    assert "Traceback" not in err and not (tmp_path / name).exists()


def test_variant_is_authored_and_recorded_in_the_provenance(capsys, tmp_path):
    from pxr import Usd

    from builders import MAP as PIPELINE_MAP, blocked_stage, openface_csv
    from pikupiku_usd import formats

    openface_csv(tmp_path / "ref.csv")
    (tmp_path / "map.yaml").write_text(PIPELINE_MAP)
    src = blocked_stage(tmp_path / "blocked.usda")
    for flags, name in (([], "plain.usda"), (["--variant"], "variant.usda"), (["--variant", "--flatten"], "flat.usdc")):
        code, _, err = run(capsys, src, tmp_path / name, "--map", tmp_path / "map.yaml", "-q", *flags)
        assert code == 0, err
        record = formats.read_provenance(tmp_path / name)
        assert record["run"]["variant"] is bool(flags) and record["run"]["flatten"] is ("--flatten" in flags)
        stage = Usd.Stage.Open(str(tmp_path / name))
        has_set = stage.GetPrimAtPath("/Root").GetVariantSets().HasVariantSet("pikupiku")
        assert has_set is bool(flags), name
    # the detailed selection holds what the plain run wrote
    (plain,), (variant,), (flat,) = (formats.read(tmp_path / n) for n in ("plain.usda", "variant.usda", "flat.usdc"))
    assert (variant.weights == plain.weights).all() and (flat.weights == plain.weights).all()


def test_console_script_is_installed_and_reports_errors():
    exe = shutil.which("pikupiku-usd")
    if exe is None:
        pytest.fail("the pikupiku-usd console script is not on PATH; install the package (pip install -e .)")
    proc = subprocess.run([exe, "--version"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0 and proc.stdout.strip() == f"pikupiku-usd {__version__}"
    proc = subprocess.run([exe, "missing.usda", "out.usda", "--map", "missing.yaml"], capture_output=True, text=True, check=False)
    assert proc.returncode == 1
    assert_one_line_error(proc.stderr, "missing.yaml", "map file not found")


def test_the_first_run_says_the_sampler_is_compiled(capsys, monkeypatch):
    from pikupiku_usd import sampler
    from pikupiku_usd.cli._common import announce_compile

    monkeypatch.setattr(sampler, "kernels_cached", lambda: False)
    announce_compile(quiet=False)
    assert "compiling the sampler" in capsys.readouterr().err
    announce_compile(quiet=True)
    monkeypatch.setattr(sampler, "kernels_cached", lambda: True)
    announce_compile(quiet=False)
    assert capsys.readouterr().err == ""


def test_kernels_cached_reads_numba_s_index_files(monkeypatch):
    import os

    from pikupiku_usd import sampler
    from pikupiku_usd.sampler._engine import ENGINE_VARIABLE

    monkeypatch.setenv(ENGINE_VARIABLE, "numba")  # the fallback engine; the C one has nothing to cache

    sampler.compile_kernels()  # compiles or loads every kernel; numba then has them in its cache
    assert sampler.kernels_cached() is True
    monkeypatch.setattr(os.path, "exists", lambda path: False)
    assert sampler.kernels_cached() is False
