"""The discussion paragraph under each panel of Figs. 5-9 (templated text, numbers from results.json).

Each discussion has up to three parts:

1. what the panel shows (:data:`PANEL_TEXT`, no numbers);
2. the key numbers of the run (:data:`PANEL_METRICS`, read from results.json
   ``scenarios.<condition>.<scenario>.<controller>``; angles in rad as stored,
   with degrees in brackets);
3. the paper's statement about the panel and our verdict (the claims of
   results.json whose ``figure`` is the panel, e.g. ``"6a"``, or the figure).

Nothing here is a typed-in result: change results.json and the text follows.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from study.paper.claims import metric_label
from study.report.base import CONTROLLER_TEXT
from study.report.figures import DIFFERENCE_BASELINE, DIFFERENCE_CONTROLLERS, FIGURES, metric_window, window_text
from study.report.format import esc, labelled_value, num

__all__ = ["PANEL_TEXT", "PANEL_METRICS", "WINDOW_METRICS", "panel_discussion", "metric_values_text", "claims_text",
           "window_claims", "difference_discussion", "anfsmc_circle_offset"]

#: What each panel shows (figure id, panel letter) -> text.
PANEL_TEXT = {
    ("fig5", "a"): "Depth against time over the depth-step schedule, with the desired depth dotted.",
    ("fig5", "b"): "The stern-plane angle each controller commands over the depth steps.",
    ("fig5", "c"): "Pitch rate over the depth steps.",
    ("fig5", "d"): "Depth error z − z<sub>D</sub> over the depth steps.",
    ("fig6", "a"): "Depth against time on the sinusoidal depth path, desired depth dotted.",
    ("fig6", "b"): "Stern-plane angle on the sine; the y-axis shows the tracking part (after the dive from "
                   "the start) and the inset the first seconds at full scale.",
    ("fig6", "c"): "Pitch rate on the sine; the y-axis shows the tracking part and the inset the start.",
    ("fig6", "d"): "Depth error on the sine.",
    ("fig7", "a"): "Yaw against time over the heading-step schedule, desired yaw dotted.",
    ("fig7", "b"): "Rudder angle over the heading steps.",
    ("fig7", "c"): "Yaw rate over the heading steps.",
    ("fig7", "d"): "Yaw error ψ − ψ<sub>D</sub> over the heading steps.",
    ("fig8", "a"): "Plan view of the spline mission: the desired path (dashed) as far as the vehicles got, "
                   "start (○) and end (■) of each run, and the approach enlarged in the inset.",
    ("fig8", "b"): "Rudder angle on the spline.",
    ("fig8", "c"): "Along-track (x-axis) path error on the spline.",
    ("fig8", "d"): "Cross-track (y-axis) path error on the spline.",
    ("fig9", "a"): "The 3D circle: tracks of every controller with the desired path drawn on top (dashed).",
    ("fig9", "b"): "Rudder angle on the 3D circle.",
    ("fig9", "c"): "Stern-plane angle on the 3D circle; ANFSMC is drawn thin and underneath, as it chatters.",
    ("fig9", "d"): "Depth against time on the 3D circle (our panel: the depth claim of Fig. 9a needs it, "
                   "the 3D view cannot resolve centimetres).",
}

#: Metrics quoted per panel, in order.
PANEL_METRICS: dict[tuple[str, str], tuple[str, ...]] = {
    ("fig5", "a"): ("settling_time_s", "final_abs_error"),
    ("fig5", "b"): ("max_abs_fin_rad", "fin_rate_rms_after_transient_rad_s"),
    ("fig5", "c"): ("pitch_rate_rms_after_transient",),
    ("fig5", "d"): ("final_abs_error", "worst_vertex_final_abs_error"),
    ("fig6", "a"): ("rms_after_transient", "periodic_error_amplitude_m"),
    ("fig6", "b"): ("control_energy", "max_abs_fin_rad"),
    ("fig6", "c"): ("pitch_rate_rms_after_transient",),
    ("fig6", "d"): ("periodic_error_amplitude_m", "settling_time_s"),
    ("fig7", "a"): ("settling_time_s", "final_abs_error"),
    ("fig7", "b"): ("max_abs_fin_rad", "control_energy"),
    ("fig7", "c"): ("iae", "max_abs_error"),
    ("fig7", "d"): ("final_abs_error", "worst_vertex_final_abs_error"),
    ("fig8", "a"): ("cross_track_rms_after_transient_m", "max_cross_track_after_transient_m"),
    ("fig8", "b"): ("control_energy", "max_abs_fin_rad"),
    ("fig8", "c"): ("final_along_track_error_m",),
    ("fig8", "d"): ("final_cross_track_error_m", "cross_track_rms_after_transient_m"),
    ("fig9", "a"): ("cross_track_rms_after_transient_m", "final_cross_track_error_m"),
    ("fig9", "b"): ("rudder_energy", "max_abs_fin_rad"),
    ("fig9", "c"): ("stern_energy",),
    ("fig9", "d"): ("depth_settling_time_s", "max_depth_error_after_transient_m"),
}

#: Quoted when a run lacks every metric of its panel.
FALLBACK_METRICS = ("iae_after_transient", "iae", "control_energy")

_NEVER = {"settling_time_s": "never settled", "depth_settling_time_s": "never entered the band for good",
          "periodic_settling_time_s": "never settled"}


def _label(scenario: str, metric: str) -> str:
    return metric_label(scenario, metric)


def _value_text(scenario: str, metric: str, value) -> str:
    if value is None:
        return _NEVER.get(metric, "no value (the run gives none)")
    if isinstance(value, bool):
        return "yes" if value else "no"
    label = _label(scenario, metric)
    if abs(float(value)) < 1e-9 and label.endswith(("[rad]", "[rad/s]", "[m]")):
        return num(value) + " (zero to rounding)"
    return labelled_value(value, label)


def _strip_unit(label: str) -> str:
    """"settling time [s]" -> ("settling time", "s")."""
    if label.endswith("]") and " [" in label:
        text, unit = label[:-1].rsplit(" [", 1)
        return text, unit
    return label, ""


def metric_values_text(runs: Mapping, scenario: str, metric: str, controllers: Sequence[str],
                       names: Mapping[str, str]) -> str:
    """"settling time: proposed 61.5 s, ANFSMC 80 s" (failed runs named once elsewhere)."""
    label, unit = _strip_unit(_label(scenario, metric))
    items = []
    for controller in controllers:
        metrics = runs.get(controller) or {}
        if metrics.get("failed") or metric not in metrics:
            continue
        text = _value_text(scenario, metric, metrics[metric])
        angle = text.endswith(")") and ("rad" in text)
        suffix = "" if angle or metrics[metric] is None or unit in ("", "count") else f" {esc(unit)}"
        if text.endswith("(zero to rounding)"):
            text, suffix = text.replace(" (zero to rounding)", f" {esc(unit)} (zero to rounding)"), ""
        items.append(f"{esc(names.get(controller, controller))} {text}{suffix}")
    return f"{esc(label[:1].upper() + label[1:])}: " + ", ".join(items) + "." if items else ""


def claims_text(claims: Sequence[Mapping], panel_key: str, condition: str, primary: str = "paper") -> str:
    """The paper's statement(s) about ``panel_key`` (e.g. ``"6a"``) and our verdicts."""
    parts = []
    several = sum(1 for c in claims if str(c.get("figure", "")) == panel_key) > 1
    for claim in claims:
        if str(claim.get("figure", "")) != panel_key:
            continue
        quote = " ".join(str(claim.get("paper", "")).split())
        if len(quote) > 170:
            quote = quote[:167].rsplit(" ", 1)[0] + " …"
        entry = (claim.get("conditions") or {}).get(condition) or claim
        verdict = (entry.get("verdicts") or {}).get("proposed") or entry.get("verdict", "")
        headline = claim.get("headline", "")
        sensitivity = (claim.get("sensitivity") or {}).get("proposed") or {}
        grid = ""
        if sensitivity.get("points") and sensitivity.get("fraction_reproduced") is not None:
            grid = (f", {num(round(sensitivity['fraction_reproduced'] * sensitivity['points']))} of "
                    f"{num(sensitivity['points'])} grid points")
        tested = "" if several else f" Tested as “{esc(claim.get('statement', ''))}”:"
        parts.append(f"Paper: <q>{esc(quote)}</q>{tested} "
                     f"<b>{esc(verdict)}</b> here (over the sensitivity grid: {esc(headline)}"
                     f"{grid if ' of ' not in headline else ''}; "
                     f'<a href="#claim-{esc(claim.get("id", ""))}">ledger</a>).')
    return " ".join(parts)


