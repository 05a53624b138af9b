"""The corrected laws (aurv_drake.corrected): trim, block, certificate, the Fig. 9 steady state.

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
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Jacobian, Variable

from aurv_drake.controllers import FinLimits
from aurv_drake.corrected import (
    DEFAULT_MAX_YAW_RATE,
    corrected_controllers,
    corrected_scenario,
    corrected_state_feedback_block,
    level_flight_trim,
    robust_certificate,
    trim_maps,
    trim_point,
    trim_residual,
)
from aurv_drake.diagrams import gain_controllers, scenario_wiring
from aurv_drake.linearization import UNCERTAIN_COEFFICIENTS, polytope_vertices
from aurv_drake.ops import DRAKE, NUMPY
from aurv_drake.parameters import InfanteParameters
from aurv_drake.plant import SURGE_SPEED
from aurv_drake.scenarios import CircleScenario, DepthStepsScenario, SplineScenario, YawStepsScenario
from aurv_drake.simulation import SimulationDiverged, proposed_gains, simulate
from aurv_drake.synthesis import certify, default_weights, design_robust_gain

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
    """Independent of the closed-form maps: scipy's root of (ẇ, q̇) and (v̇, ṙ) of aurv_drake.plant."""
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


# ---------------------------------------------------------------- block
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


def _fin(block, state, reference, ops=DRAKE):
    inputs = {"plane_state": np.asarray(state), "reference": np.asarray(reference)}
    return block.outputs_fn(0.0, np.zeros(0), inputs, ops)["fin_command"][0]


def test_block_output_against_a_hand_computation():
    vertical = corrected_state_feedback_block("c", GAINS["vertical"], "vertical")
    horizontal = corrected_state_feedback_block("c", GAINS["horizontal"], "horizontal")
    state_v, theta_d = [0.01, -0.002, 0.03], 0.05
    assert _fin(vertical, state_v, [0.0, 0.0, theta_d]) == pytest.approx(
        _hand_vertical(GAINS["vertical"], state_v, theta_d), rel=1e-12)
    state_h = [0.02, 0.01]
    assert _fin(horizontal, state_h, [0.0, 0.05]) == pytest.approx(
        _hand_horizontal(GAINS["horizontal"], state_h, 0.05), rel=1e-12)
    # Above r_max the trim target is that of r_max (the reference limit).
    assert _fin(horizontal, state_h, [0.0, 0.3]) == pytest.approx(
        _hand_horizontal(GAINS["horizontal"], state_h, DEFAULT_MAX_YAW_RATE), rel=1e-12)
    unlimited = corrected_state_feedback_block("c", GAINS["horizontal"], "horizontal", max_yaw_rate=None)
    assert _fin(unlimited, state_h, [0.0, 0.3]) == pytest.approx(
        _hand_horizontal(GAINS["horizontal"], state_h, 0.3), rel=1e-12)
    # At the trim the command is the trim fin angle: the feedback part is zero.
    x_star, fin_star = trim_point("vertical", [0.0, 0.0, theta_d])
    assert _fin(vertical, x_star, [0.0, 0.0, theta_d]) == pytest.approx(fin_star, rel=1e-12)


def test_block_is_scalar_generic_and_batches():
    """The same function on floats, AutoDiff, symbolic Expressions and numpy batches (blocks.py contract)."""
    cases = [("vertical", [0.01, -0.002, 0.03], [0.0, 0.0, 0.05]), ("horizontal", [0.02, 0.01], [0.0, 0.05]),
             ("horizontal", [0.02, 0.01], [0.0, -0.2])]
    for plane, state, reference in cases:
        block = corrected_state_feedback_block("c", GAINS[plane], plane)
        value = _fin(block, state, reference)
        autodiff = _fin(block, [AutoDiffXd(s, [1.0 if i == j else 0.0 for j in range(len(state))])
                                for i, s in enumerate(state)], reference)
        assert autodiff.value() == pytest.approx(value, rel=1e-14)
        np.testing.assert_allclose(autodiff.derivatives(), -GAINS[plane], rtol=1e-14)
        variables = [Variable(f"x{i}") for i in range(len(state))] + [Variable(f"r{i}") for i in range(len(state))]
        expressions = np.array([Expression(v) for v in variables])
        symbolic = _fin(block, expressions[:len(state)], expressions[len(state):])
        assert symbolic.Evaluate(dict(zip(variables, state + reference))) == pytest.approx(value, rel=1e-14)
        batch = _fin(block, np.tile(np.array(state)[:, None], (1, 4)), np.tile(np.array(reference)[:, None], (1, 4)),
                     NUMPY)
        np.testing.assert_allclose(batch, value, rtol=1e-14)


