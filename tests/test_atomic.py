import os
import re
import signal
import threading
from pathlib import Path

import pytest

from pikupiku_usd import _signals
from pikupiku_usd._atomic import atomic_output, atomic_outputs, check_output_path, output_transaction
from pikupiku_usd.errors import OutputError


def test_atomic_output_replaces_on_success(tmp_path):
    target = tmp_path / "out.usda"
    target.write_text("old")
    with atomic_output(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".usda" and tmp != target
        tmp.write_text("new")
        assert target.read_text() == "old"
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.usda"]


def test_atomic_output_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.glb"
    with pytest.raises(RuntimeError):
        with atomic_output(target) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_atomic_outputs_all_or_nothing(tmp_path):
    a, b = tmp_path / "x.gltf", tmp_path / "x.bin"
    with pytest.raises(RuntimeError):
        with atomic_outputs([a, b]) as (ta, tb):
            ta.write_text("{}")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with atomic_outputs([a, b]) as (ta, tb):
        ta.write_text("{}")
        tb.write_bytes(b"\0")
    assert a.read_text() == "{}" and b.read_bytes() == b"\0"


def test_missing_folder_is_an_output_error(tmp_path):
    with pytest.raises(OutputError, match="cannot create a file"):
        with atomic_output(tmp_path / "no" / "out.usda"):
            pass


def test_check_output_path_refuses_hard_link_to_input(tmp_path):
    src = tmp_path / "in.usda"
    src.write_text("x")
    os.link(src, tmp_path / "hard.usda")
    with pytest.raises(OutputError, match="output path is the input file"):
        check_output_path(src, tmp_path / "hard.usda")


def test_check_output_path_refuses_a_folder(tmp_path):
    src = tmp_path / "in.usda"
    src.write_text("x")
    (tmp_path / "d.usda").mkdir()
    with pytest.raises(OutputError, match="is a folder"):
        check_output_path(src, tmp_path / "d.usda")


@pytest.mark.skipif(os.name != "posix", reason="POSIX permission bits")
def test_atomic_output_gets_ordinary_permissions(tmp_path):
    # mkstemp's temp file is 0600; the output must be like one open(path, "w") makes
    mask = os.umask(0o022)
    try:
        new = tmp_path / "new.usda"
        with atomic_output(new) as tmp:
            tmp.write_text("x")
        assert new.stat().st_mode & 0o777 == 0o644
        kept = tmp_path / "kept.usda"
        kept.write_text("old")
        kept.chmod(0o640)
        with atomic_output(kept) as tmp:
            tmp.write_text("new")
        assert kept.stat().st_mode & 0o777 == 0o640
    finally:
        os.umask(mask)


# --- the run-level transaction -------------------------------------------------------------

def names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_transaction_defers_every_rename_to_its_end(tmp_path):
    out, plot = tmp_path / "out.usda", tmp_path / "plot.png"
    plot.write_text("old plot")
    with output_transaction():
        with atomic_output(out) as tmp:
            tmp.write_text("new output")
        with atomic_output(plot) as tmp:
            tmp.write_text("new plot")
        assert not out.exists() and plot.read_text() == "old plot"  # staged beside the targets, not moved yet
        assert len(names(tmp_path)) == 3
    assert out.read_text() == "new output" and plot.read_text() == "new plot"
    assert names(tmp_path) == ["out.usda", "plot.png"]


@pytest.mark.parametrize("failure", [RuntimeError("boom"), KeyboardInterrupt(), _signals.Interrupted(signal.SIGTERM)])
def test_failure_after_a_finished_file_writes_nothing(tmp_path, failure):
    out, report = tmp_path / "out.usda", tmp_path / "report.json"
    report.write_text("old report")
    with pytest.raises(type(failure)):
        with output_transaction():
            with atomic_output(out) as tmp:
                tmp.write_text("new output")
            with atomic_output(report) as tmp:
                tmp.write_text("new report")
            raise failure  # e.g. the plot fails after the output and the report were written
    assert names(tmp_path) == ["report.json"] and report.read_text() == "old report"


def test_replace_failure_midway_restores_what_was_replaced(tmp_path, monkeypatch):
    old, new, third = tmp_path / "a.usda", tmp_path / "b.png", tmp_path / "c.json"
    old.write_text("previous a")
    third.write_text("previous c")
    real_replace = os.replace
    calls = []

    def replace(src, dst):
        calls.append(Path(dst).name)
        if Path(dst) == third:
            raise PermissionError(13, "Permission denied")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OutputError, match=r"c\.json: cannot replace the output file \(permission denied\); .*; nothing was written"):
        with output_transaction():
            for target in (old, new, third):
                with atomic_output(target) as tmp:
                    tmp.write_text("new")
    assert calls[:3] == ["a.usda", "b.png", "c.json"]  # a and b were replaced before c failed ...
    assert names(tmp_path) == ["a.usda", "c.json"]  # ... and rolled back: b removed, no temp or backup left
    assert old.read_text() == "previous a" and third.read_text() == "previous c"