def anfsmc_circle_offset(results: Mapping, condition: str = "paper") -> dict | None:
    """ANFSMC's steady cross-track offset on the circle, predicted from the outer loop.

    ANFSMC's integral sliding surface drives r to r_D = −K_ψ ψ_E exactly (law (29) without the ψ̇
    feed-forward), so circling at the path's yaw rate ψ̇_t = U/R needs ψ_E = −ψ̇_t/K_ψ; the
    guidance law (35) turns that heading offset into a cross-track offset y = χ tan(ψ̇_t/K_ψ)
    (look-ahead χ).  No plant coefficient enters.

    Returns ``{"heading_gain", "look_ahead", "radius", "speed", "predicted", "measured"}`` for the
    scenario run (ANFSMC's tuned K_ψ) or None if results.json lacks a value.
    """
    settings = (results.get("scenario_settings") or {}).get("fig9_circle_3d") or {}
    run = (((results.get("scenarios") or {}).get(condition) or {}).get("fig9_circle_3d") or {}).get("anfsmc") or {}
    outer = ((((results.get("controllers") or {}).get(condition) or {}).get("anfsmc") or {}).get("outer_gains")
             or {})
    gain = outer.get("heading_gain_per_s", settings.get("heading_gain_per_s"))
    needed = (settings.get("look_ahead_m"), settings.get("radius_m"), settings.get("speed_m_s"), gain,
              run.get("final_cross_track_error_m"))
    if any(v is None for v in needed) or run.get("failed"):
        return None
    chi, radius, speed, gain, measured = (float(v) for v in needed)
    return {"heading_gain": gain, "look_ahead": chi, "radius": radius, "speed": speed,
            "predicted": chi * math.tan(speed / radius / gain), "measured": abs(measured)}