def test_factory_and_scenario_helper():
    factory = corrected_controllers(GAINS)
    for plane in ("vertical", "horizontal"):
        block = factory(plane)
        assert block.name == f"{plane}_controller"
        assert [p.name for p in block.inputs] == ["plane_state", "reference"]
        assert [p.name for p in block.outputs] == ["fin_command"]
    assert corrected_scenario(CircleScenario()).heading_rate_feedforward is True
    assert corrected_scenario(SplineScenario()).heading_rate_feedforward is True
    assert corrected_scenario(DepthStepsScenario()) == DepthStepsScenario()
    assert corrected_scenario(YawStepsScenario()) == YawStepsScenario()


# ---------------------------------------------------------------- certificate
@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_certificate_of_the_gain_the_corrected_controller_uses(plane):
    """K read off the block (∂δ/∂x, symbolically) is the proposed LMI gain, and the ±10 % polytope
    has a common Lyapunov matrix for it: the LMI's own P, and one found for K alone."""
    block = corrected_controllers(GAINS)(plane)
    n = len(GAINS[plane])
    variables = [Variable(f"x{i}") for i in range(n)]
    reference = [0.0] * (n - 1) + [0.04]
    fin = _fin(block, np.array([Expression(v) for v in variables]), reference)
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
    scenario = corrected_scenario(SplineScenario())
    result = simulate(scenario, corrected_controllers(GAINS))
    assert abs(result["cross_track_error"][-1]) <= 0.01
    with pytest.raises(SimulationDiverged, match=r"\|r\|"):
        simulate(scenario, corrected_controllers(GAINS, max_yaw_rate=None))


def _old_yaw_law(block, heading_gain):
    """Eq. (29) as printed, r_D = -K_ψ wrap(ψ - ψ_D), written out here (the loop before the correction)."""
    def outputs(t, x, inputs, ops):
        error = ops.wrap_angle(inputs["horizontal_state"][2] - inputs["desired_heading"][0])
        rate = -heading_gain * error
        return {"reference": [0.0 * rate, rate], "heading_error": [error]}
    return dataclasses.replace(block, outputs_fn=outputs)


@pytest.mark.parametrize("scenario", [CircleScenario(), SplineScenario()], ids=lambda s: s.name)
def test_feedforward_off_is_exactly_the_old_loop(scenario):
    loop = scenario_wiring(scenario, gain_controllers(GAINS)).wiring
    yaw = loop.block("yaw_backstepping")
    assert [p.name for p in yaw.inputs] == ["horizontal_state", "desired_heading"]
    assert not any(src.endswith("desired_heading_rate") for src, _ in loop.connections)
    old = loop.with_blocks([_old_yaw_law(yaw, scenario.heading_gain_per_s)])
    rng = np.random.default_rng(7)
    x = loop.initial_state[:, None] + rng.normal(scale=0.3, size=(len(loop.state_names), 64))
    xdot, outputs = loop.evaluate(0.0, x, ops=NUMPY)
    xdot_old, outputs_old = old.evaluate(0.0, x, ops=NUMPY)
    assert np.array_equal(xdot, xdot_old)
    for port in ("yaw_backstepping.reference", "horizontal_controller.fin_command", "guidance.desired_heading"):
        assert np.array_equal(np.asarray(outputs[port], dtype=float), np.asarray(outputs_old[port], dtype=float))
    # With the flag on, the only change is + ψ̇_D (the guidance's desired_heading_rate).
    on = scenario_wiring(corrected_scenario(scenario), gain_controllers(GAINS)).wiring
    _, outputs_on = on.evaluate(0.0, x, ops=NUMPY)
    np.testing.assert_allclose(np.asarray(outputs_on["yaw_backstepping.reference"][1], dtype=float),
                               np.asarray(outputs_old["yaw_backstepping.reference"][1], dtype=float)
                               + np.asarray(outputs_on["guidance.desired_heading_rate"][0], dtype=float),
                               rtol=1e-12, atol=1e-15)
