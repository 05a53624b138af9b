"""The corrected laws (aurv_drake.model.corrected): trim, system, certificate, the Fig. 9 steady state.

"Corrected" is r_D = ψ̇_D - K_ψ ψ_E (ψ̇_D from the guidance, eq. 35) plus
the trim feed-forward δ = δ*(x_D) - K (x - x*(x_D)) around the proposed
robust gain.  "Old loop" is eq. (29) as printed, r_D = -K_ψ ψ_E.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.optimize
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.symbolic import Expression, Jacobian, Variable
from pydrake.systems.framework import DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import ConstantVectorSource, Integrator
from pydrake.systems.scalar_conversion import TemplateSystem

from aurv_drake.loops import diagrams
from aurv_drake.fast.compiled import compile_loop
from aurv_drake.model.controllers import FinLimits
from aurv_drake.design.audit import robust_certificate
from aurv_drake.model.corrected import (
    DEFAULT_MAX_YAW_RATE,
    CorrectedStateFeedback,
    corrected_controllers,
    corrected_scenario,
    level_flight_trim,
    trim_maps,
    trim_point,
    trim_residual,
)
from aurv_drake.loops.diagrams import ScenarioLoop, gain_controllers, scenario_loop
from aurv_drake.design.linearization import UNCERTAIN_COEFFICIENTS, polytope_vertices
from aurv_drake.model.ops import DRAKE
from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.model.plant import SURGE_SPEED
from aurv_drake.loops.scenarios import CircleScenario, DepthStepsScenario, SplineScenario, YawStepsScenario
from aurv_drake.simulation import SimulationDiverged, proposed_gains, simulate
from aurv_drake.design.synthesis import certify, default_weights, design_robust_gain

U = SURGE_SPEED
NOMINAL = InfanteParameters()
GAINS = proposed_gains()
#: Fin models of the goal: (a) today's servo, (b) a near-ideal one (with a 0.02 s integrator step).
FINS = {"servo_0.5s_0.2rad_s": (FinLimits(), None),
        "near_ideal_0.02s": (FinLimits(max_angle_rad=0.4, max_rate_rad_s=10.0, time_constant_s=0.02), 0.02)}


def _vertex_parameters(plane: str, percent: float = 10.0):
    """Nominal and the four ±percent vertices of the plane's two added-mass coefficients."""
    names = UNCERTAIN_COEFFICIENTS[plane]
    yield "nominal", NOMINAL
    for a in (-1, 1):
        for b in (-1, 1):
            yield f"{a:+d}{b:+d}", NOMINAL.scaled({names[0]: 1 + a * percent / 100, names[1]: 1 + b * percent / 100})


def _with_fins(scenario, fins, max_step):
    if max_step is not None:
        scenario = dataclasses.replace(scenario, integrator=dataclasses.replace(scenario.integrator,
                                                                                max_step_s=max_step))
    return dataclasses.replace(scenario, fins=fins)


# ---------------------------------------------------------------- trim
@pytest.mark.parametrize("plane, reference", [
    ("vertical", [0.0, 0.0, 0.0]), ("vertical", [0.0, 0.0, 0.12]), ("vertical", [0.0, 0.0, -0.3]),
    ("horizontal", [0.0, 0.02]), ("horizontal", [0.0, -0.08]), ("horizontal", [0.0, 0.0])])
def test_trim_is_an_equilibrium_at_nominal_and_every_vertex(plane, reference):
    """The nominal trim zeroes the plant rates of eqs. (8) / (17)-(18) at every ±10 % vertex too
    (the polytope's coefficients are added masses, which divide the rates but do not enter them)."""
    x_star, fin_star = trim_point(plane, reference)
    if plane == "vertical":
        assert x_star[1] == 0.0 and x_star[2] == reference[2]
    else:
        assert x_star[1] == reference[1]
    for label, parameters in _vertex_parameters(plane):
        residual = trim_residual(plane, x_star, fin_star, parameters)
        assert np.abs(residual).max() < 1e-15, (label, residual)
        # The maps of the vertex model are those of the nominal one.
        assert trim_maps(parameters) == trim_maps(NOMINAL)


