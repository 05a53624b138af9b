"""Robustness study (issue 7): batch Monte Carlo against Drake, determinism, section schema, LQR."""

import dataclasses
import json
import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from aurv_drake.model.anfsmc import anfsmc_controller_factory
from aurv_drake.fast.compiled import compile_loop, diagram_state_names
from aurv_drake.loops.diagrams import MakeCircle3DDiagram, ScenarioLoop, gain_controllers, scenario_loop
from aurv_drake.design.gains import nominal_lqr_gain
from aurv_drake.design.linearization import linearize_plane
from aurv_drake.fast.monte_carlo import (
    BatchJob,
    MetricSpec,
    MissionMetrics,
    choose_step,
    closed_loop_eigenvalues,
    factors_from_unit,
    integrate_fixed_step,
    metrics_from_series,
    run_batch_job,
    stability_function,
    unit_draws,
)
from aurv_drake.model.parameters import HYDRODYNAMIC_COEFFICIENTS, InfanteParameters
from aurv_drake.loops.scenarios import CircleScenario
from aurv_drake.simulation import SimulationDiverged, simulate
from aurv_drake.design.synthesis import default_weights
from study.montecarlo.robustness import (
    CONTROLLERS,
    DISTURBANCE_CASES,
    default_gains,
    disturbed_circle_loop,
    metric_spec,
    mission_scenarios,
    monte_carlo_draws,
    robustness_section,
    simulate_loop,
)

COMPARED = ("depth_iae", "cross_track_rms_after_transient_m", "control_energy", "window_cross_track_max_m")


@pytest.fixture(scope="module")
def gains():
    """A fixed gain for the integrator tests (independent of the tuning)."""
    return default_gains()


@pytest.fixture(scope="module")
def setup():
    """What the robustness study flies: the ledger's tuned controllers of its condition."""
    from study.paper.setups import ROBUSTNESS_CONDITION, condition_setup

    return condition_setup(ROBUSTNESS_CONDITION)


def _draw(factors, i):
    return InfanteParameters().scaled({name: float(values[i]) for name, values in factors.items()})


def _connections(diagram):
    """The Diagram's wires as ``{("source.port", "destination.port")}``."""
    return {(f"{src.get_name()}.{src.get_output_port(j).get_name()}",
             f"{dst.get_name()}.{dst.get_input_port(i).get_name()}")
            for (dst, i), (src, j) in diagram.connection_map().items()}


def _drake_metrics(scenario, controller, parameters, spec, fast=True):
    """Metrics of one Drake Simulator run, or None if it left the safety bounds."""
    try:
        run = simulate(scenario, controller, parameters=parameters, fast=fast)
    except SimulationDiverged:
        return None
    return metrics_from_series(run.time, run.series, spec)


def test_batch_matches_drake_on_sampled_draws_of_the_circle_mission(gains):
    """Fig. 9 mission, ±20 % on every coefficient: the batch (numpy, fixed step chosen from the
    spectrum) and Drake's Simulator (SymbolicVectorSystem, error-controlled RK3) agree draw by draw,
    including which draw aborts (seed 1, draw 1 loses yaw control at about 85 s)."""
    scenario = CircleScenario()
    spec = metric_spec(scenario)
    factors = factors_from_unit(unit_draws(4, seed=1), 20.0)
    K = {plane: np.repeat(np.asarray(k)[:, None], 4, axis=1) for plane, k in gains["proposed"].items()}
    batch = run_batch_job(BatchJob(scenario, "gains", factors, spec, gains=K))
    controller = gain_controllers(gains["proposed"])
    for i in range(4):
        drake = _drake_metrics(scenario, controller, _draw(factors, i), spec)
        assert batch["failed"][i] == (drake is None)
        if drake is None:
            assert 80.0 < batch["failure_time"][i] < 90.0
            continue
        for name in COMPARED:
            assert batch[name][i] == pytest.approx(drake[name], rel=3e-3), name
    assert batch["failed"].tolist() == [False, True, False, False]


