"""Verdict logic of study.paper.claims on crafted metrics and on metrics of synthetic runs."""

from __future__ import annotations

import copy
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from aurv_drake.loops.mission_metrics import scenario_metrics
from aurv_drake.loops.scenarios import default_scenarios
from aurv_drake.loops.scenario_files import scenario_to_dict
from study.paper.claims import (
    CLAIMS,
    CIRCLE_CROSS_TRACK_RMS_M,
    FAILED,
    NEVER,
    REQUIRED_METRICS,
    SMOOTH_FIN_RATE_RMS_RAD_S,
    SMOOTH_MAX_FIN_RATE_RAD_S,
    SMOOTH_MAX_REVERSALS,
    TIE_TOLERANCE,
    Comparison,
    Threshold,
    abs_tolerance,
    check_outcome,
    claim_verdicts,
    evaluate_claims,
    evaluate_claims_on,
    metric_label,
    verdict,
)

SUBJECTS = ("proposed", "paper_gain", "proposed_corrected")


def _scenarios(proposed: float, anfsmc: float, paper_gain: float | None = None) -> dict:
    """Every required metric with the same value per controller (one condition)."""
    scenarios = {}
    for scenario, metrics in REQUIRED_METRICS.items():
        scenarios[scenario] = {
            "proposed": {m: proposed for m in metrics},
            "anfsmc": {m: anfsmc for m in metrics},
            "paper_gain": {m: proposed if paper_gain is None else paper_gain for m in metrics},
            "proposed_corrected": {m: proposed for m in metrics},
        }
    return scenarios


def _results(proposed: float, anfsmc: float, paper_gain: float | None = None, condition: str = "paper") -> dict:
    return {"scenarios": {condition: _scenarios(proposed, anfsmc, paper_gain)}}


def _by_id(evaluated):
    return {c["id"]: c for c in evaluated}


def _claim(claim_id):
    return next(c for c in CLAIMS if c.id == claim_id)


def _pair(scenario: str, metric: str, proposed, anfsmc) -> dict:
    return {scenario: {"proposed": {metric: proposed}, "anfsmc": {metric: anfsmc}}}


# ---------------------------------------------------------------- verdict logic
def test_verdict_table():
    assert verdict(["pass"]) == "reproduced"
    assert verdict(["pass", "pass"]) == "reproduced"
    assert verdict(["fail"]) == "not reproduced"
    assert verdict(["fail", "fail"]) == "not reproduced"
    assert verdict(["pass", "fail"]) == "mixed"
    assert verdict(["pass", "fail", "tie"]) == "mixed"
    assert verdict(["tie"]) == "not distinguished"
    assert verdict(["tie", "tie"]) == "not distinguished"
    assert verdict(["pass", "tie"]) == "not distinguished"
    assert verdict(["fail", "tie"]) == "not reproduced"
    assert verdict(["pass", "missing"]) == "not evaluated"
    with pytest.raises(ValueError):
        verdict([])
    with pytest.raises(ValueError):
        verdict(["maybe"])


def test_comparison_direction_and_relative_tie():
    less = Comparison("fig8_spline", "control_energy", "less")
    greater = Comparison("fig6_depth_sine", "control_energy", "greater")
    scenarios = {"fig8_spline": {"proposed": {"control_energy": 1.0}, "anfsmc": {"control_energy": 2.0}},
                 "fig6_depth_sine": {"proposed": {"control_energy": 1.0}, "anfsmc": {"control_energy": 2.0}}}
    assert check_outcome(less, scenarios)["outcome"] == "pass"
    assert check_outcome(greater, scenarios)["outcome"] == "fail"
    scenarios["fig8_spline"]["anfsmc"]["control_energy"] = 1.0 - TIE_TOLERANCE / 2
    assert check_outcome(less, scenarios)["outcome"] == "tie"
    scenarios["fig8_spline"]["anfsmc"]["control_energy"] = 1.0 - 2 * TIE_TOLERANCE
    assert check_outcome(less, scenarios)["outcome"] == "fail"
    with pytest.raises(ValueError):
        Comparison("fig8_spline", "iae", "about")


