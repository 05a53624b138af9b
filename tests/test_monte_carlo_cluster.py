"""The Monte Carlo CLI on real processes: an external Dask scheduler and workers, a killed worker,
an interrupted and resumed run, SIGTERM with a local cluster.  Every started process is killed at the end."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from study.montecarlo.store import ChunkStore

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")


def _cli(out, *extra, draws=2000, duration=20, chunk=250):
    """The CLI on one controller and level; one chunk per task (``--pack`` = chunk), so chunks finish one by one."""
    return [sys.executable, "-m", "study.monte_carlo", "--draws", str(draws), "--duration", str(duration),
            "--percent", "20", "--controllers", "proposed", "--chunk-size", str(chunk), "--pack", str(chunk),
            "--out", str(out), *extra]


def _columns(out, draws) -> dict[str, np.ndarray]:
    """Per-draw columns of a finished run, read from its chunk files (every draw exactly once)."""
    identity = json.loads((Path(out) / "manifest.json").read_text())["identity"]
    store = ChunkStore(out, identity)
    (key,) = identity["jobs"]
    chunks = store.chunks(key)
    covered = np.concatenate([np.arange(a, b) for a, b in chunks])
    np.testing.assert_array_equal(covered, np.arange(draws))     # no draw missing or counted twice
    parts = [store.read(key, a, b) for a, b in chunks]
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


def _same_bits(a, b):
    assert a.keys() == b.keys()
    for name in a:
        assert a[name].tobytes() == b[name].tobytes(), name


def _reference(draws, duration):
    """The same run in this process, one chunk."""
    from study.montecarlo.engine import run_jobs
    from study.monte_carlo import build_jobs

    (job,) = build_jobs(draws=draws, percents=[20.0], controllers=["proposed"], seed=20230277, duration_s=duration)
    return run_jobs([job], chunk_size=draws)[job.key]


def _wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _chunk_files(out):
    """Finished chunk files (not the hidden temporary file of a chunk being written)."""
    return sorted(path for path in Path(out).glob("chunks/*/*.parquet") if not path.name.startswith("."))


@contextlib.contextmanager
def _processes():
    """Start processes in their own sessions; kill every one (and its group) on exit."""
    started: list[subprocess.Popen] = []

    def start(command, log):
        process = subprocess.Popen(command, cwd=ROOT, env=ENV, stdout=log, stderr=subprocess.STDOUT,
                                   start_new_session=True)
        started.append(process)
        return process

    try:
        yield start
    finally:
        for process in started:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(process.pid, signal.SIGKILL)
            with contextlib.suppress(Exception):
                process.wait(timeout=10)


@pytest.mark.slow
def test_external_scheduler_and_two_workers_give_the_in_process_bits_and_survive_a_killed_worker(tmp_path):
    with _processes() as start:
        log = open(tmp_path / "cluster.log", "w")
        scheduler_file = tmp_path / "scheduler.json"
        start([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
               "--scheduler-file", str(scheduler_file)], log)
        _wait_for(scheduler_file.exists, 60, "the scheduler")
        time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        workers = [start([sys.executable, "-m", "dask", "worker", address, "--nthreads", "1", "--nworkers", "1",
                          "--no-dashboard", "--name", f"w{i}"], log) for i in range(2)]
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)

        # 600 draws through --scheduler in 12 chunks of 50 draws x 150 s (about 0.4 s each on one worker), a
        # worker killed after 3 of them (SIGKILL to its nanny and process): its chunk is rerun elsewhere, every
        # draw is counted once, and the bits are those of the in-process run in one chunk of 600.
        out = tmp_path / "remote"
        run = start(_cli(out, "--scheduler", address, draws=600, duration=150, chunk=50),
                    open(tmp_path / "remote.log", "w"))
        _wait_for(lambda: len(_chunk_files(out)) >= 3, 240, "three finished chunks")
        os.killpg(workers[1].pid, signal.SIGKILL)
        assert len(_chunk_files(out)) < 12       # killed mid-run
        assert run.wait(timeout=600) == 0, (tmp_path / "remote.log").read_text()
        columns = _columns(out, 600)
        reference = _reference(600, 150.0)
        assert set(reference) <= set(columns)
        _same_bits({k: v for k, v in columns.items() if k in reference}, reference)
        assert json.loads((out / "summary.json").read_text())["cases"][0]["controllers"]["proposed"]["n"] == 600


@pytest.mark.slow
def test_an_interrupted_run_resumes_skipping_finished_chunks(tmp_path):
    out = tmp_path / "run"
    command = _cli(out, draws=600, duration=120, chunk=50)
    with _processes() as start:
        run = start(command, open(tmp_path / "first.log", "w"))
        _wait_for(lambda: len(_chunk_files(out)) >= 3, 240, "three finished chunks")
        run.send_signal(signal.SIGTERM)
        assert run.wait(timeout=60) == 128 + signal.SIGTERM
    assert "re-run to resume" in (tmp_path / "first.log").read_text()
    finished = {path: path.stat().st_mtime_ns for path in _chunk_files(out)}
    assert 3 <= len(finished) < 12 and not (out / "summary.json").exists()
    # No partial file left by the interruption (the one dot file is the store's marker).
    assert [path.name for path in Path(out).rglob(".*")] == [".aurv-drake-output"]
    again = subprocess.run(command, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert all(path.stat().st_mtime_ns == mtime for path, mtime in finished.items())   # skipped, not rewritten
    assert len(_chunk_files(out)) == 12
    reference = _reference(600, 120.0)
    columns = _columns(out, 600)
    _same_bits({k: v for k, v in columns.items() if k in reference}, reference)
    # A different command in the same directory is refused, naming the field.
    other = subprocess.run(_cli(out, draws=700, duration=120, chunk=50), cwd=ROOT, env=ENV, capture_output=True,
                           text=True, timeout=120)
    assert other.returncode == 2 and "draws = 600, this run has draws = 700" in other.stderr


@pytest.mark.slow
@pytest.mark.parametrize("signum, group", [(signal.SIGTERM, False), (signal.SIGINT, True)])
def test_sigterm_or_ctrl_c_stops_the_local_cluster_and_leaves_no_process(tmp_path, signum, group):
    """SIGTERM to the CLI, or Ctrl-C (SIGINT to its whole process group, workers included): one line,
    exit 128 + n, no worker left, no traceback."""
    out = tmp_path / "run"
    with _processes() as start:
        run = start(_cli(out, "--workers", "2", "--min-cluster-draws", "0", draws=1000, duration=300, chunk=50),
                    open(tmp_path / "log", "w"))
        _wait_for(lambda: len(_chunk_files(out)) >= 2, 240, "two finished chunks")
        children = psutil.Process(run.pid).children(recursive=True)
        assert len(children) >= 2                       # the cluster's worker processes
        if group:
            os.killpg(run.pid, signum)
        else:
            run.send_signal(signum)
        assert run.wait(timeout=60) == 128 + signum
        gone, alive = psutil.wait_procs(children, timeout=15)
        assert alive == [], [p.pid for p in alive]
    log = (tmp_path / "log").read_text()
    assert "Traceback" not in log and log.strip().splitlines()[-1].startswith(f"interrupted ({signum.name})")