def test_batch_matches_drake_for_anfsmc_and_the_readable_diagram(gains):
    """ANFSMC (67 states, possibly stiffer: the automatic step may drop below 0.5 s, depending on
    its tuned gains) and the readable Diagram of named systems on a shortened circle mission."""
    scenario = mission_scenarios(quick=True)["fig9_circle_3d"]
    spec = metric_spec(scenario)
    factors = factors_from_unit(unit_draws(3, seed=3), 10.0)
    batch = run_batch_job(BatchJob(scenario, "anfsmc", factors, spec))
    steps = set(batch["step_s"].tolist())
    assert len(steps) == 1 and (0.5 / steps.pop()).is_integer()  # one step for the batch, dividing 0.5 s
    assert not batch["failed"].all()  # something to compare (the tuned gains may change)
    for i in range(3):
        drake = _drake_metrics(scenario, anfsmc_controller_factory(), _draw(factors, i), spec)
        assert batch["failed"][i] == (drake is None)
        if drake is not None:
            for name in COMPARED:
                assert batch[name][i] == pytest.approx(drake[name], rel=1.5e-2), name
    K = {plane: np.asarray(k)[:, None] for plane, k in gains["proposed"].items()}
    one = {name: values[:1] for name, values in factors.items()}
    batch = run_batch_job(BatchJob(scenario, "gains", one, spec, gains=K))
    readable = _drake_metrics(scenario, gain_controllers(gains["proposed"]), _draw(factors, 0), spec, fast=False)
    for name in COMPARED:
        assert batch[name][0] == pytest.approx(readable[name], rel=3e-3), name


def test_same_seed_same_numbers_regardless_of_processes_and_chunks(setup):
    kwargs = dict(n=6, quick=True, missions=("fig9_circle_3d",), controllers=("proposed", "lqr"))
    first = monte_carlo_draws(setup, seed=11, processes=1, **kwargs)
    again = monte_carlo_draws(setup, seed=11, processes=2, chunk_size=1, **kwargs)
    other = monte_carlo_draws(setup, seed=12, processes=1, **kwargs)
    assert first["results"].keys() == again["results"].keys()
    np.testing.assert_array_equal(first["unit"], again["unit"])
    for key, metrics in first["results"].items():
        for name, values in metrics.items():
            np.testing.assert_array_equal(values, again["results"][key][name], err_msg=f"{key} {name}")
    key = ("fig9_circle_3d", 10.0, "proposed")
    assert not np.array_equal(first["results"][key]["depth_iae"], other["results"][key]["depth_iae"])


def _shorter_quick_missions(monkeypatch):
    """The quick section's missions at 60 s instead of 120 s (half the integration; the schema and the
    values checked below do not depend on the horizon), in the robustness study and its disturbance runs."""
    import study.montecarlo.disturbances as disturbances
    import study.montecarlo.robustness as robustness

    quick_missions = robustness.mission_scenarios

    def shorter(quick=False):
        missions = quick_missions(quick)
        if not quick:
            return missions
        circle, depth = missions["fig9_circle_3d"], missions["fig5_depth_steps"]
        # Every transient inside the shorter run (depth steps may or may not carry one).
        depth_transient = {"transient_s": 30.0} if hasattr(depth, "transient_s") else {}
        return {circle.name: replace(circle, duration_s=60.0, transient_s=30.0),
                depth.name: replace(depth, duration_s=60.0, depth_steps=((0.0, 30.0, 4.0), (30.0, 60.0, 8.0)),
                                    **depth_transient)}

    monkeypatch.setattr(robustness, "mission_scenarios", shorter)
    monkeypatch.setattr(disturbances, "mission_scenarios", shorter)


