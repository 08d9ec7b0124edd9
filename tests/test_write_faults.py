"""Faults while writing, injected: every errno of a full disk, a quota, a file-size limit, a bad
disk, a read-only or forbidden folder, at every writer, as one line naming the target.

A real full disk, file-size limit and read-only folder are made in test_write_faults_real.py; here
the faults no real test can make as root (EDQUOT, EIO, EACCES, EPERM, a failing rename) are
injected: Python's ``open`` gives files whose ``write`` fails, usd-core's ``Export`` raises the
text usd-core writes for the errno, and a stand-in ffmpeg prints the log ffmpeg prints.
"""

from __future__ import annotations

import builtins
import errno
import hashlib
import io
import os
import signal
import stat
from pathlib import Path

import pytest
from pxr import Sdf, Tf

from pikupiku_usd import _signals, formats
from pikupiku_usd._atomic import atomic_output, output_transaction
from pikupiku_usd._write_faults import FAULTS, OTHER_FIX, errno_in, write_error
from pikupiku_usd.cli import main
from pikupiku_usd.errors import ELLIPSIS, LINE_LIMIT, OutputError, one_line
from pikupiku_usd.mapping import parse_map
from pikupiku_usd.pipeline import RunOptions, detail_file

from builders import MAP, blocked_stage, openface_csv
from gltf_builders import WeightsTrack, morph_gltf, save

#: the errnos a write meets, each with the words its line must say
CODES = sorted(FAULTS)
IDS = [errno.errorcode[c] for c in CODES]


def expected(target: Path, code: int, doing: str = "cannot write") -> str:
    reason, fix = FAULTS[code]
    return f"{target}: {doing} ({reason}); {fix}"


