"""Human labels of results.json keys on the page (one mapping, defined once).

Scenario metrics are named by :func:`study.paper.claims.metric_label`; the
robustness metrics by :data:`study.montecarlo.names.METRIC_TEXT`; every other
key the page shows goes through :func:`label` (a key without an entry is
spelled out, never shown raw).
"""

from __future__ import annotations

__all__ = ["LABELS", "label", "metric_text", "case_text", "OUTCOMES", "run_outcome", "disturbance_outcomes"]

#: results.json key -> label on the page.
LABELS = {
    # Monte Carlo summary per controller
    "n": "draws",
    "n_completed": "draws completed",
    "completed_fraction": "completed",
    "success_fraction": "successful",
    "failure_drivers": "coefficients most correlated with failure",
    "integration_steps_s": "integration step [s]",
    "fractions": "fractions",
    "quantiles": "quantiles",
    # disturbance runs
    "completed": "completed",
    "failure_time_s": "aborted at [s]",
    "success": "success",
    "integrator_steps": "integrator steps",
    "max_depth_error_after_transient_m": "max |depth error| after the transient [m]",
    # sweep
    "percent": "p [%]",
    "feasible": "LMI feasible",
    "cost_bound": "guaranteed-cost bound tr Z",
    "worst_vertex_max_real": "worst-vertex max Re λ, gain designed at p [1/s]",
    "gain_10_worst_vertex_max_real": "worst-vertex max Re λ, gain designed at 10 % [1/s]",
    "paper_gain_worst_vertex_max_real": "worst-vertex max Re λ, printed gain [1/s]",
    "worst_vertex_iae": "worst-vertex IAE, gain designed at p",
    "gain_10_worst_vertex_iae": "worst-vertex IAE, gain designed at 10 %",
    "vertex_failures": "vertex runs aborted, gain designed at p",
    "gain_10_vertex_failures": "vertex runs aborted, gain designed at 10 %",
    "margin_percent": "largest feasible p [%]",
    "margin_capped_by_model": "margin limited by the model (p < 100 %)",
    "gain_10": "gain designed at 10 %",
    "mission": "mission",
    "metric": "metric",
    "duration_s": "duration [s]",
    # timings
    "sweep": "uncertainty sweep",
    "monte_carlo": "Monte Carlo",
    "disturbances": "disturbances",
    "figures": "figures",
    "total": "total",
    "lqr_gains": "nominal LQR gains",
    "timings_s": "run time [s]",
    # missions
    "fig5_depth_steps": "depth steps (Fig. 5)",
    "fig6_depth_sine": "depth sine (Fig. 6)",
    "fig7_yaw_steps": "yaw steps (Fig. 7)",
    "fig8_spline": "spline (Fig. 8)",
    "fig9_circle_3d": "3D circle (Fig. 9)",
    "vertical": "vertical plane",
    "horizontal": "horizontal plane",
}

#: Disturbance case names -> label.
CASES = {"none": "no disturbance", "current_constant": "constant current", "current_varying": "varying current",
         "sensor_noise": "sensor noise", "fin_rate_limit": "fin rate limit", "combined": "combined"}


def label(key: str) -> str:
    """The page's label of a results.json key (spelled out if it has no entry)."""
    from study.montecarlo.names import METRIC_TEXT

    if key in LABELS:
        return LABELS[key]
    if key in METRIC_TEXT:
        return METRIC_TEXT[key]
    return str(key).replace("_", " ")


def metric_text(key: str) -> str:
    """A robustness metric's label with its unit."""
    from study.montecarlo.names import METRIC_TEXT

    return METRIC_TEXT.get(key, label(key))


def case_text(name: str) -> str:
    """A disturbance case's label."""
    return CASES.get(name, str(name).replace("_", " "))


#: Outcome of a disturbance run (Fig. R6): key -> label.  A run succeeds if it completes and meets the
#: section's ``success_bounds``; it fails if it aborts (leaves the safety bounds) or completes outside them.
OUTCOMES = {"success": "success", "outside": "completed outside the success bounds",
            "aborted": "aborted (left the safety bounds)"}


def run_outcome(run) -> str:
    """``"success"``, ``"outside"`` or ``"aborted"`` of a disturbance run of results.json (its ``success``
    and ``completed`` flags; a run without ``completed`` counts as completed when it has a cross-track RMS)."""
    completed = run.get("completed", run.get("cross_track_rms_after_transient_m") is not None)
    if not completed:
        return "aborted"
    return "success" if run.get("success") else "outside"


def disturbance_outcomes(section) -> dict:
    """``{case: {controller: outcome}}`` of results.json ``robustness.disturbances`` (:func:`run_outcome`)."""
    return {case: {controller: run_outcome(run) for controller, run in (entry.get("controllers") or {}).items()}
            for case, entry in (section.get("cases") or {}).items()}