@pytest.mark.slow
def test_quick_section_schema_and_set_up(setup, tmp_path, monkeypatch):
    """The quick section's schema, and what it flew: for every ledger controller the gains and outer gains
    that controller_setups gives for the same condition (the records of results.json ``controllers``), in
    every Monte Carlo case, in the disturbance runs and in the sweep; lqr its own gains, the proposed
    controller's outer gains, and ``ledger`` False."""
    from study.paper.conditions import CONDITIONS
    from study.paper.paper_runs import RunSetting, controller_setups
    from study.paper.tuning import load_frozen

    _shorter_quick_missions(monkeypatch)
    section = robustness_section(setup, tmp_path, quick=True, seed=5, n=8)
    text = json.dumps(section, allow_nan=False)  # every number finite
    assert json.loads(text) == section
    assert set(section) >= {"sweep", "monte_carlo", "disturbances", "figures"}
    monte_carlo = section["monte_carlo"]
    assert monte_carlo["seed"] == 5
    assert [(c["mission"], c["p_percent"]) for c in monte_carlo["cases"]] == [
        ("fig9_circle_3d", 10.0), ("fig9_circle_3d", 20.0), ("fig5_depth_steps", 10.0), ("fig5_depth_steps", 20.0)]
    for case in monte_carlo["cases"]:
        assert list(case["controllers"]) == list(CONTROLLERS)
        for stats in case["controllers"].values():
            assert stats["n"] == 8 and 0.0 <= stats["success_fraction"] <= 1.0
            for metric in ("cross_track_rms_after_transient_m", "depth_iae", "control_energy"):
                if metric == "cross_track_rms_after_transient_m" and case["mission"] == "fig5_depth_steps":
                    assert stats[metric] is None  # does not apply
                else:
                    assert set(stats[metric]) == {"median", "p95", "median_ci95", "p95_ci95", "median_ci95_width",
                                                  "p95_ci95_width"}
                    low, high = stats[metric]["median_ci95"]
                    assert low <= stats[metric]["median"] <= high
                    assert stats[metric]["median_ci95_width"] == high - low
            for fraction in ("success_fraction", "completed_fraction", "failure_probability"):
                low, high = stats[f"{fraction}_ci95"]
                assert 0.0 <= low <= stats[fraction] <= high <= 1.0
            assert stats["failure_probability"] == 1.0 - stats["success_fraction"]
            assert stats["n_success"] == round(stats["success_fraction"] * 8)
    proposed = monte_carlo["cases"][0]["controllers"]["proposed"]
    assert proposed["completed_fraction"] == 1.0 and proposed["depth_iae"]["median"] > 0
    for plane in ("vertical", "horizontal"):
        sweep = section["sweep"][plane]
        assert sweep["margin_percent"] > 99.0 and all(sweep["feasible"])
        assert len(sweep["worst_vertex_iae"]) == len(sweep["percent"])
        assert all(v < 0 for v in sweep["worst_vertex_max_real"])
    assert max(section["sweep"]["horizontal"]["paper_gain_worst_vertex_max_real"]) > 0  # printed gain unstable
    cases = section["disturbances"]["cases"]
    assert list(cases) == [case.name for case in DISTURBANCE_CASES]
    assert cases["none"]["controllers"]["proposed"]["completed"]
    assert cases["current_varying"]["controllers"]["proposed"]["depth_iae"] > \
        cases["none"]["controllers"]["proposed"]["depth_iae"]
    for name in section["figures"].values():
        assert (tmp_path / name).stat().st_size > 10_000
    # One set-up everywhere: the ledger's controllers of the condition, as results.json "controllers" has them.
    condition = setup.condition
    assert section["condition"] == monte_carlo["condition"] == section["sweep"]["condition"] == \
        section["disturbances"]["condition"] == condition == "realistic"
    ledger = controller_setups(RunSetting(condition, CONDITIONS[condition].fins, setup.seed), load_frozen())
    expected = {name: {"gains": s.gains, "outer_gains": dict(s.overrides)} for name, s in ledger.items()}
    expected["lqr"] = {"gains": {p: [float(k) for k in nominal_lqr_gain(p, setup.weights[p])]
                                 for p in ("vertical", "horizontal")},
                       "outer_gains": dict(ledger["proposed"].overrides)}
    entries = [case["controllers"] for case in monte_carlo["cases"]] + \
        [case["controllers"] for case in cases.values()] + [section["setups"]]
    for controllers in entries:
        assert set(controllers) == set(expected)
        for name, record in controllers.items():
            assert record["gains"] == expected[name]["gains"], name
            assert record["outer_gains"] == expected[name]["outer_gains"], name
            assert record["ledger"] is (name != "lqr")
    assert "tuned Q" in section["setups"]["lqr"]["reason"]
    assert section["setups"]["proposed_corrected"]["max_yaw_rate_rad_s"] == ledger["proposed_corrected"].max_yaw_rate
    assert section["setups"]["anfsmc"]["anfsmc_gains"] == dataclasses.asdict(ledger["anfsmc"].anfsmc)
    assert section["sweep"]["setup"]["gains"] == expected["proposed"]["gains"]
    for plane in ("vertical", "horizontal"):
        assert section["sweep"][plane]["gain_10"] == expected["proposed"]["gains"][plane]
    assert section["lqr_gains"] == expected["lqr"]["gains"]