def test_trim_agrees_with_a_root_finder_on_the_plant_rates():
    """Independent of the closed-form maps: scipy's root of (ẇ, q̇) and (v̇, ṙ) of aurv_drake.model.plant."""
    theta, r = 0.07, 0.03
    for label, parameters in _vertex_parameters("vertical"):
        root = scipy.optimize.root(lambda z: trim_residual("vertical", [z[0], 0.0, theta], z[1], parameters)[:2],
                                   [0.0, 0.0], tol=1e-14)
        x_star, fin_star = trim_point("vertical", [0.0, 0.0, theta], parameters)
        np.testing.assert_allclose([x_star[0], fin_star], root.x, rtol=1e-9, atol=1e-14, err_msg=label)
    for label, parameters in _vertex_parameters("horizontal"):
        root = scipy.optimize.root(lambda z: trim_residual("horizontal", [z[0], r], z[1], parameters),
                                   [0.0, 0.0], tol=1e-14)
        x_star, fin_star = trim_point("horizontal", [0.0, r], parameters)
        np.testing.assert_allclose([x_star[0], fin_star], root.x, rtol=1e-9, atol=1e-14, err_msg=label)


def test_level_flight_trim_holds_depth():
    """θ_0 = atan(w*/u): ẇ = q̇ = θ̇ = 0 and ż = -u sin θ + w cos θ = 0 (eqs. 2, 8, 25 with z_e = 0)."""
    x_star, fin_star = level_flight_trim()
    w, q, theta = x_star
    assert theta == pytest.approx(math.atan(w / U), abs=1e-15)
    assert np.abs(trim_residual("vertical", x_star, fin_star)).max() < 1e-15
    assert -U * math.sin(theta) + w * math.cos(theta) == pytest.approx(0.0, abs=1e-15)
    # The heavy vehicle (W - B = 23.35 N) needs a small nose-up trim and a non-zero stern angle.
    assert 0.0 < theta < 0.01 and 0.0 < fin_star < 0.01


def test_trim_maps_reject_quadratic_damping():
    with pytest.raises(ValueError, match="Yvv"):
        trim_maps(NOMINAL.replaced(Yvv=-10.0))


# ---------------------------------------------------------------- system
def _hand_vertical(K, state, theta_d, p=NOMINAL):
    a = np.array([[p.Zw * U, p.Zds * U**2], [p.Mw * U, p.Mds * U**2]])
    b = np.array([-p.weight_minus_buoyancy * math.cos(theta_d), -p.zB_buoyancy * math.sin(theta_d)])
    w_star, fin_star = np.linalg.solve(a, b)
    return fin_star - np.dot(K, np.asarray(state) - [w_star, 0.0, theta_d])


def _hand_horizontal(K, state, r_d, p=NOMINAL):
    a = np.array([[p.Yv * U, p.Yds * U**2], [p.Nv * U, p.Nds * U**2]])
    b = np.array([-(p.Yr - p.mass) * U * r_d, -p.Nr * U * r_d])
    v_star, fin_star = np.linalg.solve(a, b)
    return fin_star - np.dot(K, np.asarray(state) - [v_star, r_d])


def _fin(system, state, reference):
    """fin_command of ``system`` with its inputs fixed to ``state``, ``reference``."""
    context = system.CreateDefaultContext()
    system.GetInputPort("plane_state").FixValue(context, np.asarray(state))
    system.GetInputPort("reference").FixValue(context, np.asarray(reference))
    return system.GetOutputPort("fin_command").Eval(context)[0]


def test_block_output_against_a_hand_computation():
    vertical = CorrectedStateFeedback(GAINS["vertical"], "vertical")
    horizontal = CorrectedStateFeedback(GAINS["horizontal"], "horizontal")
    state_v, theta_d = [0.01, -0.002, 0.03], 0.05
    assert _fin(vertical, state_v, [0.0, 0.0, theta_d]) == pytest.approx(
        _hand_vertical(GAINS["vertical"], state_v, theta_d), rel=1e-12)
    state_h = [0.02, 0.01]
    assert _fin(horizontal, state_h, [0.0, 0.05]) == pytest.approx(
        _hand_horizontal(GAINS["horizontal"], state_h, 0.05), rel=1e-12)
    # Above r_max the trim target is that of r_max (the reference limit).
    assert _fin(horizontal, state_h, [0.0, 0.3]) == pytest.approx(
        _hand_horizontal(GAINS["horizontal"], state_h, DEFAULT_MAX_YAW_RATE), rel=1e-12)
    unlimited = CorrectedStateFeedback(GAINS["horizontal"], "horizontal", max_yaw_rate=None)
    assert _fin(unlimited, state_h, [0.0, 0.3]) == pytest.approx(
        _hand_horizontal(GAINS["horizontal"], state_h, 0.3), rel=1e-12)
    # At the trim the command is the trim fin angle: the feedback part is zero.
    x_star, fin_star = trim_point("vertical", [0.0, 0.0, theta_d])
    assert _fin(vertical, x_star, [0.0, 0.0, theta_d]) == pytest.approx(fin_star, rel=1e-12)