def test_absolute_tolerances_per_quantity():
    assert abs_tolerance("fig8_spline", "final_along_track_error_m") == 0.005          # 5 mm
    assert abs_tolerance("fig7_yaw_steps", "max_abs_error_after_transient") == 1e-3    # 1 mrad
    assert abs_tolerance("fig5_depth_steps", "max_abs_error_after_transient") == 0.005
    assert abs_tolerance("fig6_depth_sine", "settling_time_s") == 1.0                  # 1 s
    assert abs_tolerance("fig6_depth_sine", "iae_after_transient") == pytest.approx(0.5)   # 5 mm x 100 s
    assert abs_tolerance("fig7_yaw_steps", "iae") == pytest.approx(0.1)                    # 1 mrad x 100 s
    assert abs_tolerance("fig6_depth_sine", "ise") == pytest.approx(2.5e-3)
    assert abs_tolerance("fig9_circle_3d", "depth_iae") == pytest.approx(0.5)
    assert abs_tolerance("fig5_depth_steps", "fin_reversals_after_transient") == 0.0


def test_fig8c_tiny_along_track_errors_are_a_tie():
    """Both final along-track errors are about 2e-4 m: far below 5 mm, a tie (relative-only: a fail)."""
    check = _claim("fig8c_x_error").checks[0]
    scenarios = _pair("fig8_spline", "final_along_track_error_m", 1.889e-4, 1.517e-4)
    outcome = check_outcome(check, scenarios)
    assert outcome["outcome"] == "tie"
    assert "max(0.005 m, 1%)" in outcome["check"]
    assert abs(1.889e-4 - 1.517e-4) > TIE_TOLERANCE * 1.889e-4          # the relative rule alone would not tie
    # A difference above 5 mm is still decided.
    assert check_outcome(check, _pair("fig8_spline", "final_along_track_error_m", 0.02, 0.08))["outcome"] == "pass"
    assert check_outcome(check, _pair("fig8_spline", "final_along_track_error_m", 0.0121, 0.0070))["outcome"] \
        == "fail"
    assert check_outcome(check, _pair("fig8_spline", "final_along_track_error_m", 0.0120, 0.0071))["outcome"] \
        == "tie"
    # Settling times tie within 1 s; heading errors within 1 mrad.
    settle = Comparison("fig6_depth_sine", "settling_time_s")
    assert check_outcome(settle, _pair("fig6_depth_sine", "settling_time_s", 20.0, 20.9))["outcome"] == "tie"
    assert check_outcome(settle, _pair("fig6_depth_sine", "settling_time_s", 20.0, 21.5))["outcome"] == "pass"
    yaw = Comparison("fig7_yaw_steps", "max_abs_error_after_transient")
    assert check_outcome(yaw, _pair("fig7_yaw_steps", "max_abs_error_after_transient", 2e-4, 9e-4))["outcome"] \
        == "tie"
    assert check_outcome(yaw, _pair("fig7_yaw_steps", "max_abs_error_after_transient", 2e-4, 2e-3))["outcome"] \
        == "pass"


def test_never_settled_counts_as_infinite():
    check = Comparison("fig6_depth_sine", "settling_time_s")
    scenarios = _pair("fig6_depth_sine", "settling_time_s", 50.0, None)
    assert check_outcome(check, scenarios)["outcome"] == "pass"
    scenarios["fig6_depth_sine"]["proposed"]["settling_time_s"] = None
    assert check_outcome(check, scenarios)["outcome"] == "tie"
    threshold = Threshold("fig5_depth_steps", "settling_time_s", 200.0)
    never = {"fig5_depth_steps": {"proposed": {"settling_time_s": None}}}
    assert check_outcome(threshold, never)["outcome"] == "fail"


