"""Inner-loop (dynamics) controllers, fin actuators and state selectors.

Controller interface (shared with every inner-loop controller of the project,
e.g. the ANFSMC baseline, and open to any Drake system: a ``LeafSystem`` of
your own, or a Diagram around Drake primitives such as ``PidController``,
see :func:`aurv_drake.loops.diagrams.wrap_controller`): a Drake system with

* input ``plane_state``: vertical ``[w, q, θ]`` (3), horizontal ``[v, r]`` (2);
* input ``reference`` of the same size: vertical ``[0, 0, θ_D]``, horizontal
  ``[0, r_D]`` (what :mod:`aurv_drake.model.guidance` outputs);
* output ``fin_command`` (1) [rad], the fin angle *before* actuator limits;
* optionally its own state.

:class:`StateFeedback_` is the paper's robust state feedback
δ = -K (x - x_ref) (eqs. 37, 50 applied to the error from the backstepping
reference).  :func:`fin_actuator` is the fin actuator that applies the
:class:`FinLimits` (the paper states none, see :data:`FIN_ASSUMPTIONS`):
Drake's ``Saturation`` (ideal fin), ``Saturation`` + ``FirstOrderLowPassFilter``,
or the rate-limited :class:`FinServo_`.  :class:`StateSelector_` (via
:func:`plane_state_selector`, :func:`vehicle_selector`) cuts the inner loop's
``plane_state`` and the outer loop's kinematic states out of a plant or
vehicle state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from pydrake.systems.framework import BasicVector_, DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import FirstOrderLowPassFilter, Saturation

from aurv_drake.model.ops import DRAKE
from aurv_drake.model.leaf import template_system

__all__ = [
    "PLANES",
    "PLANE_STATE_NAMES",
    "FinLimits",
    "IDEAL_FINS",
    "FIN_ASSUMPTIONS",
    "gain_vector",
    "StateFeedback_",
    "StateFeedback",
    "FinServo_",
    "FinServo",
    "fin_actuator",
    "StateSelector_",
    "StateSelector",
    "plane_state_selector",
    "vehicle_selector",
    "plane_state_size",
]

#: The two decoupled planes of Section 2.
PLANES = ("vertical", "horizontal")
#: Inner-loop states per plane (eq. 19), the controller's ``plane_state``.
PLANE_STATE_NAMES = {"vertical": ("w", "q", "theta"), "horizontal": ("v", "r")}


def plane_state_size(plane: str) -> int:
    """3 for ``"vertical"``, 2 for ``"horizontal"``."""
    if plane not in PLANE_STATE_NAMES:
        raise ValueError(f"plane must be one of {PLANES}, got {plane!r}")
    return len(PLANE_STATE_NAMES[plane])


@dataclass(frozen=True)
class FinLimits:
    """Fin actuator model (the paper states none; our choice, see :data:`FIN_ASSUMPTIONS`).

    Two kinds of actuator:

    * a **servo** (``time_constant_s`` a number): first order with saturated
      command and, if ``max_rate_rad_s`` is a number, saturated rate,
      δ̇ = clip((clip(δ_cmd, -δ_max, δ_max) - δ) / τ, -δ̇_max, δ̇_max);
    * the **ideal** actuator of the paper (``time_constant_s=None``, which
      requires ``max_rate_rad_s=None``): the fin angle is the saturated
      command, δ = clip(δ_cmd, -δ_max, δ_max), with no state.

    Parameters
    ----------
    max_angle_rad : δ_max [rad], in (0, π/2].
    max_rate_rad_s : δ̇_max [rad/s], > 0, or ``None`` for no rate limit.
    time_constant_s : τ [s], > 0, or ``None`` for the ideal actuator.

    Raises
    ------
    ValueError
        A value that is not a finite positive number (naming the field), or
        an ideal actuator with a rate limit.
    """

    max_angle_rad: float = 0.4
    max_rate_rad_s: float | None = 0.2
    time_constant_s: float | None = 0.5

    def __post_init__(self):
        for name in ("max_angle_rad", "max_rate_rad_s", "time_constant_s"):
            value = getattr(self, name)
            if value is None and name != "max_angle_rad":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"FinLimits.{name} must be a number"
                                 + ("" if name == "max_angle_rad" else " or null") + f", got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"FinLimits.{name} must be finite and > 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.max_angle_rad > math.pi / 2:
            raise ValueError(f"FinLimits.max_angle_rad must be <= π/2 rad, got {self.max_angle_rad!r}")
        if self.time_constant_s is None and self.max_rate_rad_s is not None:
            raise ValueError("FinLimits.max_rate_rad_s must be null for the ideal actuator "
                             "(time_constant_s: null): an ideal fin has no rate")

    @property
    def ideal(self) -> bool:
        """True for the ideal actuator (fin angle = saturated command)."""
        return self.time_constant_s is None

    def describe(self) -> str:
        """One line, e.g. ``"ideal, |δ| <= 0.4 rad"`` or ``"servo τ = 0.5 s, |δ| <= 0.4 rad, |δ̇| <= 0.2 rad/s"``."""
        if self.ideal:
            return f"ideal (δ = clip(δ_cmd)), |δ| <= {self.max_angle_rad:g} rad"
        rate = "no rate limit" if self.max_rate_rad_s is None else f"|δ̇| <= {self.max_rate_rad_s:g} rad/s"
        return f"servo τ = {self.time_constant_s:g} s, |δ| <= {self.max_angle_rad:g} rad, {rate}"

    def fin_rate(self, fin_command, fin_angle, time=None):
        """The fin rate δ̇ [rad/s] at samples of a run.

        Servo: the servo's own rate law evaluated at the samples (exact).
        Ideal actuator: the fin angle has no state, so its rate is the
        central difference of the sampled angle (``time`` required).
        """
        import numpy as _np

        command = _np.asarray(fin_command, dtype=float)
        angle = _np.asarray(fin_angle, dtype=float)
        if self.ideal:
            if time is None:
                raise ValueError("FinLimits.fin_rate: the ideal actuator needs the sample times")
            return _np.gradient(angle, _np.asarray(time, dtype=float))
        target = _np.clip(command, -self.max_angle_rad, self.max_angle_rad)
        rate = (target - angle) / self.time_constant_s
        if self.max_rate_rad_s is not None:
            rate = _np.clip(rate, -self.max_rate_rad_s, self.max_rate_rad_s)
        return rate


#: The actuator of the paper's stated conditions: ideal fins, only the saturation kept.
IDEAL_FINS = FinLimits(max_angle_rad=0.4, max_rate_rad_s=None, time_constant_s=None)

_DEFAULT_FINS = FinLimits()
#: Assumption records for the fin limits (report's assumptions table).
FIN_ASSUMPTIONS = (
    {"item": "fin saturation |δs|, |δr|", "paper": "not stated",
     "ours": f"{_DEFAULT_FINS.max_angle_rad:g} rad ({math.degrees(_DEFAULT_FINS.max_angle_rad):.0f}°)",
     "reason": "typical stern-plane/rudder travel of a torpedo-shaped AUV (±20-30°); "
               "large enough that the paper's small-signal responses are unsaturated"},
    {"item": "fin rate limit", "paper": "not stated",
     "ours": f"{_DEFAULT_FINS.max_rate_rad_s:g} rad/s ({math.degrees(_DEFAULT_FINS.max_rate_rad_s):.1f}°/s)",
     "reason": "a slow electric fin servo; makes actuator limits visible in the missions"},
    {"item": "fin servo dynamics", "paper": "not stated (ideal actuator)",
     "ours": f"first order, τ = {_DEFAULT_FINS.time_constant_s:g} s",
     "reason": "a servo with state gives a rate limit without algebraic loops; its pole (-2 rad/s) "
               "is faster than the slow closed-loop modes"},
)


def gain_vector(K, plane: str) -> np.ndarray:
    """The gain of ``plane`` as a float vector of 3 (w, q, θ) or 2 (v, r) entries, validated."""
    n = plane_state_size(plane)
    gain = np.asarray(K, dtype=float)
    if gain.size != n:
        raise ValueError(f"state feedback gain for the {plane} plane needs {n} entries "
                         f"({', '.join(PLANE_STATE_NAMES[plane])}), got shape {np.shape(K)}")
    gain = gain.reshape(n)
    if not np.all(np.isfinite(gain)):
        raise ValueError(f"state feedback gain must be finite, got {gain}")
    return gain


@template_system("StateFeedback_")
def StateFeedback_(T):  # noqa: N802
    """Robust state feedback δ = -K (x - x_ref), eqs. (37)/(50) [rad].

    Constructor: ``StateFeedback(K, plane)``; ``K`` has 3 entries (vertical:
    w, q, θ) or 2 (horizontal: v, r), e.g. the synthesized gain or
    ``aurv_drake.model.paper.VERTICAL["K"]``.  Numeric parameter 0: K.
    Inputs ``plane_state``, ``reference`` (n); output ``fin_command`` (1).
    The same law as Drake's ``MatrixGain`` with D = [-K, K] on the stacked
    inputs (tested); this class keeps K in the Context and names its ports.
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, K, plane: str, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._init = (gain_vector(K, plane), plane)
            n = plane_state_size(plane)
            self.parameter_names = {0: tuple(f"K_{name}" for name in PLANE_STATE_NAMES[plane])}
            self.DeclareNumericParameter(BasicVector_[T](self._init[0]))
            self.DeclareVectorInputPort("plane_state", n)
            self.DeclareVectorInputPort("reference", n)
            self.DeclareVectorOutputPort("fin_command", 1, self._calc)
            self.description = (f"state feedback δ = -K (x - x_ref), eq. (50), {plane} plane, "
                                f"K = [{', '.join(f'{v:.4g}' for v in self._init[0])}]")

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def _calc(self, context, output):
            K = context.get_numeric_parameter(0).CopyToVector()
            state = self.get_input_port(0).Eval(context)
            reference = self.get_input_port(1).Eval(context)
            command = 0.0
            for i in range(len(K)):
                command = command - K[i] * (state[i] - reference[i])
            output.SetFromVector(np.array([command]))

    return Impl


