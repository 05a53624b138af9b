"""Our mission integrator (aurv_drake.fast.missions) against Drake's and against the exact solution.

(a) Every paper scenario with every built-in controller: the fast path (our error-controlled RK3,
    ``simulate(...)``), Drake's ``Simulator`` with the same scheme and settings on the readable Diagram
    (``simulate(..., fast=False)``) and a tight reference (Drake's ``runge_kutta5`` at target accuracy
    1e-9) give the same scenario metrics within the integration error (tolerance below).
(b) ``integrate_mission`` run as plain Python is the compiled integrator's numbers bit for bit, is
    within its accuracy of the exact solution of a linear system, samples exactly at k · period, and
    reports each way a run stops.
(c) The results do not depend on the kernel cache (empty or warm).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numba
import numpy as np
import pytest

from aurv_drake.fast import missions
from aurv_drake.fast.missions import (COMPLETED, NON_FINITE, RHS_SIGNATURE, STALLED, STEP_TOO_SMALL,
                                      integrate_mission, run_mission)
from aurv_drake.loops import scenarios
from aurv_drake.loops.mission_metrics import scenario_metrics
from aurv_drake.loops.scenarios import IntegratorSettings
from aurv_drake.simulation import SimulationDiverged, simulate

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------- (a) every scenario and controller
def _scenario(key: str):
    """The paper's scenarios, shortened where the scenario allows (the metrics keep their windows)."""
    if key == "fig5":
        steps = scenarios.DepthStepsScenario().depth_steps[:2]          # two of the three steps
        return scenarios.DepthStepsScenario(duration_s=steps[-1][1], depth_steps=steps)
    if key == "fig6":
        return scenarios.DepthSineScenario(duration_s=400.0)             # the transient period and one more
    if key == "fig7":
        steps = scenarios.YawStepsScenario().heading_steps[:2]
        return scenarios.YawStepsScenario(duration_s=steps[-1][1], heading_steps=steps)
    if key == "fig8":
        return scenarios.SplineScenario()                                # 200 s already
    if key == "fig9":
        return scenarios.CircleScenario(duration_s=300.0)                # 150 s after the transient
    raise KeyError(key)


def _controller(key: str, scenario):
    """(scenario as flown, controller spec) of a built-in controller at the library's defaults (the kinds
    study/paper/setups.py flies with the ledger's tuned values)."""
    from aurv_drake.design.gains import paper_gains, proposed_gains
    from aurv_drake.loops.diagrams import gain_controllers
    from aurv_drake.model.anfsmc import anfsmc_controller_factory
    from aurv_drake.model.corrected import corrected_controllers, corrected_scenario

    if key == "proposed":
        return scenario, None                                           # simulate's default: the robust gain
    if key == "paper_gain":
        return scenario, gain_controllers(paper_gains())
    if key == "corrected":
        return corrected_scenario(scenario), corrected_controllers(proposed_gains())
    if key == "anfsmc":
        return scenario, anfsmc_controller_factory()
    raise KeyError(key)


REFERENCE = IntegratorSettings(scheme="runge_kutta5", target_accuracy=1e-9)
#: The printed gain leaves the safety bounds (|r| > 2 rad/s) in the horizontal plane on every
#: integrator (Section 5's known result; tests/test_closed_loop.py); compared as failures.
DIVERGING = {("fig7", "paper_gain"), ("fig8", "paper_gain"), ("fig9", "paper_gain")}
CASES = [pytest.param(s, c, marks=[pytest.mark.slow] if c == "anfsmc" or s == "fig9" else [], id=f"{s}-{c}")
         for s in ("fig5", "fig6", "fig7", "fig8", "fig9") for c in ("proposed", "paper_gain", "corrected", "anfsmc")]

