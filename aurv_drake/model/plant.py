"""INFANTE plant at constant surge: equations and Drake systems.

Equations (paper Section 2, with the corrections recorded in
:data:`MODEL_CORRECTIONS`), written once, generic over the scalar type:

* vertical plane, state (w, q, θ, x, z), input stern angle δs:
  kinematics eqs. (1)-(3), dynamics eqs. (7)-(9);
* horizontal plane, state (v, r, ψ, x, y), input rudder angle δr:
  kinematics eqs. (10)-(12), dynamics eqs. (16)-(18);
* the combined 3D vehicle (both planes at the shared constant surge,
  Assumptions 1-2): state (w, q, θ, v, r, ψ, x, y, z), roll neglected.

The rigid-body/hydrodynamic coefficients are :class:`InfanteParameters`.
:class:`VerticalPlant_`, :class:`HorizontalPlant_` and :class:`Vehicle3D_` are
templated Drake ``LeafSystem`` classes with named ports; the coefficients and
the surge speed are numeric parameters of the Context (so a Monte Carlo draw
changes them without rebuilding anything), and AutoDiff and symbolic scalar
conversion work (``Linearize``, ``FirstOrderTaylorApproximation``, and the
compiled loop of :mod:`aurv_drake.fast.compiled`, which is ``ToSymbolic()`` of the
Diagram).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_

from aurv_drake.model.leaf import named_values, positive, template_system
from aurv_drake.model.ops import DRAKE, Ops
from aurv_drake.model.parameters import InfanteParameters

__all__ = [
    "SURGE_SPEED",
    "vertical_rates",
    "horizontal_rates",
    "vertical_kinematics",
    "horizontal_kinematics",
    "vehicle_kinematics",
    "VerticalPlant_",
    "HorizontalPlant_",
    "Vehicle3D_",
    "VerticalPlant",
    "HorizontalPlant",
    "Vehicle3D",
    "COEFFICIENT_NAMES",
    "COEFFICIENTS_PARAMETER",
    "SPEED_PARAMETER",
    "coefficient_vector",
    "MakeVerticalPlant",
    "MakeHorizontalPlant",
    "MakeVehicle3D",
    "VERTICAL_STATE",
    "HORIZONTAL_STATE",
    "VEHICLE_STATE",
    "MODEL_CORRECTIONS",
]

#: Constant surge speed of Section 5 [m/s] (Assumption 1).
SURGE_SPEED = 2.0

VERTICAL_STATE = ("w", "q", "theta", "x", "z")
HORIZONTAL_STATE = ("v", "r", "psi", "x", "y")
VEHICLE_STATE = ("w", "q", "theta", "v", "r", "psi", "x", "y", "z")

#: Corrections of printed model equations (feed the report's assumptions table).
MODEL_CORRECTIONS = (
    {"item": "eq. (5) heave dynamics",
     "paper": "(ẇ - u q) = (W - B) cos θ + ... (no mass on the left)",
     "ours": "m (ẇ - u q) = ...",
     "reason": "eq. (8) divides by (m - Zẇ) and carries the m u q term, which requires the mass factor"},
    {"item": "eq. (9) input gain denominator",
     "paper": "m - Z_w",
     "ours": "m - Zẇ",
     "reason": "the denominator of eq. (8) and the Table 2 uncertainty on Zẇ; Z_w (damping) has other units"},
    {"item": "eq. (11) sway kinematics",
     "paper": "ẏ = -u sin ψ + v cos ψ",
     "ours": "ẏ = u sin ψ + v cos ψ",
     "reason": "NED kinematics (rotation by ψ about z); the guidance law (35) steers towards the path "
               "only with this sign (with the printed sign the path frame is mirrored and (35) diverges)"},
    {"item": "eq. (15) rudder input",
     "paper": "N_δr u² δ_h",
     "ours": "N_δr u² δ_r",
     "reason": "δ_h is undefined; the input of the horizontal plane is the rudder angle δ_r (eq. 18)"},
    {"item": "eq. (16) input term",
     "paper": "ẋ = f(x) + g(x) u and eq. (7) ẋ = f(x) + g(u)",
     "ours": "ẋ = f(x) + g u (input-affine, g constant)",
     "reason": "eqs. (9), (18) give g independent of x and u"},
    {"item": "3D kinematics (Fig. 3, Section 5.2)",
     "paper": "planes combined without stating the kinematics",
     "ours": "ZYX Euler kinematics with roll 0: ẋ = u cψ cθ - v sψ + w cψ sθ, ẏ = u sψ cθ + v cψ + w sψ sθ, "
             "ż = -u sθ + w cθ, θ̇ = q, ψ̇ = r / cos θ",
     "reason": "reduces to eqs. (1)-(3) at ψ = 0, v = r = 0 and to eqs. (10)-(12) at θ = 0, w = q = 0"},
    {"item": "surge dynamics eqs. (4), (13)",
     "paper": "printed, with thrust T",
     "ours": "not modelled: u = 2 m/s constant",
     "reason": "Assumption 1; the paper's simulations and linearizations use u = 2 m/s"},
)


def vertical_rates(p: InfanteParameters, u, w, q, theta, stern, ops: Ops):
    """(ẇ, q̇) of eqs. (8)-(9) with the corrections of :data:`MODEL_CORRECTIONS`.

    ẇ = [(W - B) cos θ + Z_w u w + Z_q u q + m u q + Z_δs u² δs] / (m - Zẇ)
    q̇ = [z_B B sin θ + M_w u w + M_q u q + M_δs u² δs] / (Iy - Mq̇)
    """
    w_dot = (p.weight_minus_buoyancy * ops.cos(theta) + p.Zw * u * w + p.Zq * u * q
             + p.mass * u * q + p.Zds * u * u * stern) / (p.mass - p.Zwdot)
    q_dot = (p.zB_buoyancy * ops.sin(theta) + p.Mw * u * w + p.Mq * u * q
             + p.Mds * u * u * stern) / (p.Iy - p.Mqdot)
    return w_dot, q_dot


def horizontal_rates(p: InfanteParameters, u, v, r, rudder, ops: Ops):
    """(v̇, ṙ) of eqs. (17)-(18) (rudder δr in eq. 15, see corrections).

    v̇ = [Y_r|r| r|r| + Y_v|v| v|v| + Y_r u r + Y_v u v - m u r + Y_δr u² δr] / (m - Yv̇)
    ṙ = [N_v u v + N_r u r + N_r|r| r|r| + N_v|v| v|v| + N_δr u² δr] / (Iz - Nṙ)

    Written as ``v * abs(v)``: its AutoDiff derivative is exact (0) at v = 0.
    """
    v_abs, r_abs = ops.abs(v), ops.abs(r)
    v_dot = (p.Yrr * r * r_abs + p.Yvv * v * v_abs + p.Yr * u * r + p.Yv * u * v
             - p.mass * u * r + p.Yds * u * u * rudder) / (p.mass - p.Yvdot)
    r_dot = (p.Nv * u * v + p.Nr * u * r + p.Nrr * r * r_abs + p.Nvv * v * v_abs
             + p.Nds * u * u * rudder) / (p.Iz - p.Nrdot)
    return v_dot, r_dot


def vertical_kinematics(u, w, q, theta, ops: Ops):
    """(ẋ, ż, θ̇) of eqs. (1)-(3) (NED, z down)."""
    return (u * ops.cos(theta) + w * ops.sin(theta),
            -u * ops.sin(theta) + w * ops.cos(theta),
            q)


def horizontal_kinematics(u, v, r, psi, ops: Ops):
    """(ẋ, ẏ, ψ̇) of eqs. (10)-(12), with the NED sign of eq. (11) (see corrections)."""
    return (u * ops.cos(psi) - v * ops.sin(psi),
            u * ops.sin(psi) + v * ops.cos(psi),
            r)


def vehicle_kinematics(u, v, w, q, r, theta, psi, ops: Ops):
    """(ẋ, ẏ, ż, θ̇, ψ̇) for roll 0 (ZYX Euler angles); see :data:`MODEL_CORRECTIONS`."""
    ct, st, cp, sp = ops.cos(theta), ops.sin(theta), ops.cos(psi), ops.sin(psi)
    return (u * cp * ct - v * sp + w * cp * st,
            u * sp * ct + v * cp + w * sp * st,
            -u * st + w * ct,
            q,
            r / ct)


# ----------------------------------------------------------------------
#: Names of the plant's first numeric parameter vector (the INFANTE coefficients).
COEFFICIENT_NAMES = InfanteParameters.field_names()
#: Index of the coefficient vector and of the surge speed [u] among the plant's numeric parameters.
COEFFICIENTS_PARAMETER, SPEED_PARAMETER = 0, 1


def coefficient_vector(parameters: InfanteParameters | None = None) -> np.ndarray:
    """The plant's coefficient parameter vector, in :data:`COEFFICIENT_NAMES` order.

    Fields may be arrays of shape (batch,) (Monte Carlo): the result is then (26, batch).
    """
    p = parameters or InfanteParameters()
    return np.array(np.broadcast_arrays(*[np.asarray(getattr(p, name), dtype=float) for name in COEFFICIENT_NAMES]))


class _PlantBase:
    """What the three plants share: parameters in the Context, state with a default, a state port."""

    def _declare_common(self, T, parameters, speed, initial_state, state_names, description):
        self._init = (parameters, speed, tuple(float(v) for v in initial_state))
        self.state_names = tuple(state_names)
        if len(self._init[2]) != len(self.state_names):
            raise ValueError(f"{type(self).__name__}: initial_state needs {len(self.state_names)} entries "
                             f"{self.state_names}, got {len(self._init[2])}")
        self.parameter_names = {COEFFICIENTS_PARAMETER: COEFFICIENT_NAMES, SPEED_PARAMETER: ("surge_speed",)}
        self.DeclareNumericParameter(BasicVector_[T](coefficient_vector(parameters or InfanteParameters())))
        self.DeclareNumericParameter(BasicVector_[T]([positive(type(self).__name__, "speed", speed)]))
        index = self.DeclareContinuousState(BasicVector_[T](np.array(self._init[2])))
        self.DeclareStateOutputPort("state", index)
        self.description = description

    def _parameters(self, context):
        coefficients = named_values(COEFFICIENT_NAMES, context.get_numeric_parameter(COEFFICIENTS_PARAMETER).CopyToVector())
        return coefficients, context.get_numeric_parameter(SPEED_PARAMETER).CopyToVector()[0]

    @property
    def initial_state(self) -> np.ndarray:
        return np.array(self._init[2])


@template_system("VerticalPlant_")
def VerticalPlant_(T):  # noqa: N802 (Drake template style)
    """INFANTE vertical plane, eqs. (1)-(3), (7)-(9): state (w, q, θ, x, z), input ``stern_angle``.

    Constructor: ``VerticalPlant(parameters=None, speed=2.0, initial_state=(0,) * 5)``.
    Numeric parameters: 0 the :data:`COEFFICIENT_NAMES` (an :class:`InfanteParameters`),
    1 the surge speed u [m/s].  Output ``state`` (5).
    """

    class Impl(_PlantBase, LeafSystem_[T]):
        def _construct(self, parameters=None, speed=SURGE_SPEED, initial_state=(0.0,) * 5, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.DeclareVectorInputPort("stern_angle", 1)
            self._declare_common(T, parameters, speed, initial_state, VERTICAL_STATE,
                                 "INFANTE vertical plane, eqs. (1)-(3), (7)-(9)")

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):  # noqa: N802
            p, u = self._parameters(context)
            w, q, theta, _, _ = context.get_continuous_state_vector().CopyToVector()
            stern = self.get_input_port(0).Eval(context)[0]
            w_dot, q_dot = vertical_rates(p, u, w, q, theta, stern, DRAKE)
            x_dot, z_dot, theta_dot = vertical_kinematics(u, w, q, theta, DRAKE)
            derivatives.get_mutable_vector().SetFromVector(np.array([w_dot, q_dot, theta_dot, x_dot, z_dot]))

    return Impl


@template_system("HorizontalPlant_")
def HorizontalPlant_(T):  # noqa: N802
    """INFANTE horizontal plane, eqs. (10)-(12), (16)-(18): state (v, r, ψ, x, y), input ``rudder_angle``.

    Constructor and numeric parameters as :class:`VerticalPlant_`.  Output ``state`` (5).
    """

    class Impl(_PlantBase, LeafSystem_[T]):
        def _construct(self, parameters=None, speed=SURGE_SPEED, initial_state=(0.0,) * 5, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.DeclareVectorInputPort("rudder_angle", 1)
            self._declare_common(T, parameters, speed, initial_state, HORIZONTAL_STATE,
                                 "INFANTE horizontal plane, eqs. (10)-(12), (16)-(18)")

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):  # noqa: N802
            p, u = self._parameters(context)
            v, r, psi, _, _ = context.get_continuous_state_vector().CopyToVector()
            rudder = self.get_input_port(0).Eval(context)[0]
            v_dot, r_dot = horizontal_rates(p, u, v, r, rudder, DRAKE)
            x_dot, y_dot, psi_dot = horizontal_kinematics(u, v, r, psi, DRAKE)
            derivatives.get_mutable_vector().SetFromVector(np.array([v_dot, r_dot, psi_dot, x_dot, y_dot]))

    return Impl


@template_system("Vehicle3D_")
def Vehicle3D_(T):  # noqa: N802
    """Combined 3D vehicle: state (w, q, θ, v, r, ψ, x, y, z), roll neglected (Assumptions 1-2).

    Constructor: ``Vehicle3D(parameters=None, speed=2.0, initial_state=(0,) * 9, with_current=False)``.
    Inputs ``stern_angle``, ``rudder_angle`` and, with ``with_current``,
    ``current`` (earth-fixed water velocity [c_x, c_y, c_z] m/s, added to the
    kinematics; the body-relative dynamics are unchanged).  Outputs ``state``
    (9), ``position`` (x, y, z) and ``attitude`` (roll, pitch, yaw) = (0, θ, ψ).
    Numeric parameters as :class:`VerticalPlant_`.
    """

    class Impl(_PlantBase, LeafSystem_[T]):
        def _construct(self, parameters=None, speed=SURGE_SPEED, initial_state=(0.0,) * 9, with_current=False,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._with_current = bool(with_current)
            self.DeclareVectorInputPort("stern_angle", 1)
            self.DeclareVectorInputPort("rudder_angle", 1)
            if self._with_current:
                self.DeclareVectorInputPort("current", 3)
            self._declare_common(T, parameters, speed, initial_state, VEHICLE_STATE,
                                 "INFANTE 3D (both planes, constant surge, no roll)")
            state_only = {self.all_state_ticket()}
            self.DeclareVectorOutputPort(
                "position", 3, lambda context, out: out.SetFromVector(self._state(context)[6:9]),
                prerequisites_of_calc=state_only)
            self.DeclareVectorOutputPort(
                "attitude", 3, lambda context, out: out.SetFromVector(
                    np.array([0.0 * self._state(context)[2], self._state(context)[2], self._state(context)[5]])),
                prerequisites_of_calc=state_only)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, with_current=other._with_current, converter=converter)

        @staticmethod
        def _state(context):
            return context.get_continuous_state_vector().CopyToVector()

        def DoCalcTimeDerivatives(self, context, derivatives):  # noqa: N802
            p, u = self._parameters(context)
            w, q, theta, v, r, psi = self._state(context)[:6]
            stern = self.GetInputPort("stern_angle").Eval(context)[0]
            rudder = self.GetInputPort("rudder_angle").Eval(context)[0]
            w_dot, q_dot = vertical_rates(p, u, w, q, theta, stern, DRAKE)
            v_dot, r_dot = horizontal_rates(p, u, v, r, rudder, DRAKE)
            x_dot, y_dot, z_dot, theta_dot, psi_dot = vehicle_kinematics(u, v, w, q, r, theta, psi, DRAKE)
            if self._with_current:
                current = self.GetInputPort("current").Eval(context)
                x_dot, y_dot, z_dot = x_dot + current[0], y_dot + current[1], z_dot + current[2]
            derivatives.get_mutable_vector().SetFromVector(
                np.array([w_dot, q_dot, theta_dot, v_dot, r_dot, psi_dot, x_dot, y_dot, z_dot]))

    return Impl


#: The double-typed plants (``VerticalPlant_[AutoDiffXd]`` etc. by scalar conversion).
VerticalPlant = VerticalPlant_[None]
HorizontalPlant = HorizontalPlant_[None]
Vehicle3D = Vehicle3D_[None]


def MakeVerticalPlant(parameters: InfanteParameters | None = None, speed: float = SURGE_SPEED):  # noqa: N802
    """A :class:`VerticalPlant` named ``vertical_plant`` (ports ``stern_angle`` -> ``state``)."""
    system = VerticalPlant(parameters, speed)
    system.set_name("vertical_plant")
    return system


def MakeHorizontalPlant(parameters: InfanteParameters | None = None, speed: float = SURGE_SPEED):  # noqa: N802
    """A :class:`HorizontalPlant` named ``horizontal_plant`` (``rudder_angle`` -> ``state``)."""
    system = HorizontalPlant(parameters, speed)
    system.set_name("horizontal_plant")
    return system


def MakeVehicle3D(parameters: InfanteParameters | None = None, speed: float = SURGE_SPEED,  # noqa: N802
                  with_current: bool = False):
    """A :class:`Vehicle3D` named ``vehicle``."""
    system = Vehicle3D(parameters, speed, with_current=with_current)
    system.set_name("vehicle")
    return system