#: The metrics read in the after-transient window from the signal a difference panel plots.
WINDOW_METRICS = {
    "depth_error": ("iae_after_transient", "ise_after_transient", "rms_after_transient",
                    "max_abs_error_after_transient"),
    "heading_error": ("iae_after_transient", "ise_after_transient", "rms_after_transient",
                      "max_abs_error_after_transient"),
    "cross_track_error": ("iae_after_transient", "ise_after_transient", "rms_after_transient",
                          "max_abs_error_after_transient", "cross_track_rms_after_transient_m",
                          "max_cross_track_after_transient_m"),
}


def window_claims(claims: Sequence[Mapping], figure: str, signal: str) -> list[Mapping]:
    """The claims with a check that compares a metric of ``signal`` in the after-transient window of
    ``figure``'s scenario with ANFSMC (from results.json's check values, keys "Fig. 6 <metric> anfsmc")."""
    number = FIGURES[figure].number
    metrics = WINDOW_METRICS.get(signal, ())
    found = []
    for claim in claims:
        keys = [key for check in claim.get("checks") or [] for key in (check.get("values") or {})]
        if any(key == f"Fig. {number} {metric} {DIFFERENCE_BASELINE}" for key in keys for metric in metrics):
            found.append(claim)
    return found


def difference_discussion(report, figure: str, letter: str, condition: str) -> str:
    """The discussion of a difference panel (ours − ANFSMC): what is plotted, the window (shaded), its
    integral as the difference of the IAE after the transient (results.json), and the claims decided in
    that window with their verdicts (or that none compares the figure with ANFSMC)."""
    spec = FIGURES[figure]
    panel = next(p for p in spec.panels if p.letter == letter)
    runs = report.get("scenarios", condition, spec.scenario, default={}) or {}
    names = CONTROLLER_TEXT
    settings = report.get("scenario_settings", spec.scenario, default={}) or {}
    window = metric_window(spec.scenario, float(settings.get("duration_s") or math.inf))
    transient = settings.get("transient_s")
    what = {"depth_error": "|z − z<sub>D</sub>|", "heading_error": "|ψ − ψ<sub>D</sub>|",
            "cross_track_error": "|y<sub>f/t</sub>|"}.get(panel.signal, esc(panel.signal))
    drawn = [c for c in DIFFERENCE_CONTROLLERS if c in runs and not (runs[c] or {}).get("failed")]
    sentences = [f"{what} of {' and of '.join(esc(names.get(c, c)) for c in drawn) or 'ours'} minus {what} of "
                 f"{esc(names.get(DIFFERENCE_BASELINE, DIFFERENCE_BASELINE))}, against t; below zero ours has "
                 f"the smaller error. Shaded: the window the after-transient metrics read, "
                 f"{esc(window_text(window))}" + (f" (each step but its first {num(transient)} s, its transient)"
                                                  if len(window) > 1 and transient is not None else "")
                 + "; the curves are drawn there (and shortly before), which sets the y-scale."]
    base = runs.get(DIFFERENCE_BASELINE) or {}
    items = []
    for controller in drawn:
        ours, theirs = (runs[controller] or {}).get("iae_after_transient"), base.get("iae_after_transient")
        if isinstance(ours, (int, float)) and isinstance(theirs, (int, float)):
            label = metric_label(spec.scenario, "iae_after_transient")
            unit = _strip_unit(label)[1]
            items.append(f"{esc(names.get(controller, controller))} {labelled_value(ours, label)} − "
                         f"{labelled_value(theirs, label)} = {labelled_value(ours - theirs, label)} {esc(unit)}")
    if items:
        in_degrees = panel.ylabel.endswith("[deg]")
        sentences.append("The window's ∫Δ dt in the legend is the difference of the IAE after the transient "
                         f"(results.json, {esc(condition)} condition"
                         + ("; the legend gives it in deg·s" if in_degrees else "") + "): " + "; ".join(items) + ".")
    claims = window_claims(report.get("claims", default=[]) or [], figure, panel.signal)
    if claims:
        decided = []
        for claim in claims:
            entry = (claim.get("conditions") or {}).get(condition) or claim
            verdict = (entry.get("verdicts") or {}).get("proposed") or entry.get("verdict", "")
            where = str(claim.get("figure", ""))
            where = f"the claim on Figs. {where}" if "," in where else f"claim {where}"
            decided.append(f'<a href="#claim-{esc(claim.get("id", ""))}">{esc(where)}</a> '
                           f"(<b>{esc(verdict)}</b> for our gain)")
        sentences.append("Decided in this window by a comparison with ANFSMC: " + ", ".join(decided) + ".")
    else:
        sentences.append(f"No claim compares Fig. {spec.number} with ANFSMC (the paper shows the proposed "
                         "controller alone; the ledger's checks of this figure are thresholds on it, see "
                         "panels a and d): the panel shows what the overlapping curves of panels a and d hide.")
    return " ".join(sentences)


