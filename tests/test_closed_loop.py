"""Closed loops of Figs. 5-9: both realizations agree, the missions meet stated bounds,
failures raise, and the paper's printed horizontal gain behaves as reported.

Gains: "proposed" is the robust design of aurv_drake.design.synthesis on the ±10 %
polytope (aurv_drake.simulation.proposed_gains); "paper" is aurv_drake.model.paper's K.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from aurv_drake.fast.compiled import compile_loop
from aurv_drake.model.controllers import FinLimits
from aurv_drake.loops.diagrams import gain_controllers, scenario_loop
from aurv_drake.loops.scenarios import (
    CircleScenario,
    DepthSineScenario,
    DepthStepsScenario,
    IntegratorSettings,
    SplineScenario,
    YawStepsScenario,
)
from aurv_drake.loops.scenario_files import load_scenario
from aurv_drake.simulation import (
    SimulationDiverged,
    paper_gains,
    path_following_max_real_part,
    proposed_gains,
    simulate,
)
from aurv_drake.model import paper
from study.bench.mission import time_mission_3d
from study.paper.scenario_runs import scenarios_section

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.fixture(scope="module")
def gains():
    return proposed_gains()


@pytest.fixture(scope="module")
def proposed(gains):
    return gain_controllers(gains)


@pytest.fixture(scope="module")
def printed():
    return gain_controllers(paper_gains())


# ---------------------------------------------------------------- realizations agree
@pytest.mark.parametrize("scenario", [
    dataclasses.replace(CircleScenario(), duration_s=200.0),
    DepthStepsScenario(),
    dataclasses.replace(SplineScenario(), duration_s=80.0),
], ids=lambda s: s.name)
def test_fast_and_readable_paths_agree(scenario, proposed):
    """Our RK3 on the compiled loop against Drake's RK3 on the readable Diagram: two error-controlled
    integrators at the default accuracy 1e-5, so they agree to integration error, not bit for bit.
    Measured against RK5 at 1e-10: ours within 1.4e-5 (depth steps) and 1.8e-5 (spline), Drake's
    within 8.4e-6 and 1.3e-5; the two differ by at most 1.3e-5 (m, rad, m/s, rad/s).  5e-5 allows
    for 3x that."""
    fast = simulate(scenario, proposed, fast=True)
    readable = simulate(scenario, proposed, fast=False)
    np.testing.assert_array_equal(fast.time, readable.time)
    assert set(fast.series) == set(readable.series)
    for name in fast.series:
        np.testing.assert_allclose(fast[name], readable[name], rtol=0, atol=5e-5, err_msg=name)


def test_ocean_current_input_on_both_paths(proposed):
    scenario = dataclasses.replace(CircleScenario(), duration_s=60.0)
    current = {"current": [0.2, -0.1, 0.0]}
    fast = simulate(scenario, proposed, exported_input_values=current)
    readable = simulate(scenario, proposed, fast=False, exported_input_values=current)
    np.testing.assert_allclose(fast["x"], readable["x"], atol=1e-7)
    still = simulate(scenario, proposed)
    drift = np.hypot(fast["x"] - still["x"], fast["y"] - still["y"])
    assert np.max(drift) > 1.0  # the current moved the vehicle (the guidance then compensates)


def test_default_integrator_is_within_its_tolerance(proposed):
    """Default RK3 (accuracy 1e-5) against RK5 at accuracy 1e-9 on the 600 s circle."""
    default = simulate(CircleScenario(), proposed)
    tight = simulate(dataclasses.replace(CircleScenario(), integrator=IntegratorSettings(
        scheme="runge_kutta5", target_accuracy=1e-9, max_step_s=0.25, sample_period_s=0.5)), proposed)
    for name in ("x", "y", "depth"):
        np.testing.assert_allclose(default[name], tight[name], atol=2e-3, err_msg=name)
    np.testing.assert_allclose(default["rudder_angle"], tight["rudder_angle"], atol=1e-3)


@TemplateSystem.define("StandInController_")
def StandInController_(T):  # noqa: N802
    """A controller with its own state (like ANFSMC): δ = -0.01 ∫e - K (x - x_ref), e = last state error."""

    class Impl(LeafSystem_[T]):
        def _construct(self, gain, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._gain = np.asarray(gain, dtype=float)
            n = self._gain.size
            self.DeclareVectorInputPort("plane_state", n)
            self.DeclareVectorInputPort("reference", n)
            self.DeclareContinuousState(BasicVector_[T]([0.0]))
            self.DeclareVectorOutputPort("fin_command", 1, self._command)
            self.state_names = ("integral",)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._gain, converter=converter)

        def _command(self, context, output):
            state, reference = self.get_input_port(0).Eval(context), self.get_input_port(1).Eval(context)
            command = -context.get_continuous_state_vector()[0] * 0.01
            for i in range(self._gain.size):
                command = command - self._gain[i] * (state[i] - reference[i])
            output.SetFromVector(np.array([command]))

        def DoCalcTimeDerivatives(self, context, derivatives):  # noqa: N802
            n = self._gain.size
            error = self.get_input_port(0).Eval(context)[n - 1] - self.get_input_port(1).Eval(context)[n - 1]
            derivatives.get_mutable_vector().SetFromVector(np.array([error]))

    return Impl


def test_a_stateful_controller_drops_in():
    """Any Drake system with the interface (here with its own state, like ANFSMC) runs on both paths
    (two integrators at accuracy 1e-5: within 5e-5 m, as test_fast_and_readable_paths_agree; 1.3e-6 m
    measured)."""

    def controller(plane):
        system = StandInController_[None](proposed_gains()[plane])
        system.set_name("stand_in")
        return system

    scenario = dataclasses.replace(CircleScenario(), duration_s=100.0)
    fast = simulate(scenario, controller)
    readable = simulate(scenario, controller, fast=False)
    np.testing.assert_allclose(fast["cross_track_error"], readable["cross_track_error"], rtol=0, atol=5e-5)


# ---------------------------------------------------------------- missions
def _depth_hold_equilibrium(controller, scenario):
    """z - z_D at the depth-hold equilibrium, solved from the closed-loop RHS (independent of the simulator)."""
    loop = compile_loop(scenario_loop(dataclasses.replace(scenario, depth_steps=((0.0, 1.0, 6.0),)), controller))
    names = loop.state_names
    index = {name: i for i, name in enumerate(names)}

    def residual(unknowns):
        w, theta, delta, z_error = unknowns
        x = np.zeros(len(names))
        x[index["vertical_plant.w"]], x[index["vertical_plant.theta"]] = w, theta
        x[index["stern_servo.fin_angle"]], x[index["vertical_plant.z"]] = delta, 6.0 + z_error
        xdot = loop.rhs(10.0, x)
        return [xdot[index[n]] for n in ("vertical_plant.w", "vertical_plant.q", "vertical_plant.z",
                                         "stern_servo.fin_angle")]

    solution, info, ok, message = scipy.optimize.fsolve(residual, [0.0, 0.0, 0.0, 0.0], full_output=True)
    assert ok == 1, message
    return solution[3]


def test_depth_steps_settle_with_the_proposed_gain(proposed):
    scenario = DepthStepsScenario()
    run = simulate(scenario, proposed)
    from aurv_drake.loops.metrics import step_settling_times

    times = step_settling_times(run.time, run["depth_error"], scenario.settling_band_m,
                                [s[0] for s in scenario.depth_steps])
    assert all(t is not None and t <= 40.0 for t in times), times   # within 0.1 m in 40 s
    assert abs(run["depth_error"][-1]) <= 0.1
    # The type-0 inner loop leaves a small offset: the equilibrium of the loop.
    assert run["depth_error"][-1] == pytest.approx(_depth_hold_equilibrium(proposed, scenario), abs=1e-3)
    assert np.max(run["depth"][(run.time >= 200) & (run.time < 400)]) <= 8.0 + scenario.settling_band_m


def test_depth_steps_with_the_paper_gain_keep_a_steady_offset(printed):
    """The printed vertical gain is stable but ~4x weaker: about 0.4 m steady depth error."""
    scenario = DepthStepsScenario()
    run = simulate(scenario, printed)
    expected = _depth_hold_equilibrium(printed, scenario)
    assert 0.3 < abs(expected) < 0.6
    assert run["depth_error"][-1] == pytest.approx(expected, abs=5e-3)


def test_depth_sine_is_tracked(proposed):
    run = simulate(DepthSineScenario(), proposed)
    assert np.max(np.abs(run["depth_error"][run.time >= 100.0])) <= 0.8  # of a 2 m amplitude


def test_yaw_steps_settle(proposed):
    scenario = YawStepsScenario()
    run = simulate(scenario, proposed)
    from aurv_drake.loops.metrics import settling_time

    assert settling_time(run.time, run["heading_error"], scenario.settling_band_rad,
                         [s[0] for s in scenario.heading_steps]) <= 30.0
    assert abs(run["heading_error"][-1]) <= 1e-3


def test_yaw_steps_with_the_paper_gain_survive_only_small_steps(printed):
    """Open-loop-unstable sway-yaw plant + rudder saturation: 0.2 rad steps settle, Fig. 7's 0.5 rad steps diverge."""
    scenario = YawStepsScenario()
    small = dataclasses.replace(scenario, heading_steps=((0.0, 200.0, 0.2), (200.0, 400.0, 0.4),
                                                         (400.0, 600.0, 0.3)))
    run = simulate(small, printed)
    assert abs(run["heading_error"][-1]) <= 1e-3
    with pytest.raises(SimulationDiverged, match="fig7_yaw_steps"):
        simulate(scenario, printed)
    simulate(scenario, gain_controllers(proposed_gains()))  # the proposed gain handles them