# Tolerance.  Each path integrates at the scenarios' target accuracy (1e-5; 1e-3 when this was measured), so each metric
# carries an integration error; Drake's own error at these settings is |drake - reference|.  Ours may
# differ from Drake's result and from the reference by at most
#
#     FACTOR · (|drake - reference| + REL · |reference| + ABS) + one quantum
#
# i.e. our integrator is about as accurate as Drake's with the same scheme and settings.  REL covers a
# metric that Drake happens to get almost exactly right (then our own error, of the same size as Drake's
# elsewhere, is all that is left); ABS, in the metric's unit, the metrics that are zero up to rounding;
# the quantum, the metrics that count (fin reversals: 1) or are sample times (settling times: one
# sample period), which an integration error can move by one unit.  The ANFSMC loops chatter at accuracy
# 1e-3 on both RK3s (the fin rate rms after the transient: 8e-4 rad/s on either path, 2e-6 to 1e-4 in the
# reference): an integration error, the same on both, which the |drake - reference| term carries.
#
# Measured at the former default accuracy 1e-3, at the durations of _scenario: the largest of |ours - X| / (bound / FACTOR) over the metrics,
# X = Drake / reference, and the largest |ours - drake| relative to Drake's value:
#   fig5  proposed 0.05 / 0.17 (5.8e-4, control energy), paper_gain 0.12 / 0.64 (1.5e-3, max |fin|),
#         corrected 0.03 / 0.14 (3.3e-4), anfsmc 0.09 / 1.07 (6.0e-2: fin rate rms after the transient,
#         8.27e-4 against 7.80e-4 rad/s; the reference 2.5e-6)
#   fig6  proposed 0.03 / 0.11 (2.8e-4), paper_gain 0.32 / 0.58 (4.3e-3, max |fin|), corrected 0.02 / 0.11
#         (2.1e-4), anfsmc 0.07 / 1.05 (4.7e-2, fin rate rms after the transient)
#   fig7  proposed 0.00 / 0.05 (3.5e-5), corrected 0.04 / 0.08 (2.1e-3 of an ise of 8e-19), anfsmc
#         0.15 / 1.00 (4.6e-2, fin rate rms after the transient, 1.2e-7 rad/s)
#   fig8  proposed 0.00 / 0.80 (2.7e-5), corrected 0.65 / 1.42 (2.9e-2: final cross-track error, ours
#         1.084 m, Drake 1.117 m, reference 1.156 m), anfsmc 1.61 / 1.27 (2.5e-2, fin rate after the
#         transient: ours 8.81e-3, Drake 9.03e-3, reference 8.98e-3 rad/s)
#   fig9  proposed 0.00 / 0.17 (5.1e-5), corrected 0.00 / 0.85 (3.8e-5; 3 fin reversals after the transient
#         on both paths, 4 in the reference: within the quantum), anfsmc 0.16 / 1.09 (8.3e-2, stern rate
#         rms: 7.41e-4 against 6.84e-4 rad/s, reference 9.2e-5)
#   paper_gain on fig7, fig8, fig9: stopped by the same check (|r| > 2 rad/s at 40, 20 and 70 s) on all three.
# FACTOR = 3 leaves about a factor 2 over the largest (1.61).
FACTOR, REL, ABS = 3.0, 1e-2, 1e-6
#: Integrator steps of ours and Drake's RK3 at the same settings (measured: within 8 %, fig8 corrected).
STEPS_REL = 0.15


def _quantum(name: str, scenario) -> float:
    if "reversals" in name:
        return 1.0
    if "settling_time" in name:
        return scenario.integrator.sample_period_s
    return 0.0


def _agreement(metrics: dict, scenario) -> tuple[dict, list]:
    """``({"drake": r, "reference": r}, failures)``: per comparison the largest |ours - X| / (bound without
    its quantum, over FACTOR), and the metrics beyond the bound."""
    worst, failures = {"drake": 0.0, "reference": 0.0}, []
    for name, value in metrics["ours"].items():
        d, r = metrics["drake"][name], metrics["reference"][name]
        if value is None or d is None or r is None:        # e.g. a step that never settles: on every path
            if not (value is None and d is None and r is None):
                failures.append(f"{name}: ours {value}, drake {d}, reference {r}")
            continue
        scale = abs(d - r) + REL * abs(r) + ABS
        for label, other in (("drake", d), ("reference", r)):
            difference = abs(value - other)
            worst[label] = max(worst[label], max(0.0, difference - _quantum(name, scenario)) / scale)
            if not difference <= FACTOR * scale + _quantum(name, scenario):
                failures.append(f"{name}: ours {value!r}, {label} {other!r} (|diff| {difference:.3g} > "
                                f"{FACTOR * scale + _quantum(name, scenario):.3g})")
    return worst, failures