def test_threshold_reads_scenario_settings():
    threshold = Threshold("fig5_depth_steps", "final_abs_error", ("settling_band_m", 0.1))
    scenarios = {"fig5_depth_steps": {"proposed": {"final_abs_error": 0.05}}}
    assert threshold.resolve_limit(None) == 0.1
    assert check_outcome(threshold, scenarios)["outcome"] == "pass"
    settings = {"fig5_depth_steps": {"settling_band_m": 0.01}}
    assert check_outcome(threshold, scenarios, settings)["outcome"] == "fail"
    assert check_outcome(threshold, scenarios, settings)["check"].endswith("= 0.01")
    steps = Threshold("fig5_depth_steps", "settling_time_s", ("depth_steps", 200.0))
    settings["fig5_depth_steps"]["depth_steps"] = [[0, 150, 4], [150, 400, 8]]
    assert steps.resolve_limit(settings) == 150.0
    # evaluate_claims reads results["scenario_settings"][scenario]
    results = {"scenarios": {"paper": scenarios}, "scenario_settings": settings}
    claim = _by_id(evaluate_claims(results, "paper", [_claim("fig5d_error_to_zero")], ("proposed",)))
    assert claim["fig5d_error_to_zero"]["measured"]["Fig. 5 final_abs_error limit"] == 0.01


# ---------------------------------------------------------------- whole ledger
def test_all_better_reproduces_every_less_claim():
    evaluated = _by_id(evaluate_claims(_results(proposed=1.0, anfsmc=3.0)))    # beyond the 1 s time tolerance
    assert set(evaluated) == {c.id for c in CLAIMS}
    # Sine energy is the one claim that expects the proposed controller to be *greater*.
    assert evaluated["fig6b_sine_energy"]["verdict"] == "not reproduced"
    for claim_id in ("fig6a_sine_tracking", "fig8a_spline_tracking", "fig8b_spline_energy", "fig8c_x_error",
                     "fig8d_y_error", "fig9a_depth_approach", "fig9a_path_deviation", "fig9b_rudder",
                     "fig9c_stern_approach",
                     "conclusion_effort", "conclusion_error", "fig6_settling_time", "fig6c_pitch_rate"):
        assert evaluated[claim_id]["verdict"] == "reproduced", claim_id
    # Thresholds: value 1.0 <= 200 s passes the settling times, 1.0 > 0.1 m band fails.
    assert evaluated["fig5d_error_to_zero"]["verdict"] == "mixed"
    assert evaluated["fig5_robust_vertices"]["verdict"] == "mixed"
    # The paper's Fig. 9 starts at the desired depth: those two claims are not testable as set up.
    assert evaluated["fig9a_depth"]["verdict"] == evaluated["fig9c_stern"]["verdict"] == "not testable as set up"
    # 1 rad/s fin rates are not smooth; 1 reversal is fine.
    assert [c["outcome"] for c in evaluated["fig5b_smooth_input"]["checks"]] == ["fail", "fail", "pass"]
    # 1 m cross-track RMS is at the limit (passes), 1 m depth error is outside the 0.1 m band.
    assert [c["outcome"] for c in evaluated["fig9a_follows_circle"]["checks"]] == ["pass", "fail"]


def test_all_worse_and_mixed():
    worse = _by_id(evaluate_claims(_results(proposed=2.0, anfsmc=1.0)))
    assert worse["fig8b_spline_energy"]["verdict"] == "not reproduced"
    assert worse["fig6b_sine_energy"]["verdict"] == "reproduced"
    mixed = _results(proposed=1.0, anfsmc=2.0)
    mixed["scenarios"]["paper"]["fig8_spline"]["proposed"]["control_energy"] = 3.0
    claim = _by_id(evaluate_claims(mixed))["conclusion_effort"]
    assert claim["verdict"] == "mixed"
    assert [c["outcome"] for c in claim["checks"]] == ["pass", "fail", "pass"]


