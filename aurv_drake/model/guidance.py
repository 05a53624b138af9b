"""Kinematic (outer-loop) control: backstepping and Serret-Frenet guidance.

Equations of Section 3 of the paper, each written once as a pure function of
its arguments and an :class:`~aurv_drake.model.ops.Ops`, and used by a templated
Drake ``LeafSystem`` class (:class:`DepthBackstepping_`, :class:`YawBackstepping_`,
:class:`SerretFrenetGuidance_`, :class:`ReferenceSource_`):

* depth backstepping, Theorem 1, eq. (25):
  θ_D = θ_G tanh(K_p z_e) + atan(w/u), z_e = z - z_D (NED, z down);
  with ż = -w_v sin(θ - atan(w/u)) (eqs. 26-28) a pitch θ = θ_D gives
  ż = -w_v sin(θ_G tanh(K_p z_e)), which drives z_e to zero for θ_G < π/2;
* yaw backstepping, Theorem 2, eq. (29): r_D = -K_ψ ψ_E, ψ_E = ψ - ψ_D
  wrapped to (-π, π]; optionally corrected to r_D = ψ̇_D - K_ψ ψ_E (see
  "The dropped ψ̇_D term" below);
* path-following guidance, eqs. (35)-(36), for a :class:`~aurv_drake.model.paths.PlanarPath`
  with the path parameter c_a as the system's state.

The outer-loop systems output the inner loop's ``reference`` in the layout of
the controller interface (see :mod:`aurv_drake.model.controllers`): vertical
``[0, 0, θ_D]`` for ``[w, q, θ]``, horizontal ``[0, r_D]`` for ``[v, r]``.

Serret-Frenet errors and signs
------------------------------
The errors (x_f/t, y_f/t) of eq. (20) are the vehicle position relative to
the path point p(c_a), resolved in the path frame (tangent ψ_t):

    x_f/t =  cos ψ_t (x - x_D) + sin ψ_t (y - y_D)      (along-track),
    y_f/t = -sin ψ_t (x - x_D) + cos ψ_t (y - y_D)      (cross-track,
                                                          > 0 to starboard).

With the NED kinematics ẋ = u cos ψ - v sin ψ, ẏ = u sin ψ + v cos ψ (the
printed eq. 11 has the sign of u sin ψ wrong, see
``aurv_drake.model.plant.MODEL_CORRECTIONS``) the course is ψ + atan(v/u) at speed
U = sqrt(u² + v²).  Eq. (35) sets the course to ψ_t - atan(y_f/t / Δ),
Δ = sqrt(χ² + x_f/t²), so, along a path of any curvature,

    d/dt y_f/t = -U y_f/t / sqrt(Δ² + y_f/t²) - p_e ċ_a x_f/t,
    d/dt x_f/t =  U Δ / sqrt(Δ² + y_f/t²) - s_dot + p_e ċ_a y_f/t,

and the update law (36), s_dot = U (Δ + x_f/t) / sqrt(Δ² + y_f/t²), leaves
d/dt x_f/t = -U x_f/t / sqrt(Δ² + y_f/t²) + p_e ċ_a y_f/t: with
V = (x_f/t² + y_f/t²)/2, V̇ = -U (x_f/t² + y_f/t²) / sqrt(Δ² + y_f/t²) < 0, the
errors converge (this is the check asked for; with the printed eq. 11 the
path frame is mirrored and (35) steers away).

Eq. (36) is a speed along the path [m/s].  For a path whose parameter is
not arc length (the quartic of Table 4) we integrate
ċ_a = s_dot / |p'(c_a)|, which reduces to (36) for arc-length paths (the
circle of Fig. 9, R k = 1).  0 < s_dot < 2U always (numerator in
(0, 2Δ), denominator >= Δ).

The dropped ψ̇_D term (Theorem 2)
--------------------------------
The proof of Theorem 2 differentiates (31), ψ_E = ψ_h - ψ_D, as
ψ̇_E = r_h (32), i.e. it takes ψ̇_D = 0.  With the guidance (35) ψ_D moves
(on the circle at the path rate ψ̇_t = p_e ċ_a, Section 5.2), so (32) is
really ψ̇_E = r_h - ψ̇_D and, with ε_h = ψ_E²/2 (30) and the yaw rate taken
as the virtual input r_h = r_D, the backstepping step that gives
ε̇_h = -K_ψ ψ_E² is

    r_D = ψ̇_D - K_ψ ψ_E                                   (29, corrected).

Differentiating (35),

    ψ̇_D = ψ̇_t - d/dt atan(v/u) - d/dt atan(y_f/t / Δ),

with ψ̇_t = p_e(c_a) ċ_a (Section 5.2) and, for Δ = sqrt(χ² + x_f/t²),

    d/dt atan(y_f/t / Δ) = (ẏ_f/t Δ - y_f/t Δ̇) / (Δ² + y_f/t²),
    Δ̇ = x_f/t ẋ_f/t / Δ,

where ẋ_f/t, ẏ_f/t are the Serret-Frenet kinematics (20) (derived from the
definitions above, ċ_a |p'(c_a)| = s_dot of (36)):

    ẋ_f/t =  u cos(ψ - ψ_t) - v sin(ψ - ψ_t) - s_dot + ψ̇_t y_f/t,
    ẏ_f/t =  u sin(ψ - ψ_t) + v cos(ψ - ψ_t)         - ψ̇_t x_f/t.

These depend on positions, v, ψ and ċ_a only, so the feed-forward is free
of algebraic loops.  The sideslip-rate term d/dt atan(v/u) = u v̇ / (u² + v²)
is left out: v̇ depends on the rudder angle at the same instant (eq. 17),
so through the inner controller it would close an algebraic loop; it
vanishes in every steady state (v constant).  :func:`desired_heading_rate`
is this ψ̇_D without it, the guidance output ``desired_heading_rate``.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer

from aurv_drake.model.leaf import positive, template_system
from aurv_drake.model.ops import DRAKE, Ops
from aurv_drake.model.paths import PlanarPath, ScalarReference
from aurv_drake.model.plant import SURGE_SPEED

__all__ = [
    "desired_pitch",
    "desired_yaw_rate",
    "path_frame_errors",
    "guidance_heading",
    "along_path_speed",
    "path_frame_error_rates",
    "look_ahead_angle_rate",
    "desired_heading_rate",
    "DepthBackstepping_",
    "DepthBackstepping",
    "YawBackstepping_",
    "YawBackstepping",
    "SerretFrenetGuidance_",
    "SerretFrenetGuidance",
    "GUIDANCE_OUTPUTS",
    "ReferenceSource_",
    "ReferenceSource",
]


# ---------------------------------------------------------------- equations
def desired_pitch(depth_error, heave, speed, approach_angle, depth_gain, ops: Ops):
    """θ_D = θ_G tanh(K_p z_e) + atan(w/u), eq. (25) [rad].

    Parameters
    ----------
    depth_error : z_e = z - z_D [m] (positive when too deep).
    heave : w [m/s].
    speed : surge u [m/s] (> 0).
    approach_angle : θ_G, the maximum approach angle [rad], 0 < θ_G < π/2.
    depth_gain : K_p [1/m] (> 0).
    """
    return approach_angle * ops.tanh(depth_gain * depth_error) + ops.atan(heave / speed)


def desired_yaw_rate(heading, desired_heading, heading_gain, ops: Ops):
    """(r_D, ψ_E): r_D = -K_ψ ψ_E, eq. (29), ψ_E = wrap(ψ - ψ_D) in (-π, π]."""
    heading_error = ops.wrap_angle(heading - desired_heading)
    return -heading_gain * heading_error, heading_error


def path_frame_errors(path: PlanarPath, parameter, x, y, ops: Ops):
    """(x_f/t, y_f/t, ψ_t): position error in the path frame at p(c_a) [m, m, rad]."""
    x_path, y_path = path.position(parameter, ops)
    cos_t, sin_t = path.unit_tangent(parameter, ops)
    dx, dy = x - x_path, y - y_path
    return cos_t * dx + sin_t * dy, -sin_t * dx + cos_t * dy, path.tangent_angle(parameter, ops)


def guidance_heading(tangent, sway, speed, along_track, cross_track, look_ahead, ops: Ops):
    """ψ_D = ψ_t - atan(v/u) - atan(y_f/t / sqrt(χ² + x_f/t²)), eq. (35) [rad].

    Not wrapped (ψ_t may be continuous, as for the circle): the heading error
    of eq. (29) is wrapped where it is formed, once, which keeps the
    symbolic expression of the loop small.
    """
    delta = ops.sqrt(look_ahead * look_ahead + along_track * along_track)
    return tangent - ops.atan(sway / speed) - ops.atan(cross_track / delta)


def along_path_speed(sway, speed, along_track, cross_track, look_ahead, ops: Ops):
    """Update law (36): sqrt(u² + v²) (Δ + x_f/t) / sqrt(Δ² + y_f/t²) [m/s], Δ = sqrt(χ² + x_f/t²)."""
    delta_squared = look_ahead * look_ahead + along_track * along_track
    delta = ops.sqrt(delta_squared)
    return (ops.sqrt(speed * speed + sway * sway) * (delta + along_track)
            / ops.sqrt(delta_squared + cross_track * cross_track))


def path_frame_error_rates(sway, speed, heading, tangent, tangent_rate, along_track, cross_track,
                           path_speed, ops: Ops):
    """(ẋ_f/t, ẏ_f/t), the Serret-Frenet kinematics (20) [m/s].

    ẋ_f/t =  u cos(ψ - ψ_t) - v sin(ψ - ψ_t) - s_dot + ψ̇_t y_f/t,
    ẏ_f/t =  u sin(ψ - ψ_t) + v cos(ψ - ψ_t)         - ψ̇_t x_f/t,

    the time derivatives of :func:`path_frame_errors` along the NED
    kinematics (eqs. 10-11, corrected sign of eq. 11).

    Parameters
    ----------
    sway : v [m/s].
    speed : surge u [m/s].
    heading : ψ [rad].
    tangent : ψ_t(c_a) [rad].
    tangent_rate : ψ̇_t = p_e(c_a) ċ_a [rad/s] (Section 5.2).
    along_track, cross_track : x_f/t, y_f/t [m].
    path_speed : s_dot = ċ_a |p'(c_a)| [m/s], the update law (36).
    """
    relative = heading - tangent
    cos_r, sin_r = ops.cos(relative), ops.sin(relative)
    along_rate = speed * cos_r - sway * sin_r - path_speed + tangent_rate * cross_track
    cross_rate = speed * sin_r + sway * cos_r - tangent_rate * along_track
    return along_rate, cross_rate


def look_ahead_angle_rate(along_track, cross_track, along_rate, cross_rate, look_ahead, ops: Ops):
    """d/dt atan(y_f/t / Δ), Δ = sqrt(χ² + x_f/t²), the look-ahead term of eq. (35) [rad/s].

    = (ẏ_f/t Δ - y_f/t Δ̇) / (Δ² + y_f/t²), Δ̇ = x_f/t ẋ_f/t / Δ.
    """
    delta_squared = look_ahead * look_ahead + along_track * along_track
    delta = ops.sqrt(delta_squared)
    delta_rate = along_track * along_rate / delta
    return (cross_rate * delta - cross_track * delta_rate) / (delta_squared + cross_track * cross_track)


def desired_heading_rate(tangent_rate, along_track, cross_track, along_rate, cross_rate, look_ahead,
                         ops: Ops):
    """ψ̇_D of eq. (35) without the sideslip-rate term [rad/s] (module docstring).

    ψ̇_D = ψ̇_t - d/dt atan(y_f/t / sqrt(χ² + x_f/t²)); the omitted
    -d/dt atan(v/u) needs v̇, which is feedthrough from the rudder.
    """
    return tangent_rate - look_ahead_angle_rate(along_track, cross_track, along_rate, cross_rate,
                                                look_ahead, ops)


# ---------------------------------------------------------------- systems
@template_system("DepthBackstepping_")
def DepthBackstepping_(T):  # noqa: N802
    """Theorem 1, eq. (25): the desired pitch of the vertical plane.

    Constructor: ``DepthBackstepping(approach_angle, depth_gain, speed=2.0)``
    (θ_G in (0, π/2) rad, K_p > 0 1/m, u > 0 m/s); numeric parameter 0:
    [θ_G, K_p, u].  Inputs ``vertical_state`` (5: w, q, θ, x, z) and
    ``desired_depth`` (1, z_D [m]).  Outputs ``reference`` (3: [0, 0, θ_D],
    for the inner controller's ``[w, q, θ]``), ``desired_pitch`` (1, θ_D
    [rad]) and ``depth_error`` (1, z_e = z - z_D [m]).
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, approach_angle: float, depth_gain: float, speed: float = SURGE_SPEED,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            theta_g = positive("DepthBackstepping", "approach_angle", approach_angle)
            if theta_g >= math.pi / 2:
                raise ValueError(f"DepthBackstepping: approach_angle must be < π/2 rad, got {theta_g!r}")
            k_p = positive("DepthBackstepping", "depth_gain", depth_gain)
            u = positive("DepthBackstepping", "speed", speed)
            self._init = (theta_g, k_p, u)
            self.parameter_names = {0: ("approach_angle_rad", "depth_gain_per_m", "speed_m_s")}
            self.DeclareNumericParameter(BasicVector_[T](list(self._init)))
            self.DeclareVectorInputPort("vertical_state", 5)
            self.DeclareVectorInputPort("desired_depth", 1)
            self.DeclareVectorOutputPort("reference", 3, lambda c, o: o.SetFromVector(self._reference(c)))
            self.DeclareVectorOutputPort("desired_pitch", 1, lambda c, o: o.SetFromVector(
                np.array([self._terms(c)[0]])))
            self.DeclareVectorOutputPort("depth_error", 1, lambda c, o: o.SetFromVector(
                np.array([self._terms(c)[1]])))
            self.description = (f"depth backstepping θ_D = θ_G tanh(K_p z_e) + atan(w/u), eq. (25) "
                                f"(θ_G = {theta_g:g} rad, K_p = {k_p:g} 1/m)")

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def _terms(self, context):
            theta_g, k_p, u = context.get_numeric_parameter(0).CopyToVector()
            state = self.get_input_port(0).Eval(context)
            depth_error = state[4] - self.get_input_port(1).Eval(context)[0]
            return desired_pitch(depth_error, state[0], u, theta_g, k_p, DRAKE), depth_error

        def _reference(self, context):
            theta_desired = self._terms(context)[0]
            return np.array([0.0 * theta_desired, 0.0 * theta_desired, theta_desired])

    return Impl