def _three_runs(scenario_key: str, controller_key: str):
    scenario, controller = _controller(controller_key, _scenario(scenario_key))
    runs = {}
    for label, kwargs in (("ours", {}), ("drake", {"fast": False})):
        runs[label] = _run(scenario, controller, **kwargs)
    runs["reference"] = _run(dataclasses.replace(scenario, integrator=REFERENCE), controller)
    return runs


def _run(scenario, controller, **kwargs):
    try:
        return simulate(scenario, controller, **kwargs)
    except SimulationDiverged as error:
        return error


@pytest.mark.parametrize("scenario_key, controller_key", CASES)
def test_our_integrator_agrees_with_drakes_within_the_integration_error(scenario_key, controller_key):
    runs = _three_runs(scenario_key, controller_key)
    if (scenario_key, controller_key) in DIVERGING:
        # Every integrator stops the run at the same health check, on the same quantity.
        found = []
        for label, run in runs.items():
            assert isinstance(run, SimulationDiverged), (label, run)
            match = re.search(r"(\|\w+\|) = [-\d.e+]+ \S+ exceeds .* at t = ([\d.]+) s", str(run))
            assert match, str(run)
            found.append(match.groups())
        assert found[0] == found[1] == found[2], found
        return
    ours, drake, reference = (runs[k] for k in ("ours", "drake", "reference"))
    for label, run in runs.items():
        assert not isinstance(run, Exception), (label, run)
    assert ours.fast and not drake.fast and ours.time.shape == drake.time.shape == reference.time.shape
    np.testing.assert_allclose(ours.time, drake.time, rtol=1e-15, atol=0)
    assert abs(ours.steps - drake.steps) <= STEPS_REL * drake.steps, (ours.steps, drake.steps)
    metrics = {label: scenario_metrics(run) for label, run in runs.items()}
    assert metrics["ours"].keys() == metrics["drake"].keys() == metrics["reference"].keys()
    _, failures = _agreement(metrics, reference.scenario)
    assert not failures, "\n".join(failures)


# ---------------------------------------------------------------- (b) the integrator itself
def _linear_rhs(t, x, c, out):
    """ẋ = A x, A = [[-a, -w], [w, -a]] (c = [a, w]): a decaying rotation."""
    out[0] = -c[0] * x[0] - c[1] * x[1]
    out[1] = c[1] * x[0] - c[0] * x[1]


def _linear_exact(t, x0, c):
    a, w = c
    decay, cos, sin = np.exp(-a * t), np.cos(w * t), np.sin(w * t)
    return np.array([decay * (cos * x0[0] - sin * x0[1]), decay * (sin * x0[0] + cos * x0[1])])


def _nan_after_one(t, x, c, out):
    out[0] = math.nan if t > 1.0 else -x[0]


def _jump_after_one(t, x, c, out):
    """0 up to t = 1 s, then 1e300: the error estimate of a step past 1 s never falls below the accuracy."""
    out[0] = 1e300 if t > 1.0 else 0.0


def _decay(t, x, c, out):
    out[0] = -x[0]


_COMPILED: dict = {}


def _compiled(rhs):
    """``rhs`` compiled to the loop kernels' signature (what run_mission and compiled_integrator() call)."""
    if rhs not in _COMPILED:
        _COMPILED[rhs] = numba.njit(RHS_SIGNATURE)(rhs)
    return _COMPILED[rhs]


