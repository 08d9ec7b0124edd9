"""Shots as Dask tasks: a LocalCluster in this process, and a real ``dask scheduler`` and
``dask worker --preload pikupiku_usd.dask_preload`` started here on 127.0.0.1.

Skipped only when the dask extra is not installed (CI installs it)."""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed", reason="the dask extra is not installed: pip install -e '.[dask]'")

from pikupiku_usd.cli import main  # noqa: E402
from pikupiku_usd.errors import InputError  # noqa: E402
from pikupiku_usd.mapping import load_map  # noqa: E402
from pikupiku_usd.pipeline import RunOptions, batch, detail_batch  # noqa: E402

from builders import MAP, blocked_stage, openface_csv  # noqa: E402

BIN = Path(sys.executable).parent


@pytest.fixture
def farm(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    openface_csv(tmp_path / "ref.csv")
    (tmp_path / "map.yaml").write_text(MAP + "  tongueOut: AU19\n")  # not in the inputs: every shot warns
    stage = blocked_stage(tmp_path / "template.usda")
    for rel in ("shots/seq1/a.usda", "shots/seq1/b.usda", "shots/seq2/a.usda", "shots/seq2/c.usda"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(stage, tmp_path / rel)
    (tmp_path / "shots/seq2/broken.usda").write_text("#usda 1.0\nnot usd at all\n")
    return tmp_path


def outputs(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_local_cluster_in_process(farm):
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None
    ) as cluster:
        summary = detail_batch(["shots"], "out", load_map("map.yaml"), RunOptions(), scheduler=cluster.scheduler_address)
    by_input = {str(r.input.relative_to(farm)): r for r in summary.results}
    assert {k: r.status for k, r in by_input.items()} == {
        "shots/seq1/a.usda": "done", "shots/seq1/b.usda": "done", "shots/seq2/a.usda": "done",
        "shots/seq2/broken.usda": "failed", "shots/seq2/c.usda": "done",
    }
    assert "broken.usda" in by_input["shots/seq2/broken.usda"].error_line()
    # two shots ran at once in the worker's threads; each kept its own warning
    for key, result in by_input.items():
        if result.status == "done":
            assert len(result.warnings) == 1 and "tongueOut" in result.warnings[0], key
    assert sorted(outputs(farm / "out")) == ["seq1/a.usda", "seq1/b.usda", "seq2/a.usda", "seq2/c.usda"]


def test_an_unreachable_scheduler_is_one_error(farm, monkeypatch):
    monkeypatch.setattr(batch, "CONNECT_TIMEOUT", "1s")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, never listening: nothing answers there
        with pytest.raises(InputError, match=rf"--scheduler tcp://127.0.0.1:{port}: cannot reach the Dask scheduler"):
            detail_batch(["shots"], "out", load_map("map.yaml"), RunOptions(), scheduler=f"tcp://127.0.0.1:{port}")
    assert not (farm / "out").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=20)


@pytest.fixture
def real_cluster(tmp_path):
    """``dask scheduler`` and one ``dask worker`` (2 threads, the preload), as separate processes."""
    address = f"tcp://127.0.0.1:{_free_port()}"
    elsewhere = tmp_path / "worker-home"  # the worker does not share the client's working folder
    elsewhere.mkdir()
    logs = [open(tmp_path / name, "w") for name in ("scheduler.log", "worker.log")]
    procs = []
    try:
        procs.append(subprocess.Popen(
            [BIN / "dask", "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1], "--no-dashboard"],
            cwd=elsewhere, stdout=logs[0], stderr=subprocess.STDOUT,
        ))
        procs.append(subprocess.Popen(
            [BIN / "dask", "worker", address, "--host", "127.0.0.1", "--nworkers", "1", "--nthreads", "2",
             "--no-dashboard", "--preload", "pikupiku_usd.dask_preload", "--death-timeout", "60"],
            cwd=elsewhere, stdout=logs[1], stderr=subprocess.STDOUT,
        ))
        deadline = time.monotonic() + 120
        client = None
        while client is None:
            assert all(p.poll() is None for p in procs), (tmp_path / "scheduler.log").read_text()
            try:
                client = distributed.Client(address, timeout="5s", set_as_default=False)
            except (OSError, TimeoutError):
                assert time.monotonic() < deadline, "the scheduler did not start"
        try:
            client.wait_for_workers(1, timeout=120)
            preloaded = client.run(eval, "'pikupiku_usd.dask_preload' in __import__('sys').modules")
            # the sampler's kernels loaded in the worker by its warm-up run: the driver imported (the C
            # engine has nothing to compile), or numba's dispatchers with compiled signatures (the fallback)
            kernels = client.run(eval, "(lambda loaded, e: loaded if e.engine() == 'c' else sum(len(f.signatures) "
                                       "for f in vars(__import__('pikupiku_usd.sampler._kernel', fromlist=['_'])).values() "
                                       "if type(f).__name__ == 'CPUDispatcher') >= 1)"
                                       "('pikupiku_usd.sampler._kernel' in __import__('sys').modules, "
                                       "__import__('pikupiku_usd.sampler._engine', fromlist=['_']))")
        finally:
            client.close()
        yield address, preloaded, kernels
    finally:
        for proc in reversed(procs):
            _stop(proc)
        for log in logs:
            log.close()


def test_real_scheduler_and_worker(capsys, farm, real_cluster):
    address, preloaded, kernels = real_cluster
    assert list(preloaded.values()) == [True] and list(kernels.values()) == [True]  # the preload warmed the worker
    # relative paths: the client makes them absolute, for the workers in another working folder
    code = main(["batch", "shots", "--out-dir", "out", "--map", "map.yaml", "--seed", "4", "--scheduler", address])
    err = capsys.readouterr().err
    assert code == 1
    failures = [line for line in err.splitlines() if line.startswith("pikupiku-usd: error: ")]
    assert len(failures) == 2 and "broken.usda" in failures[0] and "1 of 5 shot(s) failed (4 done" in failures[1], err
    dask_out = outputs(farm / "out")
    assert sorted(dask_out) == ["seq1/a.usda", "seq1/b.usda", "seq2/a.usda", "seq2/c.usda"]
    # the shots record absolute paths: the single-file command with those paths writes the same bytes
    for rel in dask_out:
        (farm / "out" / rel).unlink()
        code = main([str(farm / "shots" / rel), str(farm / "out" / rel), "--map", str(farm / "map.yaml"), "--seed", "4"])
        assert code == 0, capsys.readouterr().err
    assert outputs(farm / "out") == dask_out
