"""Paths, backstepping laws (eqs. 25, 29) and Serret-Frenet guidance (eqs. 35, 36)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.symbolic import Expression, Variable

from aurv_drake.fast.compiled import numpy_function
from aurv_drake.model.guidance import (
    DepthBackstepping,
    ReferenceSource,
    SerretFrenetGuidance,
    YawBackstepping,
    along_path_speed,
    desired_heading_rate,
    desired_pitch,
    desired_yaw_rate,
    guidance_heading,
    look_ahead_angle_rate,
    path_frame_error_rates,
    path_frame_errors,
)
from aurv_drake.model.ops import DRAKE, NUMPY
from aurv_drake.model.paths import (
    CirclePath,
    ConstantReference,
    PiecewiseConstantReference,
    PolynomialPath,
    SineReference,
    StraightLinePath,
)
from aurv_drake.model import paper

U = paper.SURGE_SPEED
CHI = paper.LOOK_AHEAD
CIRCLE = CirclePath(paper.CIRCLE["radius"], paper.CIRCLE["rate"])
QUARTIC = PolynomialPath(paper.TABLE4["p"], paper.TABLE4["q"])
finite = st.floats(-1e3, 1e3, allow_nan=False)


def _context(system, inputs, x=(), t=0.0):
    """A Context of ``system`` with ``inputs`` fixed on its named input ports, state ``x`` and time ``t``."""
    context = system.CreateDefaultContext()
    for name, value in inputs.items():
        value = np.asarray(value)
        system.GetInputPort(name).FixValue(context, value if value.dtype == object else value.astype(float))
    if len(x):
        context.SetContinuousState(np.asarray(x))
    context.SetTime(t)
    return context


def _outputs(system, inputs, x=(), t=0.0):
    """Every output port of ``system`` evaluated at (t, x, inputs): ``{port name: array}``."""
    context = _context(system, inputs, x, t)
    return {system.get_output_port(i).get_name(): system.get_output_port(i).Eval(context)
            for i in range(system.num_output_ports())}


def _state_rate(system, inputs, x, t=0.0):
    return system.EvalTimeDerivatives(_context(system, inputs, x, t)).CopyToVector()


# ---------------------------------------------------------------- paths
def test_circle_matches_section_5_2():
    for c in (0.0, 50.0, 157.0, 400.0):
        x, y = CIRCLE.position(c, NUMPY)
        assert (x, y) == pytest.approx((100 * math.cos(0.01 * c), 100 * math.sin(0.01 * c)))
        # ψ_t = atan2(y', x') up to 2π; the circle returns it unwrapped.
        dx, dy = CIRCLE.derivative(c, NUMPY)
        assert math.cos(CIRCLE.tangent_angle(c, NUMPY) - math.atan2(dy, dx)) == pytest.approx(1.0)
        assert CIRCLE.heading_rate_per_parameter(c, NUMPY) == pytest.approx(0.01)
        assert CIRCLE.parametric_speed(c, NUMPY) == pytest.approx(1.0)  # R k = 1: arc length


def test_quartic_matches_table4():
    c = np.linspace(0.0, 120.0, 7)
    x, y = QUARTIC.position(c, NUMPY)
    np.testing.assert_allclose(x, np.polyval(paper.TABLE4["p"][::-1], c))
    np.testing.assert_allclose(y, np.polyval(paper.TABLE4["q"][::-1], c))
    dx, dy = QUARTIC.derivative(c, NUMPY)
    np.testing.assert_allclose(dx, np.polyval(np.polyder(paper.TABLE4["p"][::-1]), c))
    np.testing.assert_allclose(dy, np.polyval(np.polyder(paper.TABLE4["q"][::-1]), c))


@pytest.mark.parametrize("path", [CIRCLE, QUARTIC, StraightLinePath(0.3, (1.0, 2.0))], ids=type)
def test_path_quantities_against_finite_differences(path):
    h = 1e-5
    for c in (3.0, 20.0, 75.0):
        x0, y0 = path.position(c - h, NUMPY)
        x1, y1 = path.position(c + h, NUMPY)
        tangent = math.atan2(y1 - y0, x1 - x0)
        assert math.cos(path.tangent_angle(c, NUMPY) - tangent) == pytest.approx(1.0, abs=1e-9)
        assert path.parametric_speed(c, NUMPY) == pytest.approx(math.hypot(x1 - x0, y1 - y0) / (2 * h), rel=1e-6)
        cos_t, sin_t = path.unit_tangent(c, NUMPY)
        assert math.hypot(cos_t, sin_t) == pytest.approx(1.0)
        rate = (np.unwrap([path.tangent_angle(c - h, NUMPY), path.tangent_angle(c + h, NUMPY)])[1]
                - np.unwrap([path.tangent_angle(c - h, NUMPY), path.tangent_angle(c + h, NUMPY)])[0]) / (2 * h)
        assert path.heading_rate_per_parameter(c, NUMPY) == pytest.approx(rate, abs=1e-6)


def test_references():
    steps = PiecewiseConstantReference(paper.DEPTH_STEPS)
    t = np.array([0.0, 199.9, 200.0, 399.9, 400.0, 599.0, 700.0])
    np.testing.assert_array_equal(steps.value(t, NUMPY), [4, 4, 8, 8, 6, 6, 6])
    assert [steps.value(v, DRAKE) for v in (0.0, 250.0, 450.0)] == [4.0, 8.0, 6.0]
    symbolic = steps.value(Expression(Variable("t")), DRAKE)
    assert isinstance(symbolic, Expression)
    sine = SineReference(6.0, 2.0, 200.0)
    assert sine.value(50.0, NUMPY) == pytest.approx(8.0)
    assert ConstantReference(10.0).value(np.zeros(3), NUMPY).tolist() == [10.0] * 3
    with pytest.raises(ValueError, match="contiguous"):
        PiecewiseConstantReference(((0.0, 10.0, 1.0), (20.0, 30.0, 2.0)))


def test_reference_source_is_symbolic_friendly():
    system = ReferenceSource(PiecewiseConstantReference(paper.DEPTH_STEPS), "desired_depth")
    assert _outputs(system, {}, t=250.0)["desired_depth"].tolist() == [8.0]
    symbolic = system.ToSymbolic()
    t = Variable("t")
    expression = _outputs(symbolic, {}, t=Expression(t))["desired_depth"][0]
    assert isinstance(expression, Expression)
    assert expression.Evaluate({t: 250.0}) == 8.0


# ---------------------------------------------------------------- eq. (25)
def test_desired_pitch_at_zero_depth_error_is_the_flow_angle():
    system = DepthBackstepping(approach_angle=0.35, depth_gain=0.2)
    for w in (-0.3, 0.0, 0.12):
        out = _outputs(system, {"vertical_state": [w, 0.0, 0.0, 0.0, 7.0], "desired_depth": [7.0]})
        assert out["desired_pitch"][0] == pytest.approx(math.atan(w / U))
        assert out["reference"][2] == pytest.approx(math.atan(w / U))
        assert out["reference"][0] == 0.0 and out["reference"][1] == 0.0
        assert out["depth_error"][0] == 0.0


def test_desired_pitch_pitches_up_when_too_deep():
    # NED: z down; too deep (z_e > 0) needs ż < 0 = -u sin θ, i.e. θ_D > 0 (nose up).
    assert desired_pitch(3.0, 0.0, U, 0.35, 0.2, NUMPY) == pytest.approx(0.35 * math.tanh(0.6))
    assert desired_pitch(-3.0, 0.0, U, 0.35, 0.2, NUMPY) < 0


@settings(max_examples=200, deadline=None)
@given(z_error=finite, heave=st.floats(-2.0, 2.0), theta_g=st.floats(0.01, 1.5), k_p=st.floats(1e-3, 10.0))
def test_desired_pitch_is_bounded(z_error, heave, theta_g, k_p):
    # |θ_D - atan(w/u)| <= θ_G for every depth error (Theorem 1's "maximum approach angle").
    value = desired_pitch(z_error, heave, U, theta_g, k_p, NUMPY)
    assert abs(value - math.atan(heave / U)) <= theta_g + 1e-12
    # With θ = θ_D, eqs. (26)-(28): ż = -w_v sin(θ - σ) has the sign opposite to z_e.
    z_dot = -U * math.sin(value) + heave * math.cos(value)
    assert z_dot * z_error <= 1e-12


def test_depth_backstepping_rejects_bad_gains():
    with pytest.raises(ValueError, match="approach_angle"):
        DepthBackstepping(approach_angle=2.0, depth_gain=0.2)
    with pytest.raises(ValueError, match="depth_gain"):
        DepthBackstepping(approach_angle=0.3, depth_gain=-1.0)


# ---------------------------------------------------------------- eq. (29)
def test_desired_yaw_rate_wraps_the_error():
    system = YawBackstepping(heading_gain=0.5)
    out = _outputs(system, {"horizontal_state": [0.0, 0.0, 2 * math.pi + 0.1, 0.0, 0.0], "desired_heading": [0.0]})
    assert out["heading_error"][0] == pytest.approx(0.1)
    assert out["reference"][1] == pytest.approx(-0.05)
    assert out["reference"][0] == 0.0


def test_heading_rate_feedforward_is_added():
    system = YawBackstepping(heading_gain=0.5, heading_rate_feedforward=True)
    out = _outputs(system, {"horizontal_state": [0.0, 0.0, 0.2, 0.0, 0.0], "desired_heading": [0.0],
                           "heading_rate_feedforward": [0.02]})
    assert out["reference"][1] == pytest.approx(-0.1 + 0.02)


@settings(max_examples=200, deadline=None)
@given(heading=st.floats(-50.0, 50.0), desired=st.floats(-50.0, 50.0), gain=st.floats(1e-3, 10.0))
def test_heading_error_is_wrapped(heading, desired, gain):
    rate, error = desired_yaw_rate(heading, desired, gain, NUMPY)
    assert -math.pi <= error <= math.pi
    assert math.cos(error - (heading - desired)) == pytest.approx(1.0, abs=1e-9)
    assert rate == pytest.approx(-gain * error)


# ---------------------------------------------------------------- eqs. (35), (36)
def test_on_the_path_with_zero_error():
    system = SerretFrenetGuidance(CIRCLE, CHI)
    c, v = 123.0, 0.07
    x, y = CIRCLE.position(c, NUMPY)
    psi_t = CIRCLE.tangent_angle(c, NUMPY)
    state = [v, 0.0, psi_t, x, y]
    out = _outputs(system, {"horizontal_state": state}, x=[c])
    assert out["path_errors"] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert out["desired_heading"][0] == pytest.approx(psi_t - math.atan(v / U))
    c_dot = _state_rate(system, {"horizontal_state": state}, [c])[0]
    assert c_dot == pytest.approx(math.hypot(U, v))  # (36) with zero error: the vehicle speed
    assert out["path_heading_rate"][0] == pytest.approx(0.01 * c_dot)


def test_update_law_divides_by_the_parametric_speed_for_the_quartic():
    system = SerretFrenetGuidance(QUARTIC, CHI)
    c = 20.0
    x, y = QUARTIC.position(c, NUMPY)
    state = np.array([0.0, 0.0, QUARTIC.tangent_angle(c, NUMPY), x, y])
    c_dot = _state_rate(system, {"horizontal_state": state}, [c])[0]
    assert c_dot == pytest.approx(U / QUARTIC.parametric_speed(c, NUMPY))
    assert c_dot > 0


def test_cross_track_sign_and_steering_direction():
    path = StraightLinePath(0.0)  # along north
    along, cross, tangent = path_frame_errors(path, 0.0, 0.0, 5.0, NUMPY)  # 5 m east = starboard
    assert (along, cross, tangent) == pytest.approx((0.0, 5.0, 0.0))
    heading = guidance_heading(tangent, 0.0, U, along, cross, CHI, NUMPY)
    assert heading < 0  # turn to port, back towards the path
    assert heading == pytest.approx(-math.atan(5.0 / CHI))


@settings(max_examples=200, deadline=None)
@given(along=finite, cross=finite, sway=st.floats(-1.0, 1.0), chi=st.floats(0.5, 100.0))
def test_update_law_bounds(along, cross, sway, chi):
    speed = along_path_speed(sway, U, along, cross, chi, NUMPY)
    total = math.hypot(U, sway)
    assert 0.0 < speed < 2 * total + 1e-9
    assert speed <= 2 * total * math.sqrt(chi**2 + along**2) / math.sqrt(chi**2 + along**2 + cross**2) + 1e-9


@settings(max_examples=100, deadline=None)
@given(c=st.floats(0.0, 600.0), dx=st.floats(-30.0, 30.0), dy=st.floats(-30.0, 30.0), sway=st.floats(-0.5, 0.5))
def test_guidance_makes_the_path_errors_converge(c, dx, dy, sway):
    """With the course set to eq. (35) and c_a by (36), V = (x_f/t² + y_f/t²)/2 decreases.

    Uses the NED kinematics ẋ = u cos ψ - v sin ψ, ẏ = u sin ψ + v cos ψ
    (the sign of the corrected eq. 11); the time derivative of the errors is
    a central difference of :func:`path_frame_errors` along the motion.
    """
    xp, yp = CIRCLE.position(c, NUMPY)
    x, y = xp + dx, yp + dy
    along, cross, tangent = path_frame_errors(CIRCLE, c, x, y, NUMPY)
    if math.hypot(along, cross) < 1e-3:
        return
    psi = guidance_heading(tangent, sway, U, along, cross, CHI, NUMPY)
    c_dot = along_path_speed(sway, U, along, cross, CHI, NUMPY) / CIRCLE.parametric_speed(c, NUMPY)
    x_dot, y_dot = U * math.cos(psi) - sway * math.sin(psi), U * math.sin(psi) + sway * math.cos(psi)
    h = 1e-6
    ahead = path_frame_errors(CIRCLE, c + h * c_dot, x + h * x_dot, y + h * y_dot, NUMPY)
    behind = path_frame_errors(CIRCLE, c - h * c_dot, x - h * x_dot, y - h * y_dot, NUMPY)
    v_dot = (along * (ahead[0] - behind[0]) + cross * (ahead[1] - behind[1])) / (2 * h)
    total = math.hypot(U, sway)
    expected = -total * (along**2 + cross**2) / math.sqrt(CHI**2 + along**2 + cross**2)
    assert v_dot == pytest.approx(expected, rel=1e-4, abs=1e-6)
    assert v_dot < 0


def test_guidance_system_is_scalar_generic():
    system = SerretFrenetGuidance(QUARTIC, CHI)
    assert [system.get_input_port(i).get_name() for i in range(system.num_input_ports())] == ["horizontal_state"]
    assert system.GetOutputPort("desired_heading").size() == 1
    assert system.GetOutputPort("path_errors").size() == 2
    assert system.num_continuous_states() == 1
    x, state = np.array([17.0]), np.array([0.1, 0.02, 0.4, 8.0, 9.0])
    numeric = _outputs(system, {"horizontal_state": state}, x=x)
    variables, c_var = [Variable(f"s{i}") for i in range(5)], Variable("c")
    symbolic = _outputs(system.ToSymbolic(), {"horizontal_state": np.array([Expression(v) for v in variables])},
                        x=np.array([Expression(c_var)]))
    environment = {**dict(zip(variables, state)), c_var: 17.0}
    ports = ("desired_heading", "path_errors", "path_tangent", "path_heading_rate", "desired_heading_rate")
    # Batch: the symbolic outputs compiled to numpy (the batch path of aurv_drake.fast.compiled), 3 equal columns.
    flat = [Expression(e) if not isinstance(e, Expression) else e for port in ports for e in symbolic[port]]
    batch_values = numpy_function(flat, {"s": variables, "c": [c_var]})(
        s=np.tile(state[:, None], (1, 3)), c=np.tile(x[:, None], (1, 3)))
    start = 0
    for port in ports:
        size = len(symbolic[port])
        batch = np.array([np.broadcast_to(v, (3,)) for v in batch_values[start:start + size]])
        start += size
        np.testing.assert_allclose(batch[:, 0], numeric[port], rtol=1e-12)
        np.testing.assert_allclose(batch[:, 2], numeric[port], rtol=1e-12)
        values = [e.Evaluate(environment) if isinstance(e, Expression) else float(e)
                  for e in symbolic[port]]
        np.testing.assert_allclose(values, numeric[port], rtol=1e-12)


def test_guidance_outputs_are_computed_once_per_context_value(monkeypatch):
    """The seven output ports read one cache entry: one computation for all of them, redone (with the
    new numbers) after the state changes; numeric and symbolic scalars alike."""
    for system in (SerretFrenetGuidance(CIRCLE, CHI), SerretFrenetGuidance(CIRCLE, CHI).ToSymbolic()):
        calls = []
        impl = type(system)
        original = impl._outputs
        monkeypatch.setattr(impl, "_outputs", lambda self, c: calls.append(1) or original(self, c))
        context = system.CreateDefaultContext()
        system.get_input_port(0).FixValue(context, np.array([0.1, 0.02, 0.4, 8.0, 9.0]))
        first = [system.get_output_port(i).Eval(context) for i in range(system.num_output_ports())]
        assert system.num_output_ports() == 7 and len(calls) == 1
        context.SetContinuousState([35.0])
        second = [system.get_output_port(i).Eval(context) for i in range(system.num_output_ports())]
        assert len(calls) == 2
        assert str(first[2][0]) != str(second[2][0])            # path_parameter follows the state
        monkeypatch.undo()


# ---------------------------------------------------------------- ψ̇_D of eq. (35), the corrected eq. (29)
def _flow(path, c, state):
    """(ċ_a, ẋ, ẏ) of the guidance update (36) and the NED kinematics (10)-(11) at constant u."""
    v, _, psi, x, y = state
    along, cross, _ = path_frame_errors(path, c, x, y, NUMPY)
    c_dot = along_path_speed(v, U, along, cross, CHI, NUMPY) / path.parametric_speed(c, NUMPY)
    return c_dot, U * math.cos(psi) - v * math.sin(psi), U * math.sin(psi) + v * math.cos(psi)


@pytest.mark.parametrize("path, c, offset", [(CIRCLE, 40.0, (3.0, -7.0)), (CIRCLE, 300.0, (-12.0, 5.0)),
                                             (QUARTIC, 20.0, (4.0, 6.0)), (QUARTIC, 55.0, (-2.0, -9.0))],
                         ids=["circle-a", "circle-b", "quartic-turn", "quartic-b"])
def test_desired_heading_rate_is_the_time_derivative_of_eq_35_at_constant_sway(path, c, offset):
    """ψ̇_D output = d/dt [ψ_D + atan(v/u)] along the motion (central difference in time).

    Holding v fixed removes exactly the sideslip-rate term the output leaves
    out; everything else (ψ_t(c_a), x_f/t, y_f/t) moves with ċ_a, ẋ, ẏ.
    """
    system = SerretFrenetGuidance(path, CHI)
    xp, yp = path.position(c, NUMPY)
    state = np.array([0.15, 0.03, path.tangent_angle(c, NUMPY) + 0.4, xp + offset[0], yp + offset[1]])
    out = _outputs(system, {"horizontal_state": state}, x=[c])
    c_dot, x_dot, y_dot = _flow(path, c, state)
    assert out["path_heading_rate"][0] == pytest.approx(path.heading_rate_per_parameter(c, NUMPY) * c_dot)

    def heading_without_sideslip(h):
        moved = state + h * np.array([0.0, 0.0, state[1], x_dot, y_dot])
        return (_outputs(system, {"horizontal_state": moved}, x=[c + h * c_dot])["desired_heading"][0]
                + math.atan(state[0] / U))

    h = 1e-5
    expected = (heading_without_sideslip(h) - heading_without_sideslip(-h)) / (2 * h)
    assert out["desired_heading_rate"][0] == pytest.approx(expected, rel=1e-6, abs=1e-9)
    assert abs(out["desired_heading_rate"][0] - out["path_heading_rate"][0]) > 1e-3  # the look-ahead term


def test_path_frame_error_rates_are_eq_20():
    """(ẋ_f/t, ẏ_f/t) against a central difference of the errors along the motion, quartic path."""
    c, state = 33.0, np.array([-0.2, 0.05, 1.1, 0.0, 0.0])
    xp, yp = QUARTIC.position(c, NUMPY)
    state[3:] = (xp - 5.0, yp + 8.0)
    c_dot, x_dot, y_dot = _flow(QUARTIC, c, state)
    along, cross, tangent = path_frame_errors(QUARTIC, c, state[3], state[4], NUMPY)
    rates = path_frame_error_rates(state[0], U, state[2], tangent,
                                   QUARTIC.heading_rate_per_parameter(c, NUMPY) * c_dot, along, cross,
                                   c_dot * QUARTIC.parametric_speed(c, NUMPY), NUMPY)
    h = 1e-6
    ahead = path_frame_errors(QUARTIC, c + h * c_dot, state[3] + h * x_dot, state[4] + h * y_dot, NUMPY)
    behind = path_frame_errors(QUARTIC, c - h * c_dot, state[3] - h * x_dot, state[4] - h * y_dot, NUMPY)
    np.testing.assert_allclose(rates, [(ahead[0] - behind[0]) / (2 * h), (ahead[1] - behind[1]) / (2 * h)],
                               rtol=1e-6, atol=1e-9)


def test_desired_heading_rate_on_the_circle_with_zero_error_is_the_path_rate():
    """On the path with the course along the tangent, ẏ_f/t = 0 and ψ̇_D = ψ̇_t = U / R."""
    system = SerretFrenetGuidance(CIRCLE, CHI)
    c, v = 250.0, -0.07
    x, y = CIRCLE.position(c, NUMPY)
    state = [v, 0.02, CIRCLE.tangent_angle(c, NUMPY) - math.atan(v / U), x, y]
    out = _outputs(system, {"horizontal_state": state}, x=[c])
    assert out["desired_heading_rate"][0] == pytest.approx(0.01 * math.hypot(U, v), rel=1e-9)
    assert out["desired_heading_rate"][0] == pytest.approx(out["path_heading_rate"][0], rel=1e-9)


def test_look_ahead_angle_rate_by_hand():
    # atan(y / sqrt(χ² + x²)) with x = 3, y = 4, ẋ = 0.5, ẏ = -0.2, χ = 10.
    delta = math.sqrt(109.0)
    expected = (-0.2 * delta - 4.0 * (3.0 * 0.5 / delta)) / (109.0 + 16.0)
    assert look_ahead_angle_rate(3.0, 4.0, 0.5, -0.2, 10.0, NUMPY) == pytest.approx(expected, rel=1e-12)
    assert desired_heading_rate(0.02, 3.0, 4.0, 0.5, -0.2, 10.0, NUMPY) == pytest.approx(0.02 - expected, rel=1e-12)
