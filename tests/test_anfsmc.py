"""ANFSMC baseline (issue 5): equations, system interface, adaptation, closed loops, tuning module."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.symbolic import Expression, Variable

from aurv_drake.model import anfsmc
from aurv_drake.model.anfsmc import (
    AnfsmcChannel,
    AnfsmcGains,
    ChannelGains,
    anfsmc_controller_factory,
    firing_strengths,
    initial_rule_table,
    input_gain,
    membership_grades,
    neuro_fuzzy_correction,
    project_update,
)
from aurv_drake.loops.diagrams import resolve_controller
from aurv_drake.model.ops import NUMPY
from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.model.plant import horizontal_rates, vertical_rates
from study.paper import tune_anfsmc

P = InfanteParameters()
GAINS = AnfsmcGains()
N_RULES = 25


def _pitch():
    return AnfsmcChannel("vertical", GAINS.pitch)


def _yaw():
    return AnfsmcChannel("horizontal", GAINS.yaw)


def _initial_state(system):
    return system.CreateDefaultContext().get_continuous_state_vector().CopyToVector()


def _context(system, x, plane_state, reference, t=0.0):
    """A Context of ``system`` at ``(t, x)`` with its inputs fixed."""
    context = system.CreateDefaultContext()
    context.SetTime(t)
    context.SetContinuousState(x)
    system.GetInputPort("plane_state").FixValue(context, plane_state)
    system.GetInputPort("reference").FixValue(context, reference)
    return context


def _outputs(system, x, plane_state, reference):
    context = _context(system, np.asarray(x, float), np.asarray(plane_state, float), np.asarray(reference, float))
    return float(system.GetOutputPort("fin_command").Eval(context)[0])


def _derivatives(system, x, plane_state, reference):
    context = _context(system, np.asarray(x, float), np.asarray(plane_state, float), np.asarray(reference, float))
    return system.EvalTimeDerivatives(context).CopyToVector()


# ---------------------------------------------------------------- interface
@pytest.mark.parametrize("factory, plane, size, states", [
    (_pitch, "vertical", 3, 2 + N_RULES),
    (_yaw, "horizontal", 2, 3 + N_RULES),
])
def test_block_interface(factory, plane, size, states):
    system = factory()
    assert [(system.get_input_port(i).get_name(), system.get_input_port(i).size())
            for i in range(system.num_input_ports())] == [("plane_state", size), ("reference", size)]
    assert [(system.get_output_port(i).get_name(), system.get_output_port(i).size())
            for i in range(system.num_output_ports())] == [("fin_command", 1)]
    assert system.num_continuous_states() == states and system.HasAnyDirectFeedthrough()
    assert len(system.state_names) == states
    # The scenario builders accept it (the interface check of aurv_drake.loops.diagrams).
    assert resolve_controller(system, plane).get_name() == f"{plane}_controller"
    assert resolve_controller(anfsmc_controller_factory(), plane).num_continuous_states() == states
    # Initial consequents: the diagonal fuzzy sliding table of amplitude K.
    gains = GAINS.pitch if plane == "vertical" else GAINS.yaw
    np.testing.assert_allclose(_initial_state(system)[-N_RULES:],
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
    from aurv_drake.model import paper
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
    pitch = _pitch()
    reference_filter = 0.0
    x = np.array([reference_filter, 0.0] + list(_initial_state(pitch)[2:]))
    # θ = θ_r + 0.05 rad, level, at rest: s > 0.
    fin_up = _outputs(pitch, x, [0.0, 0.0, 0.05], [0.0, 0.0, 0.0])
    fin_down = _outputs(pitch, x, [0.0, 0.0, -0.05], [0.0, 0.0, 0.0])
    assert fin_up > 0.0 > fin_down
    yaw = _yaw()
    x = np.array([0.0, 0.0, 0.0] + list(_initial_state(yaw)[3:]))
    assert _outputs(yaw, x, [0.0, 0.02], [0.0, 0.0]) > 0.0 > _outputs(yaw, x, [0.0, -0.02], [0.0, 0.0])


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_equivalent_control_cancels_the_nominal_model(plane):
    """With zero consequents, δ = δ_eq makes ṡ = 0 on the nominal model (ideal fin)."""
    gains = GAINS.pitch if plane == "vertical" else GAINS.yaw
    block = _pitch() if plane == "vertical" else _yaw()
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
    block = _pitch()
    gains = GAINS.pitch
    table = np.array(_initial_state(block)[2:])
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


@pytest.mark.parametrize("factory, size", [(_pitch, 3), (_yaw, 2)])
def test_same_equations_on_every_scalar_type(factory, size):
    """float, AutoDiff, symbolic and compiled-numpy evaluations agree; the system is scalar-convertible."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from aurv_drake.fast.compiled import compile_loop
    from aurv_drake.loops.diagrams import ScenarioLoop

    system = factory()
    n = system.num_continuous_states()
    rng = np.random.default_rng(5)
    x = _initial_state(system) + 0.02 * rng.standard_normal(n)
    plane_state = 0.05 * rng.standard_normal(size)
    reference = np.zeros(size)
    reference[-1] = 0.04
    value = _outputs(system, x, plane_state, reference)
    rates = _derivatives(system, x, plane_state, reference)
    # AutoDiff: the same value and rates, and ∂δ/∂x agrees with central differences.
    autodiff = system.ToAutoDiffXd()
    assert autodiff.num_continuous_states() == n
    context = autodiff.CreateDefaultContext()
    context.SetContinuousState(InitializeAutoDiff(x).ravel())
    autodiff.GetInputPort("plane_state").FixValue(context, np.array([AutoDiffXd(v) for v in plane_state]))
    autodiff.GetInputPort("reference").FixValue(context, np.array([AutoDiffXd(v) for v in reference]))
    fin = autodiff.GetOutputPort("fin_command").Eval(context)
    assert ExtractValue(fin)[0, 0] == pytest.approx(value, rel=1e-12)
    np.testing.assert_allclose(ExtractValue(autodiff.EvalTimeDerivatives(context).CopyToVector()).ravel(), rates,
                               rtol=1e-10, atol=1e-14)
    h = 1e-6
    finite = [(_outputs(system, x + h * e, plane_state, reference)
               - _outputs(system, x - h * e, plane_state, reference)) / (2 * h) for e in np.eye(n)]
    np.testing.assert_allclose(ExtractGradient(fin)[0], finite, rtol=1e-5, atol=1e-8)
    # Symbolic: the expression of the output and of the rates evaluates to the same numbers.
    symbolic = system.ToSymbolic()
    variables = [Variable(f"x{i}") for i in range(n)]
    context = symbolic.CreateDefaultContext()
    context.SetContinuousState(np.array([Expression(v) for v in variables]))
    symbolic.GetInputPort("plane_state").FixValue(context, np.array([Expression(v) for v in plane_state]))
    symbolic.GetInputPort("reference").FixValue(context, np.array([Expression(v) for v in reference]))
    env = {v: float(xi) for v, xi in zip(variables, x)}
    expression = symbolic.GetOutputPort("fin_command").Eval(context)[0]
    assert expression.Evaluate(env) == pytest.approx(value, rel=1e-10)
    np.testing.assert_allclose([e.Evaluate(env) for e in symbolic.EvalTimeDerivatives(context).CopyToVector()],
                               rates, rtol=1e-10, atol=1e-14)
    # Compiled numpy batch (aurv_drake.fast.compiled), the inputs held by constant sources: every column agrees.
    builder = DiagramBuilder()
    channel = builder.AddNamedSystem("controller", factory())
    for port, signal in (("plane_state", plane_state), ("reference", reference)):
        source = builder.AddNamedSystem(port, ConstantVectorSource(signal))
        builder.Connect(source.get_output_port(), channel.GetInputPort(port))
    compiled = compile_loop(ScenarioLoop(None, builder.Build(), {"controller": channel}, {}),
                            ports=("controller.fin_command",))
    batch = np.stack([x, _initial_state(system)], axis=1)
    xdot, outputs = compiled.evaluate(0.0, batch, ports=("controller.fin_command",))
    assert outputs["controller.fin_command"][0, 0] == pytest.approx(value, rel=1e-12)
    assert outputs["controller.fin_command"][0, 1] == pytest.approx(
        _outputs(system, batch[:, 1], plane_state, reference), rel=1e-12)
    np.testing.assert_allclose(xdot[:, 0], rates, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_gains_are_numeric_parameters_of_the_context(plane):
    """The gains and the nominal model live in the Context: changing them there changes the law as written.

    A new λ in the Context gives the output of a channel built with it, and δ_eq(λ) + δ_nf(s(λ)) of the
    equations (item 1-3 of aurv_drake.model.anfsmc), with the consequents of the state.
    """
    system = _pitch() if plane == "vertical" else _yaw()
    gains = GAINS.pitch if plane == "vertical" else GAINS.yaw
    names = anfsmc.GAIN_NAMES
    assert tuple(names) == tuple(gains.as_dict())
    if plane == "vertical":
        x = np.array([0.01, 0.0] + list(_initial_state(system)[2:]))
        plane_state, reference = [0.1, -0.03, 0.08], [0.0, 0.0, -0.1]
    else:
        x = np.array([0.01, 0.0, 0.004] + list(_initial_state(system)[3:]))
        plane_state, reference = [0.05, 0.02], [0.0, -0.03]
    context = _context(system, x, np.asarray(plane_state, float), np.asarray(reference, float))
    np.testing.assert_allclose(context.get_numeric_parameter(0).CopyToVector(), list(gains.as_dict().values()))
    fin = system.GetOutputPort("fin_command")
    before = fin.Eval(context)[0]
    changed = dataclasses.replace(gains, surface_slope=1.5 * gains.surface_slope)
    context.get_mutable_numeric_parameter(0).SetFromVector(list(changed.as_dict().values()))
    after = fin.Eval(context)[0]
    fresh = AnfsmcChannel(plane, changed)
    assert after == pytest.approx(_outputs(fresh, x, plane_state, reference), rel=1e-12)
    assert after != pytest.approx(before, rel=1e-6)
    # The hand law with the new λ: δ = δ_eq + δ_nf(s, ṡ) with the consequents of the state.
    lam, tau = changed.surface_slope, changed.reference_filter_time
    offset = 2 if plane == "vertical" else 3
    b, u = input_gain(plane), 2.0
    if plane == "vertical":
        w, q, theta = plane_state
        rate = (np.clip(reference[2], -changed.reference_limit, changed.reference_limit) - x[0]) / tau
        s = (q - rate) + lam * (theta - x[0])
        drift = vertical_rates(P, u, w, q, theta, 0.0, NUMPY)[1]
        equivalent = (-rate / tau - lam * (q - rate) - drift) / b
    else:
        v, r = plane_state
        rate = (np.clip(reference[1], -changed.reference_limit, changed.reference_limit) - x[0]) / tau
        s = (r - x[0]) + lam * x[2]
        drift = horizontal_rates(P, u, v, r, 0.0, NUMPY)[1]
        equivalent = (rate - lam * (r - x[0]) - drift) / b
    correction = neuro_fuzzy_correction(s, (s - x[1]) / changed.surface_filter_time, x[offset:], changed, NUMPY)[0]
    assert after == pytest.approx(float(equivalent + correction), rel=1e-12)
    # The model (parameter 1) is the nominal one of the equivalent control, in COEFFICIENT_NAMES order.
    from aurv_drake.model.plant import coefficient_vector
    np.testing.assert_array_equal(context.get_numeric_parameter(1).CopyToVector(), coefficient_vector(P))
    np.testing.assert_allclose(context.get_numeric_parameter(2).CopyToVector(), [2.0, b])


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
    from aurv_drake.model.controllers import FinLimits
    from aurv_drake.fast.compiled import diagram_state_names
    from aurv_drake.loops.diagrams import scenario_loop
    from aurv_drake.loops.scenarios import DepthSineScenario
    from aurv_drake.simulation import simulate

    pitch = GAINS.pitch if adaptation_rate is None else dataclasses.replace(GAINS.pitch,
                                                                             adaptation_rate=adaptation_rate)
    controller = anfsmc_controller_factory(AnfsmcGains(pitch=pitch))
    fins = FinLimits(max_rate_rad_s=5.0, time_constant_s=0.05) if fast_servo else FinLimits()
    scenario = DepthSineScenario(duration_s=duration, sine_period_s=150.0, fins=fins)
    parameters = P.scaled(Zwdot=1.1, Mqdot=0.9, Mw=1.2, Zw=0.8)
    result = simulate(scenario, controller, parameters=parameters, label="anfsmc")
    names = diagram_state_names(scenario_loop(scenario, controller).diagram)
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
    from aurv_drake.loops.scenarios import CircleScenario
    from aurv_drake.simulation import simulate

    result = simulate(CircleScenario(), anfsmc_controller_factory(), label="anfsmc")
    t = result.time
    assert abs(result["cross_track_error"][-1]) <= 1.0
    assert abs(result["depth"][-1] - CircleScenario().depth_m) <= 0.5
    assert np.max(np.abs(result["cross_track_error"][t > 300.0])) <= 1.0


# ---------------------------------------------------------------- tuning module
def test_tuning_scenarios_are_not_the_papers():
    from aurv_drake.loops.scenarios import default_scenarios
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


#: Cost of every tuning run of the frozen gains (scenario -> plant -> cost), from ``tune_anfsmc.objective``
#: on 2026-12-16; their objective (sum over scenarios of the mean over plants) is ``RECORDED_COST``.
RECORDED_RUN_COSTS = {
    "vertical": {"depth_steps": {"nominal": 0.7047726118903417, "vertex_1": 0.7036985921290909,
                                 "vertex_2": 0.7070084934642327, "vertex_3": 0.7027127541126198,
                                 "vertex_4": 0.7059956518890214}},
    "horizontal": {"heading_steps": {"nominal": 1.8605389632958564, "vertex_1": 1.8798552433401665,
                                     "vertex_2": 1.8553795173181895, "vertex_3": 1.8651252976328137,
                                     "vertex_4": 1.8407745492635577},
                   "line_following": {"nominal": 0.26283592604113337, "vertex_1": 0.26525239878699447,
                                      "vertex_2": 0.25478678146120637, "vertex_3": 0.28434545239221554,
                                      "vertex_4": 0.2636191618164143}},
}


def test_the_recorded_runs_make_the_recorded_objective():
    for plane, runs in RECORDED_RUN_COSTS.items():
        assert set(runs) == set(tune_anfsmc.PLANE_SCENARIOS[plane])
        total = sum(float(np.mean(list(costs.values()))) for costs in runs.values())
        assert total == pytest.approx(tune_anfsmc.RECORDED_COST[plane], rel=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_frozen_gains_reproduce_the_recorded_runs_of_the_objective(plane):
    """The nominal plant and the first polytope corner (the other corners are the same code on other
    coefficients): each tuning run's cost as recorded, to 1e-4.  The costs were recorded with Drake's
    RK3 at the tuning accuracy 1e-4; the fast path now integrates with our own RK3 at that accuracy,
    whose steps differ: the costs moved by up to 2.3e-5 relative (line following, vertex 1), the
    integration error of an ANFSMC loop at that accuracy."""
    channel = GAINS.pitch if plane == "vertical" else GAINS.yaw
    plants = {name: parameters for name, parameters in tune_anfsmc.tuning_plants(plane).items()
              if name in ("nominal", "vertex_1")}
    result = tune_anfsmc.objective(plane, anfsmc_controller_factory(AnfsmcGains(**{
        ("pitch" if plane == "vertical" else "yaw"): channel})), plants=plants)
    for scenario, runs in result["runs"].items():
        for plant, run in runs.items():
            assert "error" not in run and run["cost"] < tune_anfsmc.FAILURE_COST, (scenario, plant)
            assert run["cost"] == pytest.approx(RECORDED_RUN_COSTS[plane][scenario][plant], rel=1e-4), (scenario, plant)


def test_pitch_reference_has_a_right_half_plane_zero():
    """Why the command filter: δs -> θ - w/u is non-minimum phase (module docstring, item 1)."""
    zero = anfsmc.pitch_reference_zero()
    assert zero.real == pytest.approx(1.59, abs=0.01) and zero.imag == 0.0
    from aurv_drake.design.linearization import linearize_plane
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
