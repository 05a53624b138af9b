"""Why the proposed gain aborts or completes on the Fig. 8 spline path, under each study condition.

The ``proposed`` controller (:func:`study.paper.paper_runs.controller_setups`) flies the Table 4 quartic
(``fig8_spline``) under both conditions of :mod:`study.paper.conditions`.  A run that leaves the
scenario's safety bounds raises :class:`aurv_drake.simulation.SimulationDiverged` and the report
records only "failed run"; this module explains it from the run itself (every number is computed):

1. **The trace up to the abort** (:func:`run_to_abort`): the mission re-run to the abort time with the
   bounds opened gives the aborted run's samples exactly (same chunk ends, same steps), kept at the
   report's rate :data:`REPORT_RATE_HZ` (ψ_E of eq. 29, r and v of eqs. 14-15, rudder command and
   angle, y_f/t of eq. 35, c_a of eq. 36).
2. **What grows first**: windows of :data:`WINDOW_S` before the abort, the first time each quantity
   exceeds :data:`ONSET_FACTOR` times its first-window maximum, and envelope growth rates
   (:func:`envelope_growth_rate`).
3. **The linear analysis** (:func:`linear_analysis`): H_T, G_T of eq. (19) with the run's K -- the inner
   loop, the cascade with the yaw law (29), the same with the servo's lag, the whole Fig. 8 loop on a
   straight path (:func:`aurv_drake.simulation.path_following_jacobian`) and, describing-function
   style, the smallest saturation gain N that keeps it stable.  With the rudder pinned the sway-yaw
   plant has the unstable eigenvalue λ_u of H_T; its modal coordinate z (ż = λ_u z + δ) cannot be
   brought back by any |δ| <= δ_max once |z| > δ_max / λ_u: the *point of no return* (exact for a
   linear (v, r) plant, which is checked).
4. **Checks against the simulation**: each condition's tuning behind every actuator of
   :func:`actuator_variants`, and the K_ψ at which the mission stops completing (bisection): whether
   the servo or the tuning decides.

:func:`fig8_diagnosis_section` builds ``results.json`` ``fig8_diagnosis`` (finite floats or None) and
draws ``fig8_divergence.png``; :func:`diagnosis_sentence` is the findings' sentence.  The section runs
its own missions (about 50 short Fig. 8 runs).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from study.jsonable import jsonable

__all__ = ["SCENARIO", "CONTROLLER", "CONDITION_NAMES", "REPORT_RATE_HZ", "WINDOW_S", "ONSET_FACTOR",
           "RATE_ONLY_TIME_CONSTANT_S", "TRACE_SIGNALS", "FIGURE_FILE", "Abort", "ConditionRun", "parse_abort",
           "relaxed_bounds", "run_to_abort", "run_condition", "envelope_growth_rate", "saturation_describing_function",
           "linear_analysis", "actuator_variants", "diagnose", "divergence_figure", "diagnosis_sentence",
           "explanation_sentence", "condition_phrase", "fig8_diagnosis_section"]

#: The mission and controller diagnosed.
SCENARIO = "fig8_spline"
CONTROLLER = "proposed"
#: The study conditions, in the report's order.
CONDITION_NAMES = ("paper", "realistic")
#: Sample rate of the trace [Hz]: the rate of the report's time series (timeseries.npz,
#: :func:`study.reproduce.scenarios_section`).
REPORT_RATE_HZ = 2.0
#: Length of the windows in which growth is compared [s] (two health-check intervals).
WINDOW_S = 10.0
#: A quantity "has grown" once |x| exceeds this factor times its maximum over the first window.
ONSET_FACTOR = 2.0
#: τ [s] of the "rate limit without lag" actuator: a servo needs τ > 0 (FinLimits); 50x below the
#: realistic servo's τ = 0.5 s, so the lag is negligible beside the rate limit.
RATE_ONLY_TIME_CONSTANT_S = 0.01
#: Bisection steps of the K_ψ boundary (full run, quick run).
BOUNDARY_STEPS = (6, 4)
#: Bisection steps of the critical saturation gain N.
GAIN_STEPS = 30
#: The trace's series (names of :attr:`aurv_drake.simulation.SimulationResult.series`), in the figure's order.
TRACE_SIGNALS = ("heading_error", "yaw_rate", "desired_yaw_rate", "sway", "rudder_command", "rudder_angle",
                 "cross_track_error", "path_parameter")
#: The figure's file, beside results.json.
FIGURE_FILE = "fig8_divergence.png"

_SERIES_OF_QUANTITY = {"r": "yaw_rate", "yaw_rate": "yaw_rate", "rudder_angle": "rudder_angle"}
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


# ---------------------------------------------------------------- runs
@dataclass(frozen=True)
class Abort:
    """Where and why a run stopped (parsed from the :class:`~aurv_drake.simulation.SimulationError`).

    Attributes
    ----------
    time_s : time of the check that stopped the run [s].
    quantity : what left its bound (``"r"``, ``"q"``, ``"pitch"``, ``"depth"``, ``"non-finite state"``,
        ``"integrator stall"``, ``"integrator failure"``, or a series name of the final check).
    value : the quantity's |value| at the check, if the message gives it.
    limit : the bound, if the message gives it.
    message : the error's text.
    """

    time_s: float
    quantity: str
    value: float | None
    limit: float | None
    message: str


def parse_abort(message: str) -> Abort:
    """An :class:`Abort` from the text of a :class:`~aurv_drake.simulation.SimulationError`.

    The messages of :mod:`aurv_drake.simulation` and :mod:`aurv_drake.loops.health` end their cause with
    ``at t = <t> s`` (``before t = ...`` for a stall, ``from t = ...`` for a non-finite series).

    Raises
    ------
    ValueError
        No time in the message.
    """
    times = re.findall(rf"t = ({_NUMBER}) s", message)
    if not times:
        raise ValueError(f"no abort time in the simulation error {message!r}")
    time_s = float(times[0])
    bound = re.search(rf"\|(\w+)\| (?:= ({_NUMBER}) rad(?:/s)? )?exceeds ({_NUMBER})", message)
    if bound:
        value = float(bound.group(2)) if bound.group(2) else None
        return Abort(time_s, bound.group(1), value, float(bound.group(3)), message)
    for key, quantity in (("non-finite", "non-finite state"), ("depth", "depth"), ("stalled", "integrator stall"),
                          ("integration failed", "integrator failure")):
        if key in message:
            return Abort(time_s, quantity, None, None, message)
    return Abort(time_s, "unknown", None, None, message)


def relaxed_bounds(bounds):
    """``bounds`` (a :class:`~aurv_drake.loops.scenarios.SafetyBounds`) opened to the widest values its fields allow."""
    from aurv_drake.loops.scenarios import SafetyBounds

    fields = {f.name: f.metadata for f in dataclasses.fields(SafetyBounds)}
    return dataclasses.replace(bounds, max_abs_pitch_rad=fields["max_abs_pitch_rad"]["hi"],
                               min_depth_m=fields["min_depth_m"]["lo"], max_depth_m=fields["max_depth_m"]["hi"],
                               max_abs_rate_rad_s=fields["max_abs_rate_rad_s"]["hi"])


def run_to_abort(scenario, spec, label: str = CONTROLLER):
    """Run ``scenario``; if it aborts, its samples up to the abort.

    A run that raises :class:`~aurv_drake.simulation.SimulationError` is re-run with its duration cut to
    the abort time and :func:`relaxed_bounds` (no check of the final series): the same chunk ends, so
    the same samples up to the abort.  If that re-run fails too (a non-finite state), the mission is
    re-run with the original bounds to the last check before the abort.

    Returns
    -------
    (result, abort) : the :class:`~aurv_drake.simulation.SimulationResult` (the whole run, or the run up
        to the abort) and the :class:`Abort` (None if the run completed).
    """
    from aurv_drake.simulation import CHECK_INTERVAL_S, SimulationError, simulate

    try:
        return simulate(scenario, spec, label=label), None
    except SimulationError as error:
        abort = parse_abort(str(error))
    period = scenario.integrator.sample_period_s
    cut = dataclasses.replace(scenario, duration_s=max(abort.time_s, period), bounds=relaxed_bounds(scenario.bounds))
    try:
        return simulate(cut, spec, label=label, check=False), abort
    except SimulationError:
        before = max(abort.time_s - CHECK_INTERVAL_S, period)
        return simulate(dataclasses.replace(scenario, duration_s=before), spec, label=label, check=False), abort


@dataclass(frozen=True)
class ConditionRun:
    """The diagnosed controller on Fig. 8 under one condition.

    Attributes
    ----------
    condition : the study condition (its tuning and its fins).
    setup : the :class:`study.paper.paper_runs.ControllerSetup` flown.
    scenario : the scenario as flown (outer gains and fins of the condition).
    result : the whole run or the run up to the abort (:func:`run_to_abort`).
    abort : None if the run completed.
    """

    condition: str
    setup: object
    scenario: object
    result: object
    abort: Abort | None

    @property
    def completed(self) -> bool:
        return self.abort is None


def _scenario(setup, fins, heading_gain: float | None = None):
    from study.paper.paper_runs import scenario_for, study_scenarios

    scenario = scenario_for(study_scenarios()[SCENARIO], setup, fins)
    if heading_gain is not None:
        scenario = dataclasses.replace(scenario, heading_gain_per_s=float(heading_gain))
    return scenario


def _setups(frozen: Mapping | None, seed: int | None) -> dict:
    from study.paper.conditions import CONDITIONS
    from study.paper.paper_runs import RunSetting, controller_setups
    from study.paper.tuning import SEEDS, load_frozen

    frozen = frozen if frozen is not None else load_frozen()
    seed = SEEDS[0] if seed is None else seed
    return {name: controller_setups(RunSetting(name, CONDITIONS[name].fins, seed), frozen, (CONTROLLER,))[CONTROLLER]
            for name in CONDITION_NAMES}


def run_condition(condition: str, setup) -> ConditionRun:
    """The diagnosed mission under ``condition`` (its fins) flown by ``setup`` (its tuning)."""
    from study.paper.conditions import CONDITIONS

    scenario = _scenario(setup, CONDITIONS[condition].fins)
    result, abort = run_to_abort(scenario, setup.spec)
    return ConditionRun(condition, setup, scenario, result, abort)


# ---------------------------------------------------------------- trace analysis
def _wrap(angle):
    return (np.asarray(angle, dtype=float) + math.pi) % (2 * math.pi) - math.pi


def _trace(result) -> dict[str, np.ndarray]:
    """The trace at :data:`REPORT_RATE_HZ` (ψ_E interpolated unwrapped, then wrapped to [-π, π))."""
    from study.report.timeseries import resample

    values = {name: np.asarray(result[name], dtype=float) for name in TRACE_SIGNALS}
    trace = resample(result.time, values, REPORT_RATE_HZ, angles=("heading_error",))
    trace["heading_error"] = _wrap(trace["heading_error"])
    return trace


def envelope_growth_rate(time, values, start_s: float | None = None, end_s: float | None = None,
                         method: str = "auto") -> dict:
    """Exponential growth rate σ [1/s] of the envelope of ``|values|``: least squares of log(envelope) on t.

    The envelope points (``method="auto"``):

    * ``"lobe peaks"``: the peak of |x| in each complete lobe (a stretch between two sign changes inside
      the window), when there are at least two: an oscillation A e^(σt) sin(ωt + φ) gives σ;
    * ``"samples"``: every sample with |x| > 0, for a signal of one sign (a monotone runaway, e.g. with
      the rudder pinned): A e^(σt) gives σ;
    * ``"record highs"``: otherwise, the samples where |x| exceeds every earlier sample (the running
      maximum's rises; an oscillation that turns into a runaway).

    Parameters
    ----------
    time, values : the samples [s] and the signal.
    start_s, end_s : the window [s] (default: all samples).
    method : ``"auto"`` or one of the three above.

    Returns
    -------
    ``{"rate_per_s", "doubling_time_s" (None unless σ > 0), "method", "points", "start_s", "end_s",
    "r_squared"}``; rate and r_squared None with fewer than two points.
    """
    t = np.asarray(time, dtype=float)
    x = np.asarray(values, dtype=float)
    keep = np.ones(t.size, dtype=bool)
    if start_s is not None:
        keep &= t >= start_s
    if end_s is not None:
        keep &= t <= end_s
    t, x = t[keep], x[keep]
    sign = np.sign(x)
    changes = np.flatnonzero(sign[1:] * sign[:-1] < 0) + 1     # index of the first sample of a new lobe
    peaks = []
    for lo, hi in zip(changes[:-1], changes[1:]):
        k = lo + int(np.argmax(np.abs(x[lo:hi])))
        peaks.append(k)
    if method not in ("auto", "lobe peaks", "samples", "record highs"):
        raise ValueError(f"method must be 'auto', 'lobe peaks', 'samples' or 'record highs', got {method!r}")
    if method == "auto":
        method = "lobe peaks" if len(peaks) >= 2 else ("samples" if changes.size == 0 else "record highs")
    a = np.abs(x)
    if method == "lobe peaks":
        points = np.asarray(peaks, dtype=int)
    elif method == "samples":
        points = np.flatnonzero(a > 0)
    else:
        before = np.concatenate(([-np.inf], np.maximum.accumulate(a)[:-1])) if a.size else a
        points = np.flatnonzero((a > before) & (a > 0))
    out = {"rate_per_s": None, "doubling_time_s": None, "method": method, "points": int(points.size),
           "start_s": float(t[0]) if t.size else None, "end_s": float(t[-1]) if t.size else None,
           "r_squared": None}
    if points.size < 2:
        return out
    tt, yy = t[points], np.log(np.abs(x[points]))
    slope, intercept = np.polyfit(tt, yy, 1)
    residual = yy - (slope * tt + intercept)
    spread = float(np.sum((yy - yy.mean()) ** 2))
    out["rate_per_s"] = float(slope)
    out["doubling_time_s"] = float(math.log(2.0) / slope) if slope > 0 else None
    out["r_squared"] = float(1.0 - np.sum(residual ** 2) / spread) if spread > 0 else None
    return out


def _pinned_stretches(t, angle, limit: float, tolerance: float) -> list[dict]:
    """Contiguous stretches with the rudder on one limit: ``{"start_s", "end_s", "sign"}``."""
    on = np.where(angle >= limit - tolerance, 1, np.where(angle <= -limit + tolerance, -1, 0))
    stretches, k = [], 0
    while k < on.size:
        if on[k] == 0:
            k += 1
            continue
        j = k
        while j + 1 < on.size and on[j + 1] == on[k]:
            j += 1
        stretches.append({"start_s": float(t[k]), "end_s": float(t[j]), "sign": int(on[k]),
                          "duration_s": float(t[j] - t[k])})
        k = j + 1
    return stretches


def _onset(t, x, first_window_end: float) -> float | None:
    a = np.abs(x)
    reference = float(np.max(a[t < first_window_end])) if np.any(t < first_window_end) else 0.0
    if reference <= 0.0:
        return None
    above = np.flatnonzero(a > ONSET_FACTOR * reference)
    return float(t[above[0]]) if above.size else None


def _windows(t, trace, limit, tolerance, ratio) -> list[dict]:
    rows = []
    end = float(t[-1])
    edges = np.arange(0.0, end + 1e-9, WINDOW_S)
    if edges[-1] < end:
        edges = np.append(edges, end)
    for lo, hi in zip(edges[:-1], edges[1:]):
        inside = (t >= lo) & ((t < hi) if hi < end else (t <= hi))
        if not np.any(inside):
            continue
        angle = trace["rudder_angle"][inside]
        rows.append({
            "start_s": float(lo), "end_s": float(hi),
            "max_abs_heading_error_rad": float(np.max(np.abs(trace["heading_error"][inside]))),
            "max_abs_yaw_rate_rad_s": float(np.max(np.abs(trace["yaw_rate"][inside]))),
            "max_abs_sway_m_s": float(np.max(np.abs(trace["sway"][inside]))),
            "max_abs_rudder_command_rad": float(np.max(np.abs(trace["rudder_command"][inside]))),
            "saturated_fraction": float(np.mean(np.abs(angle) >= limit - tolerance)),
            "max_unstable_mode_ratio": float(np.max(np.abs(ratio[inside]))),
        })
    return rows


# ---------------------------------------------------------------- linear analysis
def _eigenvalues(values) -> list[dict]:
    """Eigenvalues as ``[{"re", "im"}]``, largest real part first."""
    values = sorted(np.asarray(values, dtype=complex).ravel(), key=lambda v: (-v.real, -v.imag))
    return [{"re": float(v.real), "im": float(v.imag)} for v in values]


def saturation_describing_function(amplitude_ratio: float) -> float:
    """Describing function N(A) of a unit-slope saturation at ±δ_max for a sine of amplitude A.

    ``amplitude_ratio`` = A / δ_max; N = 1 for A <= δ_max, else
    N = (2/π) [asin(δ_max/A) + (δ_max/A) sqrt(1 - (δ_max/A)²)].
    """
    rho = float(amplitude_ratio)
    if rho <= 1.0:
        return 1.0
    s = 1.0 / rho
    return (2.0 / math.pi) * (math.asin(s) + s * math.sqrt(1.0 - s * s))


def _amplitude_ratio_for(gain: float) -> float | None:
    """A / δ_max at which :func:`saturation_describing_function` equals ``gain`` (0 < gain < 1)."""
    from scipy.optimize import brentq

    if not 0.0 < gain < 1.0:
        return None
    return float(brentq(lambda rho: saturation_describing_function(rho) - gain, 1.0, 1e9, xtol=1e-12))


def _path_loop(K, heading_gain: float, fins) -> tuple[np.ndarray, float]:
    """Eigenvalues (structural zero removed) and max real part of the Fig. 8 loop on a straight path."""
    from aurv_drake.loops.diagrams import gain_controllers
    from aurv_drake.simulation import path_following_jacobian

    A, _ = path_following_jacobian(gain_controllers({"horizontal": np.asarray(K, dtype=float)}), heading_gain, fins)
    values = np.linalg.eigvals(A)
    values = values[np.abs(values) > 1e-9]
    return values, float(values.real.max())


def _critical_gain(K, heading_gain: float, fins) -> dict:
    """Smallest equivalent saturation gain N in (0, 1] for which the path-following loop with N K is stable."""
    K = np.asarray(K, dtype=float)
    out = {"critical_saturation_gain": None, "critical_period_s": None, "critical_command_amplitude_rad": None,
           "note": ""}
    stable = lambda n: _path_loop(n * K, heading_gain, fins)[1] < 0.0   # noqa: E731
    low = 1e-3
    if not stable(1.0):
        out["note"] = "the small-signal loop (N = 1) is unstable"
        return out
    if stable(low):
        out["note"] = f"stable down to N = {low:g}: the saturation cannot destabilize it"
        return out
    lo, hi = low, 1.0           # unstable at lo, stable at hi
    for _ in range(GAIN_STEPS):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if stable(mid) else (mid, hi)
    values, _ = _path_loop(hi * K, heading_gain, fins)
    critical = values[np.argmax(values.real)]
    out["critical_saturation_gain"] = float(hi)
    out["critical_period_s"] = float(2 * math.pi / abs(critical.imag)) if abs(critical.imag) > 1e-9 else None
    out["critical_command_amplitude_rad"] = None       # filled in with δ_max by linear_analysis
    return out


def linear_analysis(K, heading_gain: float, fins, servo, parameters=None) -> dict:
    """The linear loops of one tuning (K, K_ψ) and the pinned-rudder plant (module docstring, item 3).

    Parameters
    ----------
    K : [K_v, K_r], δ = -K (x - x_ref), x_ref = [0, r_D] (eqs. 37, 50).
    heading_gain : K_ψ of eq. (29) [1/s].
    fins : the condition's :class:`~aurv_drake.model.controllers.FinLimits` (for the path-following loop).
    servo : a servo FinLimits whose τ [s] is the lag of the cascade with the servo.
    parameters : plant coefficients (default nominal INFANTE).

    Returns
    -------
    dict of eigenvalue lists ``[{"re", "im"}]`` [1/s], the critical saturation gain and its command
    amplitude [rad].
    """
    from aurv_drake.model.controllers import IDEAL_FINS
    from aurv_drake.design.linearization import linearize_plane

    model = linearize_plane("horizontal", parameters)
    H, G = model.H, model.G
    K = np.asarray(K, dtype=float)
    k_v, k_r = K
    inner = H - np.outer(G, K)
    cascade = np.zeros((3, 3))                 # [v, r, ψ_E]: δ = -K_v v - K_r (r + K_ψ ψ_E), ψ̇_E = r
    cascade[:2, :2] = inner
    cascade[:2, 2] = -G * k_r * heading_gain
    cascade[2, 1] = 1.0
    tau = servo.time_constant_s
    lag = np.zeros((4, 4))                     # [v, r, ψ_E, δ]: δ̇ = (δ_cmd - δ) / τ
    lag[:2, :2] = H
    lag[:2, 3] = G
    lag[2, 1] = 1.0
    lag[3, :3] = np.array([-k_v, -k_r, -k_r * heading_gain]) / tau
    lag[3, 3] = -1.0 / tau
    ideal_values, ideal_max = _path_loop(K, heading_gain, IDEAL_FINS)
    fins_values, fins_max = _path_loop(K, heading_gain, fins)
    critical = _critical_gain(K, heading_gain, IDEAL_FINS)
    ratio = _amplitude_ratio_for(critical["critical_saturation_gain"] or 0.0)
    critical["critical_command_amplitude_rad"] = None if ratio is None else ratio * fins.max_angle_rad
    return {
        "K": [float(k) for k in K], "heading_gain_per_s": float(heading_gain),
        "inner_eigenvalues": _eigenvalues(np.linalg.eigvals(inner)),
        "cascade_eigenvalues": _eigenvalues(np.linalg.eigvals(cascade)),
        "cascade_lag_time_constant_s": float(tau),
        "cascade_lag_eigenvalues": _eigenvalues(np.linalg.eigvals(lag)),
        "path_loop_ideal_eigenvalues": _eigenvalues(ideal_values),
        "path_loop_ideal_max_real_per_s": ideal_max,
        "path_loop_fins_eigenvalues": _eigenvalues(fins_values),
        "path_loop_fins_max_real_per_s": fins_max,
        **critical,
    }


def _plant_analysis(max_angle: float, parameters=None) -> dict:
    """H_T, G_T, the unstable mode λ_u and the point of no return δ_max / λ_u of the pinned rudder."""
    from aurv_drake.design.linearization import DEFAULT_OPERATING_POINT, linearize_plane

    model = linearize_plane("horizontal", parameters)
    H, G = model.H, model.G
    far = linearize_plane("horizontal", parameters, operating_point=tuple(10.0 * v for v in DEFAULT_OPERATING_POINT[
        "horizontal"]))
    linear = bool(np.allclose(far.H, H, rtol=1e-9, atol=1e-12) and np.allclose(far.G, G, rtol=1e-9, atol=1e-12))
    values, right = np.linalg.eig(H)
    out = {"H": H.tolist(), "G": G.tolist(), "operating_point": list(model.operating_point),
           "plant_linear_in_v_r": linear, "open_loop_eigenvalues": _eigenvalues(values),
           "unstable_eigenvalue_per_s": None, "doubling_time_s": None, "unstable_eigenvector_v_over_r": None,
           "left_eigenvector": None, "no_return_bound_rad_s": None, "max_angle_rad": float(max_angle),
           "full_rudder_equilibrium": None}
    real = np.abs(values.imag) < 1e-12
    if not np.any(real & (values.real > 0)):
        return out
    k = int(np.argmax(np.where(real, values.real, -np.inf)))
    lam = float(values[k].real)
    left_values, left = np.linalg.eig(H.T)
    w = np.real(left[:, int(np.argmin(np.abs(left_values - lam)))])
    w = w / float(w @ G)                       # z = w·x: ż = λ_u z + δ
    vector = np.real(right[:, k])
    x_eq = -np.linalg.solve(H, G * float(max_angle))
    out["full_rudder_equilibrium"] = {"v_m_s": float(x_eq[0]), "r_rad_s": float(x_eq[1]), "fin_rad": float(max_angle)}
    out.update(unstable_eigenvalue_per_s=lam, doubling_time_s=math.log(2.0) / lam,
               unstable_eigenvector_v_over_r=float(vector[0] / vector[1]) if vector[1] != 0 else None,
               left_eigenvector=w.tolist(), no_return_bound_rad_s=float(max_angle) / lam)
    return out


# ---------------------------------------------------------------- simulation checks
def actuator_variants() -> dict:
    """The actuators of the checks: ideal fins, the realistic servo, its lag alone, its rate limit alone."""
    from study.paper.conditions import CONDITIONS

    ideal, servo = CONDITIONS["paper"].fins, CONDITIONS["realistic"].fins
    return {
        "ideal": ideal,
        "servo": servo,
        "lag only": dataclasses.replace(servo, max_rate_rad_s=None),
        "rate limit only": dataclasses.replace(servo, time_constant_s=RATE_ONLY_TIME_CONSTANT_S),
    }


def _outcome(setup, fins, heading_gain: float | None = None) -> dict:
    from aurv_drake.simulation import SimulationError, simulate

    try:
        simulate(_scenario(setup, fins, heading_gain), setup.spec, label=CONTROLLER)
    except SimulationError as error:
        abort = parse_abort(str(error))
        return {"completed": False, "abort_time_s": abort.time_s, "abort_quantity": abort.quantity,
                "error": str(error)}
    return {"completed": True, "abort_time_s": None, "abort_quantity": None, "error": None}


def _heading_gain_boundary(completes: Callable[[float], bool], start: float, steps: int) -> dict:
    """The K_ψ between a completing and an aborting mission, by bisection from ``start`` [1/s]."""
    from aurv_drake.loops.scenarios import SplineScenario

    hi_allowed = {f.name: f.metadata for f in dataclasses.fields(SplineScenario)}["heading_gain_per_s"]["hi"]
    good = bad = None
    runs = 0

    def probe(heading_gain: float) -> None:
        nonlocal good, bad, runs
        runs += 1
        if completes(heading_gain):
            good = heading_gain
        else:
            bad = heading_gain

    probe(start)
    for _ in range(4):                         # bracket: halve or double up to 4 times
        if good is not None and bad is not None:
            break
        probe(bad / 2.0 if good is None else min(good * 2.0, hi_allowed))
    if good is not None and bad is not None:
        for _ in range(steps):
            probe(0.5 * (good + bad))
    return {"completes_at_per_s": good, "aborts_at_per_s": bad, "runs": runs}


def _checks(setups: Mapping, quick: bool) -> dict:
    actuators = actuator_variants()
    rows = []
    for tuning, setup in setups.items():
        for name, fins in actuators.items():
            rows.append({"tuning": tuning, "actuator": name,
                         "heading_gain_per_s": setup.overrides["heading_gain_per_s"], **_outcome(setup, fins)})
    boundaries = []
    steps = BOUNDARY_STEPS[1] if quick else BOUNDARY_STEPS[0]
    for tuning, setup in setups.items():
        for name in ("ideal", "servo"):
            fins = actuators[name]
            row = _heading_gain_boundary(lambda k: _outcome(setup, fins, k)["completed"],
                                         float(setup.overrides["heading_gain_per_s"]), steps)
            boundaries.append({"tuning": tuning, "actuator": name,
                               "tuned_heading_gain_per_s": float(setup.overrides["heading_gain_per_s"]), **row})
    return {"actuators": {name: {**dataclasses.asdict(f), "text": f.describe()} for name, f in actuators.items()},
            "runs": rows, "heading_gain_boundary": boundaries}


def _outcome_of(checks: Mapping, tuning: str, actuator: str) -> bool | None:
    for row in checks.get("runs", []):
        if row["tuning"] == tuning and row["actuator"] == actuator:
            return bool(row["completed"])
    return None


# ---------------------------------------------------------------- the diagnosis
#: Significant digits of the trace in results.json (the analysis uses the unrounded samples).
TRACE_DIGITS = 7


def _rounded(values) -> list:
    return [float(f"{v:.{TRACE_DIGITS}g}") if math.isfinite(v) else None for v in np.asarray(values, dtype=float)]


def _condition_entry(run: ConditionRun, plant: Mapping, linear: Mapping) -> dict:
    from aurv_drake.simulation import FIN_TOLERANCE_RAD

    fins = run.scenario.fins
    trace = _trace(run.result)
    t = trace["t"]
    limit = fins.max_angle_rad
    w = plant["left_eigenvector"]
    lam = plant["unstable_eigenvalue_per_s"]
    if w is not None:
        z = w[0] * trace["sway"] + w[1] * trace["yaw_rate"]       # ż = λ_u z + δ
        ratio = z / plant["no_return_bound_rad_s"]
    else:
        z = ratio = np.zeros_like(t)
    entry = {
        "condition": run.condition, "tuning_condition": run.condition,
        "fins": dataclasses.asdict(fins), "fins_text": fins.describe(),
        "K": list(run.setup.gains["horizontal"]), "heading_gain_per_s": float(run.scenario.heading_gain_per_s),
        "duration_s": float(run.scenario.duration_s), "end_time_s": float(t[-1]),
        "completed": run.completed, "error": None if run.abort is None else run.abort.message, "abort": None,
        "sample_rate_hz": REPORT_RATE_HZ,
        "trace": {"t": t, **{name: trace[name] for name in TRACE_SIGNALS}, "unstable_mode_ratio": ratio},
    }
    bound = run.scenario.bounds
    if run.abort is not None:
        abort = run.abort
        series = _SERIES_OF_QUANTITY.get(abort.quantity)
        crossing = value_from_trace = None
        if series is not None and abort.limit is not None:
            a = np.abs(trace[series])
            above = np.flatnonzero(a > abort.limit)
            crossing = float(t[above[0]]) if above.size else None
            value_from_trace = float(a[int(np.argmin(np.abs(t - abort.time_s)))])
        text = (f"|{abort.quantity}| <= {abort.limit:g}" + (" rad/s" if abort.quantity in ("r", "q") else "")
                if abort.limit is not None else abort.quantity)
        entry["abort"] = {"time_s": abort.time_s, "quantity": abort.quantity, "value": abort.value,
                          "limit": abort.limit, "bound": text, "value_from_trace": value_from_trace,
                          "first_crossing_time_s": crossing,
                          "bound_field": "max_abs_rate_rad_s" if abort.quantity in ("r", "q") else None,
                          "bound_value_of_scenario": float(bound.max_abs_rate_rad_s)
                          if abort.quantity in ("r", "q") else None}
    # Growth: windows, onsets, saturation.
    entry["windows"] = _windows(t, trace, limit, FIN_TOLERANCE_RAD, ratio)
    entry["onset_s"] = {name: _onset(t, trace[name], WINDOW_S)
                        for name in ("heading_error", "yaw_rate", "sway", "rudder_command")}
    onsets = {k: v for k, v in entry["onset_s"].items() if v is not None}
    entry["grows_first"] = min(onsets, key=onsets.get) if onsets else None
    saturated = np.abs(trace["rudder_angle"]) >= limit - FIN_TOLERANCE_RAD
    entry["saturated_fraction"] = float(np.mean(saturated))
    stretches = _pinned_stretches(t, trace["rudder_angle"], limit, FIN_TOLERANCE_RAD)
    entry["longest_pinned"] = max(stretches, key=lambda s: s["duration_s"]) if stretches else None
    final = stretches[-1] if stretches and stretches[-1]["end_s"] == float(t[-1]) else None
    entry["final_pinned"] = final if not run.completed else None
    split = entry["final_pinned"]["start_s"] if entry["final_pinned"] else float(t[-1])
    psi_unwrapped = np.unwrap(trace["heading_error"])
    growth = {"yaw_rate_envelope": envelope_growth_rate(t, trace["yaw_rate"]),
              "heading_error_oscillation": envelope_growth_rate(t, psi_unwrapped, end_s=split),
              "yaw_rate_runaway": None, "unstable_mode_runaway": None}
    if entry["final_pinned"] and entry["final_pinned"]["duration_s"] > 0 and lam is not None:
        start = entry["final_pinned"]["start_s"]
        growth["yaw_rate_runaway"] = envelope_growth_rate(t, trace["yaw_rate"], start_s=start)
        pinned_fin = entry["final_pinned"]["sign"] * limit
        growth["unstable_mode_runaway"] = envelope_growth_rate(t, z + pinned_fin / lam, start_s=start)
        x_eq = -np.linalg.solve(np.asarray(plant["H"]), np.asarray(plant["G"]) * pinned_fin)
        dv, dr = trace["sway"][-1] - x_eq[0], trace["yaw_rate"][-1] - x_eq[1]
        entry["final_direction_v_over_r"] = float(dv / dr) if dr != 0 else None
        entry["pinned_equilibrium"] = {"v_m_s": float(x_eq[0]), "r_rad_s": float(x_eq[1]), "fin_rad": pinned_fin}
    else:
        entry["final_direction_v_over_r"] = None
        entry["pinned_equilibrium"] = None
    entry["growth"] = growth
    beyond = np.flatnonzero(np.abs(ratio) > 1.0)
    entry["unstable_mode"] = {"max_ratio": float(np.max(np.abs(ratio))),
                              "no_return_time_s": float(t[beyond[0]]) if beyond.size else None,
                              "time_of_max_s": float(t[int(np.argmax(np.abs(ratio)))]),
                              "ratio_at_no_return": None, "rudder_at_no_return_rad": None,
                              "rudder_pushes_mode_outward": None, "pinned_at_no_return": None,
                              "outward_at_no_return": None, "command_terms_at_no_return": None}
    outward = (np.abs(trace["rudder_angle"]) >= limit - FIN_TOLERANCE_RAD) & (
        np.sign(trace["rudder_angle"]) == np.sign(z)) & (z != 0)
    pushes = _pinned_stretches(t, np.where(outward, trace["rudder_angle"], 0.0), limit, FIN_TOLERANCE_RAD)
    entry["longest_outward_pinned"] = max(pushes, key=lambda s: s["duration_s"]) if pushes else None
    entry["max_abs_desired_yaw_rate_rad_s"] = float(np.max(np.abs(trace["desired_yaw_rate"])))
    if beyond.size:
        k = int(beyond[0])
        fin = float(trace["rudder_angle"][k])
        entry["unstable_mode"].update(
            ratio_at_no_return=float(ratio[k]), rudder_at_no_return_rad=fin,
            # ż = λ_u z + δ: a rudder of the sign of z drives |z| up
            rudder_pushes_mode_outward=bool(np.sign(fin) == np.sign(ratio[k]) and fin != 0.0),
            pinned_at_no_return=next((s for s in stretches if s["start_s"] <= t[k] <= s["end_s"] + 1e-9), None),
            outward_at_no_return=next((s for s in pushes if s["start_s"] <= t[k] <= s["end_s"] + 1e-9), None),
            # δ_cmd = -K_v v - K_r (r - r_D) (eqs. 37, 50): which term holds the rudder on its limit
            command_terms_at_no_return={
                "sway_term_rad": float(-run.setup.gains["horizontal"][0] * trace["sway"][k]),
                "yaw_rate_term_rad": float(-run.setup.gains["horizontal"][1]
                                           * (trace["yaw_rate"][k] - trace["desired_yaw_rate"][k])),
                "desired_yaw_rate_rad_s": float(trace["desired_yaw_rate"][k])})
    entry["trace"] = {name: _rounded(values) for name, values in entry["trace"].items()}
    amplitude = linear.get("critical_command_amplitude_rad")
    command = np.abs(trace["rudder_command"])
    above = np.flatnonzero(command > amplitude) if amplitude is not None else np.array([], dtype=int)
    entry["describing_function"] = {
        "critical_command_amplitude_rad": amplitude,
        "first_window_max_command_rad": entry["windows"][0]["max_abs_rudder_command_rad"] if entry["windows"] else None,
        "first_time_above_s": float(t[above[0]]) if above.size else None,
        "fraction_above": float(np.mean(command > amplitude)) if amplitude is not None else None,
    }
    first = entry["describing_function"]["first_window_max_command_rad"]
    predicts = None if amplitude is None or first is None else bool(first > amplitude)
    entry["describing_function"]["predicts_divergence"] = predicts
    entry["describing_function"]["agrees_with_run"] = None if predicts is None else predicts == (not run.completed)
    return entry


def _explanation(conditions: Mapping, checks: Mapping) -> dict:
    """What decides completion: the actuator, the tuning, or both (from the 2 x 2 of tuning and actuator)."""
    ideal = {t: _outcome_of(checks, t, "ideal") for t in CONDITION_NAMES}
    servo = {t: _outcome_of(checks, t, "servo") for t in CONDITION_NAMES}
    out = {"completes": {t: {"ideal": ideal[t], "servo": servo[t]} for t in CONDITION_NAMES}, "decided_by": None}
    if None in ideal.values() or None in servo.values():
        return out
    by_tuning = all(ideal[t] == servo[t] for t in CONDITION_NAMES) and ideal["paper"] != ideal["realistic"]
    by_actuator = all(ideal[t] != servo[t] for t in CONDITION_NAMES) and ideal["paper"] == ideal["realistic"]
    if by_tuning:
        out["decided_by"] = "tuning"
    elif by_actuator:
        out["decided_by"] = "actuator"
    elif all(ideal.values()) and all(servo.values()):
        out["decided_by"] = "nothing (every combination completes)"
    elif not any(ideal.values()) and not any(servo.values()):
        out["decided_by"] = "nothing (every combination aborts)"
    else:
        out["decided_by"] = "both"
    return out


def diagnose(runs: Mapping[str, ConditionRun], *, checks: bool = True, quick: bool = False) -> dict:
    """The diagnosis of the runs ``{condition: ConditionRun}`` (module docstring), JSON-ready.

    Parameters
    ----------
    runs : one :class:`ConditionRun` per condition (:func:`run_condition`).
    checks : also run the simulation checks (actuator variants and the K_ψ boundary; about 50 runs).
    quick : fewer bisection steps of the K_ψ boundary.

    Returns
    -------
    dict
        ``{"scenario", "controller", "report_rate_hz", "window_s", "onset_factor", "plant": {...},
        "linear": {condition: {...}}, "conditions": {condition: {...}}, "checks": {...},
        "explanation": {...}, "diagnosis": str}`` with finite floats or None only.
    """
    from study.paper.conditions import CONDITIONS

    max_angle = max(run.scenario.fins.max_angle_rad for run in runs.values())
    plant = _plant_analysis(max_angle)
    servo = CONDITIONS["realistic"].fins
    linear = {name: linear_analysis(run.setup.gains["horizontal"], run.scenario.heading_gain_per_s,
                                    run.scenario.fins, servo) for name, run in runs.items()}
    conditions = {name: _condition_entry(run, plant, linear[name]) for name, run in runs.items()}
    check_data = _checks({name: run.setup for name, run in runs.items()}, quick) if checks else {}
    entry = {"scenario": SCENARIO, "controller": CONTROLLER, "report_rate_hz": REPORT_RATE_HZ,
             "window_s": WINDOW_S, "onset_factor": ONSET_FACTOR, "plant": plant, "linear": linear,
             "conditions": conditions, "checks": check_data,
             "explanation": _explanation(conditions, check_data) if checks else {}}
    entry = jsonable(entry, non_finite="none")
    entry["diagnosis"] = diagnosis_sentence(entry)
    return entry


# ---------------------------------------------------------------- text
def _f(value, digits: int = 3) -> str:
    """A number for the text: ``digits`` significant digits (``—`` for None)."""
    return "—" if value is None else f"{value:.{digits}g}".replace("-", "−")


def _signed_angle(value: float) -> str:
    return f"{'+' if value > 0 else '−'}{_f(abs(value))}"


def _fins_phrase(c: Mapping) -> str:
    return "ideal fins" if c["fins"].get("time_constant_s") is None else "the slow servo"


def _mechanism(c: Mapping, plant: Mapping, detail: bool = False) -> str:
    """How an aborted run got there: the rudder on its limit drives the unstable mode past no return."""
    mode = c.get("unstable_mode") or {}
    lam = plant.get("unstable_eigenvalue_per_s")
    no_return = mode.get("no_return_time_s")
    if no_return is None or lam is None:
        return ""
    limit = c["fins"]["max_angle_rad"]
    where = f"past the point of no return of a ±{_f(limit)} rad rudder at t = {_f(no_return)} s"
    mode_text = f"the open-loop unstable sway-yaw mode of H_T (λ_u = {_f(lam)} 1/s)"
    pinned, outward = mode.get("pinned_at_no_return"), mode.get("outward_at_no_return")
    if pinned and outward:
        text = (f"the rudder, on its {_signed_angle(pinned['sign'] * limit)} rad limit from t = "
                f"{_f(pinned['start_s'])} s to {_f(pinned['end_s'])} s, pushes {mode_text} outward from "
                f"t = {_f(outward['start_s'])} s {where} ({_f(no_return - outward['start_s'])} s of push; "
                f"the mode doubles in {_f(plant.get('doubling_time_s'))} s)")
    elif pinned:
        text = (f"with the rudder on its {_signed_angle(pinned['sign'] * limit)} rad limit from t = "
                f"{_f(pinned['start_s'])} s, {mode_text} passes {where[5:]}")
    else:
        text = f"{mode_text} passes {where[5:]}"
    terms = mode.get("command_terms_at_no_return") or {}
    if detail and terms:
        text += (f"; there the command −K_r (r − r_D) = {_f(terms['yaw_rate_term_rad'])} rad (r_D = "
                 f"{_f(terms['desired_yaw_rate_rad_s'])} rad/s from eq. 29) outweighs −K_v v = "
                 f"{_f(terms['sway_term_rad'])} rad" if abs(terms["yaw_rate_term_rad"]) > abs(terms["sway_term_rad"])
                 else f"; there the command's sway term −K_v v = {_f(terms['sway_term_rad'])} rad outweighs "
                      f"−K_r (r − r_D) = {_f(terms['yaw_rate_term_rad'])} rad")
    runaway = (c.get("growth") or {}).get("unstable_mode_runaway") or {}
    if detail and runaway.get("rate_per_s") is not None:
        text += f"; on the final limit the mode grows at {_f(runaway['rate_per_s'])} 1/s"
    return text


def condition_phrase(name: str, c: Mapping, plant: Mapping, detail: bool = False) -> str:
    head = f"under {_fins_phrase(c)} ({name} condition and tuning, K_ψ = {_f(c['heading_gain_per_s'])} 1/s)"
    if c["completed"]:
        ratio = c["unstable_mode"]["max_ratio"]
        return (f"{head} it completes the {_f(c['duration_s'])} s mission, its sway-yaw mode never beyond "
                f"{_f(100 * ratio, 2)} % of the point of no return")
    abort = c["abort"]
    text = f"{head} it aborts at t = {_f(abort['time_s'])} s on {abort['bound']}"
    mechanism = _mechanism(c, plant, detail)
    return text + (": " + mechanism if mechanism else "")


def _boundary_ranges(entry: Mapping) -> dict[str, tuple[float, float]]:
    """``{actuator: (min, max)}`` over the tunings of the largest K_ψ found to complete [1/s]."""
    rows = (entry.get("checks") or {}).get("heading_gain_boundary") or []
    ranges: dict[str, list[float]] = {}
    for row in rows:
        if row.get("completes_at_per_s") is not None and row.get("aborts_at_per_s") is not None:
            ranges.setdefault(row["actuator"], []).append(row["completes_at_per_s"])
    return {k: (min(v), max(v)) for k, v in ranges.items()}


def _range_text(low: float, high: float) -> str:
    return f"≈ {_f(low)} 1/s" if _f(low) == _f(high) else f"≈ {_f(low)}-{_f(high)} 1/s"


def explanation_sentence(entry: Mapping) -> str:
    """What decides completion (tuning or actuator), from the checks of :func:`diagnose`."""
    conditions = entry.get("conditions") or {}
    explanation = entry.get("explanation") or {}
    completes = explanation.get("completes") or {}
    decided = explanation.get("decided_by")
    gains = {n: conditions[n]["heading_gain_per_s"] for n in conditions}
    word = lambda ok: "completes" if ok else "aborts"     # noqa: E731
    if decided == "tuning":
        good = [t for t in CONDITION_NAMES if completes[t]["ideal"]]
        bad = [t for t in CONDITION_NAMES if not completes[t]["ideal"]]
        text = (f"The tuning decides, not the servo: the {'/'.join(bad)}-tuned gains (K_ψ = "
                f"{', '.join(_f(gains[t]) for t in bad)} 1/s) abort behind either actuator and the "
                f"{'/'.join(good)}-tuned ones (K_ψ = {', '.join(_f(gains[t]) for t in good)} 1/s) complete "
                "behind either")
    elif decided == "actuator":
        fins_ok = "ideal fins" if all(completes[t]["ideal"] for t in CONDITION_NAMES) else "the servo"
        text = f"The actuator decides: both tunings complete with {fins_ok} and abort with the other actuator"
    elif decided == "both":
        text = "Tuning and actuator both matter (" + "; ".join(
            f"{t}-tuned: ideal fins {word(completes[t]['ideal'])}, servo {word(completes[t]['servo'])}"
            for t in CONDITION_NAMES) + ")"
    elif decided:
        text = f"Swapping tunings and actuators changes nothing ({decided})"
    else:
        return ""
    ranges = _boundary_ranges(entry)
    if ranges:
        text += "; with either tuning's K the mission completes up to K_ψ " + " and ".join(
            f"{_range_text(*ranges[a])} {'with ideal fins' if a == 'ideal' else 'behind the servo'}"
            for a in ("ideal", "servo") if a in ranges)
        if "ideal" in ranges and "servo" in ranges:
            if ranges["servo"][1] < ranges["ideal"][0]:
                text += " (the servo lowers it)"
            elif ranges["servo"][0] > ranges["ideal"][1]:
                text += " (the servo raises it)"
    return text + "."


def diagnosis_sentence(entry: Mapping) -> str:
    """One or two sentences on the Fig. 8 runs of the proposed gain (for the findings), from the dict of
    :func:`diagnose` (``results.json`` ``fig8_diagnosis``)."""
    conditions = entry.get("conditions") or {}
    plant = entry.get("plant") or {}
    phrases = [condition_phrase(name, conditions[name], plant) for name in CONDITION_NAMES if name in conditions]
    if not phrases:
        return ""
    first = "On the Fig. 8 spline the proposed gain, " + "; ".join(phrases) + "."
    return (first + " " + explanation_sentence(entry)).strip()


# ---------------------------------------------------------------- figure
#: Colour of each condition's trace.
CONDITION_COLOURS = {"paper": "#1f5fa8", "realistic": "#c77d00"}


def divergence_figure(entry: Mapping, path) -> Path:
    """The traces of both conditions up to the abort (PNG or SVG by the suffix of ``path``), drawn and
    saved in the robustness figures' style (:func:`study.montecarlo.figures.style`: a pure function of
    ``entry``, no global matplotlib setting changed).

    Rows: heading error ψ_E (eq. 29), yaw rate r with the abort bound, sway v, rudder command (dashed)
    and fin angle (solid) with the fin limits and the stretches on a limit shaded, cross-track error
    y_f/t (eq. 35), and the unstable-mode coordinate z / (δ_max/λ_u) with the points of no return ±1.
    Each aborted run's abort is a dotted vertical line (× on r); its point of no return a ○ on z.
    """
    from study.montecarlo.figures import style

    with style():
        return _divergence_figure(entry, path)


def _divergence_figure(entry: Mapping, path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from study.atomic import save_figure
    from study.montecarlo.figures import DPI

    conditions = entry["conditions"]
    aborts = [c["abort"]["time_s"] for c in conditions.values() if c.get("abort")]
    durations = [c["duration_s"] for c in conditions.values()]
    shown = min(max(durations), 2.0 * max(aborts)) if aborts else max(durations)
    rows = [("heading_error", "ψ_E [rad]"), ("yaw_rate", "r [rad/s]"), ("sway", "v [m/s]"),
            ("rudder", "rudder δ [rad]"), ("cross_track_error", "cross-track y_f/t [m]"),
            ("unstable_mode_ratio", "z / (δ_max/λ_u)")]
    fig, axes = plt.subplots(len(rows), 1, figsize=(9.0, 12.0), dpi=DPI, sharex=True)
    command_span, mode_span, handles = 0.0, 1.0, []
    for ax, (_, ylabel) in zip(axes, rows):
        ax.set_ylabel(ylabel)
    limits = sorted({c["fins"]["max_angle_rad"] for c in conditions.values()})
    for name, c in conditions.items():
        trace = {k: np.array([np.nan if v is None else v for v in values], dtype=float)
                 for k, values in c["trace"].items()}
        t = trace["t"]
        visible = t <= shown
        colour = CONDITION_COLOURS.get(name)
        label = f"{name}: {c['fins_text']}, K_ψ = {_f(c['heading_gain_per_s'])} 1/s"
        label += " — completes" if c["completed"] else f" — aborts at t = {_f(c['abort']['time_s'])} s"
        psi = trace["heading_error"].copy()
        psi[1:][np.abs(np.diff(psi)) > math.pi] = np.nan          # no line across a wrap of ±π
        axes[0].plot(t, psi, color=colour, linewidth=1.2, label=label)
        handles.append(axes[0].lines[-1])
        axes[1].plot(t, trace["yaw_rate"], color=colour, linewidth=1.2)
        axes[2].plot(t, trace["sway"], color=colour, linewidth=1.2)
        axes[3].plot(t, trace["rudder_command"], color=colour, linestyle="--", linewidth=0.9, label=f"{name}: command")
        axes[3].plot(t, trace["rudder_angle"], color=colour, linewidth=1.4, label=f"{name}: fin angle")
        axes[4].plot(t, trace["cross_track_error"], color=colour, linewidth=1.2)
        axes[5].plot(t, trace["unstable_mode_ratio"], color=colour, linewidth=1.2)
        command_span = max(command_span, float(np.nanmax(np.abs(trace["rudder_command"][visible]))))
        mode_span = max(mode_span, float(np.nanmax(np.abs(trace["unstable_mode_ratio"][visible]))))
        for stretch in _pinned_stretches(t, trace["rudder_angle"], c["fins"]["max_angle_rad"], 1e-3):
            if stretch["duration_s"] > 0:
                axes[3].axvspan(stretch["start_s"], stretch["end_s"], color=colour, alpha=0.10, linewidth=0)
        if c.get("abort"):
            at = c["abort"]["time_s"]
            for ax in axes:
                ax.axvline(at, color=colour, linestyle=":", linewidth=1.0)
            index = int(np.argmin(np.abs(t - at)))
            axes[1].plot([t[index]], [trace["yaw_rate"][index]], "x", color=colour, markersize=8)
            axes[1].annotate(f"abort ({name}): t = {_f(at)} s, {c['abort']['bound']}", (at, trace["yaw_rate"][index]),
                             xytext=(6, -4), textcoords="offset points", fontsize=7.0, color=colour, va="top")
        no_return = (c.get("unstable_mode") or {}).get("no_return_time_s")
        if no_return is not None:
            index = int(np.argmin(np.abs(t - no_return)))
            axes[5].plot([t[index]], [trace["unstable_mode_ratio"][index]], "o", color=colour, markersize=5,
                         fillstyle="none")
            axes[5].annotate(f"no return ({name}): t = {_f(no_return)} s",
                             (t[index], trace["unstable_mode_ratio"][index]),
                             xytext=(8, 8), textcoords="offset points", fontsize=7.0, color=colour, va="bottom")
    for limit in limits:
        for sign in (1, -1):
            axes[3].axhline(sign * limit, color="black", linewidth=0.8, linestyle="-.")
    axes[3].text(0.0, limits[-1], f" fin limit ±{_f(limits[-1])} rad", fontsize=7.0, va="bottom")
    span = max(limits[-1] * 2.5, min(command_span, limits[-1] * 6.0))
    axes[3].set_ylim(-span, span)
    rate_bounds = {c["abort"]["limit"] for c in conditions.values()
                   if c.get("abort") and c["abort"].get("limit") is not None and c["abort"]["quantity"] == "r"}
    for bound in rate_bounds:
        for sign in (1, -1):
            axes[1].axhline(sign * bound, color="red", linewidth=0.8, linestyle="-.")
        axes[1].text(0.0, bound, f" abort bound |r| = {_f(bound)} rad/s", fontsize=7.0, va="bottom", color="red")
    for sign in (1, -1):
        axes[5].axhline(sign, color="red", linewidth=0.8, linestyle="-.")
    axes[5].text(0.0, 1.0, " point of no return: beyond ±1 no |δ| <= δ_max brings z back", fontsize=7.0,
                 va="bottom", color="red")
    mode_limit = min(mode_span, 4.0) * 1.15
    axes[5].set_ylim(-mode_limit, mode_limit)
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.975), fontsize=7.5, ncol=1,
               frameon=False)
    axes[3].legend(loc="upper right", fontsize=6.5, ncol=2)
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(0.0, shown)
    for ax in axes:
        ax.grid(True, linewidth=0.3)
    fig.suptitle("Fig. 8 spline, proposed gain: each condition's run up to its abort", fontsize=9.0, y=0.995)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.955))
    path = Path(path)
    save_figure(fig, path)
    plt.close(fig)
    return path


# ---------------------------------------------------------------- section
def fig8_diagnosis_section(out_dir, *, quick: bool = False, frozen: Mapping | None = None,
                           seed: int | None = None, figure: bool = True) -> dict:
    """``results.json`` ``fig8_diagnosis``: run both conditions, diagnose, draw :data:`FIGURE_FILE` in ``out_dir``.

    Parameters
    ----------
    out_dir : the directory of results.json (the figure goes there).
    quick : fewer bisection steps of the K_ψ boundary.
    frozen : the frozen tuning (default :func:`study.paper.tuning.load_frozen`); seed default ``SEEDS[0]``.
    figure : draw the figure (``entry["figure"]`` is then its file name, else None).
    """
    setups = _setups(frozen, seed)
    runs = {name: run_condition(name, setups[name]) for name in CONDITION_NAMES}
    entry = diagnose(runs, quick=quick)
    from study.paper.tuning import SEEDS

    entry["seed"] = int(SEEDS[0] if seed is None else seed)
    entry["figure"] = None
    if figure:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        entry["figure"] = divergence_figure(entry, out_dir / FIGURE_FILE).name
    return entry