def test_conditions_are_evaluated_separately():
    results = {"scenarios": {"paper": _scenarios(1.0, 2.0), "realistic": _scenarios(2.0, 1.0)}}
    paper = _by_id(evaluate_claims(results, condition="paper"))
    realistic = _by_id(evaluate_claims(results, condition="realistic"))
    assert paper["fig8b_spline_energy"]["verdict"] == "reproduced"
    assert realistic["fig8b_spline_energy"]["verdict"] == "not reproduced"
    assert {c["verdict"] for c in evaluate_claims(results, condition="other")
            if not c["untestable"]} == {"not evaluated"}


def test_pure_evaluation_and_fast_verdicts_agree():
    scenarios = _scenarios(1.0, 2.0, paper_gain=3.0)
    scenarios["fig8_spline"]["proposed"]["control_energy"] = 3.0
    settings = {name: scenario_to_dict(s) for name, s in default_scenarios().items()}
    full = evaluate_claims_on(scenarios, settings)
    for subject in SUBJECTS:
        assert claim_verdicts(scenarios, settings, subject=subject) == {c["id"]: c["verdicts"][subject] for c in full}
    assert evaluate_claims({"scenarios": {"paper": scenarios}, "scenario_settings": settings}) == full


def test_subjects_are_judged_separately():
    results = _results(proposed=1.0, anfsmc=2.0, paper_gain=3.0)
    claim = _by_id(evaluate_claims(results))["fig8b_spline_energy"]
    assert claim["verdict"] == "reproduced"
    assert claim["verdicts"] == {"proposed": "reproduced", "paper_gain": "not reproduced",
                                 "proposed_corrected": "reproduced"}
    assert claim["measured"]["Fig. 8 control_energy paper_gain"] == 3.0


def test_missing_metric_is_not_evaluated():
    results = _results(proposed=1.0, anfsmc=2.0)
    del results["scenarios"]["paper"]["fig9_circle_3d"]["anfsmc"]["rudder_energy"]
    claim = _by_id(evaluate_claims(results))["fig9b_rudder"]
    assert claim["verdict"] == "not evaluated"
    assert claim["measured"]["Fig. 9 rudder_energy anfsmc"] is None
    assert {c["verdict"] for c in evaluate_claims({}) if not c["untestable"]} == {"not evaluated"}


def test_a_failed_run_loses_and_is_named():
    """A diverged run reproduces nothing: it loses every comparison and fails every threshold."""
    results = _results(proposed=1.0, anfsmc=2.0)
    results["scenarios"]["paper"]["fig8_spline"]["anfsmc"] = {"failed": True, "error": "diverged at t = 12 s"}
    claims = _by_id(evaluate_claims(results))
    claim = claims["fig8b_spline_energy"]
    assert claim["verdict"] == "reproduced"                    # the subject completed, ANFSMC diverged
    assert claim["checks"][0]["outcome"] == "pass"
    assert claim["measured"]["Fig. 8 control_energy anfsmc"] == FAILED
    assert claims["fig6a_sine_tracking"]["verdict"] == "reproduced"
    # The subject diverges instead: every check on that run fails.
    results["scenarios"]["paper"]["fig8_spline"]["anfsmc"] = {"control_energy": 2.0}
    results["scenarios"]["paper"]["fig8_spline"]["proposed"] = {"failed": True, "error": "diverged at t = 20 s"}
    claims = _by_id(evaluate_claims(results))
    assert claims["fig8b_spline_energy"]["verdict"] == "not reproduced"
    assert claims["fig8b_spline_energy"]["measured"]["Fig. 8 control_energy proposed"] == FAILED
    # Both diverge: a tie, so the claim is at most not distinguished.
    results["scenarios"]["paper"]["fig8_spline"]["anfsmc"] = {"failed": True, "error": "diverged"}
    assert _by_id(evaluate_claims(results))["fig8b_spline_energy"]["checks"][0]["outcome"] == "tie"
    assert verdict(["pass", FAILED]) == "not evaluated"