StateFeedback = StateFeedback_[None]


@template_system("FinServo_")
def FinServo_(T):  # noqa: N802
    """Fin servo with saturated command and rate, δ̇ = clip((clip(δ_cmd, ±δ_max) - δ)/τ, ±δ̇_max).

    Constructor: ``FinServo(limits)`` (a :class:`FinLimits` with a time
    constant).  Numeric parameter 0: [δ_max, δ̇_max, τ] (δ̇_max = inf without
    a rate limit).  State ``fin_angle``; input ``fin_command``, output
    ``fin_angle`` (1, rad, no feedthrough).  |δ| <= δ_max whenever it starts
    inside.  Drake has no rate-limited first-order primitive; without a rate
    limit :func:`fin_actuator` uses ``Saturation`` + ``FirstOrderLowPassFilter``.
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, limits: FinLimits, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if limits.ideal:
                raise ValueError("FinServo needs FinLimits.time_constant_s (the ideal fin is fin_actuator's Saturation)")
            self._init = (limits,)
            self.rate_limited = limits.max_rate_rad_s is not None
            self.parameter_names = {0: ("max_angle_rad", "max_rate_rad_s", "time_constant_s")}
            rate = limits.max_rate_rad_s if self.rate_limited else math.inf
            self.DeclareNumericParameter(BasicVector_[T]([limits.max_angle_rad, rate, limits.time_constant_s]))
            self.DeclareVectorInputPort("fin_command", 1)
            index = self.DeclareContinuousState(1)
            self.DeclareStateOutputPort("fin_angle", index)
            self.state_names = ("fin_angle",)
            self.description = f"fin servo, {limits.describe()}"

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):  # noqa: N802
            angle, rate, tau = context.get_numeric_parameter(0).CopyToVector()
            command = self.get_input_port(0).Eval(context)[0]
            target = DRAKE.clip(command, -angle, angle)
            servo = (target - context.get_continuous_state_vector()[0]) / tau
            if self.rate_limited:
                servo = DRAKE.clip(servo, -rate, rate)
            derivatives.get_mutable_vector().SetFromVector(np.array([servo]))

    return Impl


FinServo = FinServo_[None]


def fin_actuator(name: str, limits: FinLimits | None = None):
    """The fin actuator of ``limits`` as a Drake system named ``name``: input ``fin_command``, output ``fin_angle``.

    * ideal (``limits.ideal``): a Diagram around Drake's ``Saturation``, δ = clip(δ_cmd, ±δ_max);
    * servo without rate limit: ``Saturation`` -> ``FirstOrderLowPassFilter`` (τ);
    * servo with rate limit: :class:`FinServo`.
    """
    limits = limits or FinLimits()
    if limits.time_constant_s is not None and limits.max_rate_rad_s is not None:
        system = FinServo(limits)
        system.set_name(name)
        return system
    builder = DiagramBuilder()
    saturation = builder.AddNamedSystem("saturation", Saturation([-limits.max_angle_rad], [limits.max_angle_rad]))
    builder.ExportInput(saturation.get_input_port(0), "fin_command")
    if limits.ideal:
        builder.ExportOutput(saturation.get_output_port(0), "fin_angle")
    else:
        servo = builder.AddNamedSystem("servo", FirstOrderLowPassFilter(limits.time_constant_s, 1))
        builder.Connect(saturation.get_output_port(0), servo.get_input_port(0))
        builder.ExportOutput(servo.get_output_port(0), "fin_angle")
    diagram = builder.Build()
    diagram.set_name(name)
    diagram.description = f"fin actuator, {limits.describe()}"
    return diagram


@template_system("StateSelector_")
def StateSelector_(T):  # noqa: N802
    """Named views of one vector input: ``StateSelector(input_name, input_size, {output: indices})``.

    Stateless; each output is the selected entries of the input (feedthrough).
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, input_name: str, input_size: int, selections: Mapping[str, Sequence[int]],
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            selections = {key: tuple(int(i) for i in value) for key, value in dict(selections).items()}
            for key, indices in selections.items():
                if not indices or min(indices) < 0 or max(indices) >= input_size:
                    raise ValueError(f"StateSelector: indices {indices} of output {key!r} out of range for "
                                     f"input size {input_size}")
            self._init = (input_name, int(input_size), selections)
            self.DeclareVectorInputPort(input_name, int(input_size))
            for key, indices in selections.items():
                self.DeclareVectorOutputPort(
                    key, len(indices),
                    lambda context, out, idx=indices: out.SetFromVector(self.get_input_port(0).Eval(context)[list(idx)]))
            self.description = "selects " + ", ".join(f"{key} = {input_name}{list(idx)}"
                                                      for key, idx in selections.items())

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

    return Impl


