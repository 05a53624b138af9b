"""The command-line layer under bad input, OS errors and signals (issue 13).

Each test feeds the bad input or sends the signal and asserts the exit code, a one-line
message naming the culprit, that no process is left behind and that the previous output
directory is byte-identical (or the new one complete).
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from study import reproduce
from study.atomic import MARKER, StagedDirectory, save_figure, write_text

REPO = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------- helpers
def _snapshot(directory: Path) -> dict[str, bytes]:
    """Every entry of ``directory`` (hidden ones too) with its bytes."""
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())} if directory.exists() else {}


def _old_report(directory: Path) -> dict[str, bytes]:
    """A previous complete report (what a quick partial run writes), with the marker that makes it ours."""
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "results.json").write_text(json.dumps({"linearization": {}, "marker": "previous run",
                                                        "environment": {"complete": True}}))
    (directory / "timeseries.npz").write_bytes(b"previous archive")
    (directory / "robustness_sweep.png").write_bytes(b"previous figure")
    (directory / MARKER).write_text(json.dumps({"tool": "study.reproduce", "format": 1, "identity": None,
                                                "files": ["results.json", "robustness_sweep.png", "timeseries.npz"]}))
    return _snapshot(directory)


def _siblings(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.parent.iterdir() if p.name.startswith(f".{directory.name}."))


def _one_line(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1, text
    return lines[0]


def _processes_with(token: str) -> list[int]:
    """Processes whose environment holds ``token`` (the command and everything it started)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if token.encode() in (entry / "environ").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                pass
    return found