def _batch_fin(system, states, reference):
    """fin_command for the columns of ``states`` (n, batch): the system compiled to numpy
    (aurv_drake.fast.compiled), its plane_state the state of a Drake Integrator, its reference constant."""
    builder = DiagramBuilder()
    n = states.shape[0]
    controller = builder.AddNamedSystem("controller", system)
    state = builder.AddNamedSystem("state", Integrator(n))
    source = builder.AddNamedSystem("reference", ConstantVectorSource(np.asarray(reference, dtype=float)))
    builder.Connect(state.get_output_port(), controller.GetInputPort("plane_state"))
    builder.Connect(source.get_output_port(), controller.GetInputPort("reference"))
    still = builder.AddNamedSystem("still", ConstantVectorSource(np.zeros(n)))
    builder.Connect(still.get_output_port(), state.get_input_port())
    compiled = compile_loop(ScenarioLoop(None, builder.Build(), {"controller": controller}, {}),
                            ports=("controller.fin_command",))
    return compiled.outputs(0.0, states)["controller.fin_command"][0]


def _symbolic_fin(system, state, reference):
    """fin_command of the symbolic system with inputs of Expressions."""
    symbolic = system.ToSymbolic()
    context = symbolic.CreateDefaultContext()
    symbolic.GetInputPort("plane_state").FixValue(context, np.array([Expression(e) for e in state]))
    symbolic.GetInputPort("reference").FixValue(context, np.array([Expression(e) for e in reference]))
    return symbolic.GetOutputPort("fin_command").Eval(context)[0]


def test_block_is_scalar_generic_and_batches():
    """The same law on floats, AutoDiff, symbolic Expressions and compiled numpy batches (a templated LeafSystem)."""
    cases = [("vertical", [0.01, -0.002, 0.03], [0.0, 0.0, 0.05]), ("horizontal", [0.02, 0.01], [0.0, 0.05]),
             ("horizontal", [0.02, 0.01], [0.0, -0.2])]
    for plane, state, reference in cases:
        system = CorrectedStateFeedback(GAINS[plane], plane)
        value = _fin(system, state, reference)
        autodiff = system.ToAutoDiffXd()
        context = autodiff.CreateDefaultContext()
        autodiff.GetInputPort("plane_state").FixValue(context, InitializeAutoDiff(np.asarray(state)).ravel())
        autodiff.GetInputPort("reference").FixValue(context, np.array([AutoDiffXd(r) for r in reference]))
        fin = autodiff.GetOutputPort("fin_command").Eval(context)
        assert ExtractValue(fin)[0, 0] == pytest.approx(value, rel=1e-14)
        np.testing.assert_allclose(ExtractGradient(fin)[0], -GAINS[plane], rtol=1e-14)
        variables = [Variable(f"x{i}") for i in range(len(state))] + [Variable(f"r{i}") for i in range(len(state))]
        symbolic = _symbolic_fin(system, variables[:len(state)], variables[len(state):])
        assert symbolic.Evaluate(dict(zip(variables, state + reference))) == pytest.approx(value, rel=1e-14)
        batch = _batch_fin(CorrectedStateFeedback(GAINS[plane], plane), np.tile(np.array(state)[:, None], (1, 4)),
                           reference)
        np.testing.assert_allclose(batch, value, rtol=1e-14)


