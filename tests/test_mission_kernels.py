"""A mission in machine code takes Drake's steps: the same samples, bit for bit, and the same step
count as Drake's Simulator (aurv_drake.fast.mission_kernels)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.symbolic import Variable, sqrt
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import SymbolicVectorSystem

from aurv_drake.model.anfsmc import anfsmc_controller_factory
from aurv_drake.fast.compiled import compile_loop
from aurv_drake.model.controllers import FinLimits
from aurv_drake.loops.diagrams import ScenarioLoop, gain_controllers, scenario_loop
from aurv_drake.design.gains import paper_gains, proposed_gains
from aurv_drake.fast.mission_kernels import COMPILE_AFTER_SIGHTINGS, mission_available, run_mission
from aurv_drake.loops.scenarios import (CircleScenario, DepthSineScenario, DepthStepsScenario, IntegratorSettings,
                                  SplineScenario, YawStepsScenario)
from aurv_drake.simulation import CHECK_INTERVAL_S, MAX_STEPS_PER_SECOND, SimulationDiverged, chunk_ends, simulate

_BUDGET = MAX_STEPS_PER_SECOND * CHECK_INTERVAL_S


def _symbolic_loop(state, dynamics):
    """A SymbolicVectorSystem alone (state 0 at t = 0), compiled."""
    builder = DiagramBuilder()
    system = builder.AddNamedSystem("symbolic", SymbolicVectorSystem(state=state, dynamics=dynamics, output=state))
    return compile_loop(ScenarioLoop(None, builder.Build(), {"symbolic": system}, {}), ports=())


def test_a_constant_rate_by_hand():
    """ẋ = 1 from 0, h_max = 0.5 s, samples every 0.5 s over 5 s: RK3 is exact and its error estimate
    0, so the steps are the first 0.05 s (0.1 h_max), then 0.25 s (grown 5x), then 0.2 s (cut to the
    sample at 0.5 s, which keeps the grown ideal step: 0.5 s), then nine of 0.5 s: 12 steps, 11
    samples x(t) = t, two chunks of 5 s -> one chunk."""
    x = Variable("x")
    compiled = _symbolic_loop([x], [1.0 + 0.0 * x])
    settings = IntegratorSettings(max_step_s=0.5, sample_period_s=0.5)
    run = run_mission(compiled, chunk_ends(5.0), settings, _BUDGET)
    assert run.steps == 12
    np.testing.assert_array_equal(run.times, np.arange(11) * 0.5)
    np.testing.assert_allclose(run.states[0], run.times, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(run.chunk_steps, [12])
    # Chunks ending at 2 and 5 s: the step that would pass 2 s is cut there (chunk end, no sample).
    run = run_mission(compiled, [2.0, 5.0], settings, _BUDGET)
    np.testing.assert_array_equal(run.times, np.arange(11) * 0.5)
    np.testing.assert_allclose(run.chunk_states[:, 0], [2.0, 5.0], rtol=0, atol=1e-15)
    assert run.chunk_steps.sum() == run.steps


_MISSIONS = {
    "fig5 proposed": lambda: (DepthStepsScenario(), gain_controllers(proposed_gains())),
    "fig6 paper gain": lambda: (DepthSineScenario(), gain_controllers(paper_gains())),
    "fig7 proposed": lambda: (YawStepsScenario(), gain_controllers(proposed_gains())),
    "fig8 ANFSMC": lambda: (SplineScenario(duration_s=120.0), anfsmc_controller_factory()),
    "fig9 ANFSMC": lambda: (CircleScenario(duration_s=60.0), anfsmc_controller_factory()),
    # a slow servo with a rate limit: the realistic condition's actuator
    "fig9 proposed, servo 0.5 s, 0.2 rad/s": lambda: (
        dataclasses.replace(CircleScenario(duration_s=120.0),
                            fins=FinLimits(max_angle_rad=0.4, max_rate_rad_s=0.2, time_constant_s=0.5)),
        gain_controllers(proposed_gains())),
    # h_max 0.1 s under 0.5 s samples: steps ended at t + h_max, not at a sample
    "fig9 corrected law, servo 0.1 s, h_max 0.1 s": lambda: _corrected_fig9_with_a_fast_servo(),
    # samples every 0.3 s and 12.7 s: chunk ends (5, 10, 12.7 s) between samples
    "fig5, samples 0.3 s, 12.7 s": lambda: (
        DepthStepsScenario(duration_s=12.7, integrator=IntegratorSettings(sample_period_s=0.3)),
        gain_controllers(proposed_gains())),
}


def _corrected_fig9_with_a_fast_servo():
    from aurv_drake.model.corrected import corrected_controllers, corrected_scenario

    scenario = corrected_scenario(CircleScenario(duration_s=60.0))
    scenario = dataclasses.replace(scenario, fins=FinLimits(max_angle_rad=0.4, max_rate_rad_s=None, time_constant_s=0.1),
                                   integrator=dataclasses.replace(scenario.integrator, max_step_s=0.1))
    return scenario, corrected_controllers(proposed_gains())


@pytest.mark.parametrize("name", list(_MISSIONS))
def test_a_mission_takes_drakes_steps(name, monkeypatch):
    """Every sample time, state and series and the step count: Drake's Simulator (AURV_DRAKE_JIT=0)
    against the mission kernel (=1); the chunk states are the samples at the chunk ends."""
    scenario, controller = _MISSIONS[name]()
    runs = {}
    for flag in ("0", "1"):
        monkeypatch.setenv("AURV_DRAKE_JIT", flag)
        runs[flag] = simulate(scenario, controller)
    drake, mission = runs["0"], runs["1"]
    assert mission.steps == drake.steps > 0
    np.testing.assert_array_equal(mission.time, drake.time)
    np.testing.assert_array_equal(mission.state, drake.state)
    for series in drake.series:
        np.testing.assert_array_equal(mission[series], drake[series], err_msg=series)
    compiled = compile_loop(scenario_loop(scenario, controller))
    ends = chunk_ends(scenario.duration_s)
    run = run_mission(compiled, ends, scenario.integrator, _BUDGET)
    assert int(run.chunk_steps.sum()) == run.steps == drake.steps
    for t, x in zip(ends, run.chunk_states):
        at = np.flatnonzero(run.times == t)
        if at.size:
            np.testing.assert_array_equal(x, run.states[:, at[0]])


def test_what_drake_would_decide_otherwise_goes_to_drake(monkeypatch):
    """sqrt of a negative mid-mission (Drake's evaluator throws, numba gives NaN) and a chunk over the
    step budget: no mission run, and simulate() raises what Drake's Simulator raises."""
    x = Variable("x")
    compiled = _symbolic_loop([x], [-sqrt(x + 1.0)])     # x + 1 = (1 - t/2)², then the sqrt of x + 1 < 0
    settings = IntegratorSettings()
    assert run_mission(compiled, chunk_ends(10.0), settings, _BUDGET) is None
    fig5 = compile_loop(scenario_loop(DepthStepsScenario(duration_s=20.0), gain_controllers(proposed_gains())))
    assert run_mission(fig5, chunk_ends(20.0), settings, _BUDGET) is not None
    assert run_mission(fig5, chunk_ends(20.0), settings, 5) is None    # Drake finishes the chunk first
    # Failing runs: the same error on either path.
    tight = DepthStepsScenario(duration_s=60.0)
    tight = dataclasses.replace(tight, bounds=dataclasses.replace(tight.bounds, max_abs_pitch_rad=0.05))
    errors = {}
    for flag in ("0", "1"):
        monkeypatch.setenv("AURV_DRAKE_JIT", flag)
        with pytest.raises(SimulationDiverged) as caught:
            simulate(tight)
        errors[flag] = str(caught.value)
    assert errors["0"] == errors["1"] and "pitch" in errors["0"]


def test_which_missions_get_a_kernel(monkeypatch, tmp_path):
    """Compiled on a loop's second sighting on this machine (markers in the kernel cache), then used;
    AURV_DRAKE_JIT forces either answer; another scheme is Drake's (and refused by run_mission)."""
    from aurv_drake.fast.kernels import compiled_functions

    monkeypatch.setenv("AURV_DRAKE_CACHE", str(tmp_path))
    monkeypatch.delenv("AURV_DRAKE_JIT", raising=False)
    compiled_functions.cache_clear()
    assert COMPILE_AFTER_SIGHTINGS == 2
    scenario = DepthStepsScenario(duration_s=10.0)
    compiled = compile_loop(scenario_loop(scenario, gain_controllers(proposed_gains())))
    assert not mission_available(compiled, scenario.integrator)          # first sighting
    assert mission_available(compiled, scenario.integrator)              # second: compile
    assert run_mission(compiled, chunk_ends(10.0), scenario.integrator, _BUDGET) is not None
    assert list(tmp_path.rglob("aurv_mission_*.ready"))
    assert mission_available(compiled, scenario.integrator)              # cached
    monkeypatch.setenv("AURV_DRAKE_JIT", "0")
    assert not mission_available(compiled, scenario.integrator)
    monkeypatch.setenv("AURV_DRAKE_JIT", "1")
    other = IntegratorSettings(scheme="runge_kutta2")
    assert not mission_available(compiled, other)
    with pytest.raises(ValueError, match="IntegratorSettings.scheme must be 'runge_kutta3'"):
        run_mission(compiled, chunk_ends(10.0), other, _BUDGET)
    with pytest.raises(ValueError, match="ends must increase from above 0 s"):
        run_mission(compiled, [5.0, 5.0], scenario.integrator, _BUDGET)
    compiled_functions.cache_clear()
