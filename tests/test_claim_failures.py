"""Every check of every claim can fail: a failing case for each, on crafted metrics and on synthetic runs.

A claim whose checks cannot fail reproduces by construction.  For every claim
of :data:`study.paper.claims.CLAIMS` and every check of it, :data:`FAILING_CASES`
holds a minimal ``{scenario: {controller: {metric: value}}}`` case in which
the check fails; :func:`test_every_check_has_a_failing_case` makes a new claim
(or a new check) without one fail the suite.  The metrics computed from time
series are also failed through :func:`aurv_drake.loops.mission_metrics.scenario_metrics`
itself: a run that is worse in every respect (an error that never settles, a
chattering fin, a fast pitch rate) against one that tracks, and two targeted
series for the claims that read the whole run (Fig. 5b, Fig. 6c).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Optional

import numpy as np
import pytest

from aurv_drake.loops.mission_metrics import scenario_metrics
from aurv_drake.loops.scenario_files import scenario_to_dict
from study.paper.claims import (
    _METRIC_TEXT,
    CLAIMS,
    SMOOTH_FIN_RATE_RMS_RAD_S,
    SMOOTH_MAX_FIN_RATE_RAD_S,
    SMOOTH_MAX_REVERSALS,
    Comparison,
    abs_tolerance,
    check_outcome,
    claim_verdicts,
    evaluate_claims_on,
)
from study.paper.paper_runs import study_scenarios

SCENARIOS = study_scenarios()
#: Every scenario's settings as recorded in results.json (the thresholds read their limits from them).
SETTINGS = {key: scenario_to_dict(scenario) for key, scenario in SCENARIOS.items()}
#: Metrics not computed from one run's series (the worst over the polytope-vertex runs).
VERTEX_METRICS = {"worst_vertex_settling_time_s", "worst_vertex_final_abs_error"}


@dataclass(frozen=True)
class Case:
    """A failing case of one check: ``metric`` of ``scenario`` is ``subject`` for the subject
    (``"proposed"``) and ``other`` for the compared controller (comparisons only); ``None`` is a
    time never reached."""

    scenario: str
    metric: str
    subject: Optional[float]
    other: Optional[float] = None

    def scenarios(self, check) -> dict:
        runs = {"proposed": {self.metric: self.subject}}
        if isinstance(check, Comparison):
            runs[check.other] = {self.metric: self.other}
        return {self.scenario: runs}


_F5, _F6, _F7, _F8, _F9, _AP = ("fig5_depth_steps", "fig6_depth_sine", "fig7_yaw_steps", "fig8_spline",
                                "fig9_circle_3d", "ours_fig9_depth_approach")

#: (claim id, check index) -> a case in which that check fails.  Limits: the shortest step is 200 s,
#: the depth bands 0.1 m, the heading band 0.01 rad (the recorded scenario settings).
FAILING_CASES: dict[tuple[str, int], Case] = {
    ("fig5d_error_to_zero", 0): Case(_F5, "settling_time_s", 250.0),
    ("fig5d_error_to_zero", 1): Case(_F5, "final_abs_error", 0.15),
    ("fig5b_smooth_input", 0): Case(_F5, "fin_rate_rms_rad_s", 2.0 * SMOOTH_FIN_RATE_RMS_RAD_S),
    ("fig5b_smooth_input", 1): Case(_F5, "max_abs_fin_rate_rad_s", 2.0 * SMOOTH_MAX_FIN_RATE_RAD_S),
    ("fig5b_smooth_input", 2): Case(_F5, "fin_reversals", SMOOTH_MAX_REVERSALS + 1),
    ("fig5_robust_vertices", 0): Case(_F5, "worst_vertex_settling_time_s", None),    # a vertex never settles
    ("fig5_robust_vertices", 1): Case(_F5, "worst_vertex_final_abs_error", 0.3),
    ("fig6a_sine_tracking", 0): Case(_F6, "iae_after_transient", 60.0, 20.0),
    ("fig6a_sine_tracking", 1): Case(_F6, "max_abs_error_after_transient", 0.3, 0.1),
    ("fig6b_sine_energy", 0): Case(_F6, "control_energy", 1.0, 3.0),               # expected greater
    ("fig6_settling_time", 0): Case(_F6, "periodic_settling_time_s", 300.0, 150.0),
    ("fig6_settling_time", 1): Case(_F6, "settling_time_s", None, 150.0),
    ("fig6c_pitch_rate", 0): Case(_F6, "pitch_rate_rms", 0.02, 0.01),
    ("fig6c_pitch_rate", 1): Case(_F6, "max_abs_pitch_rate_rad_s", 0.25, 0.15),
    ("fig6c_pitch_rate", 2): Case(_F6, "pitch_rate_rms_after_transient", 0.002, 0.001),
    ("fig7d_error_to_zero", 0): Case(_F7, "settling_time_s", 250.0),
    ("fig7d_error_to_zero", 1): Case(_F7, "final_abs_error", 0.05),
    ("fig7_robust_vertices", 0): Case(_F7, "worst_vertex_settling_time_s", 250.0),
    ("fig7_robust_vertices", 1): Case(_F7, "worst_vertex_final_abs_error", 0.05),
    ("fig8a_spline_tracking", 0): Case(_F8, "cross_track_rms_after_transient_m", 1.0, 0.3),
    ("fig8a_spline_tracking", 1): Case(_F8, "iae_after_transient", 300.0, 100.0),
    ("fig8b_spline_energy", 0): Case(_F8, "control_energy", 3.0, 1.0),
    ("fig8c_x_error", 0): Case(_F8, "final_along_track_error_m", 0.5, 0.05),
    ("fig8d_y_error", 0): Case(_F8, "final_cross_track_error_m", 0.5, 0.05),
    ("fig9a_follows_circle", 0): Case(_F9, "cross_track_rms_after_transient_m", 2.0),
    ("fig9a_follows_circle", 1): Case(_F9, "final_depth_error_m", 0.3),
    ("fig9a_depth", 0): Case(_F9, "depth_settling_time_s", 120.0, 40.0),
    ("fig9a_depth", 1): Case(_F9, "depth_iae", 60.0, 20.0),
    ("fig9a_depth_approach", 0): Case(_AP, "depth_settling_time_s", None, 40.0),
    ("fig9a_depth_approach", 1): Case(_AP, "depth_iae", 60.0, 20.0),
    ("fig9a_path_deviation", 0): Case(_F9, "cross_track_rms_after_transient_m", 1.5, 0.5),
    ("fig9b_rudder", 0): Case(_F9, "rudder_energy", 3.0, 1.0),
    ("fig9c_stern", 0): Case(_F9, "stern_energy", 3.0, 1.0),
    ("fig9c_stern_approach", 0): Case(_AP, "stern_rate_rms_rad_s", 0.02, 0.005),
    ("conclusion_effort", 0): Case(_F6, "control_energy", 3.0, 1.0),
    ("conclusion_effort", 1): Case(_F8, "control_energy", 3.0, 1.0),
    ("conclusion_effort", 2): Case(_F9, "control_energy", 3.0, 1.0),
    ("conclusion_error", 0): Case(_F6, "iae_after_transient", 60.0, 20.0),
    ("conclusion_error", 1): Case(_F8, "iae_after_transient", 300.0, 100.0),
    ("conclusion_error", 2): Case(_F9, "iae_after_transient", 60.0, 20.0),
}

CHECKS = [(claim, index, check) for claim in CLAIMS for index, check in enumerate(claim.checks)]
CHECK_IDS = [f"{claim.id}[{index}]" for claim, index, _ in CHECKS]


def test_every_check_has_a_failing_case():
    """A claim or check added to CLAIMS without a failing case here fails this test (and a stale case too)."""
    keys = {(claim.id, index) for claim, index, _ in CHECKS}
    assert sorted(keys - set(FAILING_CASES)) == [], "checks without a failing case"
    assert sorted(set(FAILING_CASES) - keys) == [], "failing cases of checks that no longer exist"


@pytest.mark.parametrize("claim, index, check", CHECKS, ids=CHECK_IDS)
def test_the_failing_case_fails_its_check(claim, index, check):
    case = FAILING_CASES.get((claim.id, index))
    assert case is not None, f"no failing case for {claim.id} check {index}"
    assert (case.scenario, case.metric) == (check.scenario, check.metric), "the case names another check"
    scenarios = case.scenarios(check)
    outcome = check_outcome(check, scenarios, SETTINGS)
    assert outcome["outcome"] == "fail", outcome
    # The same outcome through the ledger's evaluation of the whole claim, for every subject.
    for subject in ("proposed", "paper_gain"):
        renamed = {s: {(subject if c == "proposed" else c): m for c, m in runs.items()}
                   for s, runs in scenarios.items()}
        evaluated = evaluate_claims_on(renamed, SETTINGS, [claim], subjects=(subject,))[0]
        assert evaluated["checks"][index]["outcome"] == "fail", (subject, evaluated["checks"][index])
    # Not a near miss: a comparison fails beyond its tie tolerance, a threshold beyond its limit.
    mine = math.inf if case.subject is None else case.subject
    if isinstance(check, Comparison):
        assert abs(mine - case.other) > abs_tolerance(check.scenario, check.metric)
    else:
        assert mine > check.resolve_limit(SETTINGS)


@pytest.mark.parametrize("claim, index, check", CHECKS, ids=CHECK_IDS)
def test_a_failed_subject_run_fails_every_check(claim, index, check):
    runs = {"proposed": {"failed": True, "error": "diverged"}}
    if isinstance(check, Comparison):
        runs[check.other] = {check.metric: 1.0}
    assert check_outcome(check, {check.scenario: runs}, SETTINGS)["outcome"] == "fail"


def test_every_metric_of_the_claims_and_of_the_runs_has_a_text():
    """Readable name, unit and absolute tie tolerance of every metric the claims read or the runs record."""
    metrics = {check.metric for _, _, check in CHECKS}
    for key, scenario in SCENARIOS.items():
        metrics |= set(scenario_metrics(_run(scenario, bad=False)))
    for metric in sorted(metrics):
        assert metric in _METRIC_TEXT, metric
        name, unit, tolerance = _METRIC_TEXT[metric]
        assert name and unit, metric
    # The new whole-run metrics tie as their after-transient counterparts do.
    for whole, after in (("fin_rate_rms_rad_s", "fin_rate_rms_after_transient_rad_s"),
                         ("max_abs_fin_rate_rad_s", "max_abs_fin_rate_after_transient_rad_s"),
                         ("fin_reversals", "fin_reversals_after_transient"),
                         ("max_abs_pitch_rate_rad_s", "pitch_rate_rms_after_transient")):
        assert abs_tolerance(_F5, whole) == abs_tolerance(_F5, after)
    assert abs_tolerance(_F6, "max_abs_pitch_rate_rad_s") == 1e-4          # rad/s
    assert abs_tolerance(_F5, "fin_reversals") == 0.0                      # counts tie only when equal


# ---------------------------------------------------------------- through the metric functions
def _grid(scenario) -> np.ndarray:
    return np.arange(0.0, scenario.duration_s + 0.25, 0.5)


def _since_step(t: np.ndarray, scenario) -> np.ndarray:
    """Time since the last step start [s] (since t = 0 for a scenario without steps)."""
    steps = getattr(scenario, "depth_steps", None) or getattr(scenario, "heading_steps", None)
    if not steps:
        return t
    starts = np.array([float(step[0]) for step in steps])
    return t - starts[np.searchsorted(starts, t, side="right") - 1]


def _run(scenario, bad: bool) -> SimpleNamespace:
    """A synthetic run of ``scenario`` (t: time since the last step for the step schedules): tracking
    (``bad=False``: the error decays within about 30 s of every step to a 0.01 (m or rad) ripple of
    the sine's 200 s period, the fins and the pitch rate move slowly) or worse in every respect
    (``bad=True``: an error of 0.5 + 2 exp(-t/100) that never enters the settling bands and takes
    about 430 s to reach its periodic steady state, fins chattering ±0.05 rad at every sample, a
    pitch rate chattering ±0.2 rad/s)."""
    t = _grid(scenario)
    local = _since_step(t, scenario)
    alternate = (-1.0) ** np.arange(t.size)
    if bad:
        error = 0.5 + 2.0 * np.exp(-local / 100.0)     # never within a 0.1 m / 0.01 rad band
        fin = 0.1 + 0.05 * alternate
        pitch_rate = 0.2 * alternate
    else:
        error = 2.0 * np.exp(-local / 4.0) + 0.01 * np.sin(2 * np.pi * t / 200.0)
        fin = 0.02 + 0.0 * t
        pitch_rate = 0.01 * np.exp(-local / 4.0)
    name = scenario.name
    if name in ("fig5_depth_steps", "fig6_depth_sine"):
        series = {"depth_error": error, "stern_angle": fin, "pitch_rate": pitch_rate}
    elif name == "fig7_yaw_steps":
        series = {"heading_error": 0.1 * error, "rudder_angle": fin}     # 0.05 rad > the 0.01 rad band
    elif name == "fig8_spline":
        series = {"cross_track_error": error, "along_track_error": error, "rudder_angle": fin}
    elif name == "fig9_circle_3d":
        desired = np.full_like(t, 10.0)
        series = {"cross_track_error": 10.0 * error, "along_track_error": error, "depth": desired + error,
                  "desired_depth": desired, "stern_angle": fin, "rudder_angle": fin}
    else:
        raise AssertionError(f"no synthetic run for scenario {name!r}: add one to test every claim on it")
    return SimpleNamespace(scenario=scenario, time=t, series=series)


SERIES_CHECKS = [(claim, index, check) for claim, index, check in CHECKS if check.metric not in VERTEX_METRICS]


@pytest.mark.parametrize("claim, index, check", SERIES_CHECKS,
                         ids=[f"{c.id}[{i}]" for c, i, _ in SERIES_CHECKS])
def test_a_run_worse_in_every_respect_fails_every_check(claim, index, check):
    """Each check's metric, computed by scenario_metrics from synthetic series, fails on the bad run
    (a comparison expected ``greater`` fails when the subject is the one that tracks)."""
    scenario = SCENARIOS[check.scenario]
    bad, good = scenario_metrics(_run(scenario, bad=True)), scenario_metrics(_run(scenario, bad=False))
    assert check.metric in bad, f"scenario_metrics does not compute {check.metric} for {check.scenario}"
    subject, other = (good, bad) if getattr(check, "relation", "less") == "greater" else (bad, good)
    runs = {"proposed": subject}
    if isinstance(check, Comparison):
        runs[check.other] = other
    outcome = check_outcome(check, {check.scenario: runs}, SETTINGS)
    assert outcome["outcome"] == "fail", outcome
    # ... and passes the other way round: the check tells the two runs apart.
    runs = {"proposed": other if isinstance(check, Comparison) else good}
    if isinstance(check, Comparison):
        runs[check.other] = subject
    assert check_outcome(check, {check.scenario: runs}, SETTINGS)["outcome"] == "pass"


def test_vertex_metrics_fail_through_the_vertex_runs(monkeypatch):
    """worst_vertex_* are the worst of scenario_metrics over the vertex runs: one vertex that never
    settles fails both checks of the robustness claims (vertex runs replaced by synthetic series)."""
    import aurv_drake.simulation as simulation
    import study.paper.paper_runs as paper_runs
    import study.paper.tune_anfsmc as tune_anfsmc

    vertices = {"nominal": "n", "+C_Zw,+C_Mq": "a", "+C_Zw,-C_Mq": "b", "-C_Zw,+C_Mq": "c", "-C_Zw,-C_Mq": "d"}
    monkeypatch.setattr(tune_anfsmc, "tuning_plants", lambda plane, percent: vertices)
    monkeypatch.setattr(paper_runs, "scenario_for", lambda scenario, setup, fins: scenario)
    monkeypatch.setattr(simulation, "simulate",
                        lambda scenario, spec, parameters=None, label="": _run(scenario, bad=parameters == "c"))
    for claim_id, key in (("fig5_robust_vertices", _F5), ("fig7_robust_vertices", _F7)):
        metrics = paper_runs.vertex_metrics(SCENARIOS[key], SimpleNamespace(spec=None, label="proposed"), None)
        assert metrics["worst_vertex_settling_time_s"] is None                    # vertex c never settles
        # ... and its final error, 200 s into the last step, is the worst: 0.5 + 2 exp(-2) (m; x 0.1 rad for Fig. 7).
        final = (0.5 + 2.0 * math.exp(-2.0)) * (1.0 if key == _F5 else 0.1)
        assert metrics["worst_vertex_final_abs_error"] == pytest.approx(final, rel=1e-12)
        claim = next(c for c in CLAIMS if c.id == claim_id)
        outcomes = [check_outcome(c, {key: {"proposed": metrics}}, SETTINGS)["outcome"] for c in claim.checks]
        assert outcomes == ["fail", "fail"]


# ---------------------------------------------------------------- the claims that read the whole run
def _claim(claim_id):
    return next(c for c in CLAIMS if c.id == claim_id)


def _outcomes(claim, scenarios) -> list[str]:
    return [check_outcome(c, scenarios, SETTINGS)["outcome"] for c in claim.checks]


def test_fig5b_fails_on_a_fin_that_is_still_after_every_transient_but_jumps_at_the_steps():
    """The referee's case: the stern holds still after the transient of every step (every after-transient
    metric is 0) but jumps by 0.1 rad at each step and rings: the whole-run checks fail."""
    scenario = SCENARIOS[_F5]
    t = _grid(scenario)
    local = _since_step(t, scenario)
    step = np.searchsorted([0.0, 200.0, 400.0], t, side="right") - 1
    ring = np.where(local < 20.0, 0.1 * np.exp(-local / 5.0) * np.cos(2 * np.pi * local / 4.0), 0.0)
    fin = np.array([0.0, 0.1, 0.05])[step] + ring
    metrics = scenario_metrics(SimpleNamespace(scenario=scenario, time=t,
                                               series={"depth_error": 0.0 * t, "stern_angle": fin,
                                                       "pitch_rate": 0.0 * t}))
    assert (metrics["fin_rate_rms_after_transient_rad_s"], metrics["max_abs_fin_rate_after_transient_rad_s"],
            metrics["fin_reversals_after_transient"]) == (0.0, 0.0, 0)
    assert metrics["max_abs_fin_rate_rad_s"] > SMOOTH_MAX_FIN_RATE_RAD_S
    assert metrics["fin_rate_rms_rad_s"] > SMOOTH_FIN_RATE_RMS_RAD_S
    assert metrics["fin_reversals"] > SMOOTH_MAX_REVERSALS
    claim = _claim("fig5b_smooth_input")
    assert _outcomes(claim, {_F5: {"proposed": metrics}}) == ["fail"] * len(claim.checks)
    assert claim_verdicts({_F5: {"proposed": metrics}}, SETTINGS, [claim])[claim.id] == "not reproduced"
    # Every check reads the whole run; the statement gives the limits.
    assert all(not c.metric.endswith("after_transient") for c in claim.checks)
    for limit in (SMOOTH_FIN_RATE_RMS_RAD_S, SMOOTH_MAX_FIN_RATE_RAD_S, SMOOTH_MAX_REVERSALS):
        assert f"{limit:g}" in claim.statement
    assert "whole run" in claim.statement


def test_fig5b_hysteresis_in_the_statement_is_the_metric_hysteresis():
    import re

    from aurv_drake.loops.metrics import REVERSAL_HYSTERESIS_RAD

    stated = re.search(r"hysteresis ([0-9.eE+-]+) rad", _claim("fig5b_smooth_input").statement)
    assert stated is not None and float(stated.group(1)) == REVERSAL_HYSTERESIS_RAD


def test_fig6c_a_fast_pitch_rate_during_the_transient_fails_the_whole_run_checks_only():
    """Proposed: q reaches 0.3 rad/s during the first 100 s (the transient), then 1 mrad/s; ANFSMC:
    0.05 rad/s at the start, then the same.  The whole-run checks fail; the after-transient one, a
    separate labelled check, ties."""
    scenario = SCENARIOS[_F6]
    t = _grid(scenario)

    def run(peak):
        q = np.where(t < 100.0, peak * np.sin(2 * np.pi * t / 50.0), 1e-3 * np.sin(2 * np.pi * t / 200.0))
        return scenario_metrics(SimpleNamespace(scenario=scenario, time=t,
                                                series={"depth_error": 0.0 * t, "stern_angle": 0.0 * t,
                                                        "pitch_rate": q}))

    proposed, anfsmc = run(0.3), run(0.05)
    assert proposed["max_abs_pitch_rate_rad_s"] == pytest.approx(0.3, rel=1e-3)
    assert anfsmc["max_abs_pitch_rate_rad_s"] == pytest.approx(0.05, rel=1e-3)
    assert proposed["pitch_rate_rms_after_transient"] == anfsmc["pitch_rate_rms_after_transient"]
    claim = _claim("fig6c_pitch_rate")
    checks = {c.metric: check_outcome(c, {_F6: {"proposed": proposed, "anfsmc": anfsmc}}, SETTINGS)
              for c in claim.checks}
    assert {m: o["outcome"] for m, o in checks.items()} == {
        "pitch_rate_rms": "fail", "max_abs_pitch_rate_rad_s": "fail", "pitch_rate_rms_after_transient": "tie"}
    # The checks are labelled with their window.
    assert "over the whole run" in checks["pitch_rate_rms"]["check"]
    assert "over the whole run" in checks["max_abs_pitch_rate_rad_s"]["check"]
    assert "after the transient" in checks["pitch_rate_rms_after_transient"]["check"]
    assert "whole run" in claim.statement and "after the transient" in claim.statement
    # Swapped, the proposed controller passes the whole-run checks.
    swapped = [check_outcome(c, {_F6: {"proposed": anfsmc, "anfsmc": proposed}}, SETTINGS)["outcome"]
               for c in claim.checks]
    assert swapped == ["pass", "pass", "tie"]
