"""The qualitative claims of the paper's Section 5 and conclusion, tested on our runs.

Each :class:`Claim` is one sentence of the paper (quoted in ``paper``), our
reading of it (``statement``), and one or more *checks* that measure it on
the scenario metrics of one study condition (``results["scenarios"]
[condition][scenario][controller][metric]``, condition ``"paper"`` or
``"realistic"``):

* :class:`Comparison` -- a metric of the subject controller (ours,
  ``"proposed"``) against another controller (``"anfsmc"``), expected
  ``"less"`` or ``"greater"``;
* :class:`Threshold` -- a metric of the subject against a limit (a number, or
  a value read from ``results["scenario_settings"][scenario]`` with a default).

Verdict logic (:func:`verdict`), from the outcomes of a claim's checks:

* a comparison *ties* if the two values a, b are within the tolerance
  |a - b| <= max(abs_tol, :data:`TIE_TOLERANCE` · max(|a|, |b|)), with the
  absolute tolerance of the quantity from :func:`abs_tolerance` (its units
  and value are in the check's description); it *passes* if the relation
  holds beyond the tolerance and *fails* otherwise; a threshold check passes
  or fails (no tie); a check whose metric is absent is *missing*; a run
  recorded as failed (``{"failed": true, "error": ...}``: it diverged or left
  the safety bounds) reproduces nothing, so it loses every comparison against
  a completed run and fails every threshold, and two failed runs tie;
* the verdict of a claim under one condition (:func:`verdict`), from its
  checks' outcomes: ``"reproduced"`` (every check passes), ``"not
  distinguished"`` (no check fails and at least one ties: the data cannot
  tell the controllers apart), ``"mixed"`` (some checks pass and some
  fail), ``"not reproduced"`` (some check fails and none passes); any
  missing metric gives ``"not evaluated"``;
* a claim that the paper's set-up cannot test (``Claim.untestable`` states
  why, e.g. a time to reach the desired depth on a mission that starts at
  it) is ``"not testable as set up"``; its checks are still measured and
  shown, and where a natural variant of the set-up tests it, a separate
  claim on that variant (labelled ours) carries the verdict.

No verdict on *tracking* is decided by the initial transient: tracking
checks read the after-transient metrics of :mod:`aurv_drake.loops.metrics`
(each scenario declares its ``transient_s``).  Claims that are about the
transient itself (settling, the time to reach the desired depth) read times
to reach a band.  Claims about a signal the paper shows over the whole run
(the smooth stern input of Fig. 5b, the pitch rate of Fig. 6c) read the
whole run: after the transient the fins hold still, and a check there could
not fail; where the window changes the outcome (Fig. 6c) the after-transient
value is a second, labelled check.

The paper compares its controller; we have realizations of it: our
re-synthesized gain (``"proposed"``, the primary subject), the paper's
printed gain (``"paper_gain"``) and the corrected laws
(``"proposed_corrected"``).  :func:`evaluate_claims` gives the verdict for
the primary subject and, in ``verdicts``, for every subject.
:func:`evaluate_claims_on` does the same on a plain ``{scenario:
{controller: metrics}}`` mapping (no I/O), and :func:`claim_verdicts` only
the verdicts, fast enough to be called over a sensitivity grid.

:data:`REQUIRED_METRICS` lists the scenario metrics the claims read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence, Union

__all__ = ["TIE_TOLERANCE", "ERROR_TOLERANCE", "INTEGRAL_TOLERANCE_SPAN_S", "VERDICTS", "NOT_TESTABLE", "NEVER",
           "FAILED", "SUBJECTS", "Comparison", "Threshold", "Claim", "CLAIMS", "REQUIRED_METRICS", "abs_tolerance",
           "tolerance_text", "check_outcome", "verdict", "evaluate_claim", "evaluate_claims", "evaluate_claims_on",
           "claim_verdicts", "metric_label"]

#: Two values within this fraction of the larger magnitude are a tie (besides the absolute tolerance).
TIE_TOLERANCE = 0.01
#: Absolute tie tolerance of a tracking error, per error unit: 5 mm of position, 1e-3 rad of heading.
ERROR_TOLERANCE = {"m": 0.005, "rad": 1e-3}
#: Integrals of the error (IAE, ISE) tie within the integral of the error tolerance held this long [s].
INTEGRAL_TOLERANCE_SPAN_S = 100.0
#: The verdict of a claim that the paper's set-up cannot test (``Claim.untestable``).
NOT_TESTABLE = "not testable as set up"
#: The possible verdicts of a claim under one condition, best first.
VERDICTS = ("reproduced", "not distinguished", "mixed", "not reproduced", NOT_TESTABLE, "not evaluated")
#: Default subject controllers (realizations of the paper's method); the first gives ``verdict``.
SUBJECTS = ("proposed", "paper_gain", "proposed_corrected")

#: Key of our variant of Fig. 9 started 2 m above its depth (= study.paper.paper_runs.DEPTH_APPROACH).
_APPROACH_NAME = "ours_fig9_depth_approach"
#: Unit of the tracking error of each scenario (metrics inherit it).
_ERROR_UNIT = {
    "fig5_depth_steps": "m", "fig6_depth_sine": "m", "fig7_yaw_steps": "rad",
    "fig8_spline": "m", "fig9_circle_3d": "m", _APPROACH_NAME: "m",
}

# Absolute tie tolerances: "e" = the scenario's error tolerance (ERROR_TOLERANCE), "e·s" = e times
# INTEGRAL_TOLERANCE_SPAN_S, "e²·s" = e² times it; a number is a fixed tolerance in the metric's unit.
_E, _E_S, _E2_S = "e", "e·s", "e²·s"
_SECOND = 1.0          # settling times [s]: two samples of the 0.5 s grid
_RATE = 1e-4           # rates [rad/s]: 1e-3 rad in 10 s
_FIN = 1e-3            # fin angles [rad]
_ENERGY = _FIN ** 2 * INTEGRAL_TOLERANCE_SPAN_S   # ∫δ² dt [rad² s]: 1e-3 rad held for 100 s
_POSITION = ERROR_TOLERANCE["m"]

#: metric -> (readable name, unit ({e}: the scenario's error unit), absolute tie tolerance).
_METRIC_TEXT: dict[str, tuple[str, str, Union[str, float]]] = {
    "iae": ("IAE of the tracking error", "{e}·s", _E_S),
    "ise": ("ISE of the tracking error", "{e}²·s", _E2_S),
    "rms_error": ("RMS tracking error", "{e}", _E),
    "iae_after_transient": ("IAE of the tracking error after the transient", "{e}·s", _E_S),
    "ise_after_transient": ("ISE of the tracking error after the transient", "{e}²·s", _E2_S),
    "rms_after_transient": ("RMS tracking error after the transient", "{e}", _E),
    "max_abs_error_after_transient": ("largest |error| after the transient", "{e}", _E),
    "control_energy": ("control energy ∫δ² dt", "rad²·s", _ENERGY),
    "rudder_energy": ("rudder energy ∫δr² dt", "rad²·s", _ENERGY),
    "stern_energy": ("stern-plane energy ∫δs² dt", "rad²·s", _ENERGY),
    "stern_rate_rms_rad_s": ("RMS stern-plane rate over the run", "rad/s", _RATE),
    "max_abs_error": ("largest |error|", "{e}", _E),
    "final_abs_error": ("final |error|", "{e}", _E),
    "settling_time_s": ("settling time", "s", _SECOND),
    "periodic_settling_time_s": ("end of the transient to the periodic steady state", "s", _SECOND),
    "periodic_error_amplitude_m": ("periodic error amplitude (max |error| over the last period)", "m", _POSITION),
    "pitch_rate_rms": ("RMS pitch rate over the whole run", "rad/s", _RATE),
    "pitch_rate_rms_after_transient": ("RMS pitch rate after the transient", "rad/s", _RATE),
    "max_abs_pitch_rate_rad_s": ("largest |pitch rate| over the whole run", "rad/s", _RATE),
    "cross_track_rms_m": ("RMS cross-track error", "m", _POSITION),
    "final_cross_track_error_m": ("final |y-axis (cross-track) path error|", "m", _POSITION),
    "final_along_track_error_m": ("final |x-axis (along-track) path error|", "m", _POSITION),
    "depth_iae": ("IAE of the depth error", "m·s", _POSITION * INTEGRAL_TOLERANCE_SPAN_S),
    "depth_ise": ("ISE of the depth error", "m²·s", _POSITION ** 2 * INTEGRAL_TOLERANCE_SPAN_S),
    "depth_rms_m": ("RMS depth error", "m", _POSITION),
    "depth_iae_after_transient": ("IAE of the depth error after the transient", "m·s",
                                  _POSITION * INTEGRAL_TOLERANCE_SPAN_S),
    "depth_ise_after_transient": ("ISE of the depth error after the transient", "m²·s",
                                  _POSITION ** 2 * INTEGRAL_TOLERANCE_SPAN_S),
    "depth_rms_after_transient_m": ("RMS depth error after the transient", "m", _POSITION),
    "max_depth_error_m": ("largest |depth error|", "m", _POSITION),
    "depth_settling_time_s": ("time to reach and stay in the depth band", "s", _SECOND),
    "max_depth_error_after_transient_m": ("largest |depth error| after the transient", "m", _POSITION),
    "cross_track_rms_after_transient_m": ("RMS cross-track error after the transient", "m", _POSITION),
    "max_cross_track_after_transient_m": ("largest |cross-track error| after the transient", "m", _POSITION),
    "max_abs_fin_rad": ("largest |fin angle|", "rad", _FIN),
    "final_depth_error_m": ("final |depth error|", "m", _POSITION),
    "fin_rate_rms_after_transient_rad_s": ("RMS fin rate after the transient", "rad/s", _RATE),
    "max_abs_fin_rate_after_transient_rad_s": ("largest |fin rate| after the transient", "rad/s", _RATE),
    "fin_reversals_after_transient": ("fin direction reversals after the transient", "count", 0.0),
    "fin_rate_rms_rad_s": ("RMS fin rate over the whole run", "rad/s", _RATE),
    "max_abs_fin_rate_rad_s": ("largest |fin rate| over the whole run", "rad/s", _RATE),
    "fin_reversals": ("fin direction reversals over the whole run", "count", 0.0),
    "worst_vertex_settling_time_s": ("settling time, worst of the four ±10 % vertices", "s", _SECOND),
    "worst_vertex_final_abs_error": ("final |error|, worst of the four ±10 % vertices", "{e}", _E),
    # Monte Carlo missions (aurv_drake.fast.monte_carlo), for the report's robustness tables
    "heading_iae": ("IAE of the heading error", "rad·s", ERROR_TOLERANCE["rad"] * INTEGRAL_TOLERANCE_SPAN_S),
    "window_depth_error_max_m": ("largest |depth error| in the check windows", "m", _POSITION),
    "window_cross_track_max_m": ("largest |cross-track error| after the transient", "m", _POSITION),
}
_CONTROLLER_TEXT = {"proposed": "proposed (our gain)", "paper_gain": "proposed (paper's gain)",
                    "proposed_corrected": "proposed (corrected laws)", "anfsmc": "ANFSMC", "lqr": "LQR"}


def metric_label(scenario: str, metric: str) -> str:
    """Readable name and unit of a scenario metric, e.g. ``"IAE of the tracking error [m·s]"``."""
    text, unit, _ = _METRIC_TEXT.get(metric, (metric.replace("_", " "), "", None))
    unit = unit.format(e=_ERROR_UNIT.get(scenario, ""))
    return f"{text} [{unit}]" if unit else text


def abs_tolerance(scenario: str, metric: str) -> float:
    """Absolute tie tolerance of ``metric`` in ``scenario`` (in the metric's unit; 0 if none is defined)."""
    rule = _METRIC_TEXT.get(metric, (None, None, 0.0))[2]
    if isinstance(rule, (int, float)):
        return float(rule)
    error = ERROR_TOLERANCE.get(_ERROR_UNIT.get(scenario, ""), 0.0)
    if rule == _E:
        return error
    if rule == _E_S:
        return error * INTEGRAL_TOLERANCE_SPAN_S
    return error ** 2 * INTEGRAL_TOLERANCE_SPAN_S


def tolerance_text(scenario: str, metric: str) -> str:
    """The tie rule of a comparison, e.g. ``"tie if |Δ| ≤ max(0.005 m, 1 %)"``."""
    text, unit, _ = _METRIC_TEXT.get(metric, ("", "", 0.0))
    unit = unit.format(e=_ERROR_UNIT.get(scenario, ""))
    unit = "" if unit == "count" else unit
    return f"tie if |Δ| ≤ max({_fmt(abs_tolerance(scenario, metric))} {unit}".rstrip() + \
        f", {TIE_TOLERANCE:.0%})"


# ----------------------------------------------------------------------
@dataclass(frozen=True)
class Comparison:
    """``metric`` of the subject is expected ``relation`` (``"less"``/``"greater"``) than of ``other``."""

    scenario: str
    metric: str
    relation: str = "less"
    other: str = "anfsmc"

    def __post_init__(self):
        if self.relation not in ("less", "greater"):
            raise ValueError(f"relation must be 'less' or 'greater', got {self.relation!r}")

    def describe(self, subject: str = "proposed") -> str:
        sign = "<" if self.relation == "less" else ">"
        return (f"{_short(self.scenario)}: {metric_label(self.scenario, self.metric)}, "
                f"{_CONTROLLER_TEXT.get(subject, subject)} {sign} {_CONTROLLER_TEXT.get(self.other, self.other)} "
                f"({tolerance_text(self.scenario, self.metric)})")


@dataclass(frozen=True)
class Threshold:
    """``metric`` of the subject is expected at most ``limit``.

    ``limit`` is a number, or ``(settings key, default)``: the value of
    ``settings[scenario][key]`` (``results["scenario_settings"]``) when
    recorded, else the default.  A step schedule key (``"depth_steps"``) means
    its shortest step.
    """

    scenario: str
    metric: str
    limit: Union[float, tuple[str, float]]
    limit_text: str = ""

    def resolve_limit(self, settings: Mapping | None = None) -> float:
        if not isinstance(self.limit, tuple):
            return float(self.limit)
        key, default = self.limit
        value = ((settings or {}).get(self.scenario) or {}).get(key, default)
        if isinstance(value, (list, tuple)):          # a (start, end, value) schedule
            value = min(float(end) - float(start) for start, end, _ in value)
        return float(value)

    def describe(self, subject: str = "proposed", settings: Mapping | None = None) -> str:
        text = self.limit_text or "limit"
        return (f"{_short(self.scenario)}: {metric_label(self.scenario, self.metric)} of "
                f"{_CONTROLLER_TEXT.get(subject, subject)} ≤ {text} = {_fmt(self.resolve_limit(settings))}")


Check = Union[Comparison, Threshold]


@dataclass(frozen=True)
class Claim:
    """One qualitative claim of the paper and the checks that test it.

    ``untestable``: why the paper's set-up cannot test the claim (its verdict
    is then :data:`NOT_TESTABLE`, the checks are only shown); empty if it can.
    ``ours``: the claim is tested on a variant of the set-up of our own
    (:func:`study.paper.paper_runs.our_variants`), not on the paper's.
    """

    id: str
    figure: str
    statement: str
    paper: str
    checks: tuple[Check, ...]
    untestable: str = ""
    ours: bool = False


def _short(scenario: str) -> str:
    if scenario == _APPROACH_NAME:
        return "Fig. 9 from 2 m above (ours)"
    return "Fig. " + scenario[3] if scenario.startswith("fig") else scenario


def _fmt(value) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return str(value)
    value = float(value)
    if value == 0:
        return "0"
    if math.isinf(value):
        return "∞" if value > 0 else "-∞"
    magnitude = abs(value)
    if 1e-3 <= magnitude < 1e5:
        return f"{value:.4g}"
    return f"{value:.3e}"


# ----------------------------------------------------------------------
# Our limits for the claims the paper states without a number (the paper gives none).
#: Fig. 5b "smooth control input", over the whole run (the figure shows the whole run, the step
#: transients included): RMS stern rate [rad/s] (2.5 % of the 0.2 rad/s servo rate limit we assume in
#: the realistic condition; derived from that limit, not read from any figure).
SMOOTH_FIN_RATE_RMS_RAD_S = 0.005
#: ... largest stern rate over the whole run [rad/s] (10 % of that rate limit).
SMOOTH_MAX_FIN_RATE_RAD_S = 0.02
#: ... direction reversals of the stern angle over the whole run, three steps (one per step: an
#: overshoot may turn the fin back once; a chattering input reverses at every sample) [count].
SMOOTH_MAX_REVERSALS = 3
#: Fig. 9a "tracks the desired circular path": RMS cross-track after the transient [m]
#: (1 % of the 100 m radius, a tenth of the 10 m look-ahead distance).
CIRCLE_CROSS_TRACK_RMS_M = 1.0

_STEPS_DEPTH = Threshold("fig5_depth_steps", "settling_time_s", ("depth_steps", 200.0),
                         "the shortest step duration")
_STEPS_YAW = Threshold("fig7_yaw_steps", "settling_time_s", ("heading_steps", 200.0),
                       "the shortest step duration")
_BAND_DEPTH = ("settling_band_m", 0.1)
_BAND_YAW = ("settling_band_rad", 0.01)

_APPROACH = _APPROACH_NAME    # study.paper.paper_runs.DEPTH_APPROACH (our variant of Fig. 9)
_FIG9_DEPTH_SENTENCE = ("While in the case of ANFSMC control, it is seen that the AURV is taking more time to "
                        "reach the desired depth in tracking the desired circular path.")
_FIG9_FINS_SENTENCE = ("Figure 9b,c present the rudder and stern movement respectively. In both cases, the "
                       "proposed control algorithm performs better compared to ANFSMC.")

#: Every qualitative claim of Section 5 and of the conclusion (Section 6), and our variants' claims.
CLAIMS: tuple[Claim, ...] = (
    Claim("fig5d_error_to_zero", "5d",
          "The depth error settles to zero within each step of the depth schedule.",
          "Figure 5d indicates the error signal. Less amount of time is consumed for the error signal "
          "to reach zero.",
          (_STEPS_DEPTH,
           Threshold("fig5_depth_steps", "final_abs_error", _BAND_DEPTH, "the settling band"))),
    Claim("fig5b_smooth_input", "5b",
          "The stern-plane input of the depth steps is smooth over the whole run (Fig. 5b shows the whole "
          "run, the step transients included, so the whole run is what the claim is about): its RMS rate is "
          f"at most {SMOOTH_FIN_RATE_RMS_RAD_S:g} rad/s, its largest rate at most "
          f"{SMOOTH_MAX_FIN_RATE_RAD_S:g} rad/s, and it reverses direction at most {SMOOTH_MAX_REVERSALS} "
          "times (hysteresis 1e-3 rad) over the three steps (our limits, derived from the 0.2 rad/s servo "
          "rate limit of the realistic condition, not from any figure; the paper gives none).  The same "
          "metrics after the transient of every step stay in the scenario metrics but are no check: once a "
          "step is tracked the stern holds still for any controller that does not chatter, so they would "
          "pass whenever the depth settles (Fig. 5d) and the claim could not fail.",
          "Once the desired depth can track, it leads to the smooth control input signal as shown in "
          "Figure 5b.",
          (Threshold("fig5_depth_steps", "fin_rate_rms_rad_s", SMOOTH_FIN_RATE_RMS_RAD_S,
                     "our smoothness limit, whole run (2.5 % of a 0.2 rad/s servo rate limit)"),
           Threshold("fig5_depth_steps", "max_abs_fin_rate_rad_s", SMOOTH_MAX_FIN_RATE_RAD_S,
                     "our smoothness limit, whole run (10 % of a 0.2 rad/s servo rate limit)"),
           Threshold("fig5_depth_steps", "fin_reversals", SMOOTH_MAX_REVERSALS,
                     "our limit, whole run, one per step"))),
    Claim("fig5_robust_vertices", "5",
          "At every vertex of the ±10 % polytope (C_Zẇ, C_Mq̇) the depth steps still settle within each "
          "step, and the final depth error stays within the settling band.",
          "Figure 5. Control of depth for ±10% uncertainty.",
          (Threshold("fig5_depth_steps", "worst_vertex_settling_time_s", ("depth_steps", 200.0),
                     "the shortest step duration"),
           Threshold("fig5_depth_steps", "worst_vertex_final_abs_error", _BAND_DEPTH, "the settling band"))),
    Claim("fig6a_sine_tracking", "6a",
          "After the transient, the proposed controller tracks the sinusoidal depth better than ANFSMC.",
          "As seen in Figure 6a, the performance of the proposed control algorithm possesses better "
          "compared to the ANFSMC.",
          (Comparison("fig6_depth_sine", "iae_after_transient"),
           Comparison("fig6_depth_sine", "max_abs_error_after_transient"))),
    Claim("fig6b_sine_energy", "6b",
          "On the sine, the proposed controller uses more control energy than ANFSMC.",
          "Figure 6b indicates the amount of energy utilized in tracking the sine wave. It depicts that "
          "the energy consumption is more in the case of the proposed optimal state feedback controller.",
          (Comparison("fig6_depth_sine", "control_energy", "greater"),)),
    Claim("fig6_settling_time", "6",
          "On the sine, the proposed controller settles faster than ANFSMC, measured two ways: the end of the "
          "transient towards the periodic steady state (|error| within 1.05 times its last-period maximum, "
          "the phase lag counting as settled), and the time after which |error| stays within the absolute "
          "settling band (the phase lag counting as error; a controller whose lag exceeds the band never "
          "settles, and two such controllers tie).",
          "However, the settling time is less for the case of the proposed optimal state feedback control "
          "when compared with the ANFSMC design.",
          (Comparison("fig6_depth_sine", "periodic_settling_time_s"),
           Comparison("fig6_depth_sine", "settling_time_s"))),
    Claim("fig6c_pitch_rate", "6c",
          "On the sine, the proposed controller needs a smaller pitch rate than ANFSMC over the whole run "
          "(RMS and largest |q|): Fig. 6c shows the whole run, so the whole run is what the claim is about.  "
          "Shown beside it as a separate check: the RMS pitch rate after the transient.",
          "Figure 6c indicates an improved pitch rate by the proposed optimal state feedback control when "
          "compared with the ANFSMC control.",
          (Comparison("fig6_depth_sine", "pitch_rate_rms"),
           Comparison("fig6_depth_sine", "max_abs_pitch_rate_rad_s"),
           Comparison("fig6_depth_sine", "pitch_rate_rms_after_transient"))),
    Claim("fig7d_error_to_zero", "7d",
          "The yaw error settles to zero within each step of the heading schedule.",
          "Figure 7d indicates the error signal for an uncertainty of 10%. Less amount of time is "
          "consumed for the error signal to achieve zero value.",
          (_STEPS_YAW,
           Threshold("fig7_yaw_steps", "final_abs_error", _BAND_YAW, "the settling band"))),
    Claim("fig7_robust_vertices", "7",
          "At every vertex of the ±10 % polytope (C_Yv̇, C_Nṙ) the heading steps still settle within each "
          "step, and the final heading error stays within the settling band.",
          "Figure 7. Control of yaw for ±10% uncertainty.",
          (Threshold("fig7_yaw_steps", "worst_vertex_settling_time_s", ("heading_steps", 200.0),
                     "the shortest step duration"),
           Threshold("fig7_yaw_steps", "worst_vertex_final_abs_error", _BAND_YAW, "the settling band"))),
    Claim("fig8a_spline_tracking", "8a",
          "After the transient, the proposed controller follows the spline path better than ANFSMC.",
          "It is observed from the figure that the tracking desired value using the proposed algorithm is "
          "better compared to ANFSMC.",
          (Comparison("fig8_spline", "cross_track_rms_after_transient_m"),
           Comparison("fig8_spline", "iae_after_transient"))),
    Claim("fig8b_spline_energy", "8b",
          "On the spline, the proposed controller uses less control energy than ANFSMC.",
          "From the figure, it is seen that less amount of energy is consumed by the proposed control to "
          "track the desired path as compared to ANFSMC.",
          (Comparison("fig8_spline", "control_energy"),)),
    Claim("fig8c_x_error", "8c",
          "On the spline, the steady-state x-axis (along-track) path error is smaller for the proposed "
          "controller than for ANFSMC.",
          "Furthermore, the steady state errors in the x and y axes are more in the case of ANFSMC as "
          "shown in Figure 8c,d respectively.",
          (Comparison("fig8_spline", "final_along_track_error_m"),)),
    Claim("fig8d_y_error", "8d",
          "On the spline, the steady-state y-axis (cross-track) path error is smaller for the proposed "
          "controller than for ANFSMC.",
          "Furthermore, the steady state errors in the x and y axes are more in the case of ANFSMC as "
          "shown in Figure 8c,d respectively.",
          (Comparison("fig8_spline", "final_cross_track_error_m"),)),
    Claim("fig9a_follows_circle", "9a",
          "The proposed controller follows the 3D circle and reaches the desired depth: after the "
          f"transient its RMS cross-track error is at most {CIRCLE_CROSS_TRACK_RMS_M:g} m (our limit), and "
          "its final depth error is within the depth band.",
          "Referring to Figure 9a, it is observed that the proposed optimal state feedback control tracks "
          "the desired circular path by achieving the desired depth.",
          (Threshold("fig9_circle_3d", "cross_track_rms_after_transient_m", CIRCLE_CROSS_TRACK_RMS_M,
                     "our limit (1 % of the radius, a tenth of the look-ahead distance)"),
           Threshold("fig9_circle_3d", "final_depth_error_m", ("depth_settling_band_m", 0.1),
                     "the depth band"))),
    Claim("fig9a_depth", "9a",
          "On the 3D circle, ANFSMC takes longer than the proposed controller to reach the desired depth "
          "(to enter the depth band for good) and accumulates more depth error.",
          _FIG9_DEPTH_SENTENCE,
          (Comparison("fig9_circle_3d", "depth_settling_time_s"),
           Comparison("fig9_circle_3d", "depth_iae")),
          untestable="the paper's Fig. 9 starts at the desired depth ([0, 0, 10], z_D = 10 m), so the time to "
                     "reach it is 0 s for every controller; see the variant started 2 m above (ours)"),
    Claim("fig9a_depth_approach", "9a (ours)",
          "Our variant of Fig. 9 started 2 m above the circle's depth: ANFSMC takes longer than the proposed "
          "controller to reach the desired depth (to enter the depth band for good) and accumulates more "
          "depth error.",
          _FIG9_DEPTH_SENTENCE,
          (Comparison(_APPROACH, "depth_settling_time_s"),
           Comparison(_APPROACH, "depth_iae")), ours=True),
    Claim("fig9a_path_deviation", "9a",
          "On the 3D circle, after the approach transient, ANFSMC deviates more from the path than the "
          "proposed controller.",
          "A deviation in tracking the desired 3D circular path can be observed in the case of ANFSMC "
          "control.",
          (Comparison("fig9_circle_3d", "cross_track_rms_after_transient_m"),)),
    Claim("fig9b_rudder", "9b",
          "On the 3D circle, the proposed controller's rudder activity is smaller than ANFSMC's.",
          _FIG9_FINS_SENTENCE,
          (Comparison("fig9_circle_3d", "rudder_energy"),)),
    Claim("fig9c_stern", "9c",
          "On the 3D circle, the proposed controller's stern-plane activity is smaller than ANFSMC's.",
          _FIG9_FINS_SENTENCE,
          (Comparison("fig9_circle_3d", "stern_energy"),),
          untestable="at the constant depth of Fig. 9 the stern plane holds its trim angle, so ∫δs² dt is the "
                     "trim held for the whole run, the same for every controller that holds the depth; see the "
                     "variant started 2 m above (ours)"),
    Claim("fig9c_stern_approach", "9c (ours)",
          "Our variant of Fig. 9 started 2 m above the circle's depth: the proposed controller's stern plane "
          "moves less than ANFSMC's (RMS stern rate over the run).",
          _FIG9_FINS_SENTENCE,
          (Comparison(_APPROACH, "stern_rate_rms_rad_s"),), ours=True),
    Claim("conclusion_effort", "6, 8, 9",
          "Across the compared missions, the proposed controller needs less control effort than ANFSMC.",
          "From the results, it is observed that the control effort generated by the control algorithm is "
          "minimal compared to the ANFSMC algorithm.",
          (Comparison("fig6_depth_sine", "control_energy"), Comparison("fig8_spline", "control_energy"),
           Comparison("fig9_circle_3d", "control_energy"))),
    Claim("conclusion_error", "6, 8, 9",
          "Across the compared missions, after the transient, the proposed controller's tracking error is "
          "smaller than ANFSMC's.",
          "Besides, the error is minimum in the case of the proposed control algorithm as compared to the "
          "ANFSMC algorithm.",
          (Comparison("fig6_depth_sine", "iae_after_transient"), Comparison("fig8_spline", "iae_after_transient"),
           Comparison("fig9_circle_3d", "iae_after_transient"))),
)


def _required_metrics(claims: Sequence[Claim]) -> dict[str, tuple[str, ...]]:
    required: dict[str, list[str]] = {}
    for claim in claims:
        for check in claim.checks:
            metrics = required.setdefault(check.scenario, [])
            if check.metric not in metrics:
                metrics.append(check.metric)
    return {scenario: tuple(metrics) for scenario, metrics in required.items()}


#: ``{scenario: metrics}`` the claims read (for the subject and ANFSMC).
REQUIRED_METRICS: dict[str, tuple[str, ...]] = _required_metrics(CLAIMS)


# ----------------------------------------------------------------------
#: Stands for a time that was never reached (a ``null`` metric) in ``measured``.
NEVER = "never reached"


#: Stands for a metric of a failed run in ``measured``.
FAILED = "run failed"


def _jsonable(value):
    if isinstance(value, _FailedRun):
        return FAILED          # the error message is in results.json scenarios and the figure
    return NEVER if isinstance(value, float) and math.isinf(value) else value


class _FailedRun:
    """Marks a metric of a run recorded as failed."""

    def __init__(self, error: str):
        self.error = error


def _metric(scenarios: Mapping, scenario: str, controller: str, metric: str):
    """The metric value, ``None`` if absent, a :class:`_FailedRun` if the run failed
    (a JSON ``null`` is ``math.inf``: a time never reached)."""
    entry = ((scenarios or {}).get(scenario) or {}).get(controller)
    if isinstance(entry, Mapping) and entry.get("failed"):
        return _FailedRun(str(entry.get("error", "")))
    if not isinstance(entry, Mapping) or metric not in entry:
        return None
    value = entry[metric]
    if value is None:
        return math.inf  # e.g. a settling time that was never reached
    return float(value)


def _outcome(check: Check, scenarios: Mapping, settings: Mapping | None, subject: str):
    """``(outcome, subject value, other value or limit)`` of one check (no text)."""
    mine = _metric(scenarios, check.scenario, subject, check.metric)
    if isinstance(check, Comparison):
        theirs = _metric(scenarios, check.scenario, check.other, check.metric)
        if mine is None or theirs is None:
            return "missing", mine, theirs
        if isinstance(mine, _FailedRun) or isinstance(theirs, _FailedRun):
            # A diverged mission loses every comparison (it reproduces nothing); two diverged runs tie.
            if isinstance(mine, _FailedRun) and isinstance(theirs, _FailedRun):
                return "tie", mine, theirs
            return ("fail" if isinstance(mine, _FailedRun) else "pass"), mine, theirs
        if math.isinf(mine) and math.isinf(theirs):
            return "tie", mine, theirs
        scale = max(abs(mine), abs(theirs))
        tolerance = max(abs_tolerance(check.scenario, check.metric), TIE_TOLERANCE * scale)
        if not math.isinf(scale) and abs(mine - theirs) <= tolerance:
            return "tie", mine, theirs
        return ("pass" if (mine < theirs) == (check.relation == "less") else "fail"), mine, theirs
    limit = check.resolve_limit(settings)
    if mine is None:
        return "missing", mine, limit
    if isinstance(mine, _FailedRun):
        return "fail", mine, limit          # a diverged mission meets no threshold
    return ("pass" if mine <= limit else "fail"), mine, limit


def check_outcome(check: Check, scenarios: Mapping, settings: Mapping | None = None,
                  subject: str = "proposed") -> dict:
    """Evaluate one check on ``scenarios`` = ``{scenario: {controller: metrics}}`` (one condition).

    Returns
    -------
    dict
        ``{"check": description, "values": {label: value},
        "outcome": "pass" | "fail" | "tie" | "missing" | "run failed"}``.
    """
    outcome, mine, other = _outcome(check, scenarios, settings, subject)
    label = f"{_short(check.scenario)} {check.metric}"
    if isinstance(check, Comparison):
        values = {f"{label} {subject}": mine, f"{label} {check.other}": other}
        return {"check": check.describe(subject), "values": values, "outcome": outcome}
    values = {f"{label} {subject}": mine, f"{label} limit": other}
    return {"check": check.describe(subject, settings), "values": values, "outcome": outcome}


def verdict(outcomes: Sequence[str]) -> str:
    """Verdict of a claim from its check outcomes (see the module docstring)."""
    outcomes = list(outcomes)
    if not outcomes:
        raise ValueError("a claim needs at least one check")
    unknown = set(outcomes) - {"pass", "fail", "tie", "missing", FAILED}
    if unknown:
        raise ValueError(f"unknown check outcome(s) {sorted(unknown)}")
    if "missing" in outcomes or FAILED in outcomes:
        return "not evaluated"
    passes, fails = "pass" in outcomes, "fail" in outcomes
    if passes and fails:
        return "mixed"
    if fails:
        return "not reproduced"
    if all(o == "pass" for o in outcomes):
        return "reproduced"
    return "not distinguished"          # ties, and passes if any: nothing fails, not everything passes


def evaluate_claim(claim: Claim, scenarios: Mapping, settings: Mapping | None = None,
                   subjects: Sequence[str] = SUBJECTS) -> dict:
    """One claim evaluated for each subject on ``scenarios`` (one condition); the first subject gives ``verdict``.

    Returns
    -------
    dict
        ``{"id", "figure", "statement", "paper", "metric", "measured", "verdict",
        "verdicts": {subject: verdict}, "checks": [check_outcome dicts of the first subject]}``.
        ``measured`` maps ``"<figure> <metric> <controller>"`` to the value:
        a float, :data:`NEVER` for a time never reached (JSON ``null`` in the
        metrics), :data:`FAILED` for a failed run, or ``None`` if the metric is absent.
    """
    if not subjects:
        raise ValueError("at least one subject controller is needed")
    per_subject = {s: [check_outcome(c, scenarios, settings, s) for c in claim.checks] for s in subjects}
    measured: dict[str, Any] = {}
    for s in subjects:
        for outcome in per_subject[s]:
            outcome["values"] = {k: _jsonable(v) for k, v in outcome["values"].items()}
            measured.update(outcome["values"])
    primary = per_subject[subjects[0]]
    verdicts = {s: _claim_verdict(claim, [o["outcome"] for o in per_subject[s]]) for s in subjects}
    return {
        "id": claim.id,
        "figure": claim.figure,
        "statement": claim.statement,
        "paper": claim.paper,
        "metric": "; ".join(o["check"] for o in primary),
        "measured": measured,
        "verdict": verdicts[subjects[0]],
        "verdicts": verdicts,
        "checks": primary,
        "untestable": claim.untestable,
        "ours": claim.ours,
    }


def _claim_verdict(claim: Claim, outcomes: Sequence[str]) -> str:
    """:func:`verdict` of the outcomes, or :data:`NOT_TESTABLE` for a claim the set-up cannot test."""
    return NOT_TESTABLE if claim.untestable else verdict(outcomes)


def evaluate_claims_on(scenarios: Mapping, settings: Mapping | None = None, claims: Sequence[Claim] = CLAIMS,
                       subjects: Sequence[str] = SUBJECTS) -> list[dict]:
    """Every claim on a plain ``{scenario: {controller: {metric: value}}}`` mapping (pure, no I/O).

    ``settings`` is ``{scenario: scenario settings}`` (``results["scenario_settings"]``);
    thresholds use their defaults where it is ``None`` or lacks a key.
    """
    return [evaluate_claim(claim, scenarios, settings, subjects) for claim in claims]


def claim_verdicts(scenarios: Mapping, settings: Mapping | None = None, claims: Sequence[Claim] = CLAIMS,
                   subject: str = "proposed") -> dict[str, str]:
    """``{claim id: verdict}`` of one subject, without descriptions (for sensitivity grids)."""
    return {claim.id: _claim_verdict(claim, [_outcome(c, scenarios, settings, subject)[0] for c in claim.checks])
            for claim in claims}


def evaluate_claims(results: Mapping, condition: str = "paper", claims: Sequence[Claim] = CLAIMS,
                    subjects: Sequence[str] = SUBJECTS) -> list[dict]:
    """Evaluate every claim on one condition of ``results`` (the parsed ``results.json``).

    Parameters
    ----------
    results : mapping
        Reads ``results["scenarios"][condition][scenario][controller][metric]``
        and ``results["scenario_settings"][scenario]`` (thresholds) when present.
    condition : str
        ``"paper"`` (ideal fins) or ``"realistic"`` (servo).
    claims : sequence of Claim
        Default :data:`CLAIMS`.
    subjects : sequence of str
        Controllers standing for the paper's method; the first gives ``verdict``.

    Returns
    -------
    list of dict
        One :func:`evaluate_claim` dict per claim, in order; JSON-ready.

    Examples
    --------
    >>> results = {"scenarios": {"paper": {"fig8_spline": {"proposed": {"control_energy": 1.0},
    ...                                                    "anfsmc": {"control_energy": 2.0}}}}}
    >>> claim = next(c for c in CLAIMS if c.id == "fig8b_spline_energy")
    >>> evaluate_claims(results, "paper", [claim], subjects=("proposed",))[0]["verdict"]
    'reproduced'
    """
    scenarios = (results.get("scenarios") or {}).get(condition) or {}
    return evaluate_claims_on(scenarios, results.get("scenario_settings"), claims, subjects)
