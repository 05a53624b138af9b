"""The paper's laws, corrected: ψ̇_D feed-forward and trim feed-forward.

The controller ``proposed_corrected`` is the proposed robust state feedback
(eqs. 37, 40, 50, gain from the polytope LMI of :mod:`aurv_drake.design.synthesis`)
with two corrections of the laws around it.  Each removes a steady-state
error that the printed laws leave on the Fig. 9 circle (Section 5.2).

1. Yaw law (Theorem 2).  The proof writes ψ̇_E = r_h (eq. 32), i.e.
   ψ̇_D = 0.  The backstepping step with ψ̇_E = r_h - ψ̇_D and
   ε_h = ψ_E²/2 (eq. 30) gives r_D = ψ̇_D - K_ψ ψ_E (eq. 29 corrected),
   with ψ̇_D from the guidance (35) (ψ̇_t and the look-ahead term).  The
   sideslip-rate term is left out because it would close an algebraic
   loop.  The derivation is in :mod:`aurv_drake.model.guidance` ("The dropped ψ̇_D
   term"), and the law is
   :class:`aurv_drake.model.guidance.YawBackstepping_` with
   ``heading_rate_feedforward=True``, fed the guidance's
   ``desired_heading_rate``.  :func:`corrected_scenario` switches it on.

2. Trim feed-forward in the inner loop.  The state feedback δ = -K (x - x_D)
   of eq. (50) holds x = x_D only where the plant is in equilibrium at
   δ = 0.  In the vertical plane the W - B and z_B B terms of eq. (8) are
   not in equilibrium there, which gives a steady depth offset (4.5 cm on
   the circle).  In the horizontal plane a steady turn r = r_D ≠ 0 needs a
   steady rudder and sway (eqs. 17-18).  The corrected law is

       δ = δ*(x_D) - K (x - x*(x_D)),

   where (x*, δ*) is the equilibrium of the nominal plant consistent with
   the reference:

   * vertical, reference [0, 0, θ_D]: x* = [w*, 0, θ_D], where (w*, δs*)
     solve ẇ = q̇ = 0 of eq. (8) at q = 0, θ = θ_D:

         Z_w u w* + Z_δs u² δs* = -(W - B) cos θ_D,
         M_w u w* + M_δs u² δs* = -z_B B sin θ_D.

     So w* and δs* are linear in (cos θ_D, sin θ_D).  At the depth
     equilibrium of Theorem 1 (z_e = 0) eq. (25) gives θ_D = atan(w/u), so
     θ_D is the level-flight pitch :func:`level_flight_trim` and ż = 0
     (eq. 2).
   * horizontal, reference [0, r_D]: x* = [v*, r_D], where (v*, δr*) solve
     v̇ = ṙ = 0 of eqs. (17)-(18).  With the project's all-linear damping
     (:mod:`aurv_drake.model.parameters`: Y_v|v| = Y_r|r| = N_v|v| = N_r|r| = 0)
     these are linear in r_D:

         Y_v u v* + Y_δr u² δr* = -(Y_r - m) u r_D,
         N_v u v* + N_δr u² δr* = -N_r u r_D.

   The uncertain coefficients of the paper's polytope (Tables 2-3: Z_ẇ,
   M_q̇, Y_v̇, N_ṙ) are added masses.  They only divide the rates in eqs.
   (8), (17), so they do not enter the equilibrium, and the nominal trim is
   exact at every vertex.  The error e = x - x* obeys ė = (H - G K) e to
   first order for a constant reference, with the H, G of eq. (19) at each
   vertex.  The gain K is unchanged, so the robust certificate of the
   polytope LMI (eqs. 39-40) is the same one (:func:`aurv_drake.design.audit.robust_certificate`
   checks it for the gain used).

3. Yaw-rate reference limit (not in the paper; needed once the trim is in).
   Without the trim the inner loop tracks only about 30 % of r_D (its DC
   gain r/r_D with the proposed gain is 0.30).  With the trim it tracks r_D
   exactly, so the yaw loop asks for what the outer law (29) commands.  A
   large heading error then asks for a steady rudder δr*(r_D) beyond the
   fin travel; the open-loop sway-yaw dynamics are unstable (eigenvalue
   +0.14 1/s of H_T, Section 5), so with the rudder saturated |r| can run
   away.  The law therefore clips the inner loop's whole yaw-rate reference:
   r_lim = clip(r_D, ±r_max) replaces r_D both in the target state
   x* = [v*(r_lim), r_lim] and in the trim δr*(r_lim), so that
   δr = δr*(r_lim) - K_v (v - v*(r_lim)) - K_r (r - r_lim).  The error
   dynamics about x*(r_lim), and so the certificate, are unchanged.

   r_max is a parameter.  The library default :data:`DEFAULT_MAX_YAW_RATE`
   comes from physics alone: the yaw rate whose steady rudder is half the
   fin travel on the nominal model (:func:`yaw_rate_at_rudder_fraction`;
   0.13 rad/s for ±0.4 rad), leaving the other half to the stabilising
   feedback.  The study tunes r_max on its training manoeuvres like any
   other parameter (:mod:`study.paper.tuning`), in the box of 10 % to 100 % of
   the travel; no value is read off Figs. 5-9.

All of these are written once with :class:`~aurv_drake.model.ops.Ops`, so the block
evaluates on Drake symbolic Expressions, AutoDiff and numpy batch arrays.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from pydrake.systems.framework import BasicVector_, LeafSystem_

from aurv_drake.model.controllers import PLANE_STATE_NAMES, gain_vector, plane_state_size
from aurv_drake.model.ops import DRAKE, NUMPY, Ops
from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.model.plant import SURGE_SPEED, horizontal_rates, vertical_kinematics, vertical_rates
from aurv_drake.model.leaf import template_system

__all__ = [
    "DEFAULT_MAX_YAW_RATE",
    "yaw_rate_at_rudder_fraction",
    "TrimMaps",
    "trim_maps",
    "trim_point",
    "trim_residual",
    "level_flight_trim",
    "CorrectedStateFeedback_",
    "CorrectedStateFeedback",
    "corrected_controllers",
    "corrected_scenario",
]

_QUADRATIC_DAMPING = ("Yvv", "Yrr", "Nvv", "Nrr")



@dataclass(frozen=True)
class TrimMaps:
    """Coefficients of the steady states of eqs. (8), (17)-(18) at constant surge.

    Vertical (q = 0, θ = θ_D)::

        w*(θ_D)  = w_cos cos θ_D + w_sin sin θ_D          [m/s]
        δs*(θ_D) = stern_cos cos θ_D + stern_sin sin θ_D  [rad]

    Horizontal (r = r_D)::

        v*(r_D)  = sway_per_rate r_D                      [m/s]
        δr*(r_D) = rudder_per_rate r_D                    [rad]

    Fields are floats, or arrays for batch parameters.
    """

    w_cos: object
    w_sin: object
    stern_cos: object
    stern_sin: object
    sway_per_rate: object
    rudder_per_rate: object

    def vertical(self, pitch, ops: Ops):
        """(w*, δs*) at the pitch reference θ_D."""
        cos_t, sin_t = ops.cos(pitch), ops.sin(pitch)
        return (self.w_cos * cos_t + self.w_sin * sin_t,
                self.stern_cos * cos_t + self.stern_sin * sin_t)

    def horizontal(self, yaw_rate):
        """(v*, δr*) at the yaw-rate reference r_D."""
        return self.sway_per_rate * yaw_rate, self.rudder_per_rate * yaw_rate


def trim_maps(parameters: InfanteParameters | None = None, speed: float = SURGE_SPEED) -> TrimMaps:
    """Solve the two 2x2 linear steady-state systems of the module docstring (Cramer's rule).

    Parameters
    ----------
    parameters : InfanteParameters, optional
        The controller's model (default: nominal INFANTE).  Array-valued
        fields give array-valued maps (one per draw).
    speed : float
        Surge u [m/s] (Assumption 1).

    Returns
    -------
    TrimMaps

    Raises
    ------
    ValueError
        If the horizontal damping has |·|-quadratic terms (then v* and δr* are
        not linear in r_D and these maps do not apply), if a determinant is
        zero, or if ``speed`` is not > 0.
    """
    p = parameters or InfanteParameters()
    u = float(speed)
    if not (math.isfinite(u) and u > 0):
        raise ValueError(f"trim_maps: speed must be finite and > 0, got {speed!r}")
    for name in _QUADRATIC_DAMPING:
        if np.any(np.asarray(getattr(p, name)) != 0):
            raise ValueError(f"trim_maps: the horizontal trim is linear in r_D only for linear damping; "
                             f"InfanteParameters.{name} = {getattr(p, name)!r} is not 0")
    # Vertical, eq. (8) at q = 0: [[Z_w u, Z_δs u²], [M_w u, M_δs u²]] [w, δs] = [-(W-B) cos θ, -z_B B sin θ].
    a11, a12, a21, a22 = p.Zw * u, p.Zds * u * u, p.Mw * u, p.Mds * u * u
    det_v = a11 * a22 - a12 * a21
    # Horizontal, eqs. (17)-(18): [[Y_v u, Y_δr u²], [N_v u, N_δr u²]] [v, δr] = r [-(Y_r - m) u, -N_r u].
    b11, b12, b21, b22 = p.Yv * u, p.Yds * u * u, p.Nv * u, p.Nds * u * u
    det_h = b11 * b22 - b12 * b21
    if np.any(np.asarray(det_v) == 0) or np.any(np.asarray(det_h) == 0):
        raise ValueError("trim_maps: singular steady-state system (no unique trim)")
    weight, righting = p.weight_minus_buoyancy, p.zB_buoyancy
    force_r, moment_r = -(p.Yr - p.mass) * u, -p.Nr * u
    return TrimMaps(
        w_cos=-weight * a22 / det_v, w_sin=a12 * righting / det_v,
        stern_cos=a21 * weight / det_v, stern_sin=-a11 * righting / det_v,
        sway_per_rate=(force_r * b22 - b12 * moment_r) / det_h,
        rudder_per_rate=(b11 * moment_r - b21 * force_r) / det_h,
    )


def yaw_rate_at_rudder_fraction(fraction: float, max_angle_rad: float = 0.4,
                                parameters: InfanteParameters | None = None, speed: float = SURGE_SPEED) -> float:
    """The steady yaw rate r whose trim rudder δr*(r) is ``fraction`` of the travel ``max_angle_rad`` [rad/s].

    r = fraction · δ_max / |δr*/r| with the linear horizontal trim map of
    :func:`trim_maps` (eqs. 17-18 at v̇ = ṙ = 0).

    Raises
    ------
    ValueError
        If ``fraction`` is not in (0, 1] or ``max_angle_rad`` is not > 0.
    """
    if not (0.0 < float(fraction) <= 1.0):
        raise ValueError(f"yaw_rate_at_rudder_fraction: fraction must be in (0, 1], got {fraction!r}")
    if not (math.isfinite(max_angle_rad) and max_angle_rad > 0):
        raise ValueError(f"yaw_rate_at_rudder_fraction: max_angle_rad must be finite and > 0, got {max_angle_rad!r}")
    slope = abs(float(trim_maps(parameters, speed).rudder_per_rate))
    return float(fraction) * float(max_angle_rad) / slope


#: r_max of the yaw-rate reference limit [rad/s] (module docstring, item 3): the yaw rate whose
#: steady rudder is half the ±0.4 rad travel on the nominal model.
DEFAULT_MAX_YAW_RATE = yaw_rate_at_rudder_fraction(0.5, 0.4)


def trim_point(plane: str, reference, parameters: InfanteParameters | None = None,
               speed: float = SURGE_SPEED) -> tuple[np.ndarray, float]:
    """(x*, δ*) for a backstepping reference, numerically.

    Parameters
    ----------
    plane : ``"vertical"`` (reference [0, 0, θ_D]) or ``"horizontal"`` ([0, r_D]).
    reference : the inner loop's reference; only θ_D (resp. r_D) is used.

    Returns
    -------
    x_star : ndarray, [w*, 0, θ_D] or [v*, r_D].
    fin_star : float, δs* or δr* [rad].
    """
    n = plane_state_size(plane)
    reference = np.asarray(reference, dtype=float).reshape(-1)
    if reference.shape != (n,):
        raise ValueError(f"trim_point: the {plane} reference needs {n} entries, got {reference.shape}")
    maps = trim_maps(parameters, speed)
    if plane == "vertical":
        w_star, fin_star = maps.vertical(reference[2], NUMPY)
        return np.array([w_star, 0.0, reference[2]]), float(fin_star)
    v_star, fin_star = maps.horizontal(reference[1])
    return np.array([v_star, reference[1]]), float(fin_star)


def trim_residual(plane: str, state, fin: float, parameters: InfanteParameters | None = None,
                  speed: float = SURGE_SPEED) -> np.ndarray:
    """Plant rates at (state, fin): vertical (ẇ, q̇, θ̇) of eqs. (3), (8); horizontal (v̇, ṙ) of (17)-(18)."""
    p = parameters or InfanteParameters()
    u = float(speed)
    state = np.asarray(state, dtype=float)
    if plane == "vertical":
        w, q, theta = state
        w_dot, q_dot = vertical_rates(p, u, w, q, theta, fin, NUMPY)
        return np.array([w_dot, q_dot, vertical_kinematics(u, w, q, theta, NUMPY)[2]], dtype=float)
    plane_state_size(plane)
    v, r = state
    return np.array(horizontal_rates(p, u, v, r, fin, NUMPY), dtype=float)


def level_flight_trim(parameters: InfanteParameters | None = None, speed: float = SURGE_SPEED):
    """The depth-hold equilibrium: θ_0 = atan(w*(θ_0)/u), so ż = 0 (eq. 2) with z_e = 0 in eq. (25).

    Returns
    -------
    (x_star, fin_star) : [w*, 0, θ_0] and δs* [rad].
    """
    from scipy.optimize import brentq

    maps = trim_maps(parameters, speed)
    u = float(speed)

    def gap(theta):
        return theta - math.atan(maps.vertical(theta, NUMPY)[0] / u)

    theta0 = brentq(gap, -0.5, 0.5, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return trim_point("vertical", [0.0, 0.0, theta0], parameters, speed)


# ---------------------------------------------------------------- the system
@template_system("CorrectedStateFeedback_")
def CorrectedStateFeedback_(T):  # noqa: N802
    """State feedback with trim feed-forward, δ = δ*(x_D) - K (x - x*(x_D)) [rad].

    Constructor: ``CorrectedStateFeedback(K, plane, parameters=None, speed=2.0,
    max_yaw_rate=DEFAULT_MAX_YAW_RATE)``.  The interface of
    :class:`aurv_drake.model.controllers.StateFeedback_`.  For ``reference = [0, 0, θ_D]``
    (vertical) or ``[0, r_D]`` (horizontal), as eqs. (25), (29) produce them,
    x* and δ* are the trim of the module docstring.  In general the leading
    reference entries are added to x*:

    * vertical, reference [ref_w, ref_q, θ_D]: x* = [ref_w + w*(θ_D), ref_q, θ_D],
      δ* = δs*(θ_D) (module docstring);
    * horizontal, reference [ref_v, r_D]: x* = [ref_v + v*(r_lim), r_lim],
      δ* = δr*(r_lim), r_lim = clip(r_D, ±r_max) (module docstring, item 3).

    The value is evaluated collected by reference terms, e.g. horizontally
    δr = -K_v (v - ref_v) - K_r r + (δr*/r_D + K_v v*/r_D + K_r) r_lim, which
    keeps the closed loop's symbolic expression small.

    Numeric parameters: 0 K; 1 the feed-forward coefficients computed at
    construction from the trim maps of ``parameters`` (vertical: the cos θ_D
    and sin θ_D coefficients of δs* + K_w w*; horizontal: the r_lim
    coefficient and r_max, inf for no limit).
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, K, plane: str, parameters: InfanteParameters | None = None,
                       speed: float = SURGE_SPEED, max_yaw_rate: float | None = DEFAULT_MAX_YAW_RATE,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            gain = gain_vector(K, plane)
            if max_yaw_rate is not None:
                max_yaw_rate = float(max_yaw_rate)
                if not (math.isfinite(max_yaw_rate) and max_yaw_rate > 0):
                    raise ValueError(f"CorrectedStateFeedback: max_yaw_rate must be finite and > 0 "
                                     f"or None, got {max_yaw_rate!r}")
            self._init = (gain, plane, parameters, float(speed), max_yaw_rate)
            self._vertical = plane == "vertical"
            maps = trim_maps(parameters, speed)
            n = plane_state_size(plane)
            if self._vertical:
                # δs*(θ_D) + K_w w*(θ_D) = a cos θ_D + b sin θ_D.
                feedforward = [maps.stern_cos + gain[0] * maps.w_cos, maps.stern_sin + gain[0] * maps.w_sin]
                names = ("cos_gain", "sin_gain")
                law = "δs = δs*(θ_D) - K (x - [w*(θ_D), 0, θ_D]), eqs. (8), (50)"
            else:
                # δr*(r_D) + K_v v*(r_D) + K_r r_D, linear in r_D.
                feedforward = [maps.rudder_per_rate + gain[0] * maps.sway_per_rate + gain[1],
                               math.inf if max_yaw_rate is None else max_yaw_rate]
                names = ("rate_gain", "max_yaw_rate")
                law = ("δr = δr*(r_lim) - K (x - [v*(r_lim), r_lim]), eqs. (17)-(18), (50), "
                       + (f"r_lim = clip(r_D, ±{max_yaw_rate:g} rad/s)" if max_yaw_rate is not None
                          else "r_lim = r_D"))
            self.parameter_names = {0: tuple(f"K_{name}" for name in PLANE_STATE_NAMES[plane]), 1: names}
            self.DeclareNumericParameter(BasicVector_[T](gain))
            self.DeclareNumericParameter(BasicVector_[T](feedforward))
            self.DeclareVectorInputPort("plane_state", n)
            self.DeclareVectorInputPort("reference", n)
            self.DeclareVectorOutputPort("fin_command", 1, self._calc)
            self.description = (f"trim feed-forward + δ = -K (x - x_ref), eq. (50), {plane} plane, "
                                f"K = [{', '.join(f'{v:.4g}' for v in gain)}]; {law}")

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def _calc(self, context, output):
            rows = context.get_numeric_parameter(0).CopyToVector()
            feedforward = context.get_numeric_parameter(1).CopyToVector()
            state = self.get_input_port(0).Eval(context)
            reference = self.get_input_port(1).Eval(context)
            if self._vertical:
                pitch = reference[2]
                command = (-rows[0] * (state[0] - reference[0]) - rows[1] * (state[1] - reference[1])
                           - rows[2] * state[2] + (rows[2] * pitch + feedforward[0] * DRAKE.cos(pitch)
                                                   + feedforward[1] * DRAKE.sin(pitch)))
            else:
                yaw_rate = reference[1]
                if self._init[4] is not None:
                    yaw_rate = DRAKE.clip(yaw_rate, -feedforward[1], feedforward[1])
                command = -rows[0] * (state[0] - reference[0]) - rows[1] * state[1] + feedforward[0] * yaw_rate
            output.SetFromVector(np.array([command]))

    return Impl


CorrectedStateFeedback = CorrectedStateFeedback_[None]


def corrected_controllers(gains: Mapping[str, object], parameters: InfanteParameters | None = None,
                          speed: float = SURGE_SPEED,
                          max_yaw_rate: float | None = DEFAULT_MAX_YAW_RATE) -> Callable[[str], object]:
    """Controller factory ``plane -> CorrectedStateFeedback`` (named ``<plane>_controller``).

    Use it as the ``controller`` of :func:`aurv_drake.simulation.simulate`,
    with :func:`corrected_scenario` for the ψ̇_D feed-forward.

    Parameters
    ----------
    gains : ``{plane: K}``, e.g. :func:`aurv_drake.simulation.proposed_gains`.
    parameters : the controller's model of the plant (default: nominal).
    speed : surge u [m/s].
    max_yaw_rate : r_max of the yaw-rate reference limit [rad/s], or None.
    """
    gains = dict(gains)

    def factory(plane: str):
        if plane not in gains:
            raise KeyError(f"no state feedback gain for the {plane} plane; have {sorted(gains)}")
        system = CorrectedStateFeedback(gains[plane], plane, parameters, speed, max_yaw_rate)
        system.set_name(f"{plane}_controller")
        return system

    return factory


def corrected_scenario(scenario):
    """``scenario`` with the ψ̇_D feed-forward on (r_D = ψ̇_D - K_ψ ψ_E), where it has the field.

    Scenarios without a ``heading_rate_feedforward`` field (the depth and
    yaw-step scenarios, whose references are piecewise constant) are
    returned unchanged.
    """
    if any(f.name == "heading_rate_feedforward" for f in dataclasses.fields(scenario)):
        return dataclasses.replace(scenario, heading_rate_feedforward=True)
    return scenario