def panel_discussion(report, figure: str, letter: str, condition: str) -> str:
    """The discussion of panel ``figure``+``letter`` under ``condition`` (HTML, 2-4 sentences)."""

    spec = FIGURES[figure]
    if next((p.kind for p in spec.panels if p.letter == letter), "") == "difference":
        return difference_discussion(report, figure, letter, condition)
    runs = report.get("scenarios", condition, spec.scenario, default={}) or {}
    controllers = [c for c in spec.controllers if c in runs]
    sentences = [PANEL_TEXT.get((figure, letter), "")]
    quoted = 0
    for metric in PANEL_METRICS.get((figure, letter), ()):
        text = metric_values_text(runs, spec.scenario, metric, controllers, CONTROLLER_TEXT)
        if text:
            sentences.append(text)
            quoted += 1
    for metric in () if quoted else FALLBACK_METRICS:     # the run lacks the panel's own metrics
        text = metric_values_text(runs, spec.scenario, metric, controllers, CONTROLLER_TEXT)
        if text:
            sentences.append(text)
            break
    failed = [c for c in controllers if (runs.get(c) or {}).get("failed")]
    if failed and letter == spec.panels[0].letter:
        sentences.append("Not drawn, as its run was aborted: " + "; ".join(
            f"{esc(CONTROLLER_TEXT.get(c, c))} ({esc(runs[c].get('error', ''))})" for c in failed) + ".")
    elif failed:
        sentences.append("Not drawn: " + ", ".join(esc(CONTROLLER_TEXT.get(c, c)) for c in failed)
                         + " (aborted, see panel a).")
    claims = report.get("claims", default=[]) or []
    text = claims_text(claims, f"{spec.number}{letter}", condition)
    if not text and letter == spec.panels[0].letter:
        text = claims_text(claims, str(spec.number), condition)
    if text:
        sentences.append(text)
    elif not any(str(c.get("figure", "")).startswith(str(spec.number)) and
                 str(c.get("figure", "")) == f"{spec.number}{letter}" for c in claims):
        sentences.append("The paper makes no separate claim about this panel.")
    if figure == "fig9" and letter == "a":
        offset = anfsmc_circle_offset(report.results, condition)
        if offset:
            sentences.append(
                f"ANFSMC ends {num(offset['measured'])} m off the circle: its outer loop's steady state, "
                f"χ tan(U/(R K<sub>ψ</sub>)) = {num(offset['predicted'], 3)} m with χ = {num(offset['look_ahead'])} m, "
                f"U = {num(offset['speed'])} m/s, R = {num(offset['radius'])} m and its K<sub>ψ</sub> = "
                f"{num(offset['heading_gain'])} 1/s (see <a href=\"#anfsmc-offset\">the explanation</a>).")
    return " ".join(s for s in sentences if s)