def test_replace_failure_outside_a_transaction(tmp_path, monkeypatch):
    target = tmp_path / "out.glb"
    target.write_bytes(b"previous")

    def replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OutputError, match=r"out\.glb: cannot replace the output file \(no space left on device\); free space or choose another folder"):
        with atomic_output(target) as tmp:
            tmp.write_bytes(b"new")
    assert names(tmp_path) == ["out.glb"] and target.read_bytes() == b"previous"


def test_without_hard_links_the_backup_is_a_copy(tmp_path, monkeypatch):
    first, second = tmp_path / "a.gltf", tmp_path / "a.bin"
    first.write_text("previous gltf")
    real_replace = os.replace

    def no_link(*args, **kwargs):
        raise PermissionError(1, "Operation not permitted")

    def replace(src, dst):
        if Path(dst) == second:
            raise PermissionError(13, "Permission denied")
        real_replace(src, dst)

    monkeypatch.setattr(os, "link", no_link)
    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OutputError, match="cannot replace"):
        with atomic_outputs([first, second]) as (ta, tb):
            ta.write_text("new gltf")
            tb.write_bytes(b"new bin")
    assert names(tmp_path) == ["a.gltf"] and first.read_text() == "previous gltf"


def test_a_failed_nested_transaction_drops_only_its_own_files(tmp_path):
    with output_transaction():
        with atomic_output(tmp_path / "kept.usda") as tmp:
            tmp.write_text("kept")
        with pytest.raises(RuntimeError):
            with output_transaction():
                with atomic_output(tmp_path / "dropped.usda") as tmp:
                    tmp.write_text("dropped")
                raise RuntimeError("one shot of a batch fails")
        with output_transaction():
            with atomic_output(tmp_path / "later.usda") as tmp:
                tmp.write_text("later")
        assert [p for p in names(tmp_path) if not p.startswith(".")] == []  # the outermost one commits
    assert names(tmp_path) == ["kept.usda", "later.usda"]


def test_a_file_written_twice_in_one_run_is_refused(tmp_path):
    with pytest.raises(OutputError, match="writes this file twice"):
        with output_transaction():
            with atomic_output(tmp_path / "out.usda") as tmp:
                tmp.write_text("one")
            with atomic_output(tmp_path / "sub" / ".." / "out.usda"):
                pass
    assert names(tmp_path) == []


def test_a_signal_during_the_renames_undoes_them(tmp_path, monkeypatch):
    # The renames run with the stopping signals held back; one that arrived meanwhile
    # rolls them back and is then delivered, so "interrupted: nothing written" holds.
    out, plot = tmp_path / "out.usda", tmp_path / "plot.png"
    out.write_text("previous")
    real_replace = os.replace

    def replace(src, dst):
        real_replace(src, dst)
        os.kill(os.getpid(), signal.SIGTERM)  # blocked now: pending until the renames end

    previous = signal.signal(signal.SIGTERM, _signals._handle)
    try:
        monkeypatch.setattr(os, "replace", replace)
        with pytest.raises(_signals.Interrupted) as caught:
            with output_transaction():
                for target in (out, plot):
                    with atomic_output(target) as tmp:
                        tmp.write_text("new")
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert caught.value.signum == signal.SIGTERM
    assert names(tmp_path) == ["out.usda"] and out.read_text() == "previous"


def test_the_transaction_belongs_to_its_thread(tmp_path):
    seen = []

    def other_thread():
        with atomic_output(tmp_path / "thread.usda") as tmp:
            tmp.write_text("x")
        seen.append((tmp_path / "thread.usda").exists())

    with output_transaction():
        worker = threading.Thread(target=other_thread)
        worker.start()
        worker.join(timeout=30)
        assert seen == [True]  # not deferred by this thread's transaction
        with atomic_output(tmp_path / "main.usda") as tmp:
            tmp.write_text("y")
        assert not (tmp_path / "main.usda").exists()
    assert (tmp_path / "main.usda").exists()


def test_a_target_that_cannot_be_restored_keeps_its_backup_and_says_where(tmp_path, monkeypatch):
    first, second = tmp_path / "a.usda", tmp_path / "b.png"
    first.write_text("previous a")
    real_replace = os.replace

    def replace(src, dst):
        if Path(dst) == second or (Path(dst) == first and ".bak" in Path(src).name):
            raise PermissionError(13, "Permission denied")  # the second rename, and putting a back
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OutputError, match=r"a\.usda could not be restored \(Permission denied\); its previous content is in (\S+)") as info:
        with atomic_outputs([first, second]) as (ta, tb):
            ta.write_text("new a")
            tb.write_text("new b")
    backup = tmp_path / re.search(r"previous content is in (\S+)\)$", str(info.value)).group(1).split("/")[-1]
    assert backup.read_text() == "previous a" and first.read_text() == "new a"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["a.usda", backup.name])