DepthBackstepping = DepthBackstepping_[None]


@template_system("YawBackstepping_")
def YawBackstepping_(T):  # noqa: N802
    """Theorem 2, eq. (29): the desired yaw rate of the horizontal plane.

    Constructor: ``YawBackstepping(heading_gain, heading_rate_feedforward=False)``;
    numeric parameter 0: [K_ψ] (1/s).  Inputs ``horizontal_state`` (5: v, r,
    ψ, x, y) and ``desired_heading`` (1, ψ_D [rad]); with
    ``heading_rate_feedforward`` also ``heading_rate_feedforward`` (1, ψ̇_D
    [rad/s]), added to r_D: the corrected law r_D = ψ̇_D - K_ψ ψ_E of the
    module docstring (the paper's proof of Theorem 2 takes ψ̇_D = 0, eq. 32).
    Outputs ``reference`` (2: [0, r_D]) and ``heading_error`` (1, ψ_E =
    wrap(ψ - ψ_D) [rad]).
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, heading_gain: float, heading_rate_feedforward: bool = False, converter=None):
            LeafSystem_[T].__init__(self, converter)
            k_psi = positive("YawBackstepping", "heading_gain", heading_gain)
            self._init = (k_psi, bool(heading_rate_feedforward))
            self.parameter_names = {0: ("heading_gain_per_s",)}
            self.DeclareNumericParameter(BasicVector_[T]([k_psi]))
            self.DeclareVectorInputPort("horizontal_state", 5)
            self.DeclareVectorInputPort("desired_heading", 1)
            if self._init[1]:
                self.DeclareVectorInputPort("heading_rate_feedforward", 1)
            self.DeclareVectorOutputPort("reference", 2, lambda c, o: o.SetFromVector(self._reference(c)))
            self.DeclareVectorOutputPort("heading_error", 1, lambda c, o: o.SetFromVector(
                np.array([self._terms(c)[1]])))
            self.description = (f"yaw backstepping r_D = -K_ψ ψ_E, eq. (29) (K_ψ = {k_psi:g} 1/s"
                                + (", + ψ̇_D feedforward: r_D = ψ̇_D - K_ψ ψ_E" if self._init[1] else "") + ")")

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def _terms(self, context):
            k_psi = context.get_numeric_parameter(0).CopyToVector()[0]
            heading = self.get_input_port(0).Eval(context)[2]
            rate_desired, heading_error = desired_yaw_rate(heading, self.get_input_port(1).Eval(context)[0],
                                                           k_psi, DRAKE)
            if self._init[1]:
                rate_desired = rate_desired + self.get_input_port(2).Eval(context)[0]
            return rate_desired, heading_error

        def _reference(self, context):
            rate_desired = self._terms(context)[0]
            return np.array([0.0 * rate_desired, rate_desired])

    return Impl


YawBackstepping = YawBackstepping_[None]


#: Outputs of :class:`SerretFrenetGuidance_` and their sizes.
GUIDANCE_OUTPUTS = (("desired_heading", 1), ("path_errors", 2), ("path_parameter", 1), ("path_point", 2),
                    ("path_tangent", 2), ("path_heading_rate", 1), ("desired_heading_rate", 1))


@template_system("SerretFrenetGuidance_")
def SerretFrenetGuidance_(T):  # noqa: N802
    """Path-following guidance, eqs. (35)-(36), with the path parameter as state.

    Constructor: ``SerretFrenetGuidance(path, look_ahead, speed=2.0,
    initial_parameter=0.0)`` for a :class:`~aurv_drake.model.paths.PlanarPath`;
    numeric parameter 0: [χ, u] (m, m/s).  State ``path_parameter`` c_a,
    ċ_a = (36) / |p'(c_a)| (see the module docstring).  Input
    ``horizontal_state`` (5: v, r, ψ, x, y).  Outputs ``desired_heading``
    (1, ψ_D, eq. 35), ``path_errors`` (2: x_f/t, y_f/t [m]),
    ``path_parameter`` (1: c_a), ``path_point`` (2: x_D, y_D [m]),
    ``path_tangent`` (2: ψ_t [rad], p_e [rad per unit c]),
    ``path_heading_rate`` (1: ψ̇_t = p_e ċ_a [rad/s], Section 5.2) and
    ``desired_heading_rate`` (1: ψ̇_D of eq. 35 without the sideslip-rate
    term, :func:`desired_heading_rate` with ẋ_f/t, ẏ_f/t of eq. 20 from
    :func:`path_frame_error_rates`) [rad/s].
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, path: PlanarPath, look_ahead: float, speed: float = SURGE_SPEED,
                       initial_parameter: float = 0.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            chi = positive("SerretFrenetGuidance", "look_ahead", look_ahead)
            u = positive("SerretFrenetGuidance", "speed", speed)
            self._init = (path, chi, u, float(initial_parameter))
            self._path = path
            self.parameter_names = {0: ("look_ahead_m", "speed_m_s")}
            self.DeclareNumericParameter(BasicVector_[T]([chi, u]))
            self.DeclareVectorInputPort("horizontal_state", 5)
            self.DeclareContinuousState(BasicVector_[T]([float(initial_parameter)]))
            self.state_names = ("path_parameter",)
            # All outputs come from one computation (eqs. 20, 35, 36), cached once per Context value.
            outputs = self.DeclareCacheEntry(
                "guidance outputs", ValueProducer(allocate=lambda: AbstractValue.Make({}),
                                                  calc=lambda c, v: v.set_value(self._outputs(c))))
            for name, size in GUIDANCE_OUTPUTS:
                self.DeclareVectorOutputPort(
                    name, size, lambda c, o, name=name: o.SetFromVector(np.array(outputs.Eval(c)[name])),
                    prerequisites_of_calc={outputs.ticket()})
            self.description = (f"Serret-Frenet guidance, ψ_D eq. (35), ċ_a eq. (36) / |p'(c_a)| "
                                f"(χ = {chi:g} m, {type(path).__name__})")

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def _terms(self, context):
            chi, u = context.get_numeric_parameter(0).CopyToVector()
            parameter = context.get_continuous_state_vector()[0]
            state = self.get_input_port(0).Eval(context)
            sway = state[0]
            along, cross, tangent = path_frame_errors(self._path, parameter, state[3], state[4], DRAKE)
            path_speed = along_path_speed(sway, u, along, cross, chi, DRAKE)
            parameter_rate = path_speed / self._path.parametric_speed(parameter, DRAKE)
            return chi, u, state, parameter, sway, along, cross, tangent, path_speed, parameter_rate

        def DoCalcTimeDerivatives(self, context, derivatives):  # noqa: N802
            derivatives.get_mutable_vector().SetFromVector(np.array([self._terms(context)[-1]]))

        def _outputs(self, context):
            chi, u, state, parameter, sway, along, cross, tangent, path_speed, parameter_rate = self._terms(context)
            path = self._path
            heading = guidance_heading(tangent, sway, u, along, cross, chi, DRAKE)
            x_path, y_path = path.position(parameter, DRAKE)
            rate_per_parameter = path.heading_rate_per_parameter(parameter, DRAKE)
            tangent_rate = rate_per_parameter * parameter_rate
            along_rate, cross_rate = path_frame_error_rates(
                sway, u, state[2], tangent, tangent_rate, along, cross, path_speed, DRAKE)
            heading_rate = desired_heading_rate(tangent_rate, along, cross, along_rate, cross_rate, chi, DRAKE)
            return {"desired_heading": [heading], "path_errors": [along, cross],
                    "path_parameter": [parameter], "path_point": [x_path, y_path],
                    "path_tangent": [tangent, rate_per_parameter],
                    "path_heading_rate": [tangent_rate], "desired_heading_rate": [heading_rate]}

    return Impl


SerretFrenetGuidance = SerretFrenetGuidance_[None]


@template_system("ReferenceSource_")
def ReferenceSource_(T):  # noqa: N802
    """A stateless source: output ``output_name`` (1) = ``reference.value(t)``.

    Constructor: ``ReferenceSource(reference, output_name)`` for a
    :class:`~aurv_drake.model.paths.ScalarReference` (steps, sine, constant).  The
    references are written with :class:`~aurv_drake.model.ops.Ops` (steps as
    ``if_then_else`` of t), so the compiled loop stays one expression of
    time; Drake's ``TrajectorySource`` cannot be evaluated at a symbolic time.
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, reference: ScalarReference, output_name: str, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._init = (reference, output_name)
            self.DeclareVectorOutputPort(
                output_name, 1, lambda c, o: o.SetFromVector(np.array([reference.value(c.get_time(), DRAKE)])),
                prerequisites_of_calc={self.time_ticket()})
            self.description = f"{output_name}: {reference!r}"

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

    return Impl


ReferenceSource = ReferenceSource_[None]
