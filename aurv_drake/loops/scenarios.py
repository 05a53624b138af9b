"""The simulation scenarios of the paper's Figs. 5-9 as typed, validated data.

One frozen dataclass per figure (:class:`DepthStepsScenario` ... 
:class:`CircleScenario`).  Every number the paper prints comes from
:mod:`aurv_drake.model.paper`; every number it leaves out is a field whose metadata says
so (``metadata["paper"] == "not stated"``) and why we chose the value
(``metadata["reason"]``).  :func:`assumptions` turns those into the records
``{"item", "paper", "ours", "reason"}`` of the report's assumptions table.

Scenarios load from YAML (:func:`load_scenario`) with a strict loader:
unknown keys, wrong types and out-of-range values raise
:class:`ScenarioError` naming the field (``CircleScenario.fins.max_angle_rad``).
Ranges are checked in ``__post_init__``, so a scenario built in Python is
validated the same way (the field declarations and their checks:
:mod:`aurv_drake.loops.validation`).

Input limits, all in one place (the ``MAX_*`` constants below, each with its
unit and reason): every size a scenario can ask for is bounded before any work
is done, with a :class:`ScenarioError` naming the field, its value (shortened
to :data:`MAX_REPORTED_VALUE_CHARS` characters, never the full repr of a large
object) and the limit:

* :data:`MAX_SAMPLES_PER_MISSION` (1,000,000 samples): ``duration_s / integrator.sample_period_s``;
* :data:`MAX_SPLINE_COEFFICIENTS` (32): ``x_coefficients``, ``y_coefficients`` of Fig. 8;
* :data:`MAX_REFERENCE_STEPS` (100): ``depth_steps``, ``heading_steps`` of Figs. 5 and 7;
* :data:`MAX_YAML_BYTES` (1 MiB): a scenario file, checked from its size before it is read;
* :data:`MAX_YAML_DEPTH` (10 levels), :data:`MAX_YAML_ALIASES` (32 aliases),
  :data:`MAX_YAML_NODES` (20,000 nodes with the aliases expanded) and
  :data:`MAX_YAML_SCALAR_CHARS` (256 characters per scalar): checked by
  :mod:`aurv_drake.loops.scenario_files` while it composes the file, before any value
  is constructed.

The run-time budgets (integrator steps and wall-clock time per mission) are in
:mod:`aurv_drake.simulation`; the parameter ranges in :mod:`aurv_drake.model.parameters`.

Example YAML (``scenarios/fig9_circle_3d.yaml``)::

    scenario: fig9_circle_3d
    heading_gain_per_s: 0.5
    fins: {max_angle_rad: 0.4, max_rate_rad_s: 0.2, time_constant_s: 0.5}
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar, Mapping

import numpy as np

from aurv_drake.model.controllers import FIN_ASSUMPTIONS, FinLimits
from aurv_drake.model import paper
from aurv_drake.loops.validation import (MAX_REPORTED_VALUE_CHARS, NOT_STATED, ScenarioError, Validated,  # noqa: F401
                                         short_repr, spec_field)

__all__ = [
    "ScenarioError",
    "MAX_SAMPLES_PER_MISSION",
    "MAX_SPLINE_COEFFICIENTS",
    "MAX_REFERENCE_STEPS",
    "MAX_YAML_BYTES",
    "MAX_YAML_DEPTH",
    "MAX_YAML_ALIASES",
    "MAX_YAML_NODES",
    "MAX_YAML_SCALAR_CHARS",
    "MAX_REPORTED_VALUE_CHARS",
    "short_repr",
    "IntegratorSettings",
    "SafetyBounds",
    "DepthStepsScenario",
    "DepthSineScenario",
    "YawStepsScenario",
    "SplineScenario",
    "CircleScenario",
    "SCENARIO_TYPES",
    "default_scenarios",
    "assumptions",
]


# ---------------------------------------------------------------- input limits
#: Samples per mission at most: ``duration_s / integrator.sample_period_s`` [samples].  Every sample is
#: a logged state (8-20 floats) in every series: 1e6 samples are 60-160 MB per run; 5x the longest
#: mission the field ranges allow at the default period (1e5 s at 0.5 s = 2e5 samples).
MAX_SAMPLES_PER_MISSION = 1_000_000
#: Coefficients per path polynomial at most (degree 31) [coefficients].  The fast path compiles the
#: Horner form of the path and of its first two derivatives (guidance, eqs. 35-36) into nested symbolic
#: expressions whose depth grows with the degree: at 200 coefficients the compilation exceeds Python's
#: recursion limit, at 100 it takes seconds.  32 is 6x the paper's quartic (Table 4: 5).
MAX_SPLINE_COEFFICIENTS = 32
#: Steps of a piecewise-constant command at most [steps].  The reference is one symbolic sum with a
#: term per step; the compiled loop's cost grows with its square (300 steps: 10 s, 1000: 70 s per run,
#: against 0.3 s at 100).  The paper's schedules have 3.
MAX_REFERENCE_STEPS = 100
#: Size of a scenario file at most [bytes] (1 MiB), checked from the file size before it is read
#: or parsed.  A complete scenario file is about 1 kB; 1 MiB holds the largest lists the limits above
#: allow many times over.
MAX_YAML_BYTES = 1 << 20
#: Nesting depth of a scenario file at most [levels].  The deepest value of a scenario is 4 levels
#: down (file > depth_steps > step > number); PyYAML composes nested nodes recursively, so a deeper
#: file would otherwise end in a RecursionError.
MAX_YAML_DEPTH = 10
#: ``*alias`` uses in a scenario file at most [aliases].  A scenario needs none (a shared ``fins:``
#: block is one or two); aliases of aliases multiply (the "billion laughs" file).
MAX_YAML_ALIASES = 32
#: Nodes of a scenario file with every alias expanded at most [nodes], counted while the file is
#: composed.  A complete scenario file has about 60, a 100-step schedule about 400, two 32-coefficient
#: polynomials 70; PyYAML composes about 10,000-20,000 nodes per second here, so the limit also bounds
#: the parsing before a refusal to a second or two.
MAX_YAML_NODES = 20_000
#: Characters of one scalar of a scenario file at most [characters]: a number or a scheme name is
#: below 30; a longer scalar is a mistake (and a 5000-digit integer cannot even be converted).
MAX_YAML_SCALAR_CHARS = 256
# ----------------------------------------------------------------------
@dataclass(frozen=True)
class IntegratorSettings(Validated):
    """Integration and sampling settings (our choice; the paper used Simulink defaults, unstated).

    ``scheme`` is a Drake integration scheme name
    (``pydrake.systems.analysis.GetIntegrationSchemes()``); error control is on.
    Time series are sampled every ``sample_period_s`` (which also bounds the step).
    """

    scheme: str = spec_field("runge_kutta3", "", paper_value=NOT_STATED, item="integrator",
                         reason="Drake's default error-controlled explicit scheme; the closed loops are "
                                "not stiff (fastest pole about -4 rad/s)")
    target_accuracy: float = spec_field(1e-5, "", lo=0.0, hi=0.1, lo_open=True, paper_value=NOT_STATED,
                                    item="integrator target accuracy",
                                    reason="the coarsest of 1e-3, 1e-4 and 1e-5 at which every metric of Figs. 5-9 has "
                                           "converged for every controller: from 1e-5 to 1e-6 the ANFSMC "
                                           "metrics move by at most 0.4 %; at 1e-3 and 1e-4 its "
                                           "sliding-mode switching is resolved by the step size, and its fin "
                                           "rates and reversals are integration artefacts (up to 10³ times "
                                           "the converged value); the state feedback loops are within 1 % at 1e-3 but "
                                           "for the peak fin rate of the corrected laws on Fig. 8 (1.5 %)")
    max_step_s: float = spec_field(0.5, "s", lo=0.0, hi=10.0, lo_open=True, paper_value=NOT_STATED,
                               item="integrator maximum step",
                               reason="below the RK3 stability limit of the fastest closed-loop pole "
                                      "(about 2.5 / 4.3 s) and the slowest time constants")
    sample_period_s: float = spec_field(0.5, "s", lo=0.0, hi=10.0, lo_open=True, paper_value=NOT_STATED,
                                    item="sampling period of the logged time series",
                                    reason="1201 samples in 600 s: fine for the figures and the metric "
                                           "integrals; a shorter period caps the integrator step")

    def __post_init__(self):
        self._validate()
        from pydrake.systems.analysis import GetIntegrationSchemes
        if self.scheme not in GetIntegrationSchemes():
            raise ScenarioError(f"IntegratorSettings.scheme {short_repr(self.scheme)} is not a Drake integration "
                                f"scheme; choose one of {GetIntegrationSchemes()}")


@dataclass(frozen=True)
class SafetyBounds(Validated):
    """Physical bounds; a run that leaves them stops with an exception."""

    max_abs_pitch_rad: float = spec_field(math.radians(80.0), "rad", lo=0.0, hi=math.pi / 2, lo_open=True,
                                      paper_value=NOT_STATED, item="abort bound |θ|",
                                      reason="near the ψ̇ = r / cos θ singularity the model is meaningless")
    min_depth_m: float = spec_field(-5.0, "m", lo=-1e3, hi=0.0, paper_value=NOT_STATED,
                                item="abort bound: shallowest depth",
                                reason="a few metres above the surface means the run has broached")
    max_depth_m: float = spec_field(200.0, "m", lo=0.0, hi=1e4, lo_open=True, paper_value=NOT_STATED,
                                item="abort bound: deepest depth",
                                reason="INFANTE's depth rating is of this order; far beyond every command")
    max_abs_rate_rad_s: float = spec_field(2.0, "rad/s", lo=0.0, hi=100.0, lo_open=True,
                                       paper_value=NOT_STATED, item="abort bound |q|, |r|",
                                       reason="about 20x the largest rate of a healthy run")


def _fins() -> FinLimits:
    return FinLimits()


# Defaults of the outer loops (our choices; documented once here).
_THETA_G_REASON = ("20°: the vehicle then climbs/dives at <= u sin θ_G ≈ 0.7 m/s; small enough for "
                   "the linearization at θ = 0.1 rad to stay relevant")
_K_P_REASON = ("tanh(K_p z_e) leaves its linear range at |z_e| ≈ 1/K_p = 5 m; with the proposed gain the "
               "4 m steps then settle in about 30 s without overshoot (K_p = 0.3 overshoots, 0.1 takes "
               "100 s); the depth loop (gain u θ_G K_p = 0.14 1/s) stays slower than the inner pitch loop")
_K_PSI_REASON = ("yaw-error loop 2.5x faster than the guidance loop (U/χ = 0.2 1/s), rudder unsaturated on "
                 "the circle with the proposed gain; the linear yaw cascade with the paper's horizontal gain "
                 "needs K_ψ > 0.21 1/s.  With our assumed servo (τ = 0.5 s, 0.2 rad/s rate limit) the "
                 "printed horizontal gain's path-following loop is unstable at every K_ψ; the failure is "
                 "caused by that servo, not by a need for large rudder angles: with ±0.4 rad fins, a "
                 "near-ideal servo (τ = 0.01 s, no rate limit) and K_ψ = 2 1/s it follows the circle (final "
                 "cross-track about 0.05 m)")


def _theta_gspec_field():
    return spec_field(0.35, "rad", lo=0.0, hi=math.pi / 2, lo_open=True, paper_value=NOT_STATED,
                  item="θ_G (eq. 25)", reason=_THETA_G_REASON)


def _k_pspec_field():
    return spec_field(0.2, "1/m", lo=0.0, hi=10.0, lo_open=True, paper_value=NOT_STATED, item="K_p (eq. 25)",
                  reason=_K_P_REASON)


def _k_psispec_field():
    return spec_field(0.5, "1/s", lo=0.0, hi=100.0, lo_open=True, paper_value=NOT_STATED, item="K_ψ (eq. 29)",
                  reason=_K_PSI_REASON)

_STEP_TRANSIENT_REASON = ("counted from every step start: about twice the slowest measured settling time "
                          "(about 30 s) of the 0.1 m / 0.01 rad bands, so the remaining 140 s of each 200 s "
                          "step measure holding the command")


def _check_steps(scenario, name: str, lo: float, hi: float, outside: str):
    """A step schedule must be a valid :class:`PiecewiseConstantReference` with every level in [lo, hi]."""
    from aurv_drake.model.paths import PiecewiseConstantReference

    owner, steps = type(scenario).__name__, getattr(scenario, name)
    try:
        PiecewiseConstantReference(steps)
    except ValueError as error:
        raise ScenarioError(f"{owner}.{name}: {error}") from None
    for index, (_, _, level) in enumerate(steps):
        if not lo <= level <= hi:
            raise ScenarioError(f"{owner}.{name}[{index}] level {level!r} {outside}")


@dataclass(frozen=True)
class _Common(Validated):
    speed_m_s: float = spec_field(paper.SURGE_SPEED, "m/s", lo=0.0, hi=10.0, lo_open=True)
    fins: FinLimits = spec_field(FinLimits(), "")
    integrator: IntegratorSettings = spec_field(IntegratorSettings(), "")
    bounds: SafetyBounds = spec_field(SafetyBounds(), "")

    def _validate(self):
        super()._validate()
        owner = type(self).__name__
        period = self.integrator.sample_period_s
        samples = self.duration_s / period
        if samples > MAX_SAMPLES_PER_MISSION:
            raise ScenarioError(
                f"{owner}.integrator.sample_period_s = {period!r} s over duration_s = {self.duration_s!r} s asks "
                f"for {samples:.3g} samples: more than the limit of {MAX_SAMPLES_PER_MISSION:,} samples per "
                f"mission (MAX_SAMPLES_PER_MISSION in aurv_drake.loops.scenarios)")


@dataclass(frozen=True)
class DepthStepsScenario(_Common):
    """Fig. 5: depth steps of Section 5 (vertical plane)."""

    name: ClassVar[str] = "fig5_depth_steps"
    plane: ClassVar[str] = "vertical"

    duration_s: float = spec_field(paper.DEPTH_STEPS[-1][1], "s", lo=0.0, hi=1e5, lo_open=True)
    depth_steps: tuple[tuple[float, float, float], ...] = spec_field(
        paper.DEPTH_STEPS, "s, s, m", max_len=(MAX_REFERENCE_STEPS, "MAX_REFERENCE_STEPS"))
    initial_depth_m: float = spec_field(0.0, "m", lo=-5.0, hi=200.0, paper_value=NOT_STATED,
                                    item="Fig. 5 initial depth",
                                    reason="the vehicle starts at the surface, at rest, level, so the first "
                                           "step (to 4 m) is a transient like the other two")
    approach_angle_rad: float = _theta_gspec_field()
    depth_gain_per_m: float = _k_pspec_field()
    settling_band_m: float = spec_field(0.1, "m", lo=0.0, hi=10.0, lo_open=True, paper_value=NOT_STATED,
                                    item="Fig. 5 settling band",
                                    reason="2.5 % of the 4 m step, 5 % of the 2 m step")
    transient_s: float = spec_field(60.0, "s", lo=0.0, hi=1e5, paper_value=NOT_STATED,
                                item="Fig. 5 transient after each step, excluded from 'after transient' "
                                     "metrics",
                                reason=_STEP_TRANSIENT_REASON)

    def __post_init__(self):
        self._validate()
        lo, hi = self.bounds.min_depth_m, self.bounds.max_depth_m
        _check_steps(self, "depth_steps", lo, hi, f"m is outside the safety depth bounds [{lo:g}, {hi:g}] m "
                     "(bounds.min_depth_m, max_depth_m)")


@dataclass(frozen=True)
class DepthSineScenario(_Common):
    """Fig. 6: sinusoidal depth command (vertical plane)."""

    name: ClassVar[str] = "fig6_depth_sine"
    plane: ClassVar[str] = "vertical"

    duration_s: float = spec_field(600.0, "s", lo=0.0, hi=1e5, lo_open=True, paper_value=NOT_STATED,
                               item="Fig. 6 duration", reason="as Fig. 5 (600 s)")
    sine_mean_m: float = spec_field(6.0, "m", lo=0.0, hi=200.0, paper_value=NOT_STATED,
                                item="Fig. 6 sine mean depth", reason="the mid-range of the Fig. 5 depths")
    sine_amplitude_m: float = spec_field(2.0, "m", lo=0.0, hi=100.0, paper_value=NOT_STATED,
                                     item="Fig. 6 sine amplitude", reason="spans 4-8 m, the range of Fig. 5")
    sine_period_s: float = spec_field(200.0, "s", lo=0.0, hi=1e5, lo_open=True, paper_value=NOT_STATED,
                                  item="Fig. 6 sine period",
                                  reason="three periods in 600 s; peak vertical speed 2π·2/200 ≈ 0.06 m/s, "
                                         "well inside the u sin θ_G climb rate")
    initial_depth_m: float = spec_field(0.0, "m", lo=-5.0, hi=200.0, paper_value=NOT_STATED,
                                    item="Fig. 6 initial depth",
                                    reason="at the surface, as Fig. 5: Section 5 compares settling times in "
                                           "Fig. 6, which needs an initial transient to settle")
    approach_angle_rad: float = _theta_gspec_field()
    depth_gain_per_m: float = _k_pspec_field()
    transient_s: float = spec_field(200.0, "s", lo=0.0, hi=1e5, paper_value=NOT_STATED,
                                item="Fig. 6 transient excluded from 'after transient' metrics",
                                reason="one sine period: the descent from the surface and the start-up of the "
                                       "periodic response; two periods remain")
    settling_band_m: float = spec_field(0.1, "m", lo=0.0, hi=10.0, lo_open=True, paper_value=NOT_STATED,
                                    item="Fig. 6 settling band",
                                    reason="as Fig. 5; absolute, so a phase lag of the sine counts as error "
                                           "(5 % of the 2 m amplitude)")



@dataclass(frozen=True)
class YawStepsScenario(_Common):
    """Fig. 7: heading steps (horizontal plane)."""

    name: ClassVar[str] = "fig7_yaw_steps"
    plane: ClassVar[str] = "horizontal"

    duration_s: float = spec_field(600.0, "s", lo=0.0, hi=1e5, lo_open=True, paper_value=NOT_STATED,
                               item="Fig. 7 duration", reason="as Fig. 5 (600 s)")
    heading_steps: tuple[tuple[float, float, float], ...] = spec_field(
        ((0.0, 200.0, 0.5), (200.0, 400.0, 1.0), (400.0, 600.0, 0.75)), "s, s, rad",
        max_len=(MAX_REFERENCE_STEPS, "MAX_REFERENCE_STEPS"), paper_value=NOT_STATED, item="Fig. 7 yaw schedule",
        reason="the pattern of the Fig. 5 depths (4, 8, 6) scaled to 0.5, 1.0, 0.75 rad at 0, 200, 400 s, the "
               "first choice, made before any run (a later revision shrank the steps to 0.2, 0.4, 0.3 rad "
               "after seeing the printed gain diverge on these; reverted: a test figure must not be chosen by "
               "its outcome)")
    initial_heading_rad: float = spec_field(0.0, "rad", lo=-math.pi, hi=math.pi, paper_value=NOT_STATED,
                                        item="Fig. 7 initial heading", reason="north, at rest")
    heading_gain_per_s: float = _k_psispec_field()
    settling_band_rad: float = spec_field(0.02, "rad", lo=0.0, hi=1.0, lo_open=True, paper_value=NOT_STATED,
                                      item="Fig. 7 settling band", reason="about 1°, 4 % of the 0.5 rad step "
                                                                          "(the first choice, before any run)")
    transient_s: float = spec_field(60.0, "s", lo=0.0, hi=1e5, paper_value=NOT_STATED,
                                item="Fig. 7 transient after each step, excluded from 'after transient' "
                                     "metrics",
                                reason=_STEP_TRANSIENT_REASON)

    def __post_init__(self):
        self._validate()
        _check_steps(self, "heading_steps", -math.pi, math.pi, "rad is outside [-π, π]")


@dataclass(frozen=True)
class SplineScenario(_Common):
    """Fig. 8: the quartic path of Table 4 (horizontal plane)."""

    name: ClassVar[str] = "fig8_spline"
    plane: ClassVar[str] = "horizontal"

    duration_s: float = spec_field(200.0, "s", lo=0.0, hi=1e5, lo_open=True, paper_value=NOT_STATED,
                               item="Fig. 8 duration",
                               reason="about 400 m of travel, covering the turn of the quartic near c = 20")
    x_coefficients: tuple[float, ...] = spec_field(paper.TABLE4["p"], "m",
                                               max_len=(MAX_SPLINE_COEFFICIENTS, "MAX_SPLINE_COEFFICIENTS"))
    y_coefficients: tuple[float, ...] = spec_field(paper.TABLE4["q"], "m",
                                               max_len=(MAX_SPLINE_COEFFICIENTS, "MAX_SPLINE_COEFFICIENTS"))
    start_xy_m: tuple[float, float] = spec_field(paper.SPLINE_START, "m", lo=-1e4, hi=1e4)
    initial_heading_rad: float = spec_field(
        math.atan2(paper.TABLE4["q"][1], paper.TABLE4["p"][1]), "rad", lo=-math.pi, hi=math.pi,
        paper_value=NOT_STATED, item="Fig. 8 initial heading",
        reason="along the path tangent at c = 0, atan2(q_1, p_1), at rest; the paper gives only the "
               "position [10, -5]")
    initial_path_parameter: float = spec_field(0.0, "", lo=-1e4, hi=1e4, paper_value=NOT_STATED,
                                           item="Fig. 8 initial path parameter c_a(0)",
                                           reason="the start of the path (the origin)")
    look_ahead_m: float = spec_field(paper.LOOK_AHEAD, "m", lo=0.0, hi=1e3, lo_open=True)
    heading_gain_per_s: float = _k_psispec_field()
    heading_rate_feedforward: bool = spec_field(False, "", paper_value=None)
    transient_s: float = spec_field(60.0, "s", lo=0.0, hi=1e5, paper_value=NOT_STATED,
                                item="Fig. 8 transient excluded from 'after transient' metrics",
                                reason="about 6 guidance time constants χ/U")

    def __post_init__(self):
        self._validate()
        # The guidance divides by the tangent's length: a path whose tangent vanishes is degenerate.
        dx = np.polynomial.polynomial.polyder(np.asarray(self.x_coefficients))
        dy = np.polynomial.polynomial.polyder(np.asarray(self.y_coefficients))
        if not (np.any(dx != 0.0) or np.any(dy != 0.0)):
            raise ScenarioError("SplineScenario: the path is a single point (x_coefficients and y_coefficients "
                                "are constant): its tangent is zero everywhere")
        c = self.initial_path_parameter
        tangent = math.hypot(np.polynomial.polynomial.polyval(c, dx), np.polynomial.polynomial.polyval(c, dy))
        if tangent == 0.0:
            raise ScenarioError(f"SplineScenario: the path tangent is zero at the initial path parameter c = {c:g}")


@dataclass(frozen=True)
class CircleScenario(_Common):
    """Fig. 9: the 3D circle mission of Section 5.2 (both planes, vehicle model)."""

    name: ClassVar[str] = "fig9_circle_3d"
    plane: ClassVar[str] = "both"

    duration_s: float = spec_field(600.0, "s", lo=0.0, hi=1e5, lo_open=True, paper_value=NOT_STATED,
                               item="Fig. 9 duration", reason="as Fig. 5; about 1.7 laps after the approach")
    radius_m: float = spec_field(paper.CIRCLE["radius"], "m", lo=0.0, hi=1e4, lo_open=True)
    circle_rate: float = spec_field(paper.CIRCLE["rate"], "rad per unit c", lo=0.0, hi=10.0, lo_open=True)
    depth_m: float = spec_field(paper.CIRCLE["depth"], "m", lo=-5.0, hi=200.0)
    start_xyz_m: tuple[float, float, float] = spec_field(paper.CIRCLE["start"], "m", lo=-1e4, hi=1e4)
    initial_heading_rad: float = spec_field(0.0, "rad", lo=-math.pi, hi=math.pi, paper_value=NOT_STATED,
                                        item="Fig. 9 initial heading",
                                        reason="north, at rest: towards the path point at c = 0, (100, 0)")
    initial_path_parameter: float = spec_field(0.0, "", lo=-1e5, hi=1e5, paper_value=NOT_STATED,
                                           item="Fig. 9 initial path parameter c_a(0)",
                                           reason="c = 0, the point (R, 0) of the printed parameterization")
    look_ahead_m: float = spec_field(paper.LOOK_AHEAD, "m", lo=0.0, hi=1e3, lo_open=True)
    approach_angle_rad: float = _theta_gspec_field()
    depth_gain_per_m: float = _k_pspec_field()
    heading_gain_per_s: float = _k_psispec_field()
    heading_rate_feedforward: bool = spec_field(False, "", paper_value=None)
    transient_s: float = spec_field(150.0, "s", lo=0.0, hi=1e5, paper_value=NOT_STATED,
                                item="Fig. 9 transient excluded from 'after transient' metrics",
                                reason="the approach from the centre to the circle (100 m at 2 m/s) and "
                                       "its settling")
    depth_settling_band_m: float = spec_field(0.1, "m", lo=0.0, hi=10.0, lo_open=True, paper_value=NOT_STATED,
                                          item="Fig. 9 depth settling band",
                                          reason="as Fig. 5: the time to reach the desired depth is the time "
                                                 "after which |z - z_D| stays within it")


SCENARIO_TYPES: dict[str, type] = {cls.name: cls for cls in (
    DepthStepsScenario, DepthSineScenario, YawStepsScenario, SplineScenario, CircleScenario)}


def default_scenarios() -> dict[str, object]:
    """``{scenario name: default scenario}`` for Figs. 5-9."""
    return {name: cls() for name, cls in SCENARIO_TYPES.items()}


# ---------------------------------------------------------------- assumptions
def _format(value, unit: str) -> str:
    if isinstance(value, tuple):
        text = repr(tuple(_round(v) for v in value)).replace("'", "")
    else:
        text = f"{_round(value)}"
    return f"{text} {unit}".strip()


def _round(value):
    if isinstance(value, tuple):
        return tuple(_round(v) for v in value)
    if isinstance(value, float):
        return float(f"{value:.4g}")
    return value


def assumptions(scenarios: Mapping[str, object] | None = None) -> tuple[dict, ...]:
    """Records ``{"item", "paper", "ours", "reason"}`` for every value the paper leaves out.

    Built from the field metadata of the given (default: default) scenarios,
    so the table always shows the values actually simulated.  Repeated items
    with the same value (θ_G in Figs. 5, 6, 9) appear once.
    """
    scenarios = scenarios or default_scenarios()
    records, seen = [], {}

    def visit(obj, prefix: str):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                if not isinstance(value, FinLimits):
                    visit(value, prefix)
                continue
            meta = f.metadata
            if meta.get("paper") is None:
                continue
            ours = _format(value, meta.get("unit", ""))
            item = meta.get("item") or f"{prefix}{f.name}"
            if seen.get(item) == ours:
                continue
            if item in seen:
                item = f"{item} [{prefix.rstrip(': ')}]"
            seen[item] = ours
            records.append({"item": item, "paper": meta["paper"], "ours": ours, "reason": meta["reason"]})

    for name, scenario in scenarios.items():
        visit(scenario, f"{name}: ")
    fins = {s.fins for s in scenarios.values()}
    if fins == {FinLimits()}:
        records.extend(dict(r) for r in FIN_ASSUMPTIONS)
    else:
        for limits in fins:
            records.append({"item": "fin limits", "paper": NOT_STATED,
                            "ours": f"|δ| <= {limits.max_angle_rad:g} rad, |δ̇| <= {limits.max_rate_rad_s:g} "
                                    f"rad/s, τ = {limits.time_constant_s:g} s",
                            "reason": FIN_ASSUMPTIONS[0]["reason"]})
    records.append({"item": "inner-loop error (eqs. 37, 50)", "paper": "δ = -K x (regulation of x)",
                    "ours": "δ = -K (x - x_ref), x_ref = [0, 0, θ_D] (vertical), [0, r_D] (horizontal); "
                            "x in absolute units, not deviations from the linearization point",
                    "reason": "the cascade of Fig. 3 passes θ_D and r_D to the inner loop; the references of "
                              "the other states are not stated, zero is the only consistent choice"})
    records.append({"item": "eq. (36) for a non-arc-length path", "paper": "ċ_a = (36)",
                    "ours": "ċ_a = (36) / |p'(c_a)|",
                    "reason": "(36) is a speed along the path [m/s]; the Table 4 quartic is not parameterized "
                              "by arc length (identical for the circle, R k = 1)"})
    records.append({"item": "ψ_t (Section 5.2)", "paper": "arctan(y_D'/x_D')", "ours": "atan2(y_D', x_D')",
                    "reason": "four-quadrant tangent; arctan is wrong by π where x_D' < 0 (half the circle)"})
    records.append({"item": "yaw error ψ_E (eq. 29)", "paper": "ψ - ψ_D", "ours": "wrapped to (-π, π]",
                    "reason": "the unwrapped vehicle heading grows by 2π per lap of the circle"})
    return tuple(records)