def test_spline_is_followed(proposed):
    run = simulate(SplineScenario(), proposed)
    after = run.time >= SplineScenario().transient_s
    assert np.max(np.abs(run["cross_track_error"][after])) <= 2.5
    assert abs(run["cross_track_error"][-1]) <= 0.5


def test_circle_is_followed_with_the_proposed_gain(proposed):
    scenario = CircleScenario()
    run = simulate(scenario, proposed)
    after = run.time >= scenario.transient_s
    radius = np.hypot(run["x"], run["y"])
    assert np.max(np.abs(run["cross_track_error"][after])) <= 2.0
    assert np.max(np.abs(radius[after] - scenario.radius_m)) <= 2.0
    assert np.max(np.abs(run["depth"][after] - scenario.depth_m)) <= 0.1
    assert np.max(np.abs(run["rudder_angle"])) <= scenario.fins.max_angle_rad + 1e-3


def test_circle_with_the_paper_gain_fails_with_realistic_fins(printed):
    with pytest.raises(SimulationDiverged, match="fig9_circle_3d"):
        simulate(CircleScenario(), printed)


def test_circle_with_the_paper_gain_works_with_ideal_fins_in_a_narrow_heading_gain_window(printed):
    """Ideal fins (±0.4 rad) and K_ψ = 2: the printed K follows the circle; the servo, not the rudder, breaks it."""
    scenario = load_scenario(SCENARIO_DIR / "fig9_circle_3d_paper_gain_window.yaml")
    assert scenario.fins.ideal and scenario.fins.max_angle_rad == 0.4
    run = simulate(scenario, printed)
    after = run.time >= scenario.transient_s
    assert abs(run["cross_track_error"][-1]) <= 0.1
    assert np.max(np.abs(run["cross_track_error"][after])) <= 0.1
    assert np.max(np.abs(run["rudder_angle"])) <= 0.4 + 1e-9          # within the physical travel
    for heading_gain in (1.0, 3.0):                                  # outside the window: diverges
        with pytest.raises(SimulationDiverged):
            simulate(dataclasses.replace(scenario, heading_gain_per_s=heading_gain), printed)
    with pytest.raises(SimulationDiverged):                          # same K_ψ behind the slow servo
        simulate(dataclasses.replace(scenario, fins=FinLimits()), printed)


