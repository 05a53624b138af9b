"""Adaptive neuro-fuzzy sliding mode control (ANFSMC): the paper's comparison baseline.

Figures 6, 8 and 9 of the paper compare the proposed robust state feedback
with "the adaptive neuro-fuzzy sliding mode control (ANFSMC) by referring
[40]": G. V. Lakhekar and co-authors' adaptive neuro-fuzzy sliding mode
control of AUV diving and heading.  The paper prints neither that law nor
its gains, and no public implementation exists.  This module reconstructs
it from the published structure of that family of controllers, as the
inner (dynamics) loop of the paper's cascade (Fig. 3): the same outer
backstepping loops (eqs. 25, 29), the same fin servo and limits, and the
same port interface as the proposed controller, so a scenario builder swaps
one for the other.

Structure (each element, its source, and what is reconstructed)
----------------------------------------------------------------
1. **Sliding surface** (Slotine & Li, *Applied Nonlinear Control*, 1991,
   Sec. 7.1, eq. 7.3 and its integral form; the surface of ref. [40]):
   ``s = ε̇ + λ ε`` on the error from a *command-filtered* reference.  The
   reference θ_D (r_D) passes through a first-order filter, system state
   ``reference_filter`` θ_f with θ̇_f = (θ_D - θ_f) / τ_r, which also gives its
   exact derivative, and saturates the reference at ±L first (the
   magnitude-limited command filter of command-filtered backstepping,
   Farrell et al. 2009); then

   * pitch (diving): ε = e = θ - θ_f, s = ė + λ e with ė = q - θ̇_f;
   * yaw (heading; r has relative degree one): ε = ∫ e dt, e = r - r_f, so
     s = e + λ ∫e (system state ``error_integral``), the integral kept in
     |λ ∫e| <= φ_s by the projection of item 5 (anti-windup: it can shift
     the surface by at most one boundary-layer width).

   *Reconstructed*: the filter is not in the published designs, which track
   a smooth θ_D directly.  Here it is needed, not a convenience: the outer
   loop's θ_D = θ_G tanh(K_p z_e) + atan(w/u) (eq. 25) contains the heave w,
   and δs -> θ - w/u has a right-half-plane transmission zero at
   +1.59 rad/s (paper's nominal H_T, G_T; :func:`pitch_reference_zero`),
   so any high-gain tracking of the raw θ_D -- which a sliding mode
   controller is -- destabilizes the heave (we observed growing
   oscillations without the filter, with and without the fin servo).
   Tracking the filtered θ_f keeps the loop through w below that zero.
   The limit L matters in yaw: the horizontal plane is open-loop unstable
   (det H_T < 0, Section 5.1), and a steady turn faster than about
   0.26 rad/s needs more than the 0.4 rad of rudder (the steady turn at
   r = 0.35 rad/s needs δr = 0.54 rad), so a controller that tracks the
   r_D = -K_ψ ψ_E of a large heading error faithfully builds up sway until
   the rudder can no longer stop the turn (observed on the Fig. 8 start
   without the limit).  L is tuned with the other gains.

2. **Equivalent control** from the nominal decoupled model (paper eqs. 7-9
   and 16-18; Slotine & Li eq. 7.7, as in ref. [40]): with q̇ = f(x) + b δs
   (vertical) or ṙ = f(x) + b δr (horizontal) from
   :func:`aurv_drake.model.plant.vertical_rates` /
   :func:`~aurv_drake.model.plant.horizontal_rates` at the *nominal*
   :class:`~aurv_drake.model.parameters.InfanteParameters` (never the perturbed
   plant), ṡ = 0 gives

   * pitch: δ_eq = (θ̈_f - λ ė - f(w, q, θ)) / b, θ̈_f = -θ̇_f / τ_r
     (the filter's, with θ_D held: θ̇_D is not available),
   * yaw:   δ_eq = (ṙ_f - λ e - f(v, r)) / b.

   *Reconstructed*: ref. [40] uses the full nonlinear model; here it is the
   paper's own decoupled model (the only one the comparison has).

3. **Neuro-fuzzy corrective control** (zero-order Takagi-Sugeno network in
   ANFIS form, Jang 1993; the two-input fuzzy sliding table of the fuzzy SMC
   literature that ref. [40] builds on, e.g. Palm 1994, Guo et al. 2003):
   inputs the normalised surface σ_s = sat(s / φ_s) and its normalised rate
   σ_d = sat(ṡ / φ_d), where ṡ is a first-order "dirty derivative"
   (s - s_f) / τ_s of the system state ``surface_filter`` s_f; five
   membership functions per input (NB, NS, ZE, PS, PB, centres -1, -0.5,
   0, 0.5, 1); 25 rules, product T-norm, normalised firing strengths
   ξ_ij = μ_i(σ_s) μ_j(σ_d); output δ_nf = Σ ϑ_ij ξ_ij.  The initial rule
   table is the diagonal fuzzy sliding table ϑ_ij(0) = -sgn(b) K sat(c_i + c_j)
   (a hitting control of amplitude K).  *Reconstructed*: ref. [40]'s
   number and shape of membership functions and its table are not printed
   in the paper.  The sets here are raised cosines
   μ_i = (1 + cos(π sat((σ - c_i)/Δ))) / 2, Δ = 0.5: bell-shaped,
   continuously differentiable, and a partition of unity on [-1, 1], so the
   normalisation layer is the identity.  (Gaussians would need a division
   by the sum of 25 strengths, which multiplies the size of the symbolic
   closed loop (``ToSymbolic()`` of the Diagram, :mod:`aurv_drake.fast.compiled`) several
   times over for the same shape.)

4. **Boundary layer** (Slotine & Li Sec. 7.2): the network inputs are
   saturated, so inside the layer |s| < φ_s the corrective control is a
   smooth interpolation of the rule table, and outside it is held at the
   outermost row of consequents: a continuous, bounded "sat(s/φ)" in place
   of the chattering sgn(s).

5. **Adaptive consequents** (Wang, *Adaptive Fuzzy Systems and Control*,
   1994, Ch. 9-10, the law ref. [40] uses; Lyapunov function
   V = s²/2 + |b| ϑ̃ᵀϑ̃ / (2γ)): ϑ̇ = Proj(-γ sgn(b) s ξ), the 25 consequents
   being system states ``consequent_<i>_<j>``.  Proj keeps each ϑ_ij in the
   box |ϑ_ij| <= ϑ_max: the smooth (Lipschitz) projection operator of
   Pomet & Praly 1992 / Lavretsky & Wise 2013 (Sec. 11.4) per coordinate,
   which scales the outward part of an update down continuously over the
   outer 10 % of the box and to zero on its boundary, so the box is
   invariant.  *Fin saturation*: while the fin is saturated s stays outside
   the layer, where only the outermost row of rules fires, so only those
   consequents keep adapting and they stop at ±ϑ_max; the projection is the
   anti-windup of the adaptation (no separate one is needed).

The gains (λ, φ_s, φ_d, K, γ, ϑ_max, τ_r, τ_s) are not printed in the
paper either.  They are tuned by ``python -m study.paper.tune_anfsmc`` on
scenarios that are *none* of the paper's figures, with the outer loops and
fin servo of the proposed controller, and frozen as the defaults of
:class:`AnfsmcGains`; see that module for the procedure and the objective.
What the tuning found, for the record: (i) in pitch the adaptation rate
ends on the lower edge of its range (γ = 1e-3): with the paper's ±10 %
added-mass errors the nominal equivalent control leaves little to learn,
and faster adaptation hurts -- with the 0.2 rad/s fin servo, γ = 0.1
destabilizes the diving loop (|θ| > 80° after 260 s) on a plant perturbed
beyond the tuning set (M_w +20 %, Z_w -20 %, Zẇ +10 %, Mq̇ -10 %), the
classic instability of adaptation against unmodelled actuator dynamics;
with a fast servo even γ = 2 stays stable and the projection holds the
consequents in their box (tests/test_anfsmc.py).  (ii) the pitch table
saturates its amplitude (K = ϑ_max = the fin limit) with a wide layer
(φ_s ≈ 0.44 rad/s) and a ṡ normalisation so wide (φ_d ≈ 5.7 rad/s²) that the rate input
hardly matters: a smooth, almost linear correction on s; (iii) the yaw
channel prefers a thin layer (φ_s ≈ 0.05 rad/s) with a small amplitude
(K ≈ 0.03 rad), a strong integral (λ ≈ 4.5 1/s), slow adaptation
(γ ≈ 0.006) and the turn-rate limit L ≈ 0.11 rad/s.  (iv) on that
perturbed plant the tuned diving loop is stable but close to a limit
cycle: the stern keeps oscillating with λ = 1.17 (tuned) and settles with
λ = 1.21 (the previous tuning) -- the right-half-plane zero of item 1
leaves the sliding surface little room.

"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Callable

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_

from aurv_drake.model.leaf import named_values, template_system
from aurv_drake.model.ops import DRAKE, NUMPY, Ops
from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.model.plant import COEFFICIENT_NAMES, SURGE_SPEED, coefficient_vector, horizontal_rates, vertical_rates

__all__ = [
    "ChannelGains",
    "AnfsmcGains",
    "MEMBERSHIP_CENTRES",
    "MEMBERSHIP_SPACING",
    "RULE_LABELS",
    "input_gain",
    "membership_grades",
    "firing_strengths",
    "initial_rule_table",
    "neuro_fuzzy_correction",
    "project_update",
    "sliding_surface",
    "pitch_reference_zero",
    "ANFSMC_ASSUMPTIONS",
    "GAIN_NAMES",
    "AnfsmcChannel_",
    "AnfsmcChannel",
    "anfsmc_controller_factory",
]

#: Centres of the five membership functions on a normalised input.
MEMBERSHIP_CENTRES = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: Linguistic labels of the five sets.
RULE_LABELS = ("NB", "NS", "ZE", "PS", "PB")
#: Spacing Δ of the centres (each set reaches zero at its neighbours' centres).
MEMBERSHIP_SPACING = 0.5
#: Fraction of the projection box (outer band) over which the projection acts.
PROJECTION_BAND = 0.1

_N = len(MEMBERSHIP_CENTRES)


def _meta(unit: str, meaning: str) -> dict:
    return {"unit": unit, "meaning": meaning}


@dataclass(frozen=True)
class ChannelGains:
    """Gains of one ANFSMC channel (pitch or yaw); see the module docstring.

    Every field carries ``metadata["unit"]`` and ``metadata["meaning"]``.
    There are no defaults: the tuned values are :data:`TUNED_PITCH` and
    :data:`TUNED_YAW` (the defaults of :class:`AnfsmcGains`).

    Raises
    ------
    ValueError
        If a gain is not a finite number > 0, or the initial rule table
        (amplitude ``switching_gain``) lies outside the projection box.
    """

    surface_slope: float = field(metadata=_meta(
        "1/s", "λ in s = ε̇ + λ ε (pitch ε = θ - θ_D; yaw ε = ∫(r - r_D) dt)"))
    surface_boundary: float = field(metadata=_meta(
        "rad/s", "φ_s: boundary-layer half width, σ_s = sat(s / φ_s)"))
    surface_rate_boundary: float = field(metadata=_meta(
        "rad/s²", "φ_d: normalisation of ṡ, σ_d = sat(ṡ / φ_d)"))
    switching_gain: float = field(metadata=_meta(
        "rad", "K: amplitude of the initial rule table ϑ(0) = -sgn(b) K sat(c_i + c_j)"))
    adaptation_rate: float = field(metadata=_meta(
        "rad of ϑ per rad of ∫s dt", "γ in ϑ̇ = Proj(-γ sgn(b) s ξ)"))
    consequent_bound: float = field(metadata=_meta(
        "rad", "ϑ_max: projection box |ϑ_ij| <= ϑ_max"))
    reference_filter_time: float = field(metadata=_meta(
        "s", "τ_r of the command filter of the reference (θ_D or r_D)"))
    reference_limit: float = field(metadata=_meta(
        "rad (pitch) or rad/s (yaw)", "L: the command filter tracks sat(θ_D or r_D, ±L)"))
    surface_filter_time: float = field(metadata=_meta(
        "s", "τ_s of the dirty derivative of s"))

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not (math.isfinite(value) and value > 0):
                raise ValueError(
                    f"ChannelGains.{f.name} ({f.metadata['unit']}) must be a finite number > 0, "
                    f"got {value!r}")
            object.__setattr__(self, f.name, float(value))
        if self.consequent_bound < self.switching_gain:
            raise ValueError(
                f"ChannelGains.consequent_bound ({self.consequent_bound} rad) must be >= switching_gain "
                f"({self.switching_gain} rad): the initial rule table must lie in the projection box")

    def as_dict(self) -> dict[str, float]:
        """Field values, ``{name: float}``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: Pitch gains tuned by ``python -m study.paper.tune_anfsmc --search`` (J = 0.704838 on its depth steps;
#: ``adaptation_rate`` ends on the lower edge of the search box, see the module docstring).
TUNED_PITCH = ChannelGains(
    surface_slope=1.1715803785021583, surface_boundary=0.43685838120445225,
    surface_rate_boundary=5.687399874371964, switching_gain=0.4, adaptation_rate=0.0010000000000000002,
    consequent_bound=0.4, reference_filter_time=1.4359315061399789, reference_limit=0.8071193091403559,
    surface_filter_time=4.999999999999999)
#: Yaw gains tuned by ``python -m study.paper.tune_anfsmc --search`` (J = 2.1265, heading steps + line).
TUNED_YAW = ChannelGains(
    surface_slope=4.459254592150253, surface_boundary=0.04790977638428027,
    surface_rate_boundary=2.7437022669523654, switching_gain=0.027114978013855404,
    adaptation_rate=0.005877108240343345, consequent_bound=0.4, reference_filter_time=0.6279767528278055,
    reference_limit=0.109567656362434, surface_filter_time=1.3046269836811224)


def _format_gains(g: "ChannelGains") -> str:
    return (f"λ = {g.surface_slope:.4g} 1/s, φ_s = {g.surface_boundary:.4g} rad/s, "
            f"φ_d = {g.surface_rate_boundary:.4g} rad/s², K = {g.switching_gain:.4g} rad, "
            f"γ = {g.adaptation_rate:.4g}, ϑ_max = {g.consequent_bound:.4g} rad, "
            f"τ_r = {g.reference_filter_time:.4g} s, L = {g.reference_limit:.4g}, "
            f"τ_s = {g.surface_filter_time:.4g} s")


#: Records ``{"item", "paper", "ours", "reason"}`` of the report's assumptions table.
ANFSMC_ASSUMPTIONS = (
    {"item": "ANFSMC control law (comparison baseline, ref. [40])",
     "paper": "not printed (only cited)",
     "ours": "s = ε̇ + λε on a command-filtered reference; δ = δ_eq (nominal eqs. 7-9/16-18) + zero-order "
             "TS network, 5×5 raised-cosine rules on sat(s/φ_s), sat(ṡ/φ_d); ϑ̇ = Proj(-γ sgn(b) s ξ)",
     "reason": "the published structure of adaptive neuro-fuzzy sliding mode control (Lakhekar et al.; "
               "Wang 1994; Slotine & Li 1991); see aurv_drake.model.anfsmc"},
    {"item": "ANFSMC command filter of θ_D, r_D",
     "paper": "not printed",
     "ours": "first-order filter of sat(θ_D or r_D, ±L), time constant τ_r (both tuned)",
     "reason": "δs -> θ - atan(w/u) has a right-half-plane zero at +1.59 rad/s, so a sliding mode on the raw "
               "θ_D of eq. (25) destabilizes the heave; the unstable steering plane cannot hold turns "
               "faster than about 0.26 rad/s with 0.4 rad of rudder"},
    {"item": "ANFSMC pitch gains", "paper": "not printed", "ours": _format_gains(TUNED_PITCH),
     "reason": "tuned by python -m study.paper.tune_anfsmc (ISE + control energy + fin activity, nominal and "
               "±10 % corner plants) on depth steps 0 -> 5 -> 2 m, none of Figs. 5-9"},
    {"item": "ANFSMC yaw gains", "paper": "not printed", "ours": _format_gains(TUNED_YAW),
     "reason": "tuned by python -m study.paper.tune_anfsmc on heading steps 0 -> 0.6 -> -0.3 rad, none of Figs. 5-9"},
)


@dataclass(frozen=True)
class AnfsmcGains:
    """Gains of both ANFSMC channels; the defaults are the tuned values.

    Parameters
    ----------
    pitch : ChannelGains
        Diving (vertical-plane) channel; its fin is the stern plane.
    yaw : ChannelGains
        Heading (horizontal-plane) channel; its fin is the rudder.
    """

    pitch: ChannelGains = TUNED_PITCH
    yaw: ChannelGains = TUNED_YAW

    def __post_init__(self):
        for name in ("pitch", "yaw"):
            if not isinstance(getattr(self, name), ChannelGains):
                raise ValueError(f"AnfsmcGains.{name} must be a ChannelGains, got {getattr(self, name)!r}")


# ---------------------------------------------------------------- equations
def input_gain(plane: str, parameters: InfanteParameters | None = None, speed: float = SURGE_SPEED) -> float:
    """b of q̇ = f + b δs (vertical) or ṙ = f + b δr (horizontal) [1/s² per rad].

    The models are input-affine with constant b (eqs. 9, 18):
    b = M_δs u² / (Iy - Mq̇) or N_δr u² / (Iz - Nṙ); both are negative for
    INFANTE (a positive stern angle pitches the nose down).
    """
    p = parameters or InfanteParameters()
    u = float(speed)
    if plane == "vertical":
        return float(vertical_rates(p, u, 0.0, 0.0, 0.0, 1.0, NUMPY)[1]
                     - vertical_rates(p, u, 0.0, 0.0, 0.0, 0.0, NUMPY)[1])
    if plane == "horizontal":
        return float(horizontal_rates(p, u, 0.0, 0.0, 1.0, NUMPY)[1]
                     - horizontal_rates(p, u, 0.0, 0.0, 0.0, NUMPY)[1])
    raise ValueError(f"plane must be 'vertical' or 'horizontal', got {plane!r}")


def membership_grades(normalised, ops: Ops):
    """Grades μ_i of the five raised-cosine sets at a normalised input (sum 1 on [-1, 1]).

    μ_i(σ) = (1 + cos(π sat((σ - c_i) / Δ))) / 2 with Δ =
    :data:`MEMBERSHIP_SPACING`: 1 at its centre, 0 from its neighbours'
    centres on, continuously differentiable.
    """
    return [0.5 * (1.0 + ops.cos(math.pi * ops.clip((normalised - c) / MEMBERSHIP_SPACING, -1.0, 1.0)))
            for c in MEMBERSHIP_CENTRES]


def firing_strengths(surface_normalised, rate_normalised, ops: Ops):
    """ξ_ij = μ_i(σ_s) μ_j(σ_d), row-major (i over σ_s): 25 values summing to 1.

    With the product T-norm and grades that already sum to one these are the
    normalised firing strengths of the ANFIS.
    """
    a = membership_grades(surface_normalised, ops)
    d = membership_grades(rate_normalised, ops)
    return [a[i] * d[j] for i in range(_N) for j in range(_N)]


def initial_rule_table(switching_gain: float, input_sign: float) -> tuple[float, ...]:
    """ϑ_ij(0) = -sgn(b) K sat(c_i + c_j): the diagonal fuzzy sliding table (row-major)."""
    sign = 1.0 if input_sign > 0 else -1.0
    return tuple(-sign * switching_gain * max(-1.0, min(1.0, ci + cj))
                 for ci in MEMBERSHIP_CENTRES for cj in MEMBERSHIP_CENTRES)


def neuro_fuzzy_correction(surface, surface_rate, consequents, gains: ChannelGains, ops: Ops):
    """(δ_nf, μ(σ_s), μ(σ_d)): the network output and the grades of each input.

    σ_s = sat(s / φ_s), σ_d = sat(ṡ / φ_d) (the boundary layer);
    δ_nf = Σ_ij ϑ_ij μ_i(σ_s) μ_j(σ_d), evaluated as Σ_i μ_i (Σ_j ϑ_ij μ_j)
    (the same number with a smaller expression tree).  ``consequents`` are
    row-major, i over σ_s.
    """
    sigma_s = ops.clip(surface / gains.surface_boundary, -1.0, 1.0)
    sigma_d = ops.clip(surface_rate / gains.surface_rate_boundary, -1.0, 1.0)
    a = membership_grades(sigma_s, ops)
    d = membership_grades(sigma_d, ops)
    output = 0.0
    for i in range(_N):
        row = consequents[i * _N] * d[0]
        for j in range(1, _N):
            row = row + consequents[i * _N + j] * d[j]
        output = output + a[i] * row
    return output, a, d


def project_update(parameter, update, bound: float, ops: Ops):
    """Smooth projection of ``update`` keeping |parameter| <= bound (Lavretsky & Wise 2013, Sec. 11.4).

    With the convex f(ϑ) = ((ϑ / ϑ_max)² - (1 - ε)) / ε, ε =
    :data:`PROJECTION_BAND`, an outward update (y ϑ > 0) is multiplied by
    1 - clip(f, 0, 1): unchanged for |ϑ| <= sqrt(1 - ε) ϑ_max, zero at
    |ϑ| = ϑ_max.  Continuous in (ϑ, y) (the switch at y ϑ = 0 multiplies y = 0
    or happens deep inside the box); inward updates pass unchanged.
    """
    ratio = parameter / bound
    f = (ratio * ratio - (1.0 - PROJECTION_BAND)) / PROJECTION_BAND
    scale = ops.clip(f, 0.0, 1.0)
    outward = ops.select_less(0.0, update * parameter, 1.0, 0.0)
    return update * (1.0 - scale * outward)


def pitch_reference_zero(H=None, G=None, speed: float = SURGE_SPEED) -> complex:
    """The right-half-plane transmission zero of δs -> θ - w/u (module docstring, item 1) [rad/s].

    ``H``, ``G`` default to the paper's printed nominal vertical model
    (Section 5); θ - w/u is θ - θ_D up to the slowly varying depth term of
    eq. (25), linearized (atan(w/u) ≈ w/u).
    """
    import numpy as np
    import scipy.signal

    if H is None or G is None:
        from aurv_drake.model import paper

        H, G = paper.VERTICAL["H"], paper.VERTICAL["G"]
    import warnings

    C = np.array([[-1.0 / speed, 0.0, 1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)  # numerator leading zeros
        zeros = scipy.signal.ss2zpk(np.asarray(H, float), np.asarray(G, float).reshape(-1, 1), C,
                                    np.zeros((1, 1)))[0]
    return complex(zeros[np.argmax(zeros.real)])


def sliding_surface(plane: str, plane_state, reference, controller_state, gains: ChannelGains, ops: Ops):
    """(s, e, filtered reference, its rate) of one channel (module docstring, item 1).

    ``controller_state`` is the system state (``reference_filter``,
    ``surface_filter``, and for the yaw ``error_integral``, ...).
    """
    lam, tau_r, limit = gains.surface_slope, gains.reference_filter_time, gains.reference_limit
    filtered = controller_state[0]
    if plane == "vertical":
        filtered_rate = (ops.clip(reference[2], -limit, limit) - filtered) / tau_r
        error = plane_state[2] - filtered
        return (plane_state[1] - filtered_rate) + lam * error, error, filtered, filtered_rate
    if plane == "horizontal":
        filtered_rate = (ops.clip(reference[1], -limit, limit) - filtered) / tau_r
        error = plane_state[1] - filtered
        return error + lam * controller_state[2], error, filtered, filtered_rate
    raise ValueError(f"plane must be 'vertical' or 'horizontal', got {plane!r}")


def _consequent_names() -> tuple[str, ...]:
    return tuple(f"consequent_{a}_{b}" for a in RULE_LABELS for b in RULE_LABELS)


# ---------------------------------------------------------------- systems
#: Field names of :class:`ChannelGains` (the channel's numeric parameter 0).
GAIN_NAMES = tuple(f.name for f in fields(ChannelGains))


@template_system("AnfsmcChannel_")
def AnfsmcChannel_(T):  # noqa: N802
    """One ANFSMC channel (module docstring): pitch (``plane="vertical"``) or yaw (``"horizontal"``).

    Constructor: ``AnfsmcChannel(plane, gains=None, parameters=None, speed=2.0)``
    with ``gains`` a :class:`ChannelGains` (default: the tuned channel of
    :class:`AnfsmcGains`) and ``parameters`` the *nominal* model of the
    equivalent control (the plant may differ).  Numeric parameters: 0 the
    gains (:data:`GAIN_NAMES`), 1 the model's coefficients
    (:data:`aurv_drake.model.plant.COEFFICIENT_NAMES`), 2 [u, b] (surge [m/s] and
    the input gain b of :func:`input_gain`, computed from the model at
    construction; sgn b is fixed then too).

    Inputs ``plane_state`` (3 or 2), ``reference`` (same size); output
    ``fin_command`` (1, rad; feedthrough).  States ``reference_filter``,
    ``surface_filter``, for the yaw ``error_integral``, and the 25
    consequents ϑ_ij, starting from :func:`initial_rule_table`.

    Examples
    --------
    >>> channel = AnfsmcChannel("vertical")
    >>> channel.num_input_ports(), channel.num_continuous_states()
    (2, 27)
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, plane: str, gains: ChannelGains | None = None,
                       parameters: InfanteParameters | None = None, speed: float = SURGE_SPEED, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if plane not in ("vertical", "horizontal"):
                raise ValueError(f"plane must be 'vertical' or 'horizontal', got {plane!r}")
            gains = gains or (AnfsmcGains().pitch if plane == "vertical" else AnfsmcGains().yaw)
            if not isinstance(gains, ChannelGains):
                raise ValueError(f"AnfsmcChannel: gains must be a ChannelGains, got {gains!r}")
            model = parameters or InfanteParameters()
            self._init = (plane, gains, parameters, float(speed))
            self._vertical = plane == "vertical"
            b = input_gain(plane, model, speed)
            self._sign_b = 1.0 if b > 0 else -1.0
            self.parameter_names = {0: GAIN_NAMES, 1: COEFFICIENT_NAMES, 2: ("speed_m_s", "input_gain")}
            self.DeclareNumericParameter(BasicVector_[T]([getattr(gains, n) for n in GAIN_NAMES]))
            self.DeclareNumericParameter(BasicVector_[T](coefficient_vector(model)))
            self.DeclareNumericParameter(BasicVector_[T]([float(speed), b]))
            size = 3 if self._vertical else 2
            self.DeclareVectorInputPort("plane_state", size)
            self.DeclareVectorInputPort("reference", size)
            filters = ("reference_filter", "surface_filter") + (() if self._vertical else ("error_integral",))
            self.state_names = filters + _consequent_names()
            self._offset = len(filters)
            self.DeclareContinuousState(BasicVector_[T](
                [0.0] * len(filters) + list(initial_rule_table(gains.switching_gain, b))))
            self.DeclareVectorOutputPort("fin_command", 1,
                                         lambda c, o: o.SetFromVector(np.array([self._terms(c)[3]])))
            self.description = (_describe("pitch", "s = ė + λe", gains) if self._vertical
                                else _describe("yaw", "s = e + λ∫e", gains))

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def _terms(self, context):
            gains = named_values(GAIN_NAMES, context.get_numeric_parameter(0).CopyToVector())
            p = named_values(COEFFICIENT_NAMES, context.get_numeric_parameter(1).CopyToVector())
            u, b = context.get_numeric_parameter(2).CopyToVector()
            x = context.get_continuous_state_vector().CopyToVector()
            state, reference = self.get_input_port(0).Eval(context), self.get_input_port(1).Eval(context)
            lam, tau_r, tau_s = gains.surface_slope, gains.reference_filter_time, gains.surface_filter_time
            plane = "vertical" if self._vertical else "horizontal"
            surface, error, filtered, filtered_rate = sliding_surface(plane, state, reference, x, gains, DRAKE)
            # Second derivative of the command filter with the raw reference held (θ̇_D ≈ 0).
            filtered_acceleration = -filtered_rate / tau_r
            if self._vertical:
                w, q, theta = state[0], state[1], state[2]
                drift = vertical_rates(p, u, w, q, theta, 0.0 * q, DRAKE)[1]
                equivalent = (filtered_acceleration - lam * (q - filtered_rate) - drift) / b
            else:
                v, r = state[0], state[1]
                drift = horizontal_rates(p, u, v, r, 0.0 * r, DRAKE)[1]
                equivalent = (filtered_rate - lam * error - drift) / b
            surface_rate = (surface - x[1]) / tau_s
            consequents = [x[self._offset + k] for k in range(_N * _N)]
            correction, a, d = neuro_fuzzy_correction(surface, surface_rate, consequents, gains, DRAKE)
            return filtered_rate, error, surface, equivalent + correction, a, d, consequents, gains

        def DoCalcTimeDerivatives(self, context, derivatives):  # noqa: N802
            filtered_rate, error, surface, _, a, d, consequents, gains = self._terms(context)
            x = context.get_continuous_state_vector().CopyToVector()
            rates = [filtered_rate, (surface - x[1]) / gains.surface_filter_time]
            if not self._vertical:
                integral_bound = gains.surface_boundary / gains.surface_slope
                rates.append(project_update(x[2], error, integral_bound, DRAKE))
            scaled = -gains.adaptation_rate * self._sign_b * surface
            bound = gains.consequent_bound
            for i in range(_N):
                row = scaled * a[i]
                for j in range(_N):
                    k = i * _N + j
                    rates.append(project_update(consequents[k], row * d[j], bound, DRAKE))
            derivatives.get_mutable_vector().SetFromVector(np.array(rates))

    return Impl


AnfsmcChannel = AnfsmcChannel_[None]


def _describe(label: str, surface: str, g: ChannelGains) -> str:
    return (f"ANFSMC {label} (ref. [40] family): {surface}, δ = δ_eq + Σϑξ, "
            f"λ = {g.surface_slope:.3g} 1/s, φ_s = {g.surface_boundary:.3g}, "
            f"K = {g.switching_gain:.3g} rad, γ = {g.adaptation_rate:.3g}")


def anfsmc_controller_factory(gains: AnfsmcGains | None = None, parameters: InfanteParameters | None = None,
                              speed: float = SURGE_SPEED) -> Callable[[str], object]:
    """A controller factory ``plane -> AnfsmcChannel`` (the ``ControllerSpec`` of :mod:`aurv_drake.loops.diagrams`).

    ``factory("vertical")`` is the pitch channel, ``factory("horizontal")``
    the yaw channel, both with ``gains`` (default: the tuned values) and the
    nominal model ``parameters``.  The study uses it for the "anfsmc"
    entries of Figs. 6, 8 and 9, next to the proposed controller's
    ``gain_controllers``.

    Examples
    --------
    >>> from aurv_drake.loops.diagrams import MakeCircle3DDiagram
    >>> diagram, systems = MakeCircle3DDiagram(anfsmc_controller_factory())
    """
    gains = gains or AnfsmcGains()
    if not isinstance(gains, AnfsmcGains):
        raise ValueError(f"gains must be an AnfsmcGains, got {gains!r}")

    def factory(plane: str):
        if plane == "vertical":
            system = AnfsmcChannel("vertical", gains.pitch, parameters, speed)
        elif plane == "horizontal":
            system = AnfsmcChannel("horizontal", gains.yaw, parameters, speed)
        else:
            raise ValueError(f"plane must be 'vertical' or 'horizontal', got {plane!r}")
        system.set_name(f"{plane}_controller")
        return system

    return factory