def _python_run(rhs, c, x0, ends, *, sample_period_s, max_step_s, target_accuracy, max_steps_per_chunk):
    """:func:`run_mission`, with ``integrate_mission`` as plain Python on the Python ``rhs``."""
    ends, x0, c = (np.asarray(v, dtype=float) for v in (ends, x0, c))
    capacity = int(math.floor(ends[-1] / sample_period_s)) + 2
    times, states = np.empty(capacity), np.empty((capacity, x0.size))
    chunk_states, chunk_steps = np.empty((ends.size, x0.size)), np.zeros(ends.size, dtype=np.int64)
    info = np.zeros(5)
    integrate_mission(rhs, x0, c, ends, sample_period_s, max_step_s, target_accuracy, float(max_steps_per_chunk),
                      times, states, chunk_states, chunk_steps, info)
    samples, completed = int(info[1]), int(info[4])
    return missions.MissionRun(times=times[:samples].copy(), states=states[:samples].T.copy(), steps=int(info[2]),
                               chunk_states=chunk_states[:completed].copy(),
                               chunk_steps=chunk_steps[:completed].copy(), status=int(info[0]),
                               stop_time=float(info[3]))


def _both(rhs, c, x0, ends, **settings):
    python = _python_run(rhs, c, x0, ends, **settings)
    compiled = run_mission(_compiled(rhs), np.asarray(c, dtype=float), np.asarray(x0, dtype=float), ends,
                           **settings)
    for field in dataclasses.fields(missions.MissionRun):
        a, b = getattr(python, field.name), getattr(compiled, field.name)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=field.name)
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), field.name
    return compiled


@pytest.mark.parametrize("accuracy", [1e-3, 1e-6, 1e-9])
def test_plain_python_and_machine_code_integrate_a_linear_system_alike_and_near_its_exact_solution(accuracy):
    c, x0 = [0.3, 2.0], [1.0, -0.5]
    ends = [2.5, 5.0, 7.25]                                     # the last end off the sample grid
    period = 0.1
    run = _both(_linear_rhs, c, x0, ends, sample_period_s=period, max_step_s=0.5, target_accuracy=accuracy,
                max_steps_per_chunk=1e6)
    assert run.status == COMPLETED and run.stop_time == 7.25
    count = 73                                                  # 72 · 0.1 <= 7.25 < 73 · 0.1
    assert [k * period <= 7.25 for k in range(count + 2)] == [True] * count + [False] * 2
    np.testing.assert_array_equal(run.times, np.arange(count) * period)          # exactly k · period
    exact = np.stack([_linear_exact(t, x0, c) for t in run.times], axis=1)
    error = np.max(np.abs(run.states - exact))
    # The accuracy bounds each step's error estimate; over the run (93, 673 and 6,424 steps) the damped
    # rotation keeps the global error near it.  Measured, largest over the samples: 7.7e-4 (accuracy
    # 1e-3), 1.16e-6 (1e-6), 1.21e-9 (1e-9), so 0.77-1.21 times the accuracy: bound at twice it.
    assert 0.0 < error <= 2.0 * accuracy, error
    for end, state in zip(ends, run.chunk_states):                  # measured: 0.64-1.07 times the accuracy
        np.testing.assert_allclose(state, _linear_exact(end, x0, c), rtol=0, atol=2.0 * accuracy)
    assert run.chunk_steps.sum() == run.steps and (run.chunk_steps > 0).all()
    np.testing.assert_array_equal(run.states[:, 0], x0)


def test_the_last_sample_lands_on_the_end_where_end_over_period_rounds_down():
    """43 · 0.1 == 4.3 but 4.3 / 0.1 = 42.999...: the sample at 4.3 s is taken (the arrays once had room
    for 43 samples, and the machine code wrote the 44th past their end)."""
    assert 43 * 0.1 == 4.3 and math.floor(4.3 / 0.1) == 42
    run = _both(_decay, [], [1.0], [4.3], sample_period_s=0.1, max_step_s=0.1, target_accuracy=1e-6,
                max_steps_per_chunk=1e6)
    assert run.status == COMPLETED and run.times.size == 44 and run.times[-1] == 4.3
    np.testing.assert_array_equal(run.times, np.arange(44) * 0.1)
    np.testing.assert_allclose(run.states[0], np.exp(-run.times), rtol=0, atol=1e-6)


