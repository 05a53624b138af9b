"""Inner-loop (dynamics) controllers, fin actuators and state selectors.

Controller interface (shared with every inner-loop controller of the project,
e.g. the ANFSMC baseline): a :class:`~aurv_drake.blocks.Block` with

* input ``plane_state``: vertical ``[w, q, θ]`` (3), horizontal ``[v, r]`` (2);
* input ``reference`` of the same size: vertical ``[0, 0, θ_D]``, horizontal
  ``[0, r_D]`` (what :mod:`aurv_drake.guidance` outputs);
* output ``fin_command`` (1) [rad], the fin angle *before* actuator limits;
* optionally its own state.

:func:`state_feedback_block` is the paper's robust state feedback
δ = -K (x - x_ref) (eqs. 37, 50 applied to the error from the backstepping
reference).  :func:`fin_actuator_block` is the fin servo that applies the
:class:`FinLimits` (the paper states none, see :data:`FIN_ASSUMPTIONS`).
:func:`plane_state_selector_block` and :func:`vehicle_selector_block` cut the
inner loop's ``plane_state`` and the outer loop's kinematic states out of a
plant or vehicle state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from aurv_drake.blocks import Block, Port

__all__ = [
    "PLANES",
    "PLANE_STATE_NAMES",
    "FinLimits",
    "IDEAL_FINS",
    "FIN_ASSUMPTIONS",
    "state_feedback_block",
    "fin_actuator_block",
    "selector_block",
    "plane_state_selector_block",
    "vehicle_selector_block",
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


def _gain_rows(K, plane: str) -> list:
    """Gain entries as floats (one design) or arrays of shape (batch,) (one gain per draw)."""
    n = plane_state_size(plane)
    gain = np.asarray(K, dtype=float)
    if gain.ndim <= 1 or (gain.ndim == 2 and 1 in gain.shape and gain.size == n):
        gain = gain.reshape(n, 1) if gain.size == n else gain
    if gain.ndim != 2 or gain.shape[0] != n:
        raise ValueError(f"state feedback gain for the {plane} plane needs {n} entries "
                         f"({', '.join(PLANE_STATE_NAMES[plane])}) or shape ({n}, batch), got shape {np.shape(K)}")
    if not np.all(np.isfinite(gain)):
        raise ValueError(f"state feedback gain must be finite, got {gain}")
    return [float(gain[i, 0]) if gain.shape[1] == 1 else gain[i].copy() for i in range(n)]


def state_feedback_block(name: str, K, plane: str) -> Block:
    """Robust state feedback δ = -K (x - x_ref), eqs. (37)/(50) [rad].

    Parameters
    ----------
    name : block name in the diagram.
    K : gain, 3 entries (vertical: w, q, θ) or 2 (horizontal: v, r); e.g. the
        synthesized gain or ``aurv_drake.paper.VERTICAL["K"]``.  For batch
        (numpy) evaluation over Monte Carlo draws, shape (n, batch): one
        gain per draw.
    plane : ``"vertical"`` or ``"horizontal"``.

    Returns
    -------
    Block with inputs ``plane_state``, ``reference`` and output ``fin_command``.
    """
    coefficients = _gain_rows(K, plane)
    n = len(coefficients)

    def outputs(t, x, inputs, ops):
        state, reference = inputs["plane_state"], inputs["reference"]
        command = 0.0
        for i in range(n):
            command = command - coefficients[i] * (state[i] - reference[i])
        return {"fin_command": [command]}

    if isinstance(coefficients[0], float):
        gain_text = f"K = [{', '.join(f'{v:.4g}' for v in coefficients)}]"
    else:
        gain_text = f"{coefficients[0].size} gains (one per draw)"
    return Block(
        name=name, inputs=(Port("plane_state", n), Port("reference", n)),
        outputs=(Port("fin_command", 1),), outputs_fn=outputs, feedthrough=True,
        description=f"state feedback δ = -K (x - x_ref), eq. (50), {plane} plane, {gain_text}")


def fin_actuator_block(name: str, limits: FinLimits | None = None) -> Block:
    """Fin actuator: input ``fin_command`` (1, rad), output ``fin_angle`` (1, rad).

    Servo (``limits.time_constant_s`` a number): state ``fin_angle``,
    δ̇ = clip((clip(δ_cmd, ±δ_max) - δ)/τ, ±δ̇_max) (no rate clip without a
    rate limit); |δ| <= δ_max whenever it starts inside the limits.
    Ideal (``limits.ideal``): no state, δ = clip(δ_cmd, ±δ_max) (feedthrough).
    """
    limits = limits or FinLimits()
    angle, rate, tau = limits.max_angle_rad, limits.max_rate_rad_s, limits.time_constant_s

    if limits.ideal:
        return Block(
            name=name, inputs=(Port("fin_command", 1),), outputs=(Port("fin_angle", 1),),
            outputs_fn=lambda t, x, inputs, ops: {"fin_angle": [ops.clip(inputs["fin_command"][0], -angle, angle)]},
            feedthrough=True, description=f"ideal fin, |δ| <= {angle:g} rad (δ = clip(δ_cmd))")

    def derivatives(t, x, inputs, ops):
        target = ops.clip(inputs["fin_command"][0], -angle, angle)
        servo = (target - x[0]) / tau
        return (servo if rate is None else ops.clip(servo, -rate, rate),)

    rate_text = "no rate limit" if rate is None else f"|δ̇| <= {rate:g} rad/s"
    return Block(
        name=name, inputs=(Port("fin_command", 1),), outputs=(Port("fin_angle", 1),),
        outputs_fn=lambda t, x, inputs, ops: {"fin_angle": [x[0]]},
        derivatives_fn=derivatives, state_names=("fin_angle",), initial_state=(0.0,),
        feedthrough=False,
        description=f"fin servo τ = {tau:g} s, |δ| <= {angle:g} rad, {rate_text}")


def selector_block(name: str, input_name: str, input_size: int,
                   selections: Mapping[str, Sequence[int]]) -> Block:
    """A stateless block whose outputs are entries of its one input.

    ``selections = {output name: indices into the input}``.
    """
    selections = {key: tuple(int(i) for i in value) for key, value in selections.items()}
    for key, indices in selections.items():
        if not indices or min(indices) < 0 or max(indices) >= input_size:
            raise ValueError(f"selector {name!r}: indices {indices} of output {key!r} "
                             f"out of range for input size {input_size}")

    def outputs(t, x, inputs, ops):
        source = inputs[input_name]
        return {key: [source[i] for i in indices] for key, indices in selections.items()}

    return Block(
        name=name, inputs=(Port(input_name, input_size),),
        outputs=tuple(Port(key, len(indices)) for key, indices in selections.items()),
        outputs_fn=outputs, feedthrough=True,
        description="selects " + ", ".join(f"{key} = {input_name}{list(idx)}" for key, idx in selections.items()))


def plane_state_selector_block(plane: str, name: str | None = None) -> Block:
    """``state`` (5) of a single-plane plant -> ``plane_state`` (vertical w, q, θ; horizontal v, r)."""
    n = plane_state_size(plane)
    return selector_block(name or f"{plane}_state_selector", "state", 5, {"plane_state": range(n)})


#: Vehicle state layout (w, q, θ, v, r, ψ, x, y, z) -> plane views.
_VEHICLE_VIEWS = {
    "vertical_plane_state": (0, 1, 2),       # w, q, θ
    "horizontal_plane_state": (3, 4),        # v, r
    "vertical_state": (0, 1, 2, 6, 8),       # w, q, θ, x, z (layout of the vertical plant)
    "horizontal_state": (3, 4, 5, 6, 7),     # v, r, ψ, x, y (layout of the horizontal plant)
}


def vehicle_selector_block(name: str = "plane_selector") -> Block:
    """``state`` (9) of :func:`aurv_drake.plant.vehicle_block` -> per-plane views.

    Outputs ``vertical_plane_state`` (w, q, θ), ``horizontal_plane_state``
    (v, r), ``vertical_state`` (w, q, θ, x, z) and ``horizontal_state``
    (v, r, ψ, x, y), the layouts of the single-plane plants.
    """
    return selector_block(name, "state", 9, _VEHICLE_VIEWS)
