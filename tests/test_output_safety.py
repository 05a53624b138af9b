"""Output folders and the Monte Carlo store under a hostile but fair tester (issue 27, items 1, 2, 6, 7).

1. Never delete what we did not write: an output folder is ours only if it holds our marker;
   a partial run does not shrink a fuller output without ``--replace``.
2. Every Monte Carlo chunk records its run; a resumed run never combines chunks of two runs.
6. Bad input, OS errors and unreachable schedulers: exit 2, one line, nothing left in ``--out``.
7. Ctrl-C is never swallowed: a SIGINT whose exception was lost still ends the run with 130 and
   leaves the previous output.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import signal
import time
import weakref
from pathlib import Path

import numpy as np
import pytest

from study import reproduce
from study.atomic import OutputError, StagedDirectory, write_text
from study.sections import JsonResult

#: The ownership marker of an output folder (study.atomic.MARKER).
MARKER = ".aurv-drake-output"
MC_ARGS = ["--draws", "12", "--chunk-size", "4", "--duration", "20"]


# ---------------------------------------------------------------- helpers
def _tree(directory: Path) -> dict[str, bytes]:
    """Every file under ``directory`` (hidden ones too) with its bytes."""
    if not directory.exists():
        return {}
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def _one_line(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1, text
    return lines[0]


def _user_files(directory: Path) -> dict[str, bytes]:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "notes.json").write_text('{"mine": true}\n')
    (directory / "sketch.png").write_bytes(b"my drawing")
    (directory / "page.html").write_text("<p>my page</p>")
    (directory / "data.npz").write_bytes(b"my archive")
    (directory / "log.txt").write_text("my log\n")
    return _tree(directory)


def _reproduce(out: Path, *extra: str) -> int:
    return reproduce.main(["--only", "linearization", "--no-render", "--out", str(out), *extra])


def _siblings(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.parent.iterdir() if p.name.startswith(f".{directory.name}."))


# ---------------------------------------------------------------- 1. never delete what we did not write
def test_a_folder_of_a_users_files_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "mine"
    before = _user_files(out)
    assert _reproduce(out) == 2
    captured = capsys.readouterr()
    line = _one_line(captured.err)
    assert f"--out {out}: not empty and not an output of this study" in line and MARKER in line
    assert "linearization" not in captured.out          # refused before any section ran
    assert _tree(out) == before and _siblings(out) == []


def test_a_rerun_replaces_only_what_a_run_wrote(tmp_path):
    out = tmp_path / "report"
    assert _reproduce(out) == 0
    marker = json.loads((out / MARKER).read_text())
    assert marker["tool"] == "study.reproduce" and marker["files"] == ["results.json"]
    assert marker["identity"]["sections"] == ["linearization"] and marker["identity"]["seed"] == 20230277
    mine = _user_files(out)
    assert _reproduce(out) == 0
    after = _tree(out)
    for name, data in mine.items():
        if name not in ("results.json", MARKER):
            assert after[name] == data, name     # a user's .json, .png, .html, .npz are kept
    assert json.loads(after[MARKER])["identity"]["run"] != marker["identity"]["run"]


def test_a_partial_run_does_not_shrink_a_fuller_output_without_replace(tmp_path, capsys):
    out = tmp_path / "report"
    assert reproduce.main(["--only", "linearization", "--only", "conditions", "--no-render", "--out", str(out)]) == 0
    before = _tree(out)
    capsys.readouterr()
    assert _reproduce(out) == 2
    line = _one_line(capsys.readouterr().err)
    assert "conditions" in line and "--replace" in line
    assert _tree(out) == before and _siblings(out) == []
    assert _reproduce(out, "--replace") == 0
    assert list(json.loads((out / "results.json").read_text())) == ["linearization", "environment"]


def test_an_output_of_a_version_before_the_marker_is_ours_and_its_foreign_files_are_kept(tmp_path):
    """report/ as committed before the marker: a complete results.json names its figures; a user's
    unnamed figure beside them is not ours and is kept."""
    out = tmp_path / "report"
    out.mkdir()
    (out / "results.json").write_text(json.dumps({"linearization": {}, "robustness": {"figures": {"a": "ours.png"}},
                                                  "environment": {"packages": {}, "complete": True}}))
    (out / "ours.png").write_bytes(b"ours")
    (out / "theirs.png").write_bytes(b"theirs")
    assert _reproduce(out, "--replace") == 0
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "results.json", "theirs.png"]
    assert (out / "theirs.png").read_bytes() == b"theirs"


def test_a_study_output_and_a_monte_carlo_store_do_not_take_each_other(tmp_path, capsys):
    from study.monte_carlo import main

    store = tmp_path / "mc"
    assert main(MC_ARGS + ["--out", str(store)]) == 0
    before = _tree(store)
    capsys.readouterr()
    assert _reproduce(store) == 2
    assert "holds the output of study.monte_carlo" in _one_line(capsys.readouterr().err)
    assert _tree(store) == before
    report = tmp_path / "report"
    assert _reproduce(report) == 0
    capsys.readouterr()
    assert main(MC_ARGS + ["--out", str(report)]) == 2
    assert "holds the output of study.reproduce" in _one_line(capsys.readouterr().err)


def test_monte_carlo_refuses_a_folder_that_is_not_its_store(tmp_path, capsys):
    from study.monte_carlo import main

    out = tmp_path / "theirs"
    out.mkdir()
    (out / "summary.json").write_text('{"someone": "else"}')
    before = _tree(out)
    assert main(MC_ARGS + ["--out", str(out)]) == 2
    assert f"--out {out}: not empty and not an output of this study" in _one_line(capsys.readouterr().err)
    assert _tree(out) == before


# ---------------------------------------------------------------- 2. every chunk knows its run
def _chunk_records(out: Path) -> list[dict]:
    import pyarrow.parquet as pq

    from study.montecarlo.store import CHUNK_KEY

    return [json.loads(pq.read_schema(path).metadata[CHUNK_KEY]) for path in sorted(out.glob("chunks/*/*.parquet"))]


def _columns(out: Path) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    tables = [pq.read_table(path) for path in sorted(out.glob("chunks/*/*.parquet"))]
    return {name: np.concatenate([t.column(name).to_numpy() for t in tables]) for name in tables[0].column_names}


def test_every_chunk_records_the_run_that_wrote_it(tmp_path):
    from study.monte_carlo import main

    out = tmp_path / "mc"
    assert main(MC_ARGS + ["--out", str(out)]) == 0
    records = _chunk_records(out)
    assert [r["draws"] for r in records] == [[0, 4], [4, 8], [8, 12]]
    for record in records:
        run, job = record["run"], record["job"]
        assert run["seed"] == 20230277 and run["percent"] == [20.0] and run["scenario"] == "circle"
        assert run["disturbance"] == "none" and run["duration_s"] == 20.0
        assert run["setups"]["proposed"]["gains"]          # the controller with its gains record
        assert job["seed"] == 20230277 and job["percent"] == 20.0 and len(job["loop"]) == 64
        assert record["step"][0] and record["step"][1] > 0


def test_without_the_manifest_another_seed_recomputes_every_chunk(tmp_path, capsys):
    from study.monte_carlo import main

    out, fresh = tmp_path / "mc", tmp_path / "fresh"
    assert main(MC_ARGS + ["--out", str(out)]) == 0
    (out / "manifest.json").unlink()
    capsys.readouterr()
    assert main(MC_ARGS + ["--seed", "7", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    recomputing = [line for line in err.splitlines() if "recomputing" in line]
    assert len(recomputing) == 1 and "3 chunk file(s)" in recomputing[0] and "seed = 20230277" in recomputing[0]
    assert all(r["run"]["seed"] == 7 for r in _chunk_records(out))
    assert json.loads((out / "summary.json").read_text())["identity"]["seed"] == 7
    assert main(MC_ARGS + ["--seed", "7", "--out", str(fresh)]) == 0
    a, b = _columns(out), _columns(fresh)
    assert a.keys() == b.keys() and all(a[k].tobytes() == b[k].tobytes() for k in a)


def test_a_chunk_that_does_not_read_is_recomputed(tmp_path, capsys):
    from study.monte_carlo import main

    out = tmp_path / "mc"
    assert main(MC_ARGS + ["--out", str(out)]) == 0
    good = _columns(out)
    chunk = sorted(out.glob("chunks/*/*.parquet"))[1]
    chunk.write_bytes(chunk.read_bytes()[:50])
    capsys.readouterr()
    assert main(MC_ARGS + ["--out", str(out)]) == 0
    line = _one_line(capsys.readouterr().err)
    assert "recomputing 1 chunk file(s)" in line and chunk.name in line and "does not read" in line
    again = _columns(out)
    assert all(good[k].tobytes() == again[k].tobytes() for k in good)


def test_the_store_never_returns_a_chunk_of_another_run(tmp_path):
    from study.montecarlo.store import ChunkError, ChunkStore

    first = ChunkStore(tmp_path, {"seed": 1})
    first.write("a/b", 0, 2, {"x": np.array([1.0, 2.0])}, {"job": {"seed": 1}, "step": ["rk4", 0.5]})
    (tmp_path / "manifest.json").unlink()
    other = ChunkStore(tmp_path, {"seed": 2}, notify=lambda line: None)
    with pytest.raises(ChunkError, match=r"written by another run \(run.seed = 1, this run has run.seed = 2\)"):
        other.read("a/b", 0, 2, {"job": {"seed": 2}})
    assert ChunkStore(tmp_path, {"seed": 2}).read("a/b", 2, 4) is None


# ---------------------------------------------------------------- 6. one line, fast, nothing left in --out
@pytest.mark.parametrize("extra, message", [
    (["--seed", "-1"], "argument --seed: must be an integer in [0, 2**63), got -1"),
    (["--scheduler", "foo://x"], "--scheduler foo://x: unknown address scheme 'foo'"),
    (["--draws", "1000000000000"], "argument --draws: 1000000000000 is above the limit of 10,000,000 draws"),
    (["--draws", "5000000", "--percent", "10", "20", "30", "40", "50"],
     "= 25,000,000 draws is above the limit of 20,000,000 per run"),
])
def test_monte_carlo_bad_input_is_one_line_and_touches_nothing(tmp_path, capsys, extra, message):
    from study.monte_carlo import main

    out = tmp_path / "mc"
    assert main(MC_ARGS + ["--out", str(out), *extra]) == 2
    assert message in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_monte_carlo_help_states_the_draw_limit(capsys):
    from study.monte_carlo import main

    with pytest.raises(SystemExit):
        main(["--help"])
    assert "at most 10,000,000" in " ".join(capsys.readouterr().out.split())


def test_an_unreachable_scheduler_fails_fast_in_one_line(tmp_path, capsys):
    from study.monte_carlo import main

    out = tmp_path / "mc"
    started = time.monotonic()
    assert main(MC_ARGS + ["--out", str(out), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert time.monotonic() - started < 10
    assert "--scheduler tcp://127.0.0.1:1: cannot connect" in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_a_scheduler_that_does_not_answer_times_out_in_one_line(tmp_path, monkeypatch):
    """Past the connection check: Dask's Client is given a short timeout, and its failure is one line."""
    import distributed

    from study.montecarlo import engine as mc_engine

    seen = {}

    def client(address, timeout=None, **kwargs):
        seen["timeout"] = timeout
        raise OSError(f"Timed out trying to connect to {address} after {timeout}")

    monkeypatch.setattr(distributed, "Client", client)
    with pytest.raises(mc_engine.SchedulerUnreachable, match=r"--scheduler tcp://h:1: no answer within 5 s"):
        with mc_engine.executor(scheduler="tcp://h:1"):
            pass
    assert seen["timeout"] == "5s"


