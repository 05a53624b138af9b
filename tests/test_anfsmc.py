"""ANFSMC baseline (issue 5): equations, block interface, adaptation, closed loops, tuning module."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.symbolic import Expression, Variable

from aurv_drake import anfsmc
from aurv_drake.anfsmc import (
    AnfsmcGains,
    ChannelGains,
    anfsmc_controller_factory,
    anfsmc_controllers,
    anfsmc_pitch_block,
    anfsmc_yaw_block,
    firing_strengths,
    initial_rule_table,
    input_gain,
    membership_grades,
    neuro_fuzzy_correction,
    project_update,
)
from aurv_drake.blocks import BlockSystem
from aurv_drake.diagrams import resolve_controller
from aurv_drake.ops import DRAKE, NUMPY
from aurv_drake.parameters import InfanteParameters
from aurv_drake.plant import horizontal_rates, vertical_rates
from study import tune_anfsmc

P = InfanteParameters()
GAINS = AnfsmcGains()
N_RULES = 25


def _outputs(block, x, plane_state, reference, ops=NUMPY):
    inputs = {"plane_state": np.asarray(plane_state, float), "reference": np.asarray(reference, float)}
    return float(np.asarray(block.outputs_fn(0.0, np.asarray(x, float), inputs, ops)["fin_command"][0]))


def _derivatives(block, x, plane_state, reference):
    inputs = {"plane_state": np.asarray(plane_state, float), "reference": np.asarray(reference, float)}
    return np.array([float(np.asarray(v)) for v in block.derivatives_fn(0.0, np.asarray(x, float), inputs, NUMPY)])


# ---------------------------------------------------------------- interface
@pytest.mark.parametrize("factory, plane, size, states", [
    (anfsmc_pitch_block, "vertical", 3, 2 + N_RULES),
    (anfsmc_yaw_block, "horizontal", 2, 3 + N_RULES),
])
def test_block_interface(factory, plane, size, states):
    block = factory()
    assert [(p.name, p.size) for p in block.inputs] == [("plane_state", size), ("reference", size)]
    assert [(p.name, p.size) for p in block.outputs] == [("fin_command", 1)]
    assert block.num_states == states and block.feedthrough
    # The scenario builders accept it (the interface check of aurv_drake.diagrams).
    assert resolve_controller(block, plane).name == f"{plane}_controller"
    assert resolve_controller(anfsmc_controller_factory(), plane).num_states == states
    assert resolve_controller(anfsmc_controllers(), plane).num_states == states
    # Initial consequents: the diagonal fuzzy sliding table of amplitude K.
    gains = GAINS.pitch if plane == "vertical" else GAINS.yaw
    np.testing.assert_allclose(block.initial_state[-N_RULES:],
                               initial_rule_table(gains.switching_gain, input_gain(plane)))


def test_factory_rejects_unknown_plane():
    with pytest.raises(ValueError, match="plane"):
        anfsmc_controller_factory()("diagonal")


def test_gains_validation():
    base = GAINS.pitch
    with pytest.raises(ValueError, match="surface_slope"):
        dataclasses.replace(base, surface_slope=0.0)
    with pytest.raises(ValueError, match="adaptation_rate"):
        dataclasses.replace(base, adaptation_rate=math.nan)
    with pytest.raises(ValueError, match="projection box"):
        dataclasses.replace(base, switching_gain=0.3, consequent_bound=0.2)
    with pytest.raises(TypeError):
        ChannelGains(surface_slope=1.0)  # no defaults: every gain is stated
    with pytest.raises(ValueError, match="ChannelGains"):
        AnfsmcGains(pitch={"surface_slope": 1.0})


def test_input_gains_are_the_printed_g():
    from aurv_drake import paper
    assert input_gain("vertical") == pytest.approx(paper.VERTICAL["G"][1], abs=1e-4)
    assert input_gain("horizontal") == pytest.approx(paper.HORIZONTAL["G"][1], abs=1e-4)


# ---------------------------------------------------------------- fuzzy layer
def test_membership_partition_of_unity_and_smoothness():
    sigma = np.linspace(-1.0, 1.0, 2001)
    grades = np.array(membership_grades(sigma, NUMPY))
    assert np.all(grades >= 0.0) and np.all(grades <= 1.0)
    np.testing.assert_allclose(grades.sum(axis=0), 1.0, atol=1e-12)
    for i, c in enumerate(anfsmc.MEMBERSHIP_CENTRES):
        assert membership_grades(c, NUMPY)[i] == pytest.approx(1.0)
    # Continuously differentiable: the slope is continuous across the knots (centres).
    h = 1e-6
    for knot in anfsmc.MEMBERSHIP_CENTRES[1:-1]:
        for i in range(5):
            left = (membership_grades(knot, NUMPY)[i] - membership_grades(knot - h, NUMPY)[i]) / h
            right = (membership_grades(knot + h, NUMPY)[i] - membership_grades(knot, NUMPY)[i]) / h
            assert abs(left - right) < 1e-4
    xi = np.array(firing_strengths(0.3, -0.7, NUMPY))
    assert xi.shape == (N_RULES,) and xi.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_boundary_layer_smooth_inside_saturated_outside(plane):
    gains = GAINS.pitch if plane == "vertical" else GAINS.yaw
    b = input_gain(plane)
    table = initial_rule_table(gains.switching_gain, b)
    phi, k = gains.surface_boundary, gains.switching_gain
    s = np.linspace(-3 * phi, 3 * phi, 6001)
    correction = np.asarray(neuro_fuzzy_correction(s, 0.0 * s, table, gains, NUMPY)[0])
    # Bounded by the rule table everywhere.
    assert np.max(np.abs(correction)) <= k + 1e-12
    # Saturated outside the layer: exactly the outermost rule, -sgn(b) K sat(±1).
    outside = np.abs(s) >= phi
    np.testing.assert_allclose(correction[outside], -np.sign(b) * k * np.sign(s[outside]), atol=1e-12)
    # Inside: continuous and monotone (no jump, no chattering sign flip), zero at s = 0.
    inside = np.abs(s) < phi
    steps = np.diff(correction[inside])
    assert np.all(-np.sign(b) * steps >= -1e-12)
    assert np.max(np.abs(steps)) < 5 * k * (s[1] - s[0]) / phi
    assert float(np.asarray(neuro_fuzzy_correction(0.0, 0.0, table, gains, NUMPY)[0])) == pytest.approx(0.0)


def test_sign_of_the_correction():
    """Nose above the (filtered) desired pitch -> stern down (> 0, since M_δs < 0); yaw rate too high -> rudder > 0."""
    pitch = anfsmc_pitch_block()
    reference_filter = 0.0
    x = np.array([reference_filter, 0.0] + list(pitch.initial_state[2:]))
    # θ = θ_r + 0.05 rad, level, at rest: s > 0.
    fin_up = _outputs(pitch, x, [0.0, 0.0, 0.05], [0.0, 0.0, 0.0])
    fin_down = _outputs(pitch, x, [0.0, 0.0, -0.05], [0.0, 0.0, 0.0])
    assert fin_up > 0.0 > fin_down
    yaw = anfsmc_yaw_block()
    x = np.array([0.0, 0.0, 0.0] + list(yaw.initial_state[3:]))
    assert _outputs(yaw, x, [0.0, 0.02], [0.0, 0.0]) > 0.0 > _outputs(yaw, x, [0.0, -0.02], [0.0, 0.0])


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_equivalent_control_cancels_the_nominal_model(plane):
    """With zero consequents, δ = δ_eq makes ṡ = 0 on the nominal model (ideal fin)."""
    gains = GAINS.pitch if plane == "vertical" else GAINS.yaw
    block = anfsmc_pitch_block() if plane == "vertical" else anfsmc_yaw_block()
    lam, tau = gains.surface_slope, gains.reference_filter_time
    u = 2.0
    if plane == "vertical":
        w, q, theta, theta_f, theta_d = 0.1, -0.03, 0.08, 0.02, -0.1
        x = np.array([theta_f, 0.0] + [0.0] * N_RULES)
        fin = _outputs(block, x, [w, q, theta], [0.0, 0.0, theta_d])
        q_dot = vertical_rates(P, u, w, q, theta, fin, NUMPY)[1]
        rate = (theta_d - theta_f) / tau
        acceleration = -rate / tau  # the filter's, with θ_D held
        s_dot = q_dot - acceleration + lam * (q - rate)
    else:
        v, r, r_f, r_d, integral = 0.05, 0.02, 0.01, -0.03, 0.004
        x = np.array([r_f, 0.0, integral] + [0.0] * N_RULES)
        fin = _outputs(block, x, [v, r], [0.0, r_d])
        r_dot = horizontal_rates(P, u, v, r, fin, NUMPY)[1]
        s_dot = r_dot - (r_d - r_f) / tau + lam * (r - r_f)
    assert abs(s_dot) < 1e-12


def test_adaptation_law_and_projection():
    block = anfsmc_pitch_block()
    gains = GAINS.pitch
    table = np.array(block.initial_state[2:])
    x = np.concatenate([[0.0, 0.0], table])
    plane_state, reference = [0.0, 0.0, 0.3 * gains.surface_boundary / gains.surface_slope], [0, 0, 0]
    xdot = _derivatives(block, x, plane_state, reference)
    s = plane_state[2] * gains.surface_slope  # q = 0, reference filter at rest
    s_rate = (s - x[1]) / gains.surface_filter_time
    xi = np.array(firing_strengths(np.clip(s / gains.surface_boundary, -1, 1),
                                   np.clip(s_rate / gains.surface_rate_boundary, -1, 1), NUMPY))
    expected = -gains.adaptation_rate * np.sign(input_gain("vertical")) * s * xi
    interior = np.abs(table) < math.sqrt(1 - anfsmc.PROJECTION_BAND) * gains.consequent_bound
    np.testing.assert_allclose(xdot[2:][interior], expected[interior], rtol=1e-12, atol=1e-15)
    # Projection: outward updates vanish on the boundary, inward ones pass; the box is invariant.
    bound = 0.4
    assert project_update(bound, 1.0, bound, NUMPY) == pytest.approx(0.0)
    assert project_update(-bound, -1.0, bound, NUMPY) == pytest.approx(0.0)
    assert project_update(bound, -1.0, bound, NUMPY) == pytest.approx(-1.0)
    assert project_update(0.1, 1.0, bound, NUMPY) == pytest.approx(1.0)
    from scipy.integrate import solve_ivp
    pushed = solve_ivp(lambda t, th: project_update(th, np.sign(th) * 50.0, bound, NUMPY), (0.0, 10.0),
                       [0.39, -0.2, 0.001], rtol=1e-10, atol=1e-12, max_step=0.01)
    assert np.max(np.abs(pushed.y)) <= bound + 1e-6
    assert np.min(np.abs(pushed.y[:, -1])) > 0.99 * bound


@pytest.mark.parametrize("factory, size", [(anfsmc_pitch_block, 3), (anfsmc_yaw_block, 2)])
def test_same_equations_on_every_scalar_type(factory, size):
    """float/numpy, AutoDiff and symbolic evaluations agree; the block is a scalar-convertible LeafSystem."""
    block = factory()
    rng = np.random.default_rng(5)
    x = np.array(block.initial_state) + 0.02 * rng.standard_normal(block.num_states)
    plane_state = 0.05 * rng.standard_normal(size)
    reference = np.zeros(size)
    reference[-1] = 0.04
    value = _outputs(block, x, plane_state, reference, NUMPY)
    assert _outputs(block, x, plane_state, reference, DRAKE) == pytest.approx(value, rel=1e-12)
    system = BlockSystem(block)
    context = system.CreateDefaultContext()
    context.SetContinuousState(x)
    system.GetInputPort("plane_state").FixValue(context, plane_state)
    system.GetInputPort("reference").FixValue(context, reference)
    assert system.GetOutputPort("fin_command").Eval(context)[0] == pytest.approx(value, rel=1e-12)
    np.testing.assert_allclose(system.EvalTimeDerivatives(context).CopyToVector(),
                               _derivatives(block, x, plane_state, reference), rtol=1e-10, atol=1e-14)
    autodiff = system.ToAutoDiffXd()
    assert autodiff.num_continuous_states() == block.num_states
    variables = [Variable(f"x{i}") for i in range(block.num_states)]
    inputs = {"plane_state": [Expression(v) for v in plane_state], "reference": [Expression(v) for v in reference]}
    symbolic = block.outputs_fn(0.0, np.array([Expression(v) for v in variables]), inputs, DRAKE)["fin_command"][0]
    env = {v: float(xi) for v, xi in zip(variables, x)}
    assert symbolic.Evaluate(env) == pytest.approx(value, rel=1e-10)


# ---------------------------------------------------------------- closed loops
@pytest.mark.slow
def test_depth_steps_closed_loop_stable_nominal_and_corners():
    controller = anfsmc_controller_factory()
    for label, parameters in tune_anfsmc.tuning_plants("vertical").items():
        run = tune_anfsmc.run_tuning_scenario("depth_steps", controller, parameters)
        t, error = run["time"], run["depth_error"]
        assert abs(error[-1]) < 0.05, label               # 2 m commanded at 150 s, settled by 300 s
        assert np.max(np.abs(error[(t > 100) & (t < 150)])) < 0.1, label
        assert np.max(np.abs(run["stern_angle"])) <= 0.4 + 1e-9


def test_heading_closed_loops_stable():
    controller = anfsmc_controller_factory()
    corner = tune_anfsmc.tuning_plants("horizontal")["vertex_4"]
    run = tune_anfsmc.run_tuning_scenario("heading_steps", controller, corner)
    t, error = run["time"], run["heading_error"]
    assert abs(error[-1]) < 0.01
    assert np.max(np.abs(error[(t > 80) & (t < 120)])) < 0.02
    run = tune_anfsmc.run_tuning_scenario("line_following", controller, corner)
    assert np.max(np.abs(run["cross_track_error"][run["time"] > 100.0])) < 0.5


@pytest.mark.slow
@pytest.mark.parametrize("adaptation_rate, fast_servo, duration", [(None, False, 2000.0), (2.0, True, 600.0)])
def test_adaptation_bounded_over_a_long_run(adaptation_rate, fast_servo, duration):
    """A long sinusoidal depth command (150 s period) on a perturbed plant: consequents stay in their box.

    With the tuned γ and the scenario's servo over 2000 s (the consequents drift slowly, so the run is
    long); and with γ 2000 times larger, which pushes consequents onto the projection boundary within
    the first period and holds them there, over 600 s = 4 periods (on a fast servo, whose stiff
    dynamics make this run the expensive one: with the 0.2 rad/s servo such a γ destabilizes the
    diving loop through the unmodelled servo lag, see the module docstring).
    """
    from aurv_drake.controllers import FinLimits
    from aurv_drake.diagrams import depth_sine_wiring
    from aurv_drake.scenarios import DepthSineScenario
    from aurv_drake.simulation import simulate

    pitch = GAINS.pitch if adaptation_rate is None else dataclasses.replace(GAINS.pitch,
                                                                             adaptation_rate=adaptation_rate)
    controller = anfsmc_controller_factory(AnfsmcGains(pitch=pitch))
    fins = FinLimits(max_rate_rad_s=5.0, time_constant_s=0.05) if fast_servo else FinLimits()
    scenario = DepthSineScenario(duration_s=duration, sine_period_s=150.0, fins=fins)
    parameters = P.scaled(Zwdot=1.1, Mqdot=0.9, Mw=1.2, Zw=0.8)
    result = simulate(scenario, controller, parameters=parameters, label="anfsmc")
    names = depth_sine_wiring(scenario, controller).wiring.state_names
    consequents = [i for i, n in enumerate(names) if n.startswith("vertical_controller.consequent_")]
    assert len(consequents) == N_RULES
    values = result.state[consequents]
    assert np.all(np.isfinite(values))
    assert np.max(np.abs(values)) <= pitch.consequent_bound * (1.0 + 1e-6)  # integration tolerance
    if adaptation_rate is not None:  # the adaptation is exercised: consequents moved, some to the boundary
        assert np.max(np.abs(values[:, -1] - values[:, 0])) > 0.05
        assert np.max(np.abs(values)) > 0.99 * pitch.consequent_bound
    assert result.time[-1] == pytest.approx(duration)
    late = result.time > duration / 2
    assert np.sqrt(np.mean(result["depth_error"][late] ** 2)) < 1.0
    assert np.max(np.abs(result["stern_angle"])) <= 0.4 * (1.0 + 1e-6)


def test_circle_3d_mission():
    from aurv_drake.scenarios import CircleScenario
    from aurv_drake.simulation import simulate

    result = simulate(CircleScenario(), anfsmc_controller_factory(), label="anfsmc")
    t = result.time
    assert abs(result["cross_track_error"][-1]) <= 1.0
    assert abs(result["depth"][-1] - CircleScenario().depth_m) <= 0.5
    assert np.max(np.abs(result["cross_track_error"][t > 300.0])) <= 1.0


# ---------------------------------------------------------------- tuning module
def test_tuning_scenarios_are_not_the_papers():
    from aurv_drake.scenarios import default_scenarios
    defaults = default_scenarios()
    tuning = tune_anfsmc.TUNING_SCENARIOS
    assert tuning["depth_steps"].depth_steps != defaults["fig5_depth_steps"].depth_steps
    assert tuning["heading_steps"].heading_steps != defaults["fig7_yaw_steps"].heading_steps
    line = tuning["line_following"]
    assert len(line.x_coefficients) == len(line.y_coefficients) == 2  # a straight line, not Table 4
    assert line.start_xy_m != defaults["fig8_spline"].start_xy_m
    # Same outer loops and fins as the proposed controller's scenarios.
    assert tuning["depth_steps"].approach_angle_rad == defaults["fig6_depth_sine"].approach_angle_rad
    assert tuning["depth_steps"].depth_gain_per_m == defaults["fig9_circle_3d"].depth_gain_per_m
    assert tuning["heading_steps"].heading_gain_per_s == defaults["fig8_spline"].heading_gain_per_s
    assert line.heading_gain_per_s == defaults["fig9_circle_3d"].heading_gain_per_s
    assert line.look_ahead_m == defaults["fig9_circle_3d"].look_ahead_m
    for scenario in tuning.values():
        assert scenario.fins == defaults["fig9_circle_3d"].fins


def test_tuning_plants_and_cost():
    plants = tune_anfsmc.tuning_plants("vertical")
    assert list(plants) == ["nominal", "vertex_1", "vertex_2", "vertex_3", "vertex_4"]
    assert {round(p.Zwdot / P.Zwdot, 6) for p in plants.values()} == {0.9, 1.0, 1.1}
    assert {round(p.Nrdot / P.Nrdot, 6) for p in tune_anfsmc.tuning_plants("horizontal").values()} == {0.9, 1.0, 1.1}
    t = np.linspace(0.0, 10.0, 11)
    zero = tune_anfsmc.channel_cost("depth_steps", {"time": t, "depth_error": 0 * t, "stern_angle": 0 * t,
                                                    "stern_command": 0 * t})
    assert zero == {"ise": 0.0, "energy": 0.0, "fin_rate": 0.0, "cost": 0.0}
    # 1 m error, fin at half its limit while commanded far beyond it: the servo runs at its rate limit.
    one = tune_anfsmc.channel_cost("depth_steps", {"time": t, "depth_error": 0 * t + 1.0,
                                                   "stern_angle": 0 * t + 0.2, "stern_command": 0 * t + 5.0})
    assert one["ise"] == pytest.approx(1.0) and one["energy"] == pytest.approx(0.25)
    assert one["fin_rate"] == pytest.approx(1.0)
    assert one["cost"] == pytest.approx(1.0 + 0.25 * tune_anfsmc.CONTROL_WEIGHT["vertical"]
                                        + tune_anfsmc.RATE_WEIGHT["vertical"])
    # Cross-track errors are normalised by 10 m.
    line = tune_anfsmc.channel_cost("line_following", {"time": t, "cross_track_error": 0 * t + 10.0,
                                                       "rudder_angle": 0 * t, "rudder_command": 0 * t})
    assert line["ise"] == pytest.approx(1.0)


def test_frozen_gains_are_inside_the_search_box():
    for plane, channel in (("vertical", GAINS.pitch), ("horizontal", GAINS.yaw)):
        for name, (lo, hi) in tune_anfsmc.SEARCH_BOX[plane].items():
            assert lo <= getattr(channel, name) <= hi, name
        assert channel.consequent_bound == pytest.approx(0.4)


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_frozen_gains_reproduce_the_recorded_objective(plane):
    channel = GAINS.pitch if plane == "vertical" else GAINS.yaw
    result = tune_anfsmc.objective(plane, anfsmc_controller_factory(AnfsmcGains(**{
        ("pitch" if plane == "vertical" else "yaw"): channel})))
    assert result["cost"] == pytest.approx(tune_anfsmc.RECORDED_COST[plane], rel=1e-6)
    # ... and it beats the generic start of the search by a wide margin.
    start = tune_anfsmc.objective(plane, tune_anfsmc._controller(plane, tune_anfsmc.SEARCH_START[plane]))
    assert result["cost"] < 0.75 * start["cost"]


def test_pitch_reference_has_a_right_half_plane_zero():
    """Why the command filter: δs -> θ - w/u is non-minimum phase (module docstring, item 1)."""
    zero = anfsmc.pitch_reference_zero()
    assert zero.real == pytest.approx(1.59, abs=0.01) and zero.imag == 0.0
    from aurv_drake.linearization import linearize_plane
    model = linearize_plane("vertical")
    assert anfsmc.pitch_reference_zero(model.H, model.G).real == pytest.approx(zero.real, abs=1e-3)


def test_assumption_records():
    for record in anfsmc.ANFSMC_ASSUMPTIONS:
        assert set(record) == {"item", "paper", "ours", "reason"}
        assert all(isinstance(value, str) and value for value in record.values())
    # Values: the gains rows state the gains the controller uses (the defaults of AnfsmcGains).
    by_item = {record["item"]: record for record in anfsmc.ANFSMC_ASSUMPTIONS}
    for item, channel in (("ANFSMC pitch gains", GAINS.pitch), ("ANFSMC yaw gains", GAINS.yaw)):
        ours = by_item[item]["ours"]
        assert f"λ = {channel.surface_slope:.4g} 1/s" in ours, item
        assert f"K = {channel.switching_gain:.4g} rad" in ours, item
        assert f"τ_r = {channel.reference_filter_time:.4g} s" in ours, item
        assert by_item[item]["paper"] == "not printed"