def test_disturbances_are_blocks_of_the_diagram(gains):
    loop = disturbed_circle_loop(DISTURBANCE_CASES[-1], gain_controllers(gains["proposed"]))
    diagram, systems = loop.diagram, loop.systems
    assert {"current", "sensor_noise", "stern_servo", "rudder_servo"} <= set(systems)
    assert diagram.num_input_ports() == 0  # the current is a system now, not an exported input
    assert "sensor_noise.measured" in {src for src, _ in _connections(diagram)}
    assert ("current.current", "vehicle.current") in _connections(diagram)
    assert loop.scenario.fins.max_rate_rad_s == 0.05
    # The true depth feeds the metrics, the measured one the controller.
    assert loop.series["depth"] == ("vehicle.state", 8)
    scenario = replace(CircleScenario(), duration_s=20.0)
    run = simulate_loop(disturbed_circle_loop(DISTURBANCE_CASES[3], gain_controllers(gains["proposed"]),
                                              scenario))
    assert not run["failed"] and run["time"][-1] == pytest.approx(20.0)


def test_lqr_gain_is_drakes_riccati_solution():
    for plane in ("vertical", "horizontal"):
        weights = default_weights(plane)
        model = linearize_plane(plane)
        b = model.G.reshape(-1, 1)
        riccati = scipy.linalg.solve_continuous_are(model.H, b, weights.Q, weights.R)
        expected = np.linalg.solve(weights.R, b.T @ riccati).ravel()
        np.testing.assert_allclose(nominal_lqr_gain(plane), expected, rtol=1e-8, atol=1e-10)
        closed = model.H - b @ nominal_lqr_gain(plane).reshape(1, -1)
        assert np.linalg.eigvals(closed).real.max() < 0


