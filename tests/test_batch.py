"""The batch: finding the shots, naming the outputs, one failing shot among many, the same
bytes as the single-file command, --skip-existing, and Ctrl-C (the installed script, SIGINT)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pikupiku_usd import formats
from pikupiku_usd.cli import main
from pikupiku_usd.errors import InputError, OutputError
from pikupiku_usd.mapping import load_map
from pikupiku_usd.pipeline import RunOptions, detail_batch
from pikupiku_usd.pipeline.shots import plan_shots

from builders import MAP, blocked_stage, openface_csv

REPO = Path(__file__).resolve().parents[1]
SAMPLE_GLB = REPO / "sample_assets" / "blocked_emotions.glb"


@pytest.fixture
def farm(tmp_path, monkeypatch):
    """A project folder (the working folder): a map, its reference, and shots in two sequences."""
    monkeypatch.chdir(tmp_path)
    openface_csv(tmp_path / "ref.csv")
    (tmp_path / "map.yaml").write_text(MAP)
    stage = blocked_stage(tmp_path / "template.usda")
    for rel in ("shots/seq1/a.usda", "shots/seq1/b.usda", "shots/seq2/a.usda"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(stage, tmp_path / rel)
    return tmp_path


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def error_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("pikupiku-usd: error: ")]


# --- finding the shots and naming the outputs -------------------------------------------------


def test_a_folder_is_searched_recursively_and_keeps_relative_paths(farm):
    (farm / "shots" / "notes.txt").write_text("not an animation")
    (farm / "shots" / ".hidden.usda").write_text("#usda 1.0\n")
    shots = plan_shots(["shots"], "out", suffix="_d")
    assert [(str(s.input), str(s.output)) for s in shots] == [
        ("shots/seq1/a.usda", "out/seq1/a_d.usda"),
        ("shots/seq1/b.usda", "out/seq1/b_d.usda"),
        ("shots/seq2/a.usda", "out/seq2/a_d.usda"),
    ]


def test_loose_files_globs_and_list_files(farm):
    # loose files of one folder: their names; a glob over two folders: paths below the common one
    assert [str(s.output) for s in plan_shots(["shots/seq1/a.usda", "shots/seq1/b.usda"], "out")] == [
        "out/a.usda", "out/b.usda",
    ]
    assert [str(s.output) for s in plan_shots(["shots/*/a.usda"], "out")] == ["out/seq1/a.usda", "out/seq2/a.usda"]
    (farm / "list.txt").write_text("# the shots of today\nshots/seq2/a.usda\n\nshots/seq1\n")
    assert [str(s.input) for s in plan_shots(["@list.txt"], "out")] == [
        "shots/seq2/a.usda", "shots/seq1/a.usda", "shots/seq1/b.usda",
    ]
    # the same file named twice is one shot
    assert len(plan_shots(["shots", "shots/seq1/a.usda"], "out")) == 3


def test_the_output_folder_inside_an_input_folder_is_not_searched(farm):
    (farm / "shots" / "out" / "seq1").mkdir(parents=True)
    shutil.copy(farm / "template.usda", farm / "shots" / "out" / "seq1" / "a.usda")  # an earlier run's output
    assert [str(s.input) for s in plan_shots(["shots"], "shots/out")] == [
        "shots/seq1/a.usda", "shots/seq1/b.usda", "shots/seq2/a.usda",
    ]


@pytest.mark.parametrize(
    "inputs, needle",
    [
        (["nope.usda"], "no such file or folder"),
        (["shots/*.glb"], "matches no animation file"),
        (["map.yaml"], "unknown file extension '.yaml'"),
        (["@missing.txt"], "list file missing.txt not found"),
        (["empty"], "no animation file"),
    ],
)
def test_bad_inputs_are_refused_before_any_work(capsys, farm, inputs, needle):
    (farm / "empty").mkdir()
    code, _, err = run(capsys, "batch", *inputs, "shots", "--out-dir", "out", "--map", "map.yaml")
    assert code == 1
    assert len(error_lines(err)) == 1 and needle in err, err
    assert not (farm / "out").exists()


def test_a_bad_list_line_is_named(farm):
    (farm / "list.txt").write_text("shots/seq1/a.usda\nshots/seq9/z.usda\n")
    with pytest.raises(InputError, match=r"shots/seq9/z.usda: no such file or folder \(line 2 of list.txt\)"):
        plan_shots(["@list.txt"], "out")


def test_two_inputs_for_one_output_are_an_error_before_any_work(capsys, farm):
    shutil.copy(farm / "template.usda", farm / "shots" / "seq1" / "A.usda")  # only the case differs
    code, _, err = run(capsys, "batch", "shots", "--out-dir", "out", "--map", "map.yaml")
    assert code == 1
    (line,) = error_lines(err)
    assert "out/seq1/a.usda" in line and "shots/seq1/A.usda" in line and "shots/seq1/a.usda" in line
    assert not (farm / "out").exists()


def test_an_output_that_would_overwrite_an_input_is_an_error(farm):
    shutil.copy(farm / "template.usda", farm / "shots" / "seq1" / "a_d.usda")
    with pytest.raises(OutputError, match="would overwrite the input shots/seq1/a_d.usda"):
        plan_shots(["shots/seq1"], "shots/seq1", suffix="_d")
    with pytest.raises(OutputError, match="would overwrite the input"):
        plan_shots(["shots/seq1"], "shots/seq1")
    with pytest.raises(InputError, match="--suffix"):
        plan_shots(["shots"], "out", suffix="x/y")


def test_out_dir_that_is_a_file_is_refused(farm):
    with pytest.raises(OutputError, match="--out-dir is a file"):
        plan_shots(["shots"], "map.yaml")


# --- running ----------------------------------------------------------------------------------


@pytest.mark.parametrize("jobs", [1, 2])
def test_one_failing_shot_does_not_stop_the_others(capsys, farm, jobs):
    (farm / "shots" / "seq1" / "broken.usda").write_text("#usda 1.0\nthis is not usd\n")
    code, _, err = run(capsys, "batch", "shots", "--out-dir", "out", "--map", "map.yaml", "--jobs", jobs)
    assert code == 1
    lines = error_lines(err)
    assert len(lines) == 2, err
    assert lines[0].startswith("pikupiku-usd: error: shots/seq1/broken.usda: ")
    assert "1 of 4 shot(s) failed (3 done, 0 skipped)" in lines[1]
    assert "Traceback" not in err
    assert sorted(str(p.relative_to(farm)) for p in (farm / "out").rglob("*")  if p.is_file()) == [
        "out/seq1/a.usda", "out/seq1/b.usda", "out/seq2/a.usda",
    ]
    assert "3 done, 1 failed, 0 skipped" in err


def test_batch_writes_the_bytes_of_the_single_file_command(capsys, farm):
    shutil.copy(SAMPLE_GLB, farm / "shots" / "seq2" / "face.glb")
    options = ["--map", "map.yaml", "--k", "3", "--seed", "7", "--allow-missing-reference", "-q"]
    code, _, err = run(capsys, "batch", "shots", "--out-dir", "out", "--jobs", "2", *options)
    assert code == 0, err
    batch = {p: p.read_bytes() for p in (farm / "out").rglob("*") if p.is_file()}
    assert len(batch) == 4
    for rel in ("seq1/a.usda", "seq2/face.glb"):
        out = Path("out") / rel
        out.unlink()
        code, _, err = run(capsys, Path("shots") / rel, out, *options)
        assert code == 0, err
        assert out.read_bytes() == batch[farm / out], rel
    # and a different option changes the bytes (the comparison can fail)
    run(capsys, "shots/seq1/a.usda", "out/seq1/a.usda", *options[:-3], "9", "-q")
    assert (farm / "out/seq1/a.usda").read_bytes() != batch[farm / "out/seq1/a.usda"]


def test_library_results_summary_and_report(capsys, farm):
    facs_map = load_map("map.yaml")
    seen = []
    summary = detail_batch(["shots"], "out", facs_map, RunOptions(), jobs=1, on_result=seen.append,
                           progress=lambda done, total: seen.append((done, total)))
    assert summary.ok and summary.count("done") == 3 and summary.frames == 3 * 81
    assert [r.status for r in summary.results] == ["done"] * 3
    assert seen[1] == (1, 3) and seen[-1] == (3, 3)
    code, _, err = run(capsys, "batch", "shots", "--out-dir", "out2", "--map", "map.yaml", "--report", "batch.json")
    assert code == 0
    import json

    report = json.loads((farm / "batch.json").read_text())
    assert (report["shots"], report["done"], report["failed"]) == (3, 3, 0)
    assert [r["output"] for r in report["results"]] == ["out2/seq1/a.usda", "out2/seq1/b.usda", "out2/seq2/a.usda"]
    assert "Batch of 3 shot(s): 3 done, 0 failed, 0 skipped" in err and "shots/s" in err


def test_warnings_of_the_shots_are_shown_once(capsys, farm):
    (farm / "map2.yaml").write_text(MAP + "  tongueOut: AU19\n")  # not in the input: each shot warns
    code, _, err = run(capsys, "batch", "shots", "--out-dir", "out", "--map", "map2.yaml", "--jobs", "1")
    assert code == 0
    warned = [line for line in err.splitlines() if line.startswith("pikupiku-usd: warning: ")]
    assert len(warned) == 1 and "tongueOut" in warned[0] and warned[0].startswith("pikupiku-usd: warning: shots/seq1/a.usda: ")


def test_skip_existing_redoes_only_what_changed(capsys, farm):
    shutil.copy(SAMPLE_GLB, farm / "shots" / "seq2" / "face.glb")
    args = ["batch", "shots", "--out-dir", "out", "--map", "map.yaml", "--jobs", "1", "--skip-existing",
            "--allow-missing-reference"]
    code, _, err = run(capsys, *args)
    assert code == 0 and "4 done, 0 failed, 0 skipped" in err
    mtimes = {p: p.stat().st_mtime_ns for p in (farm / "out").rglob("*.*")}
    code, _, err = run(capsys, *args)
    assert code == 0 and "0 done, 0 failed, 4 skipped" in err  # USD and glTF outputs both read back
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes
    # a changed input: that shot is redone
    text = (farm / "shots/seq2/a.usda").read_text()
    (farm / "shots/seq2/a.usda").write_text(text.replace("0.8", "0.7"))
    code, _, err = run(capsys, *args)
    assert "1 done, 0 failed, 3 skipped" in err
    # a changed map: every shot is redone
    (farm / "map.yaml").write_text(MAP.replace("alpha: 0.8", "alpha: 0.7"))
    code, _, err = run(capsys, *args)
    assert "4 done, 0 failed, 0 skipped" in err
    # a changed reference: every shot is redone
    openface_csv(farm / "ref.csv", seed=3)
    code, _, err = run(capsys, *args)
    assert "4 done, 0 failed, 0 skipped" in err
    # another built-in take (docs/algorithm.md rule 8; a new package): every shot is redone
    import gzip

    from pikupiku_usd.reference import builtin

    other = farm / "other_take.csv.gz"
    other.write_bytes(gzip.compress(gzip.decompress(builtin.PATH.read_bytes()).replace(b"0.1", b"0.2", 1), mtime=0))
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(builtin, "PATH", other)
        code, _, err = run(capsys, *args)
        assert "4 done, 0 failed, 0 skipped" in err
        code, _, err = run(capsys, *args)
        assert "0 done, 0 failed, 4 skipped" in err
    code, _, err = run(capsys, *args)  # and back
    assert "4 done, 0 failed, 0 skipped" in err
    # other options: redone; a damaged output: redone
    code, _, err = run(capsys, *args, "--seed", "5")
    assert "4 done, 0 failed, 0 skipped" in err
    (farm / "out/seq1/b.usda").write_text("#usda 1.0\n")
    code, _, err = run(capsys, *args, "--seed", "5")
    assert "1 done, 0 failed, 3 skipped" in err


def test_variant_in_a_batch_and_skip_existing_sees_it(capsys, farm):
    from pxr import Usd

    shutil.copy(SAMPLE_GLB, farm / "shots" / "seq2" / "face.glb")
    args = ["batch", "shots", "--out-dir", "out", "--map", "map.yaml", "--jobs", "1", "--skip-existing",
            "--allow-missing-reference"]
    code, _, err = run(capsys, *args, "--variant")
    assert code == 1 and "3 done, 1 failed, 0 skipped" in err  # the glTF shot: a variant is for USD
    (line, _) = error_lines(err)
    assert line.startswith("pikupiku-usd: error: shots/seq2/face.glb: ") and "--variant" in line and "glTF" in line
    assert not (farm / "out/seq2/face.glb").exists()
    for rel in ("seq1/a.usda", "seq1/b.usda", "seq2/a.usda"):
        stage = Usd.Stage.Open(str(farm / "out" / rel))
        assert stage.GetPrimAtPath("/Root").GetVariantSets().GetVariantSet("pikupiku").GetVariantSelection() == "detailed", rel
    (farm / "shots/seq2/face.glb").unlink()
    code, _, err = run(capsys, *args, "--variant")
    assert code == 0 and "0 done, 0 failed, 3 skipped" in err
    code, _, err = run(capsys, *args)  # the outputs record --variant: without it they are redone
    assert code == 0 and "3 done, 0 failed, 0 skipped" in err
    stage = Usd.Stage.Open(str(farm / "out/seq1/a.usda"))
    assert not stage.GetPrimAtPath("/Root").GetVariantSets().GetNames()


# --- Ctrl-C -----------------------------------------------------------------------------------


def _script() -> str:
    script = shutil.which("pikupiku-usd", path=str(Path(sys.executable).parent))
    assert script, "the console script is not installed next to this Python"
    return script


@pytest.mark.parametrize(
    "signum, to_group",
    [(signal.SIGINT, True), (signal.SIGINT, False), (signal.SIGTERM, False)],
    ids=["ctrl-c-terminal", "sigint-batch-only", "sigterm-batch-only"],
)
def test_ctrl_c_keeps_finished_shots_and_leaves_no_partial_file(farm, signum, to_group):
    for i in range(60):
        shutil.copy(farm / "template.usda", farm / "shots" / "seq2" / f"s{i:02d}.usda")
    out = farm / "out"
    proc = subprocess.Popen(
        [_script(), "batch", "shots", "--out-dir", "out", "--map", "map.yaml", "--jobs", "2"],
        cwd=farm, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not list(out.rglob("*.usda")) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        if to_group:
            os.killpg(proc.pid, signum)  # what Ctrl-C in a terminal does
        else:
            proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 128 + signum, err
    assert f"interrupted by {signal.Signals(signum).name} after" in err and "Traceback" not in err
    files = [p for p in out.rglob("*") if p.is_file()]
    assert all(not p.name.startswith(".") for p in files), files  # no temporary file left
    assert 1 <= len(files) < 63
    for path in files:  # every output is complete
        assert formats.read(path)[0].weights.shape == (81, 3)


def test_references_are_loaded_once_per_process_and_again_when_they_change(capsys, farm):
    facs_map = load_map("map.yaml")
    detail_batch(["shots"], "first", facs_map, RunOptions(), jobs=1)
    openface_csv(farm / "ref.csv", seed=99)  # another recording under the same name
    detail_batch(["shots"], "second", facs_map, RunOptions(), jobs=1)
    first, second = (farm / "first/seq1/a.usda").read_bytes(), (farm / "second/seq1/a.usda").read_bytes()
    assert first != second
    (farm / "single").mkdir()
    code, _, err = run(capsys, "shots/seq1/a.usda", "single/a.usda", "--map", "map.yaml", "-q")
    assert code == 0, err
    detail_batch(["shots/seq1/a.usda"], "batch2", facs_map, RunOptions(), jobs=1, arguments=["--map", "map.yaml", "-q"])
    # each records its own OUT (same length, same depth): with that swapped, the same bytes
    assert (farm / "batch2/a.usda").read_bytes().replace(b"batch2/", b"single/") == (farm / "single/a.usda").read_bytes()


def test_a_run_without_references_fails_before_any_work(capsys, farm):
    (farm / "bare.yaml").write_text(MAP.replace("references: [ref.csv]", "references: []"))
    code, _, err = run(capsys, "batch", "shots", "--out-dir", "out", "--map", "bare.yaml")
    assert code == 1 and len(error_lines(err)) == 1 and "no reference motion given" in err
    assert not (farm / "out").exists()


def test_the_shots_record_the_detail_options_as_typed(farm):
    from pikupiku_usd.cli import build_parser
    from pikupiku_usd.cli.batch import detail_arguments

    argv = ["batch", "--jobs", "2", "--map=map.yaml", "-q", "--out-dir", "out", "shots", "extra.usda",
            "--seed", "3", "--suffix", "_d", "--skip-existing", "--reference", "ref.csv", "--report", "r.json"]
    args = build_parser()[0].parse_args(argv)
    assert args.inputs == ["shots", "extra.usda"]
    assert detail_arguments(args.option_table, argv) == ["--map=map.yaml", "-q", "--seed", "3", "--reference", "ref.csv"]
    assert detail_arguments(args.option_table, argv, absolute=True) == [
        f"--map={farm / 'map.yaml'}", "-q", "--seed", "3", "--reference", str(farm / "ref.csv"),
    ]