def test_linear_path_following_loop(printed, proposed):
    """Straight-path linearization: the printed gain is unstable with the default servo for every K_ψ
    tried; only a fast servo opens a narrow window near K_ψ = 2.5, ten times the yaw cascade's bound."""
    for heading_gain in (0.25, 0.5, 1.0, 2.0, 2.5, 3.0):
        assert path_following_max_real_part(printed, heading_gain) > 0.05
    fast = FinLimits(math.pi / 2, 10.0, 0.05)
    assert path_following_max_real_part(printed, 2.5, fast) < 0
    assert path_following_max_real_part(printed, 1.0, fast) > 0
    assert path_following_max_real_part(proposed, CircleScenario().heading_gain_per_s) < -0.02
    from aurv_drake.design.synthesis import cascade_stable_yaw_gain_range

    lo, _ = cascade_stable_yaw_gain_range(paper.HORIZONTAL["H"], paper.HORIZONTAL["G"], paper.HORIZONTAL["K"])
    assert 0.15 < lo < 0.3


# ---------------------------------------------------------------- failures
def test_an_unstable_loop_raises_instead_of_returning(gains):
    flipped = gain_controllers({"vertical": -np.asarray(gains["vertical"]), "horizontal": gains["horizontal"]})
    with pytest.raises(SimulationDiverged, match="fig5_depth_steps"):
        simulate(DepthStepsScenario(), flipped)