def listing(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (hidden ones too) and its content hash."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


# --- the pieces: the errno's words, finding it in a library's text, the line's length -----------


@pytest.mark.parametrize("code", CODES, ids=IDS)
def test_each_errno_has_its_reason_and_fix(code):
    exc = OSError(code, os.strerror(code), "/out/.x.1234.tmp.usda")
    message = str(write_error("/out/x.usda", exc))
    assert message == expected(Path("/out/x.usda"), code)
    assert ".tmp." not in message  # the target is named, never the temporary file


def test_another_errno_keeps_its_own_words():
    message = str(write_error("/out/x.json", OSError(errno.ENAMETOOLONG, os.strerror(errno.ENAMETOOLONG))))
    assert message == f"/out/x.json: cannot write ({os.strerror(errno.ENAMETOOLONG)}); {OTHER_FIX}"


def test_the_fix_of_a_full_disk_is_the_issues_words():
    assert str(write_error("OUT", errno.ENOSPC)) == "OUT: cannot write (no space left on device); free space or choose another folder"
    assert str(write_error("OUT", errno.EFBIG)).startswith("OUT: cannot write (file too large for the file-size limit); ")


@pytest.mark.parametrize("code", CODES, ids=IDS)
def test_errno_in_finds_the_fault_a_library_names(code):
    usd = [f"Error occurred writing file: {os.strerror(code)}", "Failed to write bytes"]
    assert errno_in(usd) == code
    ffmpeg = [f"[out#0/mp4 @ 0x55d] Error closing file: {os.strerror(code)}"]
    assert errno_in(ffmpeg) == code


def test_errno_in_takes_the_first_fault_named_and_none_without_one():
    both = f"{os.strerror(errno.EROFS)} then {os.strerror(errno.ENOSPC)}"
    assert errno_in(["nothing here", both]) == errno.EROFS
    assert errno_in(["Failed to write bytes", "Couldn't map file"]) is None


def test_one_line_keeps_short_lines_and_joins_broken_ones():
    assert one_line("a: b;  two spaces stay") == "a: b;  two spaces stay"
    assert one_line("a:\n\tb\r\n c\n") == "a: b c"


def test_one_line_cuts_a_long_line_in_the_middle():
    text = "/long/path/" + "x" * 5000 + "; free space or choose another folder"
    line = one_line(text)
    assert len(line) <= LINE_LIMIT and ELLIPSIS in line
    assert line.startswith("/long/path/xx") and line.endswith("; free space or choose another folder")


def test_the_command_line_bounds_its_error_line(tmp_path, capsys):
    deep = tmp_path / ("d" * 200) / ("e" * 200) / "nope.usda"
    map_file = tmp_path / "map.yaml"
    map_file.write_text("version: 1\nreferences: []\nchannels: {jawOpen: AU26}\n")
    assert main([str(deep), str(tmp_path / "out.usda"), "--map", str(map_file)]) == 1
    (line,) = capsys.readouterr().err.splitlines()
    assert len(line) <= LINE_LIMIT and line.startswith(f"pikupiku-usd: error: {tmp_path}") and line.endswith("no such file; check the path")


# --- Python's writers: JSON, PNG (matplotlib through Pillow), GIF (Pillow), glTF, glb ----------


class _FailingFile:
    """A file opened for writing whose writes fail with ``code`` once ``budget`` bytes are written.

    It has no ``fileno``, so Pillow writes through ``write`` too (not straight to the descriptor).
    """

    def __init__(self, real, code: int, budget: int) -> None:
        self._real, self._code, self._left = real, code, budget

    def write(self, data) -> int:
        size = len(data) if isinstance(data, str) else memoryview(data).nbytes
        if size > self._left:
            raise OSError(self._code, os.strerror(self._code))
        self._left -= size
        return self._real.write(data)

    def fileno(self) -> int:
        raise io.UnsupportedOperation("fileno")

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._real.close()

    def __getattr__(self, name):
        return getattr(self._real, name)


@pytest.fixture
def failing_writes(monkeypatch):
    """``arm(folder, code, budget=100)``: files opened for writing in ``folder`` fail with ``code`` after ``budget`` bytes."""
    real_open = builtins.open

    def arm(folder: Path, code: int, budget: int = 100) -> None:
        def fake_open(file, mode="r", *args, **kwargs):
            handle = real_open(file, mode, *args, **kwargs)
            if isinstance(file, (str, os.PathLike)) and Path(file).parent == folder and set(mode) & set("wax+"):
                return _FailingFile(handle, code, budget)
            return handle

        monkeypatch.setattr(builtins, "open", fake_open)
        monkeypatch.setattr(io, "open", fake_open)

    return arm


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A small detailed run: its input, map and summary (the results the plot draws)."""
    folder = tmp_path_factory.mktemp("run")
    openface_csv(folder / "ref.csv")
    src = blocked_stage(folder / "blocked.usda")
    facs_map = parse_map(MAP, label="map.yaml", base=folder)
    summary = detail_file(src, folder / "detailed.usda", facs_map, RunOptions())
    return src, facs_map, summary


@pytest.fixture(scope="module")
def glb_source(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gltf")
    asset = morph_gltf(2, [WeightsTrack(times=[0.0, 0.5, 1.0], values=[[0, 0], [1, 0.5], [0, 0]])])
    return save(asset, folder / "in.glb")


def _write_report(out: Path, run, glb_source) -> list[Path]:
    from pikupiku_usd.results import write_json

    target = out / "r.json"
    write_json(target, {"channels": [{"name": f"c{i}", "value": i} for i in range(100)]})
    return [target]


def _write_plot(out: Path, run, glb_source) -> list[Path]:
    from pikupiku_usd.plot import plot_results

    target = out / "p.png"
    plot_results(run[2].results[:1], target)
    return [target]


def _write_gif(out: Path, run, glb_source) -> list[Path]:
    from pikupiku_usd.preview import write_preview

    target = out / "v.gif"
    return write_preview(run[0], run[0], target, curves=True, size=(64, 48), fps=5)


def _write_gltf(suffix: str):
    def write(out: Path, run, glb_source) -> list[Path]:
        target = out / f"o{suffix}"
        formats.write(target, formats.read(glb_source), source=glb_source, provenance={"test": True})
        return [target] if suffix == ".glb" else [target.with_suffix(".bin"), target]  # the .bin is written first

    return write


#: name -> (writer, the file it writes first)
WRITERS = {
    "report": (_write_report, "r.json"),
    "plot": (_write_plot, "p.png"),
    "gif": (_write_gif, "v.gif"),
    "glb": (_write_gltf(".glb"), "o.glb"),
    "gltf": (_write_gltf(".gltf"), "o.bin"),
}


@pytest.mark.parametrize("code", CODES, ids=IDS)
@pytest.mark.parametrize("writer", WRITERS)
def test_a_python_writer_s_fault_is_one_line_naming_the_target(writer, code, tmp_path, failing_writes, run, glb_source):
    out = tmp_path / "out"
    out.mkdir()
    (out / "kept.txt").write_text("what was there before")
    before = listing(out)
    failing_writes(out, code)
    write, first = WRITERS[writer]
    with pytest.raises(OutputError) as info:
        write(out, run, glb_source)
    assert str(info.value) == expected(out / first, code)
    assert listing(out) == before  # no partial file, no temporary file


def test_a_writer_that_fits_writes_every_file(tmp_path, failing_writes, run, glb_source):
    # the same fixture with room to spare: the writers' files are written (the fault above is the fault's)
    for name, (write, first) in WRITERS.items():
        out = tmp_path / name
        out.mkdir()
        failing_writes(out, errno.ENOSPC, budget=1 << 30)
        written = write(out, run, glb_source)
        assert written[0].name == first
        for path in written:
            assert path.is_file() and path.stat().st_size > 0, (name, path)


# --- usd-core: its Export and its USDZ packager write from C++ ----------------------------------


@pytest.fixture(scope="module")
def usd_animations(run):
    return run[0], formats.read(run[0])


@pytest.mark.parametrize("code", CODES, ids=IDS)
@pytest.mark.parametrize("name", ["o.usda", "o.usdc", "o.usd"])
def test_usd_core_s_repeated_write_errors_become_one_line(name, code, tmp_path, monkeypatch, usd_animations):
    src, animations = usd_animations

    def export(layer, path, *args, **kwargs):
        with open(path, "wb") as stream:
            stream.write(b"#usda 1.0\n(partial")
        for _ in range(500):  # usd-core reports the fault for every buffer it fails to write
            Tf.RaiseRuntimeError(f"Error occurred writing file: {os.strerror(code)}")
        return False

    monkeypatch.setattr(Sdf.Layer, "Export", export)
    with pytest.raises(OutputError) as info:
        formats.write(tmp_path / name, animations, source=src, provenance={})
    assert str(info.value) == expected(tmp_path / name, code)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_an_unknown_usd_core_failure_names_the_target_and_says_each_message_once(tmp_path, monkeypatch, usd_animations):
    src, animations = usd_animations
    target = tmp_path / "o.usda"

    def export(layer, path, *args, **kwargs):
        for _ in range(300):
            Tf.RaiseRuntimeError(f"Could not close {path}")
        return False

    monkeypatch.setattr(Sdf.Layer, "Export", export)
    with pytest.raises(OutputError) as info:
        formats.write(target, animations, source=src, provenance={})
    message = str(info.value)
    assert message.startswith(f"{target}: cannot write the USD layer (")
    assert message.count(f"Could not close {target}") == 1 and ".tmp." not in message
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("code", CODES, ids=IDS)
def test_a_usdz_package_cut_short_is_the_fault_that_cut_it(code, tmp_path, monkeypatch, failing_writes, usd_animations):
    # usd-core's packager reports success when its writes fail: the package just ends early
    from pxr import UsdUtils

    src, animations = usd_animations

    def package(asset, path):
        with open(path, "wb") as stream:
            stream.write(b"PK\x03\x04" + bytes(60))
        failing_writes(tmp_path, code, budget=0)  # the disk is full from here on
        return True

    monkeypatch.setattr(UsdUtils, "CreateNewUsdzPackage", package)
    with pytest.raises(OutputError) as info:
        formats.write(tmp_path / "o.usdz", animations, source=src, provenance={}, flatten=True)
    assert str(info.value) == expected(tmp_path / "o.usdz", code)
    assert list(tmp_path.iterdir()) == []


def test_a_usdz_package_cut_short_with_room_to_spare_is_a_bug_to_report(tmp_path, monkeypatch, usd_animations):
    from pxr import UsdUtils

    src, animations = usd_animations

    def package(asset, path):
        Path(path).write_bytes(b"PK\x03\x04" + bytes(60))
        return True

    monkeypatch.setattr(UsdUtils, "CreateNewUsdzPackage", package)
    with pytest.raises(OutputError, match=r"o\.usdz: the USDZ package ends before its zip directory; this is a bug"):
        formats.write(tmp_path / "o.usdz", animations, source=src, provenance={}, flatten=True)
    assert list(tmp_path.iterdir()) == []


# --- ffmpeg (MP4): a process of its own, whose status and log say what happened ------------------


def _fake_ffmpeg(folder: Path, body: str) -> Path:
    script = folder / "ffmpeg"
    script.write_text("#!/bin/sh\n" + body)
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return script


@pytest.fixture
def mp4(monkeypatch, tmp_path, run):
    """``write(body)``: a preview MP4 written by a stand-in ffmpeg running ``body`` (sh); returns the target."""
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the [video] extra is not installed (.ci/run installs it)")
    tools = tmp_path / "tools"
    tools.mkdir()
    out = tmp_path / "out"
    out.mkdir()

    def write(body: str) -> Path:
        monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", lambda: str(_fake_ffmpeg(tools, body)))
        from pikupiku_usd.preview import write_preview

        write_preview(run[0], run[0], out / "v.mp4", curves=True, size=(64, 48), fps=5)
        return out / "v.mp4"

    write.out = out
    return write


@pytest.mark.parametrize("code", CODES, ids=IDS)
def test_ffmpeg_stopped_by_a_fault_is_its_one_line(code, mp4):
    body = f'last=""; for a in "$@"; do last="$a"; done\nhead -c 1000 > "$last"\n'
    body += f'echo "[out#0/mp4 @ 0x5581] Error closing file: {os.strerror(code)}" >&2\nexit 1\n'
    with pytest.raises(OutputError) as info:
        mp4(body)
    assert str(info.value) == expected(mp4.out / "v.mp4", code)
    assert list(mp4.out.iterdir()) == []


def test_ffmpeg_killed_by_the_file_size_limit_is_efbig(mp4):
    with pytest.raises(OutputError) as info:
        mp4("head -c 100 > /dev/null\nkill -XFSZ $$\n")
    assert str(info.value) == expected(mp4.out / "v.mp4", errno.EFBIG)
    assert list(mp4.out.iterdir()) == []


def test_ffmpeg_that_stops_reading_at_once_says_why(mp4):
    with pytest.raises(OutputError) as info:
        mp4("echo \"Unknown encoder 'libx264'\" >&2\necho \"Unknown encoder 'libx264'\" >&2\nexit 8\n")
    target = mp4.out / "v.mp4"
    assert str(info.value) == f"{target}: ffmpeg could not write the MP4 (exit status 8: Unknown encoder 'libx264'); write a .gif instead"
    assert list(mp4.out.iterdir()) == []


def test_ffmpeg_that_succeeds_writes_the_file(mp4):
    body = 'last=""; for a in "$@"; do last="$a"; done\ncat > "$last"\n'
    target = mp4(body)
    assert target.stat().st_size == 64 * 48 * 3 * 14  # the frames as given: 0..80 at 30 fps is 14 frames at 5 fps
    assert [p.name for p in mp4.out.iterdir()] == ["v.mp4"]


# --- the transaction: making the temporary file, keeping the old target, renaming --------------


@pytest.mark.parametrize("code", CODES, ids=IDS)
def test_a_temporary_file_that_cannot_be_made_is_one_line(code, tmp_path, monkeypatch):
    real_open = os.open

    def fake_open(path, flags, *args, **kwargs):
        if flags & os.O_CREAT and Path(path).parent == tmp_path:
            raise OSError(code, os.strerror(code), path)
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", fake_open)
    with pytest.raises(OutputError) as info:
        with atomic_output(tmp_path / "o.json"):
            pass
    assert str(info.value) == expected(tmp_path / "o.json", code, f"cannot create a file in {tmp_path}")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("code", CODES, ids=IDS)
def test_a_rename_that_fails_is_one_line_and_undoes_the_others(code, tmp_path, monkeypatch):
    first, second = tmp_path / "a.usda", tmp_path / "b.json"
    first.write_text("previous a")
    second.write_text("previous b")
    real_replace = os.replace

    def replace(src, dst):
        if Path(dst) == second:
            raise OSError(code, os.strerror(code))
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OutputError) as info:
        with output_transaction():
            for target in (first, second):
                with atomic_output(target) as tmp:
                    tmp.write_text("new")
    assert str(info.value) == expected(second, code, "cannot replace the output file") + "; nothing was written"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.usda", "b.json"]
    assert first.read_text() == "previous a" and second.read_text() == "previous b"


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EDQUOT, errno.EIO], ids=["ENOSPC", "EDQUOT", "EIO"])
def test_a_copy_of_the_old_target_that_does_not_fit_is_one_line(code, tmp_path, monkeypatch):
    # without hard links the old target is copied before it is replaced: that copy needs room
    import shutil

    target = tmp_path / "o.glb"
    target.write_bytes(b"previous")

    def no_link(*args, **kwargs):
        raise OSError(errno.EPERM, "Operation not permitted")

    def copy(*args, **kwargs):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(os, "link", no_link)
    monkeypatch.setattr(shutil, "copy2", copy)
    with pytest.raises(OutputError) as info:
        with atomic_output(target) as tmp:
            tmp.write_bytes(b"new")
    assert str(info.value) == expected(target, code, "cannot keep the existing file while it is replaced") + "; nothing was written"
    assert [p.name for p in tmp_path.iterdir()] == ["o.glb"] and target.read_bytes() == b"previous"


# --- the command line: an injected fault in --report ends the run with its one line -----------


@pytest.mark.parametrize("code", [errno.EIO, errno.EDQUOT, errno.EACCES], ids=["EIO", "EDQUOT", "EACCES"])
def test_a_report_fault_ends_the_run_with_one_line_and_writes_nothing(code, tmp_path, capfd, failing_writes, run):
    src = run[0]
    before = src.read_bytes()
    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "map.yaml").write_text(MAP)
    openface_csv(tmp_path / "ref.csv")
    failing_writes(out, code)
    assert main([str(src), str(out / "o.usda"), "--map", str(tmp_path / "map.yaml"), "-q", "--report", str(out / "r.json")]) == 1
    err = capfd.readouterr().err
    assert err.splitlines() == [f"pikupiku-usd: error: {expected(out / 'r.json', code)}"]
    assert list(out.iterdir()) == [] and src.read_bytes() == before


# --- SIGXFSZ: ignored wherever a shot runs ----------------------------------------------------


@pytest.mark.skipif(not hasattr(signal, "SIGXFSZ"), reason="no SIGXFSZ on this platform")
def test_the_file_size_signal_is_ignored_again_when_its_default_is_in_force():
    saved = signal.signal(signal.SIGXFSZ, signal.SIG_DFL)
    try:
        _signals.ignore_file_size_signal()
        assert signal.getsignal(signal.SIGXFSZ) == signal.SIG_IGN

        def handler(signum, frame):
            pass

        signal.signal(signal.SIGXFSZ, handler)  # someone's own handler stays
        _signals.ignore_file_size_signal()
        assert signal.getsignal(signal.SIGXFSZ) is handler
    finally:
        signal.signal(signal.SIGXFSZ, saved)


@pytest.mark.skipif(not hasattr(signal, "SIGXFSZ"), reason="no SIGXFSZ on this platform")
def test_batch_workers_and_dask_workers_ignore_the_file_size_signal(monkeypatch):
    from pikupiku_usd import dask_preload
    from pikupiku_usd.pipeline import batch

    monkeypatch.setattr(batch, "warm_up", lambda: None)
    monkeypatch.setattr(batch, "_ignore_stopping_signals", lambda: None)  # not in this test process
    monkeypatch.setattr(dask_preload, "warm_up", lambda: None)
    saved = signal.signal(signal.SIGXFSZ, signal.SIG_DFL)
    try:
        for start in (batch._pool_init, dask_preload.dask_setup):
            signal.signal(signal.SIGXFSZ, signal.SIG_DFL)
            start()
            assert signal.getsignal(signal.SIGXFSZ) == signal.SIG_IGN, start
    finally:
        signal.signal(signal.SIGXFSZ, saved)
