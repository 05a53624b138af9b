"""Batch (numpy) integration agrees with Drake's Simulator on the same Wiring."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from aurv_drake.batch import simulate_batch
from aurv_drake.blocks import Block, Port, Wiring, build_symbolic_system
from aurv_drake.parameters import InfanteParameters
from aurv_drake.plant import vehicle_block

GAIN_STERN = np.array([-0.6, -0.4, -0.3])   # a stabilizing test gain, not a design
GAIN_RUDDER = np.array([-1.0, -2.0, -1.5])


def _wiring(parameters):
    vehicle = vehicle_block(parameters, initial_state=(0, 0, 0, 0, 0, 0.3, 0, 0, 10))

    def law(t, x, inputs, ops):
        s = inputs["state"]
        pitch_ref = 0.3 * ops.tanh(0.1 * (s[8] - 5.0)) + ops.atan(s[0] / 2.0)
        stern = -(GAIN_STERN[0] * s[0] + GAIN_STERN[1] * s[1] + GAIN_STERN[2] * (s[2] - pitch_ref))
        rudder = -(GAIN_RUDDER[0] * s[3] + GAIN_RUDDER[1] * s[4] + GAIN_RUDDER[2] * s[5])
        return {"stern": [ops.clip(stern, -0.4, 0.4)], "rudder": [ops.clip(rudder, -0.4, 0.4)]}

    control = Block("control", (Port("state", 9),), (Port("stern", 1), Port("rudder", 1)), law)
    return Wiring((vehicle, control), (("vehicle.state", "control.state"),
                                       ("control.stern", "vehicle.stern_angle"),
                                       ("control.rudder", "vehicle.rudder_angle")))


def _drake_final_state(parameters, duration):
    loop = build_symbolic_system(_wiring(parameters), logged_outputs=[])
    simulator = Simulator(loop.system)
    simulator.get_mutable_context().SetContinuousState(_wiring(parameters).initial_state)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(1e-8)
    simulator.AdvanceTo(duration)
    return simulator.get_context().get_continuous_state_vector().CopyToVector()


def test_batch_matches_drake_on_sample_draws():
    rng = np.random.default_rng(7)
    factors = {name: rng.uniform(0.8, 1.2, 3) for name in ("Zwdot", "Mqdot", "Zw", "Mq", "Yv", "Nr", "Nds")}
    batch_params = InfanteParameters().scaled(factors)
    result = simulate_batch(_wiring(batch_params), 60.0, 3, rtol=1e-8, atol=1e-10, sample_period=60.0)
    assert not result.failed.any()
    for i in range(3):
        draw = InfanteParameters().scaled({k: float(v[i]) for k, v in factors.items()})
        np.testing.assert_allclose(result.states[-1, :, i], _drake_final_state(draw, 60.0), atol=2e-5)


def test_diverging_draw_is_frozen_and_flagged():
    params = InfanteParameters().scaled(Mds=np.array([1.0, -1.0]))  # second draw: stern reversed
    result = simulate_batch(_wiring(params), 200.0, 2,
                            bounds=lambda x: (np.abs(x[2]) < 1.2) & (np.abs(x[8] - 10) < 30))
    assert result.failed.tolist() == [False, True]
    assert np.isfinite(result.failure_time[1]) and np.isinf(result.failure_time[0])
    assert np.all(np.isfinite(result.states))


def test_bad_arguments_rejected():
    with pytest.raises(ValueError, match="duration"):
        simulate_batch(_wiring(InfanteParameters()), -1.0, 1)
    with pytest.raises(ValueError, match="batch"):
        simulate_batch(_wiring(InfanteParameters()), 1.0, 0)


def test_wiring_insert_and_replace():
    from aurv_drake.disturbances import CurrentSettings, NoiseSettings, measurement_noise_block, ocean_current_block
    from aurv_drake.ops import NUMPY
    params = InfanteParameters()
    wiring = _wiring(params)
    noisy = wiring.with_inserted(measurement_noise_block(NoiseSettings(std=(0.5,), indices=(8,)), 9),
                                 "vehicle.state", "clean", "measured")
    assert ("sensor_noise.measured", "control.state") in noisy.connections
    drifting = noisy.with_blocks(
        [vehicle_block(params, initial_state=wiring.block("vehicle").initial_state, with_current=True),
         ocean_current_block(CurrentSettings(constant=(0.0, 0.3, 0.0)))],
        [("current.current", "vehicle.current")])
    xdot, _ = drifting.evaluate(0.0, drifting.initial_state, ops=NUMPY)
    xdot0, _ = wiring.evaluate(0.0, wiring.initial_state, ops=NUMPY)
    assert xdot[7] == pytest.approx(xdot0[7] + 0.3)


# ---------------------------------------------------------------- one definition per metric
def _mission_series(t, batch=3, seed=11):
    """A batch of Fig. 9-like trajectories: approach from 100 m, then offsets, depth excursions, fins."""
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(0.1, 1.5, (batch, 1))
    cross = np.maximum(100.0 - 2.0 * t, 0.0) + offsets * np.sin(0.01 * t) + 0.05 * rng.normal(size=(batch, t.size))
    depth = 10.0 + 0.3 * np.exp(-t / 30.0) * np.sin(0.2 * t) + rng.uniform(0.0, 0.05, (batch, 1))
    return {
        "cross_track_error": cross,
        "along_track_error": 0.01 * rng.normal(size=(batch, t.size)),
        "depth": depth,
        "desired_depth": np.full((batch, t.size), 10.0),
        "heading_error": 0.2 * np.exp(-t / 20.0) + 1e-3 * rng.normal(size=(batch, t.size)),
        "stern_angle": 0.05 * np.tanh(t / 50.0) + 1e-3 * rng.normal(size=(batch, t.size)),
        "rudder_angle": 0.3 * np.exp(-t / 40.0) + 2e-3 * rng.normal(size=(batch, t.size)),
    }


def test_every_mission_metric_is_the_same_on_both_paths():
    """The same trajectories through the single-mission path (aurv_drake.metrics.scenario_metrics) and
    the batch path (monte_carlo.MissionMetrics on line, and metrics_from_series) give the same metrics."""
    from types import SimpleNamespace

    from aurv_drake.metrics import scenario_metrics
    from aurv_drake.monte_carlo import METRIC_NAMES, MetricSpec, MissionMetrics, metrics_from_series
    from aurv_drake.scenarios import CircleScenario, YawStepsScenario

    circle = CircleScenario()
    t = np.arange(0.0, circle.duration_s + 1e-9, 0.5)
    batch = 3
    series = _mission_series(t, batch)
    spec = MetricSpec(circle.duration_s, circle.transient_s, ((circle.transient_s, circle.duration_s),))

    # Batch path, on line: one observation per sample, as integrate_fixed_step makes them.
    names = list(series)
    sources = {name: ("signals.y", i) for i, name in enumerate(names)}
    on_line = MissionMetrics(sources, spec, batch=batch, step_s=0.5)
    for k, tk in enumerate(t):
        on_line.observe(k, tk, None, {"signals.y": [series[name][:, k] for name in names]}, np.zeros(batch, bool))
    on_line = on_line.result()
    offline = metrics_from_series(t, series, spec)
    assert set(on_line) == set(offline) == set(METRIC_NAMES)
    assert "cross_track_rms_m" not in METRIC_NAMES          # the whole-run RMS is a single-mission key only

    # Single-mission path, one trajectory at a time; heading metrics on the Fig. 7 scenario.
    same_key = {"depth_iae": "depth_iae", "control_energy": "control_energy",
                "cross_track_rms_after_transient_m": "cross_track_rms_after_transient_m",
                "window_cross_track_max_m": "max_cross_track_after_transient_m",
                "window_depth_error_max_m": "max_depth_error_after_transient_m"}
    yaw = YawStepsScenario()
    for j in range(batch):
        run = {name: values[j] for name, values in series.items()}
        single = scenario_metrics(SimpleNamespace(scenario=circle, time=t, series=run))
        single_yaw = scenario_metrics(SimpleNamespace(scenario=yaw, time=t, series={
            "heading_error": run["heading_error"], "rudder_angle": run["rudder_angle"]}))
        for batch_key, single_key in same_key.items():
            assert on_line[batch_key][j] == pytest.approx(single[single_key], rel=1e-12), batch_key
            assert offline[batch_key][j] == pytest.approx(single[single_key], rel=1e-12), batch_key
        assert on_line["heading_iae"][j] == pytest.approx(single_yaw["iae"], rel=1e-12)
        assert offline["heading_iae"][j] == pytest.approx(single_yaw["iae"], rel=1e-12)
        # The whole-run RMS (cross_track_rms_m) differs from the after-transient one by the approach.
        assert single["cross_track_rms_m"] > 5 * single["cross_track_rms_after_transient_m"]
    # Every batch metric has a documented definition and unit in aurv_drake.metrics.
    from aurv_drake.metrics import METRIC_DEFINITIONS
    assert set(METRIC_NAMES) <= set(METRIC_DEFINITIONS)


def test_absent_signals_give_nan_on_both_paths():
    from aurv_drake.monte_carlo import MetricSpec, MissionMetrics, metrics_from_series

    t = np.arange(0.0, 20.0 + 1e-9, 0.5)
    spec = MetricSpec(20.0, 5.0)
    depth = {"depth": 10.0 + 0.1 * np.sin(t), "desired_depth": np.full_like(t, 10.0), "stern_angle": 0.01 * t}
    offline = metrics_from_series(t, depth, spec)
    on_line = MissionMetrics({name: ("p.y", i) for i, name in enumerate(depth)}, spec, 1, 0.5)
    for k, tk in enumerate(t):
        on_line.observe(k, tk, None, {"p.y": [depth[name][k:k + 1] for name in depth]}, np.zeros(1, bool))
    on_line = on_line.result()
    for key in ("heading_iae", "cross_track_rms_after_transient_m", "window_cross_track_max_m",
                "window_depth_error_max_m"):                # no depth windows in the spec either
        assert math.isnan(offline[key]) and math.isnan(on_line[key][0]), key
    # ∫ |0.1 sin t| dt and ∫ (0.01 t)² dt on the 0.5 s grid (trapezoid), both paths.
    expected_iae = np.trapezoid(np.abs(0.1 * np.sin(t)), t)
    assert offline["depth_iae"] == pytest.approx(expected_iae, rel=1e-12)
    assert on_line["depth_iae"][0] == pytest.approx(expected_iae, rel=1e-12)
    assert offline["control_energy"] == pytest.approx(np.trapezoid((0.01 * t) ** 2, t), rel=1e-12)