StateSelector = StateSelector_[None]


def plane_state_selector(plane: str, name: str | None = None):
    """``state`` (5) of a single-plane plant -> ``plane_state`` (vertical w, q, θ; horizontal v, r)."""
    system = StateSelector("state", 5, {"plane_state": range(plane_state_size(plane))})
    system.set_name(name or f"{plane}_state_selector")
    return system


#: Vehicle state layout (w, q, θ, v, r, ψ, x, y, z) -> plane views.
_VEHICLE_VIEWS = {
    "vertical_plane_state": (0, 1, 2),       # w, q, θ
    "horizontal_plane_state": (3, 4),        # v, r
    "vertical_state": (0, 1, 2, 6, 8),       # w, q, θ, x, z (layout of the vertical plant)
    "horizontal_state": (3, 4, 5, 6, 7),     # v, r, ψ, x, y (layout of the horizontal plant)
}


def vehicle_selector(name: str = "plane_selector"):
    """``state`` (9) of :class:`aurv_drake.model.plant.Vehicle3D` -> per-plane views.

    Outputs ``vertical_plane_state`` (w, q, θ), ``horizontal_plane_state``
    (v, r), ``vertical_state`` (w, q, θ, x, z) and ``horizontal_state``
    (v, r, ψ, x, y), the layouts of the single-plane plants.
    """
    system = StateSelector("state", 9, _VEHICLE_VIEWS)
    system.set_name(name)
    return system