def test_output_is_json_ready():
    results = _results(proposed=1.0, anfsmc=2.0)
    results["scenarios"]["paper"]["fig6_depth_sine"]["anfsmc"]["settling_time_s"] = None
    evaluated = evaluate_claims(copy.deepcopy(results))
    text = json.dumps(evaluated, allow_nan=False)     # no inf / NaN
    assert NEVER in text
    claim = _by_id(evaluated)["fig6_settling_time"]
    absolute = {k: v for k, v in claim["measured"].items() if k.startswith("Fig. 6 settling_time_s")}
    assert absolute == {"Fig. 6 settling_time_s proposed": 1.0, "Fig. 6 settling_time_s anfsmc": NEVER,
                        "Fig. 6 settling_time_s paper_gain": 1.0,
                        "Fig. 6 settling_time_s proposed_corrected": 1.0}
    assert claim["metric"].endswith("Fig. 6: settling time [s], proposed (our gain) < ANFSMC "
                                    "(tie if |Δ| ≤ max(1 s, 1%))")
    assert len({c["id"] for c in evaluated}) == len(evaluated)


def test_every_section5_figure_and_the_missed_claims_have_a_claim():
    figures = " ".join(c.figure for c in CLAIMS)
    for panel in ("5b", "5d", "6a", "6b", "6c", "7d", "8a", "8b", "8c", "8d", "9a", "9b", "9c"):
        assert panel in figures
    ids = {c.id for c in CLAIMS}
    assert {"fig5b_smooth_input", "fig9a_follows_circle", "fig5_robust_vertices", "fig7_robust_vertices"} <= ids
    for claim in CLAIMS:
        for check in claim.checks:
            assert "[" in metric_label(check.scenario, check.metric), check.metric   # every label has a unit


# ---------------------------------------------------------------- tracking, not the start
def _run(name: str, t: np.ndarray, **series) -> SimpleNamespace:
    return SimpleNamespace(scenario=default_scenarios()[name], time=t, series=series)


def test_sine_tracking_verdict_is_not_decided_by_the_start():
    """A starts 6 m off (at the surface) but tracks within 2 cm; B starts 1 m off and keeps a 0.3 m
    periodic error.  The whole-run largest error says A is worse; after the transient A is better."""
    t = np.arange(0.0, 600.5, 0.5)
    zeros = np.zeros_like(t)
    a = scenario_metrics(_run("fig6_depth_sine", t, depth_error=6.0 * np.exp(-t / 10.0)
                              + 0.02 * np.sin(2 * np.pi * t / 200.0), stern_angle=zeros, pitch_rate=zeros))
    b = scenario_metrics(_run("fig6_depth_sine", t, depth_error=1.0 * np.exp(-t / 10.0)
                              + 0.3 * np.sin(2 * np.pi * t / 200.0 - 0.5), stern_angle=zeros, pitch_rate=zeros))
    scenarios = {"fig6_depth_sine": {"proposed": a, "anfsmc": b}}
    claim = _claim("fig6a_sine_tracking")
    assert verdict([check_outcome(c, scenarios)["outcome"] for c in claim.checks]) == "reproduced"
    # The transient-dominated metric would have decided against A.
    old = Comparison("fig6_depth_sine", "max_abs_error")
    assert check_outcome(old, scenarios)["outcome"] == "fail"
    # And the sine's settling time counts the phase lag: A settles, B (0.3 m > 0.1 m band) never does.
    assert a["settling_time_s"] is not None and b["settling_time_s"] is None
    settling = _claim("fig6_settling_time")
    assert [c.metric for c in settling.checks] == ["periodic_settling_time_s", "settling_time_s"]
    assert check_outcome(settling.checks[1], scenarios)["outcome"] == "pass"
    # A's 6 m start makes its transient towards the periodic steady state the longer one: the two
    # measures of "settles faster" disagree, and the claim is mixed.
    assert a["periodic_settling_time_s"] > b["periodic_settling_time_s"] + 1.0
    assert check_outcome(settling.checks[0], scenarios)["outcome"] == "fail"
    assert evaluate_claims_on(scenarios, claims=[settling], subjects=("proposed",))[0]["verdict"] == "mixed"


