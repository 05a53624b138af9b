"""study.progress: one line per quarter, with count, rate and ETA computed from the elapsed time."""

from __future__ import annotations

import io

import numpy as np

from study.montecarlo.batches import run_batch_jobs
from aurv_drake.fast.monte_carlo import BatchJob, MetricSpec, factors_from_unit, unit_draws
from aurv_drake.loops.scenarios import CircleScenario
from aurv_drake.design.gains import proposed_gains
from study.progress import Progress


def test_text_states_count_rate_and_eta():
    meter = Progress("draws", 2000, stream=io.StringIO())
    # 600 done 15 s after the start: 40 /s, 1400 left -> 35 s.
    assert meter.text(600, now=meter.start + 15.0) == "draws 600/2000 (30 %), 40 /s, ETA 35 s"


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_one_line_per_quarter_on_a_terminal_and_none_in_a_log():
    terminal, log = _Terminal(), io.StringIO()
    meters = [Progress("draws", 100, stream=stream, indent="") for stream in (terminal, log)]
    for done in (10, 20, 25, 26, 60, 74, 75, 99, 100):
        for meter in meters:
            meter.update(done)
    lines = terminal.getvalue().replace("\r\x1b[K", "").splitlines()
    assert [line.split(" ")[1] for line in lines] == ["25/100", "60/100", "75/100", "100/100"]
    assert log.getvalue() == ""


def test_batch_jobs_report_every_finished_piece():
    """Pieces of 2 draws (``min_piece=1``): progress after each; a job of fewer than ``min_piece`` draws
    is one piece."""
    scenario = CircleScenario(duration_s=10.0, transient_s=5.0)
    job = BatchJob(scenario, "gains", factors_from_unit(unit_draws(6, 1), 10.0), MetricSpec(10.0, 5.0),
                   gains=proposed_gains())
    calls = []
    results = run_batch_jobs([job, job], chunks=3, processes=1, min_piece=1,
                             progress=lambda done, total: calls.append((done, total)))
    assert calls == [(2, 12), (4, 12), (6, 12), (8, 12), (10, 12), (12, 12)]
    np.testing.assert_array_equal(results[0]["cross_track_rms_after_transient_m"],
                                  results[1]["cross_track_rms_after_transient_m"])
    calls.clear()
    whole = run_batch_jobs([job], chunks=3, processes=1, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(6, 6)]
    for name, values in whole[0].items():
        assert values.tobytes() == results[0][name].tobytes(), name   # the cut changes no bit


def test_the_engine_reports_draws_done_after_every_task():
    from study.montecarlo.engine import DrawnJob, run_jobs

    scenario = CircleScenario(duration_s=10.0, transient_s=5.0)
    job = DrawnJob("circle", scenario, "gains", MetricSpec(10.0, 5.0), 10.0, 7, 1, gains=proposed_gains())
    calls = []
    run_jobs([job], chunk_size=3, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(0, 7), (3, 7), (6, 7), (7, 7)]   # once at the start, then per chunk (largest first)