def test_parameters_in_the_context_change_the_law():
    """K and the feed-forward coefficients are numeric parameters of the Context (values as documented)."""
    from aurv_drake.model.corrected import trim_maps

    maps, K = trim_maps(), GAINS["horizontal"]
    system = CorrectedStateFeedback(K, "horizontal")
    context = system.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_numeric_parameter(0).CopyToVector(), K)
    np.testing.assert_allclose(context.get_numeric_parameter(1).CopyToVector(),
                               [maps.rudder_per_rate + K[0] * maps.sway_per_rate + K[1], DEFAULT_MAX_YAW_RATE],
                               rtol=1e-15)
    state_h = [0.02, 0.01]
    system.GetInputPort("plane_state").FixValue(context, state_h)
    system.GetInputPort("reference").FixValue(context, [0.0, 0.3])
    fin = system.GetOutputPort("fin_command")
    # A larger r_max in the Context moves the trim target to the unclipped r_D = 0.3 ...
    context.get_mutable_numeric_parameter(1).SetAtIndex(1, 0.5)
    assert fin.Eval(context)[0] == pytest.approx(_hand_horizontal(K, state_h, 0.3), rel=1e-12)
    # ... and another K in the Context (its feed-forward coefficient recomputed) is the law of that K.
    other = 1.5 * np.asarray(K)
    context.get_mutable_numeric_parameter(0).SetFromVector(other)
    context.get_mutable_numeric_parameter(1).SetFromVector(
        [maps.rudder_per_rate + other[0] * maps.sway_per_rate + other[1], DEFAULT_MAX_YAW_RATE])
    assert fin.Eval(context)[0] == pytest.approx(_hand_horizontal(other, state_h, DEFAULT_MAX_YAW_RATE), rel=1e-12)
    vertical = CorrectedStateFeedback(GAINS["vertical"], "vertical")
    context = vertical.CreateDefaultContext()
    np.testing.assert_allclose(context.get_numeric_parameter(1).CopyToVector(),
                               [maps.stern_cos + GAINS["vertical"][0] * maps.w_cos,
                                maps.stern_sin + GAINS["vertical"][0] * maps.w_sin], rtol=1e-15)


def test_factory_and_scenario_helper():
    factory = corrected_controllers(GAINS)
    for plane in ("vertical", "horizontal"):
        system = factory(plane)
        assert system.get_name() == f"{plane}_controller"
        assert [system.get_input_port(i).get_name() for i in range(system.num_input_ports())] == \
            ["plane_state", "reference"]
        assert [system.get_output_port(i).get_name() for i in range(system.num_output_ports())] == ["fin_command"]
    assert corrected_scenario(CircleScenario()).heading_rate_feedforward is True
    assert corrected_scenario(SplineScenario()).heading_rate_feedforward is True
    assert corrected_scenario(DepthStepsScenario()) == DepthStepsScenario()
    assert corrected_scenario(YawStepsScenario()) == YawStepsScenario()


# ---------------------------------------------------------------- certificate
@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_certificate_of_the_gain_the_corrected_controller_uses(plane):
    """K read off the system (∂δ/∂x, symbolically) is the proposed LMI gain, and the ±10 % polytope
    has a common Lyapunov matrix for it: the LMI's own P, and one found for K alone."""
    system = corrected_controllers(GAINS)(plane)
    n = len(GAINS[plane])
    variables = [Variable(f"x{i}") for i in range(n)]
    reference = [0.0] * (n - 1) + [0.04]
    fin = _symbolic_fin(system, variables, reference)
    K = -np.array([float(e.Evaluate()) for e in Jacobian([fin], variables)[0]])
    vertices = polytope_vertices(plane, 10.0)
    design = design_robust_gain(vertices, weights=default_weights(plane))
    np.testing.assert_allclose(K, design.K, rtol=1e-12)
    assert certify(K, design.P, vertices).valid
    certificate, P = robust_certificate(K, plane)
    assert certificate.valid
    assert certificate.P_min_eig >= 1.0 - 1e-6 and max(certificate.lyapunov_max_eig) <= -1.0 + 1e-6
    assert max(certificate.closed_loop_max_real) < 0.0


def test_robust_certificate_fails_for_a_destabilising_gain():
    certificate, _ = robust_certificate(-np.asarray(GAINS["horizontal"]), "horizontal")
    assert not certificate.valid