@pytest.mark.parametrize("where", ["a file", "under a file"])
def test_monte_carlo_out_a_file_is_one_line(tmp_path, capsys, where):
    from study.monte_carlo import main

    file = tmp_path / "file"
    file.write_text("mine")
    out = file if where == "a file" else file / "mc"
    assert main(MC_ARGS + ["--out", str(out)]) == 2
    assert f"--out {out}" in _one_line(capsys.readouterr().err)
    assert file.read_text() == "mine"


def test_monte_carlo_read_only_out_is_one_line(tmp_path, monkeypatch, capsys):
    from study.monte_carlo import main

    def read_only(fd):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr("study.atomic.os.fsync", read_only)
    out = tmp_path / "mc"
    assert main(MC_ARGS + ["--out", str(out)]) == 2
    assert "Read-only file system" in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_monte_carlo_disk_full_is_one_line_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    from study.montecarlo import store as mc_store
    from study.monte_carlo import main

    original = mc_store.replacing

    def full(path, *args, **kwargs):
        if str(path).endswith(".parquet"):
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return original(path, *args, **kwargs)

    monkeypatch.setattr(mc_store, "replacing", full)
    out = tmp_path / "mc"
    assert main(MC_ARGS + ["--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{out}/chunks/" in line and "No space left on device" in line
    assert not out.exists()


def test_an_importance_pilot_without_failures_is_one_line(tmp_path, monkeypatch, capsys):
    import study.montecarlo.missions
    from study.monte_carlo import main

    monkeypatch.setattr(study.montecarlo.missions, "mission_success", lambda mission, draws, bounds: np.ones(len(draws["step_s"]), bool))
    out = tmp_path / "mc"
    assert main(MC_ARGS + ["--out", str(out), "--importance", "1", "--pilot", "8"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "--importance 1: the pilot run (8 draws" in line and "0 failures" in line
    assert not out.exists()


def test_a_corrupt_manifest_is_one_line(tmp_path, capsys):
    from study.monte_carlo import main

    out = tmp_path / "mc"
    assert main(MC_ARGS + ["--out", str(out)]) == 0
    (out / "manifest.json").write_text("{")
    before = _tree(out)
    capsys.readouterr()
    assert main(MC_ARGS + ["--out", str(out)]) == 2
    assert f"{out}/manifest.json does not read" in _one_line(capsys.readouterr().err)
    assert _tree(out) == before


def test_the_study_names_the_users_out_not_its_staging_directory(tmp_path, monkeypatch, capsys):
    """A figure drawn in a forked helper (robustness figures) on a full disk, and the staging directory
    that cannot be made: the message names --out, never the hidden .<name>.staging-<pid>."""
    from study.background import map_forked

    def figures(gains, out_dir, **kwargs):
        def draw(index):
            raise OSError(errno.ENOSPC, "No space left on device", str(Path(out_dir) / f"figure{index}.png"))

        map_forked(draw, [0, 1], 2)

    monkeypatch.setattr("study.montecarlo.robustness.robustness_section", figures)
    out = tmp_path / "report"
    assert reproduce.main(["--quick", "--only", "robustness", "--no-render", "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{out}/figure" in line and "No space left on device" in line and ".staging" not in line
    assert not out.exists() and _siblings(out) == []

    original = Path.mkdir

    def full(self, *args, **kwargs):
        if self.name.startswith(".report.staging-"):
            raise OSError(errno.ENOSPC, "No space left on device", str(self))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", full)
    assert _reproduce(out) == 2
    line = _one_line(capsys.readouterr().err)
    assert "No space left on device" in line and ".staging" not in line


def test_a_missing_figure_file_is_named_as_missing(tmp_path):
    from types import SimpleNamespace

    from study.report.base import ReportError
    from study.report.robustness import _figures_html

    report = SimpleNamespace(results_path=tmp_path / "results.json", strict=True)
    with pytest.raises(ReportError) as error:
        _figures_html(report, {"figures": {"sweep": "robustness_sweep.png"}})
    assert "robustness_sweep.png, named in results.json, is missing from" in str(error.value)
    assert "is not in results.json" not in str(error.value)


# ---------------------------------------------------------------- 7. Ctrl-C is never swallowed
def _swallowed_sigint(config, results):
    """A section during which SIGINT lands in a weakref callback (as in an import lock's): the handler's
    exception is printed as "Exception ignored in ..." and dropped, and the section returns normally."""
    class Thing:
        pass

    thing = Thing()
    ref = weakref.ref(thing, lambda _: signal.raise_signal(signal.SIGINT))   # noqa: F841
    del thing
    return JsonResult({"finished": True})


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_swallowed_sigint_still_ends_the_run_and_keeps_the_previous_output(tmp_path, monkeypatch, capsys):
    out = tmp_path / "report"
    assert _reproduce(out) == 0
    before = _tree(out)
    sections = tuple(dataclasses.replace(s, run=_swallowed_sigint) if s.name == "linearization" else s
                     for s in reproduce.SECTIONS)
    monkeypatch.setattr(reproduce, "SECTIONS", sections)
    capsys.readouterr()
    assert _reproduce(out) == 130
    # The handler's exception was swallowed ("Exception ignored in ...", pytest's unraisable hook here);
    # the signal was not.
    assert f"interrupted (SIGINT): {out} kept as it was" in capsys.readouterr().err
    assert _tree(out) == before and _siblings(out) == []


def test_the_swap_is_abandoned_when_the_check_sees_a_signal(tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    write_text(out / MARKER, json.dumps({"tool": "study.reproduce", "files": ["results.json"]}))
    write_text(out / "results.json", "old")
    before = _tree(out)
    staged = StagedDirectory(out)
    write_text(staged.path / "results.json", "new")

    class Stop(BaseException):
        pass

    def check():
        raise Stop

    with pytest.raises(Stop):
        staged.commit({"run": "x"}, check=check)
    assert not staged.committed
    staged.discard()
    assert _tree(out) == before and _siblings(out) == []


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_swallowed_sigint_stops_the_monte_carlo(tmp_path, monkeypatch, capsys):
    from study.montecarlo import engine as mc_engine
    from study.monte_carlo import main

    original = mc_engine.chunk_result

    def swallowing(*args):
        _swallowed_sigint(None, None)
        return original(*args)

    monkeypatch.setattr(mc_engine, "chunk_result", swallowing)
    out = tmp_path / "mc"
    assert main(MC_ARGS + ["--out", str(out)]) == 130
    assert "interrupted (SIGINT)" in capsys.readouterr().err
    assert not (out / "summary.json").exists()


def test_staged_directory_refuses_a_foreign_folder_directly(tmp_path):
    (tmp_path / "x.json").write_text("{}")
    with pytest.raises(OutputError, match="not an output of this study"):
        StagedDirectory(tmp_path)
