"""The Monte Carlo engine: the same bits for any chunking or executor, resumable chunk store."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aurv_drake.fast.compiled import _BINARY, _UNARY
from aurv_drake.design.gains import proposed_gains
from aurv_drake.fast.integration import stable_candidates, step_candidates, step_from_passes
from aurv_drake.fast.monte_carlo import MetricSpec, unit_draws
from aurv_drake.loops.scenarios import CircleScenario
from study.montecarlo import engine as mc_engine
from study.montecarlo.engine import DrawnJob, ExplicitJob, plan_chunks, run_jobs
from study.montecarlo.store import ChunkStore, RunMismatch

SCENARIO = CircleScenario(duration_s=20.0, transient_s=10.0)
SPEC = MetricSpec(20.0, 10.0, ((10.0, 20.0),))


def _job(controller="gains", count=23, seed=4, percent=20.0, key=None):
    gains = proposed_gains() if controller != "anfsmc" else None
    return DrawnJob(key or f"circle/{controller}", SCENARIO, controller, SPEC, percent, count, seed, gains=gains)


def _same(a, b):
    assert a.keys() == b.keys()
    for key in a:
        assert a[key].keys() == b[key].keys()
        for name in a[key]:
            np.testing.assert_array_equal(a[key][name], b[key][name], err_msg=f"{key} {name}")
            assert a[key][name].tobytes() == b[key][name].tobytes(), f"{key} {name}"   # bits, NaNs included


def test_numpy_ufuncs_give_a_value_the_same_bits_wherever_it_sits_in_a_batch():
    """Every function the compiled loop emits (compiled._UNARY, _BINARY, arithmetic, where) is evaluated
    on 1,037 values at once and on slices of every length 1 ... 17 and 100 at odd offsets (SIMD bodies,
    masked tails and scalar paths): bit-identical.  (On this machine all are; if one were not, a draw's
    numbers would depend on its chunk.)"""
    rng = np.random.default_rng(0)
    x = rng.uniform(-3.0, 3.0, 1037)
    y = rng.uniform(0.1, 3.0, 1037)
    domains = {"np.arcsin": x / 3.0, "np.arccos": x / 3.0, "np.sqrt": np.abs(x), "np.log": np.abs(x) + 1e-3}
    cases = {name: (eval(name, {"np": np}), (domains.get(name, x),)) for name in _UNARY.values()}
    cases.update({name: (eval(name, {"np": np}), (x, y)) for name in _BINARY.values()})
    cases.update({"add": (np.add, (x, y)), "multiply": (np.multiply, (x, y)), "divide": (np.divide, (x, y)),
                  "power": (np.power, (y, x)), "square": (np.square, (x,)),
                  "where": (lambda a, b: np.where(a > 0, a, b), (x, y))})
    assert len(cases) >= 20
    for name, (function, args) in cases.items():
        whole = function(*args)
        for size in list(range(1, 18)) + [100]:
            for start in (0, 1, 3, 250, 1037 - size):
                part = function(*(a[start:start + size].copy() for a in args))
                assert part.tobytes() == whole[start:start + size].tobytes(), (name, size, start)
        stacked = function(*(np.stack([a, a[::-1]]) for a in args))[0]   # a row of a 2-D (states, batch) array
        assert stacked.tobytes() == whole.tobytes(), name


def test_draws_depend_on_the_seed_and_the_draw_index_only():
    whole = unit_draws(40, 9)
    np.testing.assert_array_equal(whole, np.random.default_rng(9).uniform(-1, 1, size=(40, 20)))  # the study's draws
    for start, stop in ((0, 1), (5, 17), (39, 40)):
        assert unit_draws(stop - start, 9, start=start).tobytes() == whole[start:stop].tobytes()
    assert not np.array_equal(unit_draws(5, 10), whole[:5])
    with pytest.raises(ValueError, match="start must be an integer >= 0"):
        unit_draws(3, 9, start=-1)


def test_pass_vectors_of_a_partition_combine_into_the_whole_batch_choice():
    rng = np.random.default_rng(3)
    eigenvalues = -rng.uniform(0.1, 12.0, (60, 5)) + 1j * rng.uniform(-3, 3, (60, 5))
    whole = stable_candidates(eigenvalues, 0.5)
    parts = [stable_candidates(eigenvalues[a:b], 0.5) for a, b in ((0, 7), (7, 40), (40, 60))]
    np.testing.assert_array_equal(np.logical_and.reduce(parts), whole)
    assert step_from_passes(whole, 0.5) == next(c for c, ok in zip(step_candidates(0.5), whole) if ok)
    with pytest.raises(ValueError, match="passes must have shape"):
        step_from_passes(whole[:3], 0.5)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["gains", "anfsmc"])
def test_chunk_size_does_not_change_a_bit(controller):
    """State feedback (K as batch parameters; chunks of 23, 5 and 1) and ANFSMC (its own 0.25 s step;
    chunks of 7, 3 and 1): one chunk, uneven chunks with a short last one, and single draws."""
    job = _job(controller, count=7 if controller == "anfsmc" else 23)
    runs = [run_jobs([job], chunk_size=size) for size in (job.count, 3 if controller == "anfsmc" else 5, 1)]
    for other in runs[1:]:
        _same(runs[0], other)
    assert runs[0][job.key]["failed"].shape == (job.count,)
    assert len(set(runs[0][job.key]["step_s"].tolist())) == 1


@pytest.mark.slow
def test_a_job_integrated_in_cache_sized_blocks_gives_the_same_bits(monkeypatch):
    """run_batch_job cuts a job into blocks of about block_draws(states) draws; ANFSMC (67 states),
    17 draws in blocks of 4 and in one."""
    from aurv_drake.fast import monte_carlo as mc

    job = mc.BatchJob(SCENARIO, "anfsmc", mc.factors_from_unit(unit_draws(17, 2), 20.0), SPEC)
    whole = mc.run_batch_job(job)
    monkeypatch.setattr(mc, "_MIN_BLOCK_DRAWS", 1)
    monkeypatch.setattr(mc, "_BLOCK_BYTES", 4 * 64 * 67)
    assert mc.block_draws(67) == 4 and mc.block_draws(12) == 22
    sizes, run_block = [], mc._run_block
    monkeypatch.setattr(mc, "_run_block", lambda part: sizes.append(part.batch) or run_block(part))
    blocks = mc.run_batch_job(job)
    assert sorted(sizes) == [4, 4, 4, 5]
    assert whole.keys() == blocks.keys()
    for name in whole:
        assert whole[name].tobytes() == blocks[name].tobytes(), name


def test_packing_chunks_of_several_jobs_into_one_batch_does_not_change_a_bit():
    """Two state feedbacks and two levels share one compiled loop: packed into shared batches or not."""
    from aurv_drake.design.gains import nominal_lqr_gain

    lqr = {plane: nominal_lqr_gain(plane) for plane in ("vertical", "horizontal")}
    jobs = [_job(count=9, percent=p, key=f"circle/proposed/p{p:g}") for p in (10.0, 20.0)]
    jobs += [DrawnJob(f"circle/lqr/p{p:g}", SCENARIO, "gains", SPEC, p, 9, 4, gains=lqr) for p in (10.0, 20.0)]
    single = run_jobs(jobs, chunk_size=9)
    steps = {job.key: ("rk3", 0.5) for job in jobs}
    tasks = mc_engine.pack_tasks(jobs, plan_chunks(jobs, 4), steps, 20)
    # 12 chunks (4, 4, 1 draws per job), one loop: tasks of <= 20 draws, 18 each
    assert [sum(b - a for _, a, b in task) for task in tasks] == [18, 18]
    _same(single, run_jobs(jobs, chunk_size=4, pack=20))
    _same(single, run_jobs(jobs, chunk_size=3, pack=1000))


def test_an_expensive_controller_is_not_packed_beyond_its_cap():
    """ANFSMC chunks of one loop and step go in tasks of at most its registry cap of draws, whatever ``pack``;
    the state feedbacks' up to ``pack``; the dearest tasks first."""
    from aurv_drake.loops import registry

    cap = registry.controller("anfsmc").max_task_draws
    jobs = [DrawnJob(f"circle/anfsmc/p{p:g}", SCENARIO, "anfsmc", SPEC, p, cap, 4) for p in (10.0, 20.0)]
    jobs += [_job(count=cap, percent=p, key=f"circle/proposed/p{p:g}") for p in (10.0, 20.0)]
    steps = {job.key: ("rk3", 0.25) for job in jobs}
    tasks = mc_engine.pack_tasks(jobs, plan_chunks(jobs, cap // 2), steps, 3 * cap)
    sizes = [(jobs[task[0][0]].controller, sum(b - a for _, a, b in task)) for task in tasks]
    assert sizes == [("anfsmc", cap), ("anfsmc", cap), ("gains", 2 * cap)]


def test_a_step_group_shares_the_step_of_all_its_draws():
    """Alone, 50 ±10 % draws of the circle take RK3 at 0.5 s and the ±20 % draws RK4; in one step group both
    take RK4 (the AND of their pass vectors), and the ±20 % job's numbers are unchanged."""
    from dataclasses import replace

    jobs = [_job(count=50, seed=1, percent=p, key=f"circle/p{p:g}") for p in (10.0, 20.0)]   # seed 1: one stiff draw
    alone = run_jobs(jobs, chunk_size=25)
    grouped = run_jobs([replace(job, step_group="circle") for job in jobs], chunk_size=25)
    assert [set(alone[job.key]["stages"]) for job in jobs] == [{3.0}, {4.0}]
    assert [set(grouped[job.key]["stages"]) for job in jobs] == [{4.0}, {4.0}]
    _same({"p20": alone["circle/p20"]}, {"p20": grouped["circle/p20"]})


def test_explicit_jobs_split_their_columns():
    drawn = _job(count=9)
    explicit = ExplicitJob("explicit", drawn.piece(0, 9))
    a = run_jobs([explicit], chunk_size=9)["explicit"]
    b = run_jobs([explicit], chunk_size=2)["explicit"]
    c = run_jobs([drawn], chunk_size=4)[drawn.key]
    for name in a:
        assert a[name].tobytes() == b[name].tobytes() == c[name].tobytes(), name


def test_plan_refuses_bad_chunks_and_duplicate_keys():
    job = _job(count=5)
    assert plan_chunks([job], 2) == [(0, 0, 2), (0, 2, 4), (0, 4, 5)]
    with pytest.raises(ValueError, match="chunk_size must be an integer >= 1"):
        plan_chunks([job], 0)
    with pytest.raises(ValueError, match="job keys must be distinct"):
        plan_chunks([job, job], 2)
    with pytest.raises(ValueError, match="DrawnJob.count"):
        _job(count=0)


def test_a_rerun_skips_finished_chunks_and_gives_the_same_result(tmp_path, monkeypatch):
    job = _job(count=12)
    first = run_jobs([job], chunk_size=4, store=ChunkStore(tmp_path, {"run": 1}))
    store = ChunkStore(tmp_path, {"run": 1})
    assert store.chunks(job.key) == [(0, 4), (4, 8), (8, 12)]
    assert set(store.steps()) == {job.key}
    store.path(job.key, 4, 8).unlink()            # as if the run had been stopped before this chunk
    calls = []
    original = mc_engine.chunk_result
    monkeypatch.setattr(mc_engine, "chunk_result",
                        lambda parts, *step: calls.extend((a, b) for _, a, b in parts) or original(parts, *step))
    passes = []
    monkeypatch.setattr(mc_engine, "chunk_passes", lambda *args: passes.append(args) or None)
    progress = []
    again = run_jobs([job], chunk_size=4, store=store, progress=lambda done, total: progress.append((done, total)))
    assert calls == [(4, 8)] and passes == []      # only the missing chunk; the step came from steps.json
    assert progress == [(8, 12), (12, 12)]
    _same(first, again)


def test_store_refuses_another_run_and_keeps_bits(tmp_path):
    ChunkStore(tmp_path, {"draws": 10, "seed": 1})
    with pytest.raises(RunMismatch, match=r"draws = 10, this run has draws = 20"):
        ChunkStore(tmp_path, {"draws": 20, "seed": 1})
    store = ChunkStore(tmp_path, {"draws": 10, "seed": 1})
    values = {"x": np.array([np.nan, np.inf, -0.0, 1e-310, 0.1 + 0.2]), "failed": np.array([True, False] * 2 + [True])}
    store.write("a/b", 5, 10, values)
    back = store.read("a/b", 5, 10)
    assert back["x"].tobytes() == values["x"].tobytes() and back["failed"].dtype == bool
    assert store.read("a/b", 0, 5) is None
    assert [p.name for p in store.path("a/b", 5, 10).parent.iterdir()] == ["0000000005-0000000010.parquet"]
    with pytest.raises(ValueError, match="expected \\(5,\\)"):
        store.write("a/b", 0, 5, {"x": np.zeros(4)})
    with pytest.raises(ValueError, match="job key"):
        store.path("../escape", 0, 1)
    assert json.loads((tmp_path / "manifest.json").read_text())["identity"] == {"draws": 10, "seed": 1}


@pytest.mark.slow
def test_local_cluster_gives_the_in_process_bits():
    """The default LocalCluster (two worker processes) against this process, other chunk sizes; with
    port 8787 (Dask's default for the scheduler's HTTP server) taken, it starts without a warning."""
    import socket
    import warnings

    jobs = [_job(count=30), _job("corrected", count=30, key="circle/corrected")]
    inline = run_jobs(jobs, chunk_size=30)
    with socket.socket() as taken, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            taken.bind(("", 8787))
        except OSError:
            pass                    # already taken by another process: the same situation
        cluster = run_jobs(jobs, chunk_size=7, workers=2, min_cluster_draws=0)
    _same(inline, cluster)
    assert not [w for w in caught if "8787" in str(w.message)], [str(w.message) for w in caught]


def test_cli_writes_the_summary_with_intervals(tmp_path, capsys):
    from study.monte_carlo import main

    out = tmp_path / "mc"
    args = ["--draws", "30", "--duration", "20", "--controllers", "proposed,lqr", "--percent", "10", "20",
            "--chunk-size", "8", "--out", str(out), "--interval", "exact"]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [case["percent"] for case in summary["cases"]] == [10.0, 20.0]
    entry = summary["cases"][1]["controllers"]["lqr"]
    assert entry["n"] == 30 and 0 <= entry["failure_probability_ci95"][0] <= entry["failure_probability"]
    assert entry["failure_probability_upper95"] <= entry["failure_probability_ci95"][1]
    rms = entry["metrics"]["cross_track_rms_after_transient_m"]
    assert rms["p05"] <= rms["median"] <= rms["p95"] and rms["p95_ci95"][0] <= rms["p95"] <= rms["p95_ci95"][1]
    assert "failure probability" in capsys.readouterr().out
    # Importance sampling toward the worst vertex: the weighted estimate, the unweighted statistics as proposal_*.
    assert main(args[:-4] + ["--out", str(tmp_path / "is"), "--importance", "1",
                             "--importance-direction", "worst_vertex"]) == 0
    tilted = json.loads((tmp_path / "is" / "summary.json").read_text())
    entry = tilted["cases"][0]["controllers"]["proposed"]
    assert entry["importance"]["n"] == 30 and "proposal_success_fraction" in entry
    assert sorted(abs(v) for v in tilted["importance"]["tilt"].values() if v) == [1.0] * 4
    # Bad input: one line naming the option.
    assert main(args[:-2] + ["--duration", "-1"]) == 2
    assert "--duration must be in (0, 1e5] s" in capsys.readouterr().err