def test_circle_deviation_verdict_is_not_decided_by_the_approach():
    """Both approach the circle from its centre (100 m); A then holds 0.4 m, B 1.3 m (as in the issue).
    The whole-run RMS ties (the approach dominates); after the transient ANFSMC (B) deviates more."""
    t = np.arange(0.0, 600.5, 0.5)
    approach = np.clip(100.0 - 2.0 * t, 0.0, None)

    def circle(offset):
        zeros, depth = np.zeros_like(t), np.full_like(t, 10.0)
        return _run("fig9_circle_3d", t, cross_track_error=np.maximum(approach, offset), along_track_error=zeros,
                    depth=depth, desired_depth=depth, stern_angle=zeros, rudder_angle=zeros)

    a, b = scenario_metrics(circle(0.4)), scenario_metrics(circle(1.3))
    scenarios = {"fig9_circle_3d": {"proposed": a, "anfsmc": b}}
    old = Comparison("fig9_circle_3d", "cross_track_rms_m")
    assert check_outcome(old, scenarios)["outcome"] == "tie"
    assert a["cross_track_rms_after_transient_m"] == pytest.approx(0.4)
    assert b["cross_track_rms_after_transient_m"] == pytest.approx(1.3)
    assert claim_verdicts(scenarios, claims=[_claim("fig9a_path_deviation")]) == {"fig9a_path_deviation": "reproduced"}
    # Swapped roles, the verdict flips: the check can fail.
    swapped = {"fig9_circle_3d": {"proposed": b, "anfsmc": a}}
    assert claim_verdicts(swapped, claims=[_claim("fig9a_path_deviation")]) == \
        {"fig9a_path_deviation": "not reproduced"}


def test_spline_and_conclusion_use_after_transient_errors():
    t = np.arange(0.0, 200.5, 0.5)
    zeros = np.zeros_like(t)

    def spline(start, offset):
        return scenario_metrics(_run("fig8_spline", t, cross_track_error=start * np.exp(-t / 8.0) + offset,
                                     along_track_error=zeros, rudder_angle=zeros))

    a, b = spline(12.0, 0.05), spline(2.0, 0.3)          # A: worse start, tighter tracking
    assert a["iae"] > b["iae"] and a["cross_track_rms_m"] > b["cross_track_rms_m"]
    scenarios = {"fig8_spline": {"proposed": a, "anfsmc": b}}
    assert claim_verdicts(scenarios, claims=[_claim("fig8a_spline_tracking")]) == \
        {"fig8a_spline_tracking": "reproduced"}
    outcomes = [check_outcome(c, scenarios)["outcome"] for c in _claim("conclusion_error").checks]
    assert outcomes == ["missing", "pass", "missing"]    # Fig. 8 decided on the after-transient IAE


# ---------------------------------------------------------------- the claims the ledger missed
def _verdict_of(claim_id: str, proposed: dict, scenario: str, settings=None) -> str:
    return claim_verdicts({scenario: {"proposed": proposed}}, settings, [_claim(claim_id)])[claim_id]