# ---------------------------------------------------------------- Fig. 9 and the old loop
@pytest.mark.parametrize("fins_id", list(FINS))
def test_fig9_steady_state_with_the_corrected_laws(fins_id):
    """Goal: final cross-track <= 0.1 m and final depth error <= 0.01 m on the Fig. 9 circle."""
    fins, max_step = FINS[fins_id]
    scenario = corrected_scenario(_with_fins(CircleScenario(), fins, max_step))
    result = simulate(scenario, corrected_controllers(GAINS))
    assert abs(result["cross_track_error"][-1]) <= 0.1
    assert abs(result["depth_error"][-1]) <= 0.01
    late = result.time >= 300.0
    assert np.abs(result["cross_track_error"][late]).max() <= 0.01
    assert np.abs(result["depth_error"][late]).max() <= 1e-3
    assert np.abs(result["rudder_angle"]).max() < fins.max_angle_rad
    # The steady rudder is the trim of the steady turn r = U / R (eq. 18 with v = v*).
    _, rudder_trim = trim_point("horizontal", [0.0, U / CircleScenario().radius_m])
    assert result["rudder_angle"][-1] == pytest.approx(rudder_trim, rel=0.02)


def test_each_correction_alone_leaves_an_offset_on_the_circle():
    """Printed laws: 1.3 m and 4.5 cm; the ψ̇_D feed-forward alone leaves the yaw-rate (rudder-trim)
    offset, the trim alone leaves ψ_E = -ψ̇_t / K_ψ (eq. 29 without ψ̇_D)."""
    base = CircleScenario()
    printed = simulate(base, gain_controllers(GAINS))
    feedforward_only = simulate(corrected_scenario(base), gain_controllers(GAINS))
    trim_only = simulate(base, corrected_controllers(GAINS))
    assert abs(printed["cross_track_error"][-1]) > 1.0 and abs(printed["depth_error"][-1]) > 0.04
    assert abs(feedforward_only["cross_track_error"][-1]) > 0.5 and abs(feedforward_only["depth_error"][-1]) > 0.04
    assert abs(trim_only["cross_track_error"][-1]) > 0.3 and abs(trim_only["depth_error"][-1]) < 1e-6
    path_rate = U / base.radius_m
    assert trim_only["heading_error"][-1] == pytest.approx(-path_rate / base.heading_gain_per_s, rel=0.02)


def test_corrected_controller_follows_the_fig8_spline_only_with_the_yaw_rate_limit():
    """The limit decides Fig. 8 (which is why the study tunes it on other manoeuvres): a quarter of the
    rudder travel follows the spline, the default half ends off the path, no limit diverges."""
    from aurv_drake.model.corrected import yaw_rate_at_rudder_fraction

    assert DEFAULT_MAX_YAW_RATE == pytest.approx(yaw_rate_at_rudder_fraction(0.5, 0.4), rel=1e-15)
    scenario = corrected_scenario(SplineScenario())
    tight = simulate(scenario, corrected_controllers(GAINS, max_yaw_rate=yaw_rate_at_rudder_fraction(0.25)))
    default = simulate(scenario, corrected_controllers(GAINS))
    assert abs(tight["cross_track_error"][-1]) <= 0.01
    assert abs(default["cross_track_error"][-1]) > 10 * abs(tight["cross_track_error"][-1])
    with pytest.raises(SimulationDiverged, match=r"\|r\|"):
        simulate(scenario, corrected_controllers(GAINS, max_yaw_rate=None))


def test_yaw_rate_at_rudder_fraction():
    from aurv_drake.model.corrected import yaw_rate_at_rudder_fraction

    maps = trim_maps()
    rate = yaw_rate_at_rudder_fraction(0.5, 0.4)
    assert abs(maps.horizontal(rate)[1]) == pytest.approx(0.2, rel=1e-12)     # the trim rudder: half of 0.4 rad
    with pytest.raises(ValueError, match="fraction must be in"):
        yaw_rate_at_rudder_fraction(1.5)
    with pytest.raises(ValueError, match="max_angle_rad"):
        yaw_rate_at_rudder_fraction(0.5, -1.0)