def test_fixed_step_integrator_on_a_linear_system():
    """RK4 against the matrix exponential; choose_step refuses a step that would be unstable."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LinearSystem

    a = np.array([[-6.0, 1.0], [0.0, -0.5]])
    builder = DiagramBuilder()
    linear = builder.AddNamedSystem("linear", LinearSystem(a, np.zeros((2, 0)), np.eye(2), np.zeros((2, 0))))
    linear.configure_default_state(np.ones(2))
    compiled = compile_loop(ScenarioLoop(None, builder.Build(), {"linear": linear}, {}), ports=())
    np.testing.assert_array_equal(compiled.initial_state, [1.0, 1.0])
    x0 = np.ones((2, 1))
    eigenvalues = closed_loop_eigenvalues(compiled, x0)
    np.testing.assert_allclose(np.sort(eigenvalues.real.ravel()), [-6.0, -0.5], atol=1e-6)
    assert abs(stability_function("rk4", -6.0 * 0.5)) > 1  # 0.5 s would blow up
    method, step, k = choose_step(eigenvalues, 0.5)
    assert k >= 2 and abs(stability_function(method, -6.0 * step)) <= 0.95
    result = integrate_fixed_step(compiled, 5.0, 1, step=0.05, method="rk4")
    np.testing.assert_allclose(result.final_state[:, 0], scipy.linalg.expm(5.0 * a) @ np.ones(2), rtol=1e-6)


def test_metrics_on_line_equal_metrics_from_series():
    series = {"depth": ("p.y", 0), "desired_depth": ("p.y", 1), "cross_track_error": ("p.y", 2),
              "stern_angle": ("p.y", 3)}
    spec = MetricSpec(10.0, 4.0, ((6.0, 9.0),))
    t = np.arange(0.0, 10.0 + 1e-9, 0.5)
    signals = np.array([np.sin(t), 0.5 + 0 * t, np.cos(t), 0.1 * t])
    metrics = MissionMetrics(series, spec, batch=1, step_s=0.5)
    for m, tm in enumerate(t):
        metrics.observe(m, tm, None, {"p.y": [signals[i][m:m + 1] for i in range(4)]}, np.zeros(1, bool))
    on_line = {k: float(v[0]) for k, v in metrics.result().items()}
    offline = metrics_from_series(t, dict(zip(("depth", "desired_depth", "cross_track_error", "stern_angle"),
                                              signals)), spec)
    for name, value in offline.items():
        if math.isnan(value):
            assert math.isnan(on_line[name])
        else:
            assert on_line[name] == pytest.approx(value, rel=1e-12), name


def test_batched_gain_block_matches_the_scalar_gain_block():
    """Per-draw gains are the StateFeedback's numeric parameter made a batch parameter (compile_loop vary):
    each column equals the scalar system with that K, built with it or set in its Context."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Integrator

    from aurv_drake.model.controllers import StateFeedback

    gains = np.array([[-0.5, -0.3], [-0.37, -0.2], [-0.55, -0.6]])
    state = [np.array([0.1, 0.2]), np.array([0.05, -0.1]), np.array([0.2, 0.3])]
    reference = [np.zeros(2), np.zeros(2), np.array([0.1, 0.4])]
    # plane_state and reference are the states of two Drake Integrators, so each column is one draw.
    builder = DiagramBuilder()
    controller = builder.AddNamedSystem("controller", StateFeedback(gains[:, 0], "vertical"))
    for port in ("plane_state", "reference"):
        signal = builder.AddNamedSystem(port, Integrator(3))
        still = builder.AddNamedSystem(f"{port}_rate", ConstantVectorSource(np.zeros(3)))
        builder.Connect(still.get_output_port(), signal.get_input_port())
        builder.Connect(signal.get_output_port(), controller.GetInputPort(port))
    compiled = compile_loop(ScenarioLoop(None, builder.Build(), {"controller": controller}, {}),
                            vary=("controller",), ports=("controller.fin_command",))
    assert compiled.parameter_names == ("controller.K_w", "controller.K_q", "controller.K_theta")
    assert compiled.state_names == tuple(f"{port}.x{i}" for port in ("plane_state", "reference") for i in range(3))
    x = np.array(state + reference)
    batched = compiled.outputs(0.0, x, gains)["controller.fin_command"][0]
    fixed = StateFeedback(gains[:, 0], "vertical")
    context = fixed.CreateDefaultContext()
    for j in range(2):
        scalar = StateFeedback(gains[:, j], "vertical")
        scalar_context = scalar.CreateDefaultContext()
        scalar.GetInputPort("plane_state").FixValue(scalar_context, [s[j] for s in state])
        scalar.GetInputPort("reference").FixValue(scalar_context, [r[j] for r in reference])
        value = scalar.GetOutputPort("fin_command").Eval(scalar_context)[0]
        assert batched[j] == pytest.approx(value, rel=1e-14)
        # The same K set in the Context of a system built with another K.
        context.get_mutable_numeric_parameter(0).SetFromVector(gains[:, j])
        fixed.GetInputPort("plane_state").FixValue(context, [s[j] for s in state])
        fixed.GetInputPort("reference").FixValue(context, [r[j] for r in reference])
        assert fixed.GetOutputPort("fin_command").Eval(context)[0] == pytest.approx(value, rel=1e-14)
    with pytest.raises(ValueError, match="shape"):
        StateFeedback(np.zeros((2, 3)), "vertical")