def test_fig5b_smooth_input_passes_and_fails():
    # The claim reads the whole run (Fig. 5b shows it), not only after the transients.
    smooth = {"fin_rate_rms_rad_s": 0.001, "max_abs_fin_rate_rad_s": 0.005, "fin_reversals": 2}
    assert _verdict_of("fig5b_smooth_input", smooth, "fig5_depth_steps") == "reproduced"
    chattering = {"fin_rate_rms_rad_s": 0.05, "max_abs_fin_rate_rad_s": 0.2, "fin_reversals": 400}
    assert _verdict_of("fig5b_smooth_input", chattering, "fig5_depth_steps") == "not reproduced"
    wobbly = dict(smooth, fin_reversals=SMOOTH_MAX_REVERSALS + 1)
    assert _verdict_of("fig5b_smooth_input", wobbly, "fig5_depth_steps") == "mixed"
    description = " ".join(c["check"] for c in
                           check_outcome_all(_claim("fig5b_smooth_input"), {"fig5_depth_steps": {"proposed": smooth}}))
    for limit in (SMOOTH_FIN_RATE_RMS_RAD_S, SMOOTH_MAX_FIN_RATE_RAD_S, SMOOTH_MAX_REVERSALS):
        assert f"= {limit:g}" in description


def check_outcome_all(claim, scenarios):
    return [check_outcome(c, scenarios) for c in claim.checks]


def test_fig5b_on_synthetic_runs():
    """The metric behind the claim: a stern angle that moves slowly to a new trim at every step passes;
    one that chatters fails (the claim reads the whole run, so the fin must not jump at the steps)."""
    t = np.arange(0.0, 600.5, 0.5)
    error = np.zeros_like(t)
    trims = np.select([t < 200.0, t < 400.0], [0.05, 0.07], 0.06)         # up, up, down: one reversal
    previous = np.select([t < 200.0, t < 400.0], [0.05, 0.05], 0.07)
    hold = previous + (trims - previous) * (1.0 - np.exp(-(t % 200.0) / 10.0))
    chatter = hold + 0.004 * (-1.0) ** np.arange(t.size)
    good = scenario_metrics(_run("fig5_depth_steps", t, depth_error=error, stern_angle=hold, pitch_rate=error))
    bad = scenario_metrics(_run("fig5_depth_steps", t, depth_error=error, stern_angle=chatter, pitch_rate=error))
    assert _verdict_of("fig5b_smooth_input", good, "fig5_depth_steps") == "reproduced"
    assert _verdict_of("fig5b_smooth_input", bad, "fig5_depth_steps") == "not reproduced"


def test_fig9a_follows_circle_passes_and_fails():
    settings = {"fig9_circle_3d": {"depth_settling_band_m": 0.1}}
    ok = {"cross_track_rms_after_transient_m": 0.4, "final_depth_error_m": 0.045}
    assert _verdict_of("fig9a_follows_circle", ok, "fig9_circle_3d", settings) == "reproduced"
    off = {"cross_track_rms_after_transient_m": CIRCLE_CROSS_TRACK_RMS_M * 1.3, "final_depth_error_m": 0.045}
    assert _verdict_of("fig9a_follows_circle", off, "fig9_circle_3d", settings) == "mixed"
    lost = {"cross_track_rms_after_transient_m": 5.0, "final_depth_error_m": 0.5}
    assert _verdict_of("fig9a_follows_circle", lost, "fig9_circle_3d", settings) == "not reproduced"
    # The band comes from the scenario settings.
    tight = {"fig9_circle_3d": {"depth_settling_band_m": 0.01}}
    assert _verdict_of("fig9a_follows_circle", ok, "fig9_circle_3d", tight) == "mixed"