def test_an_integrator_failure_raises(proposed):
    unstable_steps = IntegratorSettings(scheme="runge_kutta2", max_step_s=2.0, sample_period_s=2.0)
    with pytest.raises(SimulationDiverged):
        simulate(dataclasses.replace(CircleScenario(), integrator=unstable_steps), proposed)


# ---------------------------------------------------------------- study entry points
def test_scenarios_section(gains):
    section = scenarios_section(gains)
    assert set(section) == {"fig5_depth_steps", "fig6_depth_sine", "fig7_yaw_steps", "fig8_spline",
                            "fig9_circle_3d"}
    for name, by_controller in section.items():
        assert set(by_controller) == {"proposed", "paper_gain"}
        assert by_controller["proposed"]["failed"] is False
    assert section["fig5_depth_steps"]["proposed"]["settling_time_s"] <= 40.0
    assert section["fig9_circle_3d"]["proposed"]["final_depth_error_m"] <= 0.1
    # Fig. 7's 0.5 rad steps saturate the printed gain's rudder on the open-loop unstable sway-yaw plant.
    for name in ("fig7_yaw_steps", "fig8_spline", "fig9_circle_3d"):
        assert section[name]["paper_gain"]["failed"] is True
        assert name in section[name]["paper_gain"]["error"]


def test_path_geometry(proposed):
    from aurv_drake.simulation import path_geometry

    circle = path_geometry(CircleScenario())
    np.testing.assert_allclose(np.hypot(circle["x"], circle["y"]), paper.CIRCLE["radius"])
    assert np.all(circle["z"] == paper.CIRCLE["depth"])
    run = simulate(dataclasses.replace(SplineScenario(), duration_s=40.0), proposed)
    spline = path_geometry(run.scenario, run)
    assert (spline["x"][0], spline["y"][0]) == (0.0, 0.0)
    assert spline["x"][-1] == pytest.approx(run["path_x"][-1]) and spline["y"][-1] == pytest.approx(run["path_y"][-1])
    assert path_geometry(DepthStepsScenario()) is None


def test_time_mission_3d(gains, monkeypatch):
    """The benchmark helper times complete circle missions and returns their median.

    The clock and the simulator are stand-ins: no wall time is compared here;
    the 600 s mission's speed is ``mission_3d_600s_seconds`` of ``python -m study.benchmark``.
    """
    import types

    import study.bench.mission as mission

    runs = []
    monkeypatch.setattr(mission, "simulate", lambda scenario, controller, fast: runs.append((scenario, controller, fast)))
    ticks = iter([0.0, 0.5, 1.0, 3.0, 10.0, 10.25])  # three runs of 0.5 s, 2 s and 0.25 s
    monkeypatch.setattr(mission, "_time", types.SimpleNamespace(perf_counter=lambda: next(ticks)))
    assert time_mission_3d(repeats=3, gains=gains) == 0.5
    assert len(runs) == 5  # two untimed warm-ups (imports, the kernel compiled or loaded), then three timed runs
    assert all(scenario == CircleScenario() and scenario.duration_s == 600.0 and fast for scenario, _, fast in runs)
    with pytest.raises(ValueError, match="repeats"):
        time_mission_3d(repeats=0, gains=gains)