@TemplateSystem.define("_OldYawLaw_")
def _OldYawLaw_(T):  # noqa: N802
    """Eq. (29) as printed, r_D = -K_ψ wrap(ψ - ψ_D), written out here (the loop before the correction);
    the ports of aurv_drake.model.guidance.YawBackstepping without the feed-forward."""

    class Impl(LeafSystem_[T]):
        def _construct(self, heading_gain, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._gain = float(heading_gain)
            self.DeclareVectorInputPort("horizontal_state", 5)
            self.DeclareVectorInputPort("desired_heading", 1)
            self.DeclareVectorOutputPort("reference", 2, lambda c, o: o.SetFromVector(
                np.array([0.0 * self._rate(c), self._rate(c)])))
            self.DeclareVectorOutputPort("heading_error", 1, lambda c, o: o.SetFromVector(
                np.array([self._error(c)])))

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._gain, converter=converter)

        def _error(self, context):
            return DRAKE.wrap_angle(self.get_input_port(0).Eval(context)[2] - self.get_input_port(1).Eval(context)[0])

        def _rate(self, context):
            return -self._gain * self._error(context)

    return Impl


def _old_loop(scenario, controller, monkeypatch):
    """The scenario's loop built by aurv_drake.loops.diagrams with _OldYawLaw_ as its yaw_backstepping system."""
    with monkeypatch.context() as patch:
        patch.setattr(diagrams, "YawBackstepping",
                      lambda gain, heading_rate_feedforward=False: _OldYawLaw_[None](gain))
        return scenario_loop(scenario, controller)


def _sources(loop, system_name):
    """``{input port name: "system.port"}`` feeding the inputs of ``system_name`` in the loop's Diagram."""
    result = {}
    for (system, input_index), (source, output_index) in loop.diagram.connection_map().items():
        if system.get_name() == system_name:
            result[system.get_input_port(input_index).get_name()] = \
                f"{source.get_name()}.{source.get_output_port(output_index).get_name()}"
    return result


@pytest.mark.parametrize("scenario", [CircleScenario(), SplineScenario()], ids=lambda s: s.name)
def test_feedforward_off_is_exactly_the_old_loop(scenario, monkeypatch):
    loop = scenario_loop(scenario, gain_controllers(GAINS))
    yaw = loop.systems["yaw_backstepping"]
    assert [yaw.get_input_port(i).get_name() for i in range(yaw.num_input_ports())] == \
        ["horizontal_state", "desired_heading"]
    assert not any(source.endswith("desired_heading_rate")
                   for name in loop.systems for source in _sources(loop, name).values())
    old = _old_loop(scenario, gain_controllers(GAINS), monkeypatch)
    from aurv_drake.model.guidance import YawBackstepping

    assert isinstance(yaw, YawBackstepping) and not isinstance(old.systems["yaw_backstepping"], YawBackstepping)
    assert _sources(old, "yaw_backstepping") == _sources(loop, "yaw_backstepping")
    ports = ("yaw_backstepping.reference", "horizontal_controller.fin_command", "guidance.desired_heading")
    compiled, compiled_old = compile_loop(loop, ports=ports), compile_loop(old, ports=ports)
    assert compiled.state_names == compiled_old.state_names
    rng = np.random.default_rng(7)
    x = compiled.initial_state[:, None] + rng.normal(scale=0.3, size=(compiled.num_states, 64))
    xdot, outputs = compiled.evaluate(0.0, x, ports=ports)
    xdot_old, outputs_old = compiled_old.evaluate(0.0, x, ports=ports)
    assert np.array_equal(xdot, xdot_old)
    for port in ports:
        assert np.array_equal(outputs[port], outputs_old[port])
    # With the flag on, the only change is + ψ̇_D (the guidance's desired_heading_rate).
    on = scenario_loop(corrected_scenario(scenario), gain_controllers(GAINS))
    assert _sources(on, "yaw_backstepping")["heading_rate_feedforward"] == "guidance.desired_heading_rate"
    compiled_on = compile_loop(on, ports=("yaw_backstepping.reference", "guidance.desired_heading_rate"))
    outputs_on = compiled_on.outputs(0.0, x)
    np.testing.assert_allclose(outputs_on["yaw_backstepping.reference"][1],
                               outputs_old["yaw_backstepping.reference"][1]
                               + outputs_on["guidance.desired_heading_rate"][0],
                               rtol=1e-12, atol=1e-15)