@pytest.mark.parametrize("claim_id, scenario, band_key, band, steps_key", [
    ("fig5_robust_vertices", "fig5_depth_steps", "settling_band_m", 0.1, "depth_steps"),
    ("fig7_robust_vertices", "fig7_yaw_steps", "settling_band_rad", 0.02, "heading_steps"),
])
def test_robustness_at_the_vertices_passes_and_fails(claim_id, scenario, band_key, band, steps_key):
    settings = {scenario: scenario_to_dict(default_scenarios()[scenario])}
    assert settings[scenario][band_key] == band
    ok = {"worst_vertex_settling_time_s": 35.0, "worst_vertex_final_abs_error": 0.5 * band}
    assert _verdict_of(claim_id, ok, scenario, settings) == "reproduced"
    never = {"worst_vertex_settling_time_s": None, "worst_vertex_final_abs_error": 0.5 * band}
    assert _verdict_of(claim_id, never, scenario, settings) == "mixed"
    bad = {"worst_vertex_settling_time_s": 250.0, "worst_vertex_final_abs_error": 2.0 * band}
    assert _verdict_of(claim_id, bad, scenario, settings) == "not reproduced"
    # The step limit is the schedule's shortest step.
    short = copy.deepcopy(settings)
    short[scenario][steps_key] = [[0, 30, 1.0], [30, 600, 2.0]]
    assert _verdict_of(claim_id, ok, scenario, short) == "mixed"
    assert {"worst_vertex_settling_time_s", "worst_vertex_final_abs_error"} <= set(REQUIRED_METRICS[scenario])


def test_fig9a_depth_uses_the_time_to_reach_the_band():
    t = np.arange(0.0, 600.5, 0.5)
    zeros = np.zeros_like(t)

    def circle(excursion_s):
        depth = 10.0 + np.where(t < excursion_s, 0.5, 0.01)
        return scenario_metrics(_run("fig9_circle_3d", t, cross_track_error=zeros, along_track_error=zeros,
                                     depth=depth, desired_depth=np.full_like(t, 10.0), stern_angle=zeros,
                                     rudder_angle=zeros))

    fast, slow = circle(20.0), circle(80.0)
    assert (fast["depth_settling_time_s"], slow["depth_settling_time_s"]) == (20.0, 80.0)
    # On our variant (started 2 m above) the comparison decides; on the paper's set-up it cannot.
    claim = [_claim("fig9a_depth_approach")]
    variant = claim[0].checks[0].scenario
    assert claim_verdicts({variant: {"proposed": fast, "anfsmc": slow}}, claims=claim) == {
        "fig9a_depth_approach": "reproduced"}
    assert claim_verdicts({variant: {"proposed": slow, "anfsmc": fast}}, claims=claim) == {
        "fig9a_depth_approach": "not reproduced"}
    scenarios = {"fig9_circle_3d": {"proposed": fast, "anfsmc": slow}}
    assert claim_verdicts(scenarios, claims=[_claim("fig9a_depth")]) == {"fig9a_depth": "not testable as set up"}
    assert not math.isnan(fast["depth_iae"])


def test_untestable_premise_holds():
    """fig9a_depth and fig9c_stern are not testable as set up because Fig. 9 starts at the desired depth."""
    from aurv_drake.loops.scenarios import CircleScenario
    from study.paper.paper_runs import DEPTH_APPROACH, our_variants

    circle = CircleScenario()
    assert circle.start_xyz_m[2] == circle.depth_m
    assert _claim("fig9a_depth").untestable and _claim("fig9c_stern").untestable
    variant = our_variants()[DEPTH_APPROACH]
    assert variant.depth_m - variant.start_xyz_m[2] == pytest.approx(2.0)
    for claim_id in ("fig9a_depth_approach", "fig9c_stern_approach"):
        claim = _claim(claim_id)
        assert claim.ours and not claim.untestable
        assert {check.scenario for check in claim.checks} == {DEPTH_APPROACH}
    # Measured and shown, but never a verdict other than "not testable as set up".
    better = _pair("fig9_circle_3d", "stern_energy", 1.0, 5.0)
    result = evaluate_claims({"scenarios": {"paper": better}}, "paper", [_claim("fig9c_stern")], subjects=("proposed",))
    assert result[0]["verdict"] == "not testable as set up"
    assert result[0]["checks"][0]["outcome"] == "pass"