def test_draws_cover_every_coefficient_and_are_paired():
    unit = unit_draws(500, seed=2)
    assert unit.shape == (500, len(HYDRODYNAMIC_COEFFICIENTS)) and np.abs(unit).max() <= 1.0
    ten, twenty = factors_from_unit(unit, 10.0), factors_from_unit(unit, 20.0)
    for name in HYDRODYNAMIC_COEFFICIENTS:
        np.testing.assert_allclose(twenty[name] - 1.0, 2.0 * (ten[name] - 1.0))
        assert 0.9 <= ten[name].min() and ten[name].max() <= 1.1
    with pytest.raises(ValueError, match="percent"):
        factors_from_unit(unit, 100.0)


def test_circle_jobs_use_the_fig9_wiring(gains):
    """The batch's circle jobs are wired as the Fig. 9 diagram: same systems, wires and named series."""
    from aurv_drake.fast.monte_carlo import compiled_job_loop

    controller = gain_controllers(gains["proposed"])
    scenario = CircleScenario()
    used = scenario_loop(scenario, controller)
    reference = MakeCircle3DDiagram(controller, scenario)[1]["loop"]
    assert list(used.systems) == list(reference.systems)
    assert _connections(used.diagram) == _connections(reference.diagram)
    assert used.series == reference.series
    assert {"vehicle", "guidance", "stern_servo", "rudder_servo"} <= set(used.systems)
    assert ("stern_servo.fin_angle", "vehicle.stern_angle") in _connections(used.diagram)
    # The batch job compiles exactly that loop (state order of the Diagram, its series).
    factors = factors_from_unit(unit_draws(2, seed=1), 10.0)
    K = {plane: np.asarray(k)[:, None] for plane, k in gains["proposed"].items()}
    compiled, series = compiled_job_loop(BatchJob(scenario, "gains", factors, metric_spec(scenario), gains=K))
    assert series == reference.series
    assert compiled.state_names == diagram_state_names(reference.diagram)


def test_step_settling_time_is_the_first_sample_inside_the_band_for_good():
    """Exact sample-level settling times (the off-by-one mutation of tests/mutation_check.py).

    The scenario and Monte Carlo tables report these times; a one-sample
    shift (here 1 s) is below the closed-loop tests' tolerances.
    """
    from aurv_drake.loops.metrics import settling_time, step_settling_times

    t = np.arange(0.0, 30.0, 1.0)
    error = np.zeros_like(t)
    error[:10] = [3.0, -2.0, 1.5, 0.5, -2.0, 1.0, 0.2, -0.1, 0.0, 0.0]  # |e| = band counts as inside
    error[10:20] = 0.5                                                   # inside from the step on
    error[20:] = [0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.5]    # outside at the last sample
    assert step_settling_times(t, error, 1.0, [0.0, 10.0, 20.0]) == [5.0, 0.0, None]
    assert step_settling_times(t, error, 1.0, [0.0, 10.0]) == [5.0, None]  # last interval runs to the end
    assert step_settling_times(t, error, 1.0, [0.0, 10.0], end=20.0) == [5.0, 0.0]
    assert settling_time(t[:20], error[:20], 1.0, [0.0, 10.0]) == 5.0
    assert settling_time(t, error, 1.0, [0.0, 10.0, 20.0]) is None
    assert step_settling_times(t, error, 2.5, [0.0, 20.0]) == [1.0, 23.0 - 20.0]


def test_time_batch_paths_returns_both_back_ends_and_their_ratio():
    """The benchmark helper behind ``batch_numpy_over_compiled`` runs (a short batch; no time compared)."""
    from study.bench.monte_carlo import time_batch_paths

    seconds = time_batch_paths("gains", draws=4, duration_s=4.0, repeats=1)
    assert set(seconds) == {"numpy", "compiled", "numpy_over_compiled"}
    assert seconds["numpy"] > 0 and seconds["compiled"] > 0
    assert seconds["numpy_over_compiled"] == seconds["numpy"] / seconds["compiled"]