@pytest.mark.parametrize("rhs, status, settings", [
    (_nan_after_one, NON_FINITE, dict(max_step_s=0.5, max_steps_per_chunk=1e6)),
    (_jump_after_one, STEP_TOO_SMALL, dict(max_step_s=0.5, max_steps_per_chunk=1e6)),
    (_decay, STALLED, dict(max_step_s=0.01, max_steps_per_chunk=100)),
], ids=["non-finite", "step too small", "stalled"])
def test_every_way_a_mission_stops_is_reported(rhs, status, settings):
    run = _both(rhs, [], [1.0], [5.0, 10.0], sample_period_s=0.5, target_accuracy=1e-3, **settings)
    assert run.status == status and missions.STATUS_TEXT[status]
    assert run.chunk_states.shape == (0, 1) and run.chunk_steps.size == 0        # no chunk completed
    assert run.times[-1] <= run.stop_time and np.isfinite(run.states).all()
    if status == STALLED:
        # Step 101 of the chunk exceeds its budget of 100 (steps of at most 0.01 s, the first 0.001 s).
        assert run.steps == 101 and 0.9 < run.stop_time < 1.01
    else:
        # Both stop at t = 1 s, reached exactly (a sample time), where every later stage is bad.
        assert run.stop_time == 1.0 and run.times.tolist() == [0.0, 0.5, 1.0]


def test_run_mission_refuses_bad_arguments():
    rhs = _compiled(_decay)
    settings = dict(sample_period_s=0.5, max_step_s=0.5, target_accuracy=1e-3, max_steps_per_chunk=100)
    for ends in ([], [0.0, 1.0], [2.0, 1.0], [[1.0]]):
        with pytest.raises(ValueError, match="ends must increase"):
            run_mission(rhs, np.zeros(0), np.ones(1), ends, **settings)
    for name in ("sample_period_s", "max_step_s", "target_accuracy"):
        with pytest.raises(ValueError, match=name):
            run_mission(rhs, np.zeros(0), np.ones(1), [1.0], **dict(settings, **{name: 0.0}))


# ---------------------------------------------------------------- (c) the cache changes no number
_MISSION = textwrap.dedent("""\
    import sys
    import numpy as np
    from aurv_drake.loops.scenarios import DepthStepsScenario
    from aurv_drake.simulation import simulate
    run = simulate(DepthStepsScenario(duration_s=60.0))
    np.savez(sys.argv[1], time=run.time, state=run.state, steps=run.steps, **run.series)
    """)


@pytest.mark.slow
def test_results_do_not_depend_on_the_cache(tmp_path):
    """simulate() in a new process on an empty cache (everything compiled) and again on the now warm cache
    (everything loaded; no numba file is written again): identical arrays, and the same as this process's."""
    from aurv_drake.fast import kernels
    from aurv_drake.loops.scenarios import DepthStepsScenario

    cache = tmp_path / "cache"
    env = dict(os.environ, AURV_DRAKE_CACHE=str(cache), PYTHONPATH=str(ROOT))
    results, stamps = [], []
    for label in ("empty", "warm"):
        out = tmp_path / f"{label}.npz"
        done = subprocess.run([sys.executable, "-c", _MISSION, str(out)], cwd=ROOT, env=env, capture_output=True,
                              text=True, timeout=600)
        assert done.returncode == 0 and "KernelCacheWarning" not in done.stderr, done.stderr
        results.append(dict(np.load(out)))
        files = sorted((cache.glob("kernels-*/__pycache__/*.nb[ic]")))
        stamps.append([(f.name, f.stat().st_mtime_ns) for f in files])
    assert stamps[0] == stamps[1] and any(name.startswith("aurv_missions_") for name, _ in stamps[0]) \
        and any(name.startswith("aurv_rhs_") for name, _ in stamps[0])
    here = simulate(DepthStepsScenario(duration_s=60.0))
    results.append(dict(here.series, time=here.time, state=here.state, steps=np.array(here.steps)))
    assert results[0].keys() == results[1].keys() == results[2].keys()
    for name in results[0]:
        np.testing.assert_array_equal(results[0][name], results[1][name], err_msg=name)
        np.testing.assert_array_equal(results[0][name], results[2][name], err_msg=name)
    assert kernels.cache_directory() is not None
