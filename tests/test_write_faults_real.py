"""Faults while writing, made for real: a full disk (tmpfs mounts of 8 kB to 1.2 MB), a read-only
folder (a read-only mount), a file-size limit (RLIMIT_FSIZE of 30 kB in a subprocess).

For every kind of output the run ends with status 1 and one error line naming the file and the
fix, or (when everything fitted) status 0 with the outputs a run on an ordinary disk writes, byte
for byte; no partial or temporary file is left, the input is untouched. The disk is also filled at
chosen points (during the main output, the plot, the report, the preview; during a glTF's .gltf
after its .bin; during a batch's report) and under a batch of shots.

Mounting needs root (and a system that lets root mount): those tests skip with that reason
otherwise (CI runs as root). The file-size limit needs no privilege.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Iterator

import pytest

from pikupiku_usd.cli import main
from pikupiku_usd.errors import LINE_LIMIT

from builders import MAP, blocked_stage, openface_csv

HERE = Path(__file__).resolve().parent
SAMPLES = HERE.parent / "sample_assets"
USD, GLB, SAMPLE_MAP = SAMPLES / "blocked_emotions.usda", SAMPLES / "blocked_emotions.glb", SAMPLES / "facs_map.yaml"
#: the full disks: five sizes from 8 kB to 1.2 MB (tmpfs sizes, in KiB)
SIZES = (8, 28, 100, 350, 1200)
PAGE = 4096
FILE_SIZE_LIMIT = 30 * 1024
FULL = "no space left on device); free space or choose another folder"
TOO_LARGE = "file too large for the file-size limit); raise the limit (ulimit -f) or choose another folder"

def _mount(folder: Path, options: str) -> subprocess.CompletedProcess:
    return subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True, text=True)


@pytest.fixture(scope="session")
def tmpfs(tmp_path_factory) -> None:
    """Skips unless this process may mount a tmpfs (root, and a system that lets root mount)."""
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        pytest.skip("a full disk is made as a tmpfs mount, which needs root (CI runs as root)")
    probe = tmp_path_factory.mktemp("probe")
    done = _mount(probe, "size=64k")
    if done.returncode != 0:
        pytest.skip(f"root may not mount a tmpfs here (mount: {done.stderr.strip()}); CI's machine allows it")
    subprocess.run(["umount", str(probe)], check=True)


@contextlib.contextmanager
def mounted(folder: Path, options: str) -> Iterator[Path]:
    """A tmpfs mounted on ``folder`` (``size=28k``, ``ro``) for the block."""
    folder.mkdir(parents=True, exist_ok=True)
    done = _mount(folder, options)
    assert done.returncode == 0, f"mount -t tmpfs -o {options} failed: {done.stderr.strip()}"
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def listing(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder``, hidden ones too, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def digest(*paths: Path) -> list[str]:
    return [hashlib.sha256(p.read_bytes()).hexdigest() for p in paths]


def pages(size: int) -> int:
    return -(-size // PAGE)


def error_lines(err: str) -> list[str]:
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err, err[-3000:]
    return lines


def assert_failed_cleanly(status: int, err: str, out: Path, files: list[str], reason: str, *, inputs, before) -> str:
    """Status 1, one error line naming one of ``files`` with ``reason``, an empty ``out``, the inputs untouched."""
    lines = error_lines(err)
    assert status == 1 and len(lines) == 1, err[-3000:]
    line = lines[0]
    assert len(line) <= LINE_LIMIT, line
    named = [f for f in files if line.startswith(f"pikupiku-usd: error: {out / f}: ")]
    assert named and line.endswith(reason), line
    assert listing(out) == {}, "left behind"
    assert digest(*inputs) == before
    return named[0]


# --- the kinds of output ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def detailed_glb(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("detailed") / "detailed.glb"
    assert main([str(GLB), str(out), "--map", str(SAMPLE_MAP), "--quiet"]) == 0
    return out


def kinds(detailed: Path) -> dict[str, tuple[list[str], list[str], list[Path]]]:
    """kind -> (argv with {out} for the output folder, the files it writes, its inputs)."""
    detail = ["--map", str(SAMPLE_MAP), "-q"]
    view = ["--size", "160x90", "--fps", "5", "-q"]
    previews = ["v_happy", "v_sad", "v_angry"]
    return {
        "usd-layer": ([str(USD), "{out}/o.usda", *detail], ["o.usda"], [USD]),
        "usd-flattened": ([str(USD), "{out}/o.usda", "--flatten", *detail], ["o.usda"], [USD]),
        "usdc": ([str(USD), "{out}/o.usdc", *detail], ["o.usdc"], [USD]),
        "usdz": ([str(USD), "{out}/o.usdz", "--flatten", *detail], ["o.usdz"], [USD]),
        "gltf+bin": ([str(GLB), "{out}/o.gltf", *detail], ["o.gltf", "o.bin"], [GLB]),
        "glb": ([str(GLB), "{out}/o.glb", *detail], ["o.glb"], [GLB]),
        "report": ([str(USD), "{out}/o.usdc", "--report", "{out}/r.json", *detail], ["o.usdc", "r.json"], [USD]),
        "plot": ([str(USD), "{out}/o.usdc", "--plot", "{out}/p.png", "--plot-max", "2", *detail], ["o.usdc", "p.png"], [USD]),
        "preview-gif": (["preview", str(GLB), str(detailed), "{out}/v.gif", *view], [f"{p}.gif" for p in previews], [GLB, detailed]),
        "preview-mp4": (["preview", str(GLB), str(detailed), "{out}/v.mp4", *view], [f"{p}.mp4" for p in previews], [GLB, detailed]),
    }


KINDS = list(kinds(Path("x")))


def argv_in(argv: list[str], out: Path) -> list[str]:
    return [a.replace("{out}", str(out)) for a in argv]


def nameable(argv: list[str], files: list[str]) -> list[str]:
    """The files an error line may name: those written, and the output paths as given (a preview's OUT.gif)."""
    return files + [a.replace("{out}/", "") for a in argv if a.startswith("{out}/")]


@pytest.fixture(scope="module")
def places(tmp_path_factory, detailed_glb):
    """Per kind: its folder, and what a run writes there on an ordinary disk (made once, then cleared).

    The faulty disks are mounted on the same folder, so a run that fits must write the same bytes.
    """
    base = tmp_path_factory.mktemp("disks")
    table = kinds(detailed_glb)
    made: dict[str, tuple[Path, dict[str, bytes]]] = {}

    def place(kind: str) -> tuple[Path, dict[str, bytes]]:
        if kind not in made:
            out = base / kind
            out.mkdir()
            assert main(argv_in(table[kind][0], out)) == 0
            made[kind] = (out, listing(out))
            shutil.rmtree(out)
            out.mkdir()
        return made[kind]

    return table, place


@pytest.mark.usefixtures("tmpfs")
@pytest.mark.parametrize("fault", [f"{k}k" for k in SIZES] + ["read-only"])
@pytest.mark.parametrize("kind", KINDS)
def test_every_output_kind_on_a_full_disk_and_a_read_only_folder(kind, fault, places, capfd):
    if kind == "preview-mp4":
        pytest.importorskip("imageio_ffmpeg", reason="the [video] extra is not installed (.ci/run installs it)")
    table, place = places
    argv, files, inputs = table[kind]
    out, reference = place(kind)
    assert sorted(reference) == sorted(files)
    before = digest(*inputs)
    capfd.readouterr()
    with mounted(out, "ro" if fault == "read-only" else f"size={fault}"):
        status = main(argv_in(argv, out))
        err = capfd.readouterr().err
        if fault == "read-only":
            assert_failed_cleanly(status, err, out, nameable(argv, files), "; choose a writable output folder", inputs=inputs, before=before)
            assert f"output folder {out} is not writable (read-only file system)" in err
            return
        need = sum(pages(len(data)) for data in reference.values()) * PAGE
        size = int(fault[:-1]) * 1024
        if status == 0:
            assert error_lines(err) == [] and listing(out) == reference  # everything fitted: whole, as on any disk
            assert size >= need
        else:
            named = assert_failed_cleanly(status, err, out, files, FULL, inputs=inputs, before=before)
            assert size < 2 * need + 256 * 1024, f"{named} did not fit in {fault} though the run needs {need} bytes"


# --- full at chosen points of the write ---------------------------------------------------------


@pytest.fixture(scope="module")
def mesh_shot(tmp_path_factory):
    """A small blocked animation with a quad to draw, its map and reference."""
    folder = tmp_path_factory.mktemp("mesh")
    openface_csv(folder / "ref.csv")
    (folder / "map.yaml").write_text(MAP)
    return blocked_stage(folder / "blocked.usda", mesh=True), folder / "map.yaml"


#: a run with every extra, in the order it writes them: main output, plot, report, preview
EXTRAS = ["o.usdc", "p.png", "r.json", "v.gif"]


def extras_argv(src: Path, facs_map: Path, out: Path) -> list[str]:
    return [str(src), str(out / "o.usdc"), "--map", str(facs_map), "-q", "--plot", str(out / "p.png"), "--plot-max", "1",
            "--report", str(out / "r.json"), "--preview", str(out / "v.gif")]


@pytest.mark.usefixtures("tmpfs")
def test_the_disk_fills_during_the_output_the_plot_the_report_and_the_preview(mesh_shot, tmp_path, capfd):
    src, facs_map = mesh_shot
    out = tmp_path / "out"
    out.mkdir()
    assert main(extras_argv(src, facs_map, out)) == 0
    sizes = {name: len(data) for name, data in listing(out).items()}
    assert sorted(sizes) == sorted(EXTRAS)
    shutil.rmtree(out)
    before = digest(src, facs_map)
    for point, name in enumerate(EXTRAS):
        # room for what is written before this file, and for half of this one
        room = sum(pages(sizes[n]) for n in EXTRAS[:point]) + pages(sizes[name]) // 2
        capfd.readouterr()
        with mounted(out, f"size={room * PAGE}"):
            status = main(extras_argv(src, facs_map, out))
            named = assert_failed_cleanly(status, capfd.readouterr().err, out, EXTRAS, FULL, inputs=[src, facs_map], before=before)
        assert named == name, f"with room for {room} pages the run failed at {named}, not at {name}"


@pytest.mark.usefixtures("tmpfs")
def test_the_disk_fills_during_a_gltf_after_its_bin(tmp_path, capfd):
    out = tmp_path / "out"
    out.mkdir()
    argv = [str(GLB), str(out / "o.gltf"), "--map", str(SAMPLE_MAP), "-q"]
    assert main(argv) == 0
    sizes = {name: len(data) for name, data in listing(out).items()}
    shutil.rmtree(out)
    capfd.readouterr()
    with mounted(out, f"size={(pages(sizes['o.bin']) + pages(sizes['o.gltf']) // 2) * PAGE}"):
        status = main(argv)
        named = assert_failed_cleanly(status, capfd.readouterr().err, out, ["o.bin", "o.gltf"], FULL, inputs=[GLB], before=digest(GLB))
    assert named == "o.gltf"


# --- a batch on a full disk ---------------------------------------------------------------------


@pytest.fixture
def shots(tmp_path):
    """Five shots: three copies of the sample USD, the sample glb, one more USD in a second folder."""
    folder = tmp_path / "shots"
    for rel, source in (("a/s1.usda", USD), ("a/s2.usda", USD), ("a/s3.usda", USD), ("b/g.glb", GLB), ("b/s4.usda", USD)):
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(source, folder / rel)
    return folder


def batch_argv(shots: Path, out: Path, *extra: str) -> list[str]:
    return ["batch", str(shots), "--out-dir", str(out / "out"), "--map", str(SAMPLE_MAP), "-q", "--report", str(out / "batch.json"), *extra]


@pytest.mark.usefixtures("tmpfs")
def test_a_batch_on_a_200_kb_disk(shots, tmp_path, capfd):
    out = tmp_path / "disk"
    out.mkdir()
    assert main(batch_argv(shots, out, "--jobs", "1")) == 0  # on an ordinary disk, to compare with
    reference = listing(out)
    shutil.rmtree(out)
    inputs = sorted(shots.rglob("*.*"))
    before = digest(*inputs)
    capfd.readouterr()
    with mounted(out, "size=200k"):
        status = main(batch_argv(shots, out, "--jobs", "2"))
        lines = error_lines(capfd.readouterr().err)
        left = listing(out)
        assert status == 1
        failed = [line for line in lines if ": cannot write (" in line]
        assert failed and all(len(line) <= LINE_LIMIT for line in lines)
        for line in failed:  # each failing shot: one line naming its input, its output and the fix
            assert line.startswith(f"pikupiku-usd: error: {shots}/") and line.endswith(FULL), line
        shot_lines = [line for line in failed if not line.startswith(f"pikupiku-usd: error: {out / 'batch.json'}:")]
        assert len(shot_lines) == len({line.split(": ")[2] for line in shot_lines})  # one line per shot
        done = {name for name in left if name.startswith("out/")}
        assert len(done) + len(shot_lines) == 5, lines
        for name in done:  # a shot that fitted is whole: the bytes the same batch writes on any disk
            assert left[name] == reference[name], name
        assert set(left) - done <= {"batch.json"}, "left behind"
        last = lines[-1]
        assert last.startswith("pikupiku-usd: error: ") and len(last) < 400
        if "batch.json" in left:
            record = json.loads(left["batch.json"])
            assert record["failed"] == len(shot_lines) and last.endswith("see the lines above")
    assert digest(*inputs) == before


@pytest.mark.usefixtures("tmpfs")
def test_a_batch_whose_report_does_not_fit(shots, tmp_path, capfd):
    out = tmp_path / "disk"
    out.mkdir()
    one = [shots / "a" / "s1.usda", shots / "b" / "g.glb"]  # two shots, two formats
    argv = ["batch", *map(str, one), "--out-dir", str(out / "out"), "--map", str(SAMPLE_MAP), "-q", "--report", str(out / "batch.json"),
            "--jobs", "1"]
    assert main(argv) == 0
    sizes = listing(out)
    shutil.rmtree(out)
    capfd.readouterr()
    with mounted(out, f"size={sum(pages(len(d)) for n, d in sizes.items() if n != 'batch.json') * PAGE}"):
        status = main(argv)
        lines = error_lines(capfd.readouterr().err)
        assert status == 1 and lines == [f"pikupiku-usd: error: {out / 'batch.json'}: cannot write ({FULL}"]
        assert sorted(listing(out)) == sorted(n for n in sizes if n != "batch.json")  # the shots are written, whole


# --- a file-size limit (ulimit -f) --------------------------------------------------------------


def under_file_size_limit(cases: list[dict], tmp_path: Path) -> list[dict]:
    """Run ``cases`` (see fault_driver.py) under RLIMIT_FSIZE = 30 kB in one subprocess."""
    spec = tmp_path / "cases.json"
    spec.write_text(json.dumps(cases))
    done = subprocess.run(
        [sys.executable, str(HERE / "fault_driver.py"), str(FILE_SIZE_LIMIT), str(spec)],
        capture_output=True, text=True, timeout=600, cwd=HERE,
    )
    assert done.returncode == 0, f"the driver ended with {done.returncode}: {done.stderr[-3000:]}"
    return json.loads(done.stdout)


@pytest.mark.skipif(sys.platform == "win32", reason="no RLIMIT_FSIZE on Windows")
def test_a_file_size_limit_at_every_output_kind(detailed_glb, places, mesh_shot, shots, tmp_path):
    table, place = places
    table = dict(table)
    # the small previews' MP4s fit under the limit: one at 480x270 does not
    table["preview-mp4-large"] = (["preview", str(GLB), str(detailed_glb), "{out}/v.mp4", "--animation", "happy", "--fps", "10", "-q"],
                                  ["v.mp4"], [GLB, detailed_glb])
    src, facs_map = mesh_shot
    cases, expect = [], []
    for kind, (argv, files, inputs) in table.items():
        out = tmp_path / kind
        out.mkdir()
        cases.append({"argv": argv_in(argv, out), "sigxfsz": None})
        expect.append((kind, out, files, inputs, None))
    # the small shot's output fits under the limit, its plot does not; its report fits, its preview does not
    for kind, argv, first_too_large in (
        ("plot", [str(src), "{out}/o.usdc", "--map", str(facs_map), "-q", "--plot", "{out}/p.png"], "p.png"),
        ("preview", [str(src), "{out}/o.usdc", "--map", str(facs_map), "-q", "--report", "{out}/r.json",
                     "--preview", "{out}/v.gif"], "v.gif"),
    ):
        out = tmp_path / f"small-{kind}"
        out.mkdir()
        # SIGXFSZ at its default action, as an embedding application may leave it: the command ignores it again
        cases.append({"argv": argv_in(argv, out), "sigxfsz": "default"})
        expect.append((kind, out, ["o.usdc", "p.png", "r.json", "v.gif"], [src, facs_map], first_too_large))
    batch_out = tmp_path / "batch"
    batch_out.mkdir()
    cases.append({"argv": batch_argv(shots, batch_out, "--jobs", "2"), "sigxfsz": None})  # in two worker processes
    befores = [digest(*inputs) for _, _, _, inputs, _ in expect]
    results = under_file_size_limit(cases, tmp_path)
    for (kind, out, files, inputs, first), before, result in zip(expect, befores, results):
        if result["status"] == 0:  # everything fitted under the limit: every file written, none larger
            assert error_lines(result["stderr"]) == [] and first is None, (kind, result)
            written = listing(out)
            assert sorted(written) == sorted(files) and max(map(len, written.values())) <= FILE_SIZE_LIMIT, kind
            if kind in dict(places[0]):  # as large as on an ordinary disk (the paths recorded differ, not their sizes)
                assert {n: len(d) for n, d in written.items()} == {n: len(d) for n, d in place(kind)[1].items()}, kind
            continue
        named = assert_failed_cleanly(result["status"], result["stderr"], out, files, TOO_LARGE, inputs=inputs, before=before)
        assert first is None or named == first, (kind, named)
        if kind in dict(places[0]):  # it failed because a file it writes is larger than the limit
            assert max(map(len, place(kind)[1].values())) > FILE_SIZE_LIMIT, kind
    batch = results[-1]
    lines = error_lines(batch["stderr"])
    assert batch["status"] == 1 and len(lines) == 6 and all(len(line) <= LINE_LIMIT for line in lines), lines
    assert all(line.endswith(TOO_LARGE) for line in lines[:5]) and lines[-1].endswith("5 of 5 shot(s) failed (0 done, 0 skipped); see the lines above")
    assert sorted(listing(batch_out)) == ["batch.json"]  # the report fits; no shot left a file