def _wait_gone(token: str, timeout: float = 20.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while (left := _processes_with(token)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


# ---------------------------------------------------------------- --out
@pytest.mark.parametrize("value, message", [
    ("/proc/x", r"--out /proc/x: cannot create"),
    ("README.md", r"--out .*README.md: exists and is not a directory"),
    ("", r"--out: the output directory is an empty string"),
    (str(REPO), r"not empty and not an output of this study"),
])
def test_bad_out_is_one_line_exit_2(value, message, capsys):
    assert reproduce.main(["--only", "linearization", "--no-render", "--out",
                           str(REPO / value) if value == "README.md" else value]) == 2
    captured = capsys.readouterr()
    import re
    assert re.search(message, _one_line(captured.err)), captured.err
    assert "Traceback" not in captured.err


def test_a_directory_of_plain_files_is_refused_and_they_are_kept(tmp_path):
    """E.g. a log written into a new directory by the caller: not ours (no marker), never replaced
    (tests/test_output_safety.py has more); a new or empty directory is fine."""
    out = tmp_path / "try"
    out.mkdir()
    (out / "log").write_text("caller's log\n")
    assert reproduce.main(["--only", "linearization", "--no-render", "--out", str(out)]) == 2
    assert sorted(p.name for p in out.iterdir()) == ["log"]
    assert (out / "log").read_text() == "caller's log\n"


def test_a_run_replaces_the_previous_set_completely(tmp_path):
    out = tmp_path / "report"
    _old_report(out)
    assert reproduce.main(["--only", "linearization", "--no-render", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "results.json"]        # a new set, not a mixture
    results = json.loads((out / "results.json").read_text())
    assert results["environment"]["complete"] is True and "marker" not in results
    assert list(results)[-1] == "environment" and list(results["environment"])[-1] == "complete"
    assert _siblings(out) == []


def test_files_the_study_does_not_write_are_kept(tmp_path):
    out = tmp_path / "report"
    _old_report(out)
    (out / "NOTES.txt").write_text("mine")
    (out / ".gitattributes").write_text("*.png binary\n")
    (out / "extra").mkdir()
    (out / "extra" / "a.png").write_bytes(b"kept")
    assert reproduce.main(["--only", "linearization", "--no-render", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [MARKER, ".gitattributes", "NOTES.txt", "extra", "results.json"]
    assert (out / "extra" / "a.png").read_bytes() == b"kept" and (out / "NOTES.txt").read_text() == "mine"


def test_disk_full_keeps_the_previous_report(tmp_path, monkeypatch, capsys):
    out = tmp_path / "report"
    before = _old_report(out)

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("study.atomic.os.fsync", full)
    assert reproduce.main(["--only", "linearization", "--no-render", "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{out}/results.json: No space left on device" in line and "kept" in line
    assert _snapshot(out) == before
    assert _siblings(out) == []


def test_atomic_helpers_leave_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "results.json"
    write_text(target, "old")
    monkeypatch.setattr("study.atomic.os.fsync", lambda fd: (_ for _ in ()).throw(OSError(errno.EIO, "I/O")))
    with pytest.raises(OSError, match="results.json"):
        write_text(target, "new" * 10_000)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = plt.figure()
    with pytest.raises(OSError):
        save_figure(fig, tmp_path / "figure.png")
    plt.close(fig)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]
    assert target.read_text() == "old"


def test_stale_staging_of_a_killed_run_is_removed(tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / f".report.staging-{dead.pid}").mkdir()
    (tmp_path / f".report.staging-{dead.pid}-old").mkdir()
    staged = StagedDirectory(out)
    staged.discard()
    assert _siblings(out) == []


# ---------------------------------------------------------------- --only, --help
def test_only_resolves_what_a_section_needs():
    names = lambda only: [n for n, _ in reproduce._selected(only)]   # noqa: E731
    assert names(("robustness",)) == ["synthesis", "robustness"]
    assert names(("scenarios",)) == ["scenarios"]
    assert names(("claims",)) == ["scenario_settings", "scenarios", "sensitivity", "claims"]
    assert "robustness" not in names(("paper",))


def test_only_robustness_runs(tmp_path, monkeypatch):
    seen = {}

    def fast(gains, out_dir, **kwargs):      # the section's wiring, not its minutes of computing
        seen["gains"], seen["out_dir"] = gains, Path(out_dir)
        (Path(out_dir) / "robustness_sweep.png").write_bytes(b"png")
        return {"figures": {"sweep": "robustness_sweep.png"}}

    monkeypatch.setattr("study.montecarlo.robustness.robustness_section", fast)
    assert reproduce.main(["--quick", "--only", "robustness", "--no-render", "--out", str(tmp_path / "r")]) == 0
    results = json.loads((tmp_path / "r" / "results.json").read_text())
    assert list(results) == ["synthesis", "robustness", "environment"]
    assert np.asarray(seen["gains"]["proposed"]["vertical"]).shape == np.asarray(
        results["synthesis"]["vertical"]["drake"]["K"]).shape
    assert (tmp_path / "r" / "robustness_sweep.png").read_bytes() == b"png"
    assert seen["out_dir"] != tmp_path / "r"           # written into the staging directory, swapped in


def test_help_explains_sections_paper_and_out(capsys):
    with pytest.raises(SystemExit) as exit_info:
        reproduce.main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for section in reproduce.SECTIONS:
        assert f"\n  {section.name} " in text, section.name
    assert "\n  paper " in text and "reproduction of the paper" in text
    assert "default: report/" in text and "--out /tmp/try" in text
    assert text.count("\n  robustness ") == 1


# ---------------------------------------------------------------- render inputs
def _render(tmp_path, results, capsys, npz: bytes | None = None, strict: bool = True) -> str:
    from study.report import render

    path = tmp_path / "results.json"
    path.write_text(json.dumps(results))
    if npz is not None:
        (tmp_path / "timeseries.npz").write_bytes(npz)
    argv = ["--results", str(path), "--out", str(tmp_path / "page"), "--no-replay"]
    assert render.main(argv + ([] if strict else ["--allow-incomplete"])) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert not (tmp_path / "page" / "index.html").exists()
    return _one_line(err)


def test_render_refuses_a_list(tmp_path, capsys):
    assert "results.json: the top level is a list" in _render(tmp_path, [1, 2], capsys)


def test_render_refuses_a_truncated_time_series(tmp_path, capsys):
    from study.report.figures import save_timeseries

    save_timeseries(tmp_path / "full.npz", {"fig5_depth_steps": {"proposed": {"t": [0.0, 1.0], "depth": [0.0, 1.0]}}})
    truncated = (tmp_path / "full.npz").read_bytes()[:100]
    line = _render(tmp_path, {"scenarios": {"paper": {}}}, capsys, npz=truncated, strict=False)
    assert "timeseries.npz: unreadable time series (BadZipFile" in line


def test_render_refuses_a_metric_that_is_text(tmp_path, capsys):
    results = {"scenarios": {"paper": {"fig5_depth_steps": {"proposed": {"iae": "oops"}}}}}
    line = _render(tmp_path, results, capsys, strict=False)
    assert "scenarios.paper.fig5_depth_steps.proposed.iae is 'oops', not a number" in line


def test_render_lists_missing_sections_on_one_line(tmp_path, capsys):
    line = _render(tmp_path, {"linearization": {}}, capsys)
    assert "the report is incomplete" in line and "no 'synthesis' section" in line


def test_render_refuses_a_section_of_the_wrong_type(tmp_path, capsys):
    assert "section 'scenarios' is a list" in _render(tmp_path, {"scenarios": []}, capsys, strict=False)


# ---------------------------------------------------------------- signals
def _start(out: Path, token: str) -> subprocess.Popen:
    env = dict(os.environ, AURV_TEST_TOKEN=token, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "study.reproduce", "--quick", "--only", "scenarios",
                             "--no-render", "--replace", "--out", str(out)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _complete_new_set(out: Path) -> bool:
    names = sorted(p.name for p in out.iterdir())
    if names != [MARKER, "results.json", "timeseries.npz", "timeseries_realistic.npz"]:
        return False
    results = json.loads((out / "results.json").read_text())
    from study.report.figures import load_timeseries

    load_timeseries(out / "timeseries.npz")
    load_timeseries(out / "timeseries_realistic.npz")
    return results["environment"]["complete"] is True and set(results["scenarios"]) == {"paper", "realistic"}


def _wait_for_pool(process: subprocess.Popen, timeout: float = 60.0) -> None:
    """Until the run has started its worker pool (it has child processes), then 0.3 s into the work."""
    import psutil

    deadline = time.monotonic() + timeout
    while process.poll() is None and time.monotonic() < deadline:
        try:
            if psutil.Process(process.pid).children(recursive=True):
                break
        except psutil.NoSuchProcess:
            return
        time.sleep(0.05)
    time.sleep(0.3)


@pytest.mark.parametrize("signum, when", [
    (signal.SIGTERM, "importing"),
    (signal.SIGTERM, "pool"),     # inside the scenario worker pool
    (signal.SIGINT, "pool"),
    (signal.SIGKILL, "pool"),     # no handler runs: the staging directory is left, the old set is not touched
])
@pytest.mark.slow
def test_killed_run_keeps_the_old_set_and_leaves_no_process(tmp_path, signum, when):
    out = tmp_path / "report"
    before = _old_report(out)
    token = uuid.uuid4().hex
    process = _start(out, token)
    if when == "importing":
        time.sleep(0.3)
    else:
        _wait_for_pool(process)
    os.kill(process.pid, signum)
    stdout, stderr = process.communicate(timeout=60)
    assert _wait_gone(token) == [], "a process outlived the command"
    if _snapshot(out) != before:                         # the run finished first: the new set, complete
        assert _complete_new_set(out), sorted(_snapshot(out))
        return
    if signum == signal.SIGKILL:
        assert process.returncode == -signal.SIGKILL
    else:
        assert process.returncode == 128 + signum, stderr
        line = _one_line(stderr)
        assert f"interrupted ({signal.Signals(signum).name})" in line
        assert ("kept as it was" in line) or ("while starting: nothing written" in line)
        assert "Traceback" not in stderr
        assert _siblings(out) == []


def _wait_for_kernel(process: subprocess.Popen, token: str, timeout: float = 60.0) -> bool:
    """Until the run has started the report's kernel (a process of the run running ipykernel)."""
    import psutil

    deadline = time.monotonic() + timeout
    while process.poll() is None and time.monotonic() < deadline:
        for pid in _processes_with(token):
            try:
                if any("ipykernel" in part for part in psutil.Process(pid).cmdline()):
                    return True
            except psutil.Error:
                pass
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("signum, after_s", [
    (signal.SIGINT, 0.2),       # the kernel starting
    (signal.SIGINT, 1.5),       # nbclient executing the notebook
    (signal.SIGTERM, 1.5),
    (signal.SIGKILL, 1.5),      # no handler runs: the kernel sees its parent gone and exits
])
@pytest.mark.slow
def test_a_signal_during_the_render_stops_the_run_and_its_kernel(tmp_path, signum, after_s):
    """The study's handlers, not nbclient's, get SIGINT/SIGTERM while the report notebook runs: the exit
    code and message of an interruption, no traceback, and no kernel (nor any other process) left."""
    out = tmp_path / "report"
    token = uuid.uuid4().hex
    scratch = tmp_path / "tmp"          # the kernel's sockets and log (a SIGKILL leaves them)
    scratch.mkdir()
    env = dict(os.environ, AURV_TEST_TOKEN=token, PYTHONUNBUFFERED="1", TMPDIR=str(scratch))
    process = subprocess.Popen([sys.executable, "-m", "study.reproduce", "--quick", "--only", "linearization",
                                "--out", str(out)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    assert _wait_for_kernel(process, token), process.communicate()
    time.sleep(after_s)
    os.kill(process.pid, signum)
    stdout, stderr = process.communicate(timeout=60)
    assert _wait_gone(token) == [], "a process outlived the command"
    assert "report         done" not in stdout, "the run finished before the signal"
    if signum == signal.SIGKILL:
        assert process.returncode == -signal.SIGKILL
        return
    assert process.returncode == 128 + signum, stderr
    line = _one_line(stderr)
    assert f"interrupted ({signal.Signals(signum).name}): {out} not created" in line
    assert "Traceback" not in stderr
    assert not out.exists() and _siblings(out) == []
    assert list(scratch.iterdir()) == []     # the kernel's directory is removed


# ---------------------------------------------------------------- worker pools
_POOL_SCRIPT = """
import os, sys, time
from study.background import map_forked

def piece(_):
    os.write(1, f"{os.getpid()}\\n".encode())      # one write: the two workers' lines do not mix
    time.sleep(60)

map_forked(piece, range(2), 2)
"""


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_pool_workers_do_not_outlive_a_killed_parent(signum):
    """The forked workers (batches, sensitivity, scenarios, figures): they die with their parent, even on SIGKILL."""
    token = uuid.uuid4().hex
    parent = subprocess.Popen([sys.executable, "-c", _POOL_SCRIPT], cwd=REPO, stdout=subprocess.PIPE, text=True,
                              env=dict(os.environ, AURV_TEST_TOKEN=token), start_new_session=True)
    workers = [int(parent.stdout.readline()) for _ in range(2)]
    assert len(set(workers)) == 2 and set(_processes_with(token)) == {parent.pid, *workers}
    os.kill(parent.pid, signum)
    parent.wait(timeout=30)
    parent.stdout.close()
    assert _wait_gone(token) == []


def _piece_of_a_minute(job):
    """A stand-in for ``run_batch_job``: the piece whose first draw factor is 1 returns at once, the
    others would take a minute."""
    if next(iter(job.factors.values()))[0] != 1.0:
        time.sleep(60)
    return {"value": np.zeros(job.batch)}


def test_an_interrupted_pool_does_not_wait_for_running_pieces(monkeypatch):
    """run_batch_jobs on forked workers, interrupted (here by its progress callback, as a signal's exception
    would) after its first piece: it returns at once, without waiting for the pieces its workers run,
    and every worker is gone (reaped)."""
    import multiprocessing

    from aurv_drake.fast import monte_carlo as mc
    from study.montecarlo.batches import run_batch_jobs
    from aurv_drake.loops.scenarios import CircleScenario

    monkeypatch.setattr(mc, "run_batch_job", _piece_of_a_minute)
    factors = {"Zw": np.array([1.0] * 100 + [2.0] * 200)}
    job = mc.BatchJob(CircleScenario(duration_s=10.0, transient_s=5.0), "gains", factors, mc.MetricSpec(10.0, 5.0),
                      step_s=0.05, method="rk3")

    def interrupt(done, total):
        raise KeyboardInterrupt

    before = {child.pid for child in multiprocessing.active_children()}
    for _ in range(3):
        start = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            run_batch_jobs([job], chunks=3, processes=2, progress=interrupt)
        assert time.monotonic() - start < 20
        assert {child.pid for child in multiprocessing.active_children()} == before
    # Not interrupted: the same pool returns every piece (here: the quick ones only).
    quick = dataclasses.replace(job, factors={"Zw": np.ones(300)})
    assert run_batch_jobs([quick], chunks=3, processes=2)[0]["value"].shape == (300,)
    assert {child.pid for child in multiprocessing.active_children()} == before


def test_replay_writes_quietly_and_atomically(tmp_path):
    """No "INFO:drake:Meshcat listening ..." line (nor anything else) on the terminal."""
    script = ("import sys; from study.report.render import ReportData, _write_replay; "
              f"r = ReportData.load({str(REPO / 'report' / 'results.json')!r}, None, sys.argv[1], strict=False); "
              "print(_write_replay(r).name)")
    result = subprocess.run([sys.executable, "-c", script, str(tmp_path)], cwd=REPO, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "replay_fig9.html" and result.stderr == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["replay_fig9.html"]


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_kills_around_the_swap_leave_the_old_or_the_new_set(tmp_path, signum):
    """A short run (``--only linearization``: imports, one section, the writes, the swap) killed at
    several points: the output directory is always the previous complete set or the new one."""
    token = uuid.uuid4().hex
    env = dict(os.environ, AURV_TEST_TOKEN=token, PYTHONUNBUFFERED="1")
    outcomes = set()
    for index, after_s in enumerate((0.05, 0.15, 0.25, 0.3, 0.35, 0.4, 0.45, 0.55)):
        out = tmp_path / f"report{index}"
        before = _old_report(out)
        process = subprocess.Popen([sys.executable, "-m", "study.reproduce", "--only", "linearization",
                                    "--no-render", "--out", str(out)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            process.wait(timeout=after_s)
        except subprocess.TimeoutExpired:
            os.kill(process.pid, signum)
        _, stderr = process.communicate(timeout=30)
        assert "Traceback" not in stderr, stderr
        now = _snapshot(out)
        if now == before:
            outcomes.add("old")
            if signum == signal.SIGTERM and process.returncode == -signal.SIGTERM:
                # Killed before the interpreter reached the study's first line (a loaded machine makes
                # start-up slow): the default action, nothing written and nothing to say.
                assert stderr == "", stderr
            elif signum == signal.SIGTERM and process.returncode != 0:
                assert process.returncode == 143 and len(stderr.strip().splitlines()) == 1, stderr
        else:
            results = json.loads(now["results.json"])
            assert sorted(now) == [MARKER, "results.json"] and results["environment"]["complete"] is True
            assert set(results) == {"linearization", "environment"}
            outcomes.add("new")
    assert _wait_gone(token) == []
    assert outcomes      # which points fall where depends on the machine; every one is old or new
    assert all(not p.name.startswith(".") or signum == signal.SIGKILL for p in tmp_path.iterdir())
