"""The robustness section of the report as prose: method, numbered figures (Fig. R1, R2, ...) with a
discussion each, result tables with human labels, the two results that look like bugs explained, and
what the study means for the paper's ±10 % claim.

Every number is read from results.json ``robustness`` (and ``scenario_settings``, ``scenarios``,
``controllers`` where a comparison needs them); nothing is typed in.
"""

from __future__ import annotations

import math
from typing import Mapping

from study.paper.claims import metric_label
from study.report.base import (CONTROLLER_TEXT, ReportData, discussion_html, figure_html, generic_table,
                               missing_file_html, missing_html, png_figure, table_html, value_html)
from study.report.discussion import anfsmc_circle_offset
from study.report.figures import box_figure, ecdf_figure, figure_to_svg
from study.report.format import esc, num
from study.report.labels import LABELS, case_text, disturbance_outcomes, label, metric_text

__all__ = ["robustness_html", "sweep_facts", "anfsmc_offset_facts", "figure_items", "monte_carlo_samples_html",
           "auto_tables", "ROBUSTNESS_FIGURES", "SAME_IN_EVERY_DRAW", "PREDICTION_TOLERANCE"]

#: Numbered robustness figures: (results.json figures key, number, short title).
ROBUSTNESS_FIGURES = (
    ("sweep", "R1", "Uncertainty sweep"),
    ("monte_carlo_box_fig9_circle_3d", "R2", "Monte Carlo on the 3D circle: distributions"),
    ("monte_carlo_ecdf_fig9_circle_3d", "R3", "Monte Carlo on the 3D circle: CDFs"),
    ("monte_carlo_box_fig5_depth_steps", "R4", "Monte Carlo on the depth steps: distributions"),
    ("monte_carlo_ecdf_fig5_depth_steps", "R5", "Monte Carlo on the depth steps: CDFs"),
    ("disturbances", "R6", "Disturbances on the 3D circle"),
)


def _cname(controller: str) -> str:
    return esc(CONTROLLER_TEXT.get(controller, controller))


def _pct(fraction) -> str:
    return "—" if fraction is None else f"{num(100.0 * float(fraction), 3)} %"


def _interval(record: Mapping, key: str):
    """The 95 % interval ``record[key + "_ci95"]`` if results.json has one, else None."""
    interval = record.get(f"{key}_ci95")
    return interval if isinstance(interval, (list, tuple)) and len(interval) == 2 and None not in interval else None


def _pct_ci(stats: Mapping, key: str) -> str:
    """"99.1 % (98.3-99.5 %)" of a fraction with its 95 % interval when results.json has one."""
    interval = _interval(stats, key)
    text = _pct(stats.get(key))
    return text if interval is None else text + f" ({num(100.0 * interval[0], 3)}–{num(100.0 * interval[1], 3)} %)"


def _quantile_ci(summary: Mapping, key: str) -> str:
    """A median or 95th percentile with its 95 % interval when results.json has one."""
    interval = _interval(summary, key)
    text = num(summary.get(key))
    return text if interval is None else text + f" [{num(interval[0])}, {num(interval[1])}]"


def _cases(monte_carlo: Mapping) -> list[Mapping]:
    return [c for c in monte_carlo.get("cases") or [] if isinstance(c, Mapping)]


def _case(monte_carlo: Mapping, mission: str, percent: float) -> Mapping | None:
    for case in _cases(monte_carlo):
        if case.get("mission") == mission and case.get("p_percent") is not None \
                and math.isclose(float(case["p_percent"]), float(percent)):
            return case
    return None


# ----------------------------------------------------------------------
def _method_html(section: Mapping, results: Mapping) -> str:
    mc = section.get("monte_carlo") or {}
    sweep = section.get("sweep") or {}
    disturbances = section.get("disturbances") or {}
    items = []
    set_up = _setup_html(section, results)
    if set_up:
        items.append(set_up)
    if mc:
        coefficients = mc.get("coefficients") or []
        percents = sorted({float(c["p_percent"]) for c in _cases(mc) if c.get("p_percent") is not None})
        missions = list(dict.fromkeys(c.get("mission") for c in _cases(mc)))
        bounds = mc.get("success_bounds") or {}
        items.append(
            f"<b>Monte Carlo.</b> {num(mc.get('n'))} draws (seed {num(mc.get('seed'))}) of the "
            f"{len(coefficients)} hydrodynamic coefficients ({esc(', '.join(coefficients))}): "
            f"{esc(mc.get('distribution', ''))}. Uncertainty levels ±"
            + " %, ±".join(num(p) for p in percents) + " %; missions "
            + ", ".join(esc(label(m)) for m in missions) + ". "
            "Each draw flies the whole mission on the same closed loop as the figures (the Drake Diagram, "
            "compiled for batches and checked against Drake's own simulator below; implementation in the "
            '<a href="#environment">environment</a>). '
            f"Statistics: {esc(mc.get('statistics', ''))}. "
            + _intervals_text(mc.get("intervals")) +
            "A draw <i>completes</i> if it is never aborted ("
            + esc(bounds.get("all_missions", "")) + "); it <i>succeeds</i> if, in addition, "
            + "; ".join(f"{esc(label(k))}: {esc(v)}" for k, v in bounds.items() if k != "all_missions") + ".")
        check = _drake_check(section)
        if check:
            items.append(check)
    if sweep:
        planes = [p for p in ("vertical", "horizontal") if p in sweep]
        first = sweep[planes[0]] if planes else {}
        items.append(
            "<b>Uncertainty sweep.</b> For each plane and each p of "
            + ", ".join(num(p) for p in first.get("percent", [])) + " % on the plane's two added-mass "
            "coefficients, the robust LMI is re-solved at p (a new gain per p) and its closed loop checked at "
            "the four polytope vertices; the gain designed at 10 % and the printed gain are checked at the same "
            "vertices. Both designed gains then fly the plane's nonlinear mission at the four vertices ("
            + "; ".join(f"{esc(label(p))}: {esc(label(sweep[p].get('mission', '')))}, "
                        f"{num(sweep[p].get('duration_s'))} s" for p in planes) + ").")
    if disturbances:
        cases = disturbances.get("cases") or {}
        items.append(
            f"<b>Disturbances.</b> The {esc(label(disturbances.get('mission', '')))} mission, "
            f"{num(disturbances.get('duration_s'))} s, on the nominal vehicle, in "
            f"{esc(disturbances.get('simulator', ''))}; cases: "
            + "; ".join(f"{esc(case_text(n))} ({esc(c.get('description', ''))})" for n, c in cases.items())
            + f". Success: {esc(disturbances.get('success_bounds', ''))}.")
    return "<h3 id=\"robustness-method\">Method</h3>" + "".join(f"<p>{i}</p>" for i in items)


_OUTER_SYMBOLS = (("depth_gain_per_m", "K<sub>p</sub>", "1/m"), ("approach_angle_rad", "θ<sub>G</sub>", "rad"),
                  ("heading_gain_per_s", "K<sub>ψ</sub>", "1/s"))


def setup_records(section: Mapping) -> dict:
    """``{controller: record}`` of what the robustness runs flew (results.json ``robustness.setups``, else the
    records in the first Monte Carlo case), each with ``gains``, ``outer_gains``, ``ledger`` ..."""
    records = section.get("setups")
    if isinstance(records, Mapping) and records:
        return {name: r for name, r in records.items() if isinstance(r, Mapping)}
    for case in _cases(section.get("monte_carlo") or {}):
        found = {name: stats for name, stats in (case.get("controllers") or {}).items()
                 if isinstance(stats, Mapping) and "outer_gains" in stats}
        if found:
            return found
    return {}


def _condition_of(section: Mapping) -> str | None:
    for source in (section, section.get("monte_carlo") or {}, section.get("sweep") or {},
                   section.get("disturbances") or {}):
        if isinstance(source, Mapping) and isinstance(source.get("condition"), str):
            return source["condition"]
    return None


def _setup_html(section: Mapping, results: Mapping) -> str:
    """Which set-up the runs fly: the condition and the ledger's tuned controllers (with their numbers)."""
    condition = _condition_of(section)
    records = setup_records(section)
    if condition is None and not records:
        return ""
    fins = ((results.get("conditions") or {}).get(condition) or {}).get("fins_text") if condition else None
    rows = []
    for name, record in records.items():
        parts = []
        for plane, K in (record.get("gains") or {}).items():
            parts.append(f"{esc(label(plane))} K = [{', '.join(num(k) for k in K)}]")
        outer = record.get("outer_gains") or {}
        parts += [f"{sym} = {num(outer[key])} {unit}" for key, sym, unit in _OUTER_SYMBOLS if key in outer]
        if record.get("max_yaw_rate_rad_s") is not None:
            parts.append(f"r<sub>max</sub> = {num(record['max_yaw_rate_rad_s'])} rad/s")
        if record.get("anfsmc_gains"):
            parts.append("its tuned channel gains (results.json robustness.setups.anfsmc.anfsmc_gains)")
        text = f"{_cname(name)}: " + ", ".join(parts)
        if record.get("ledger") is False:
            text += f" — {esc(record.get('reason', 'not in the ledger'))}"
        rows.append(text)
    where = f"condition “{esc(condition)}”" if condition else "one condition"
    return (f"<b>Set-up.</b> Every run of this section (Monte Carlo, uncertainty sweep, disturbances) flies the "
            f"ledger's tuned controllers of {where}"
            + (f" (fins: {esc(fins)})" if fins else "")
            + ", the same controllers as Figs. 5-9 under that condition (results.json controllers): tuned "
            "state-feedback gains, outer gains, ANFSMC's channel gains and the corrected laws with their tuned "
            "yaw-rate limit. The uncertainty sweep's gain re-designed at each p uses the proposed controller's "
            "tuned weights, and both sweep gains fly with its tuned outer gains"
            + (". As flown: " + "; ".join(rows) + "." if rows else "."))


def _intervals_text(intervals) -> str:
    if not isinstance(intervals, Mapping) or not intervals:
        return ""
    # The descriptions end with the results.json keys they fill ("...: keys success_fraction_ci95, ..."):
    # the page shows the intervals next to their values instead.
    parts = [f"{esc(label(k))}: {esc(v.split(': keys ')[0])}" for k, v in intervals.items()
             if k != "confidence" and isinstance(v, str)]
    level = intervals.get("confidence")
    return (f"Intervals ({num(100.0 * level)} %" if level is not None else "Intervals (") + "): " \
        + "; ".join(parts) + ". "


def _drake_check(section: Mapping) -> str:
    """The batch integrator against Drake's simulator: the nominal vehicle of the disturbance study
    (Drake Simulator) next to the Monte Carlo medians at the smallest p."""
    mc = section.get("monte_carlo") or {}
    none = (((section.get("disturbances") or {}).get("cases") or {}).get("none") or {}).get("controllers") or {}
    cases = [c for c in _cases(mc) if c.get("mission") == "fig9_circle_3d"]
    if not none or not cases:
        return ""
    case = min(cases, key=lambda c: float(c.get("p_percent") or 0))
    key = "cross_track_rms_after_transient_m"
    rows = []
    for controller, stats in (case.get("controllers") or {}).items():
        nominal = (none.get(controller) or {}).get(key)
        median = ((stats.get(key) or {}) if isinstance(stats.get(key), Mapping) else {}).get("median")
        if nominal is not None and median is not None:
            apart = 100.0 * abs(median - nominal) / max(abs(nominal), 1e-12)
            rows.append(f"{_cname(controller)} {num(nominal)} m vs {num(median)} m ({num(apart, 2)} % apart)")
    if not rows:
        return ""
    return ("<b>Check against Drake.</b> results.json holds no run of the batch integrator on the nominal vehicle; "
            f"the closest comparison is the 3D circle on the nominal vehicle in Drake's simulator (disturbance case "
            f"“{esc(case_text('none'))}”) against the batch integrator's median over the ±{num(case.get('p_percent'))} "
            f"% draws, {esc(metric_text(key))}: " + "; ".join(rows) + ". Where a metric hardly depends on the "
            "coefficients the two agree; where it does (the corrected laws' offset), the median of the perturbed "
            "draws differs from the nominal run, as it should.")


# ----------------------------------------------------------------------
def sweep_facts(sweep: Mapping) -> dict:
    """Per plane: the IAE of the gain re-designed at each p and of the fixed 10 % gain at the first and
    last p, and the gains per p if results.json records them (``gains``)."""
    facts = {}
    for plane, data in sweep.items():
        if not isinstance(data, Mapping) or not data.get("percent"):
            continue
        p = data["percent"]
        at_p = data.get("worst_vertex_iae") or []
        at_10 = data.get("gain_10_worst_vertex_iae") or []
        real = data.get("worst_vertex_max_real") or []
        facts[plane] = {"p": (p[0], p[-1]), "iae_at_p": (at_p[0], at_p[-1]) if at_p else None,
                        "iae_at_10": (at_10[0], at_10[-1]) if at_10 else None,
                        "max_real_at_p": (real[0], real[-1]) if real else None,
                        "gain_10": data.get("gain_10"), "gains": data.get("gains"),
                        "metric": data.get("metric", ""), "margin": data.get("margin_percent"),
                        "capped": data.get("margin_capped_by_model")}
    return facts


def _sweep_discussion(sweep: Mapping) -> str:
    parts = []
    for plane, f in sweep_facts(sweep).items():
        text = f"{esc(label(plane)).capitalize()}: the LMI stays feasible up to p = {num(f['margin'])} %" + (
            " (the model's own limit)" if f["capped"] else "") + "."
        if f["iae_at_p"] and f["iae_at_10"] and None not in f["iae_at_p"] + f["iae_at_10"]:
            unit = f["metric"].rsplit("[", 1)[-1].rstrip("]") if "[" in f["metric"] else ""
            text += (f" From p = {num(f['p'][0])} % to {num(f['p'][1])} % the worst-vertex IAE of the gain "
                     f"re-designed at p goes from {num(f['iae_at_p'][0])} to {num(f['iae_at_p'][1])} {esc(unit)}, "
                     f"that of the fixed 10 % gain from {num(f['iae_at_10'][0])} to {num(f['iae_at_10'][1])}.")
        parts.append(text)
    return " ".join(parts)


def _sweep_explanation(sweep: Mapping) -> str:
    """Why the worst-vertex IAE falls as p rises (it is the re-designed gain, not the plant), when it
    falls in every plane; otherwise how it moves, without the explanation."""
    facts = sweep_facts(sweep)
    if not facts:
        return ""
    rows, falls = [], []
    for plane, f in facts.items():
        if not (f["iae_at_p"] and f["iae_at_10"]) or None in f["iae_at_p"] + f["iae_at_10"]:
            continue
        fall = 100.0 * (f["iae_at_p"][0] - f["iae_at_p"][1]) / f["iae_at_p"][0]
        falls.append(fall > 0)
        flat = 100.0 * (f["iae_at_10"][1] - f["iae_at_10"][0]) / f["iae_at_10"][0]
        text = (f"<li>{esc(label(plane)).capitalize()}: the re-designed gain's worst-vertex IAE "
                f"{'falls' if fall > 0 else 'rises'} by "
                f"{num(abs(fall), 3)} % ({num(f['iae_at_p'][0])} → {num(f['iae_at_p'][1])}); the fixed 10 % gain "
                f"(K = [{', '.join(num(k) for k in f['gain_10'] or [])}]) at the same, ever wider vertices changes "
                f"by {num(flat, 2)} % ({num(f['iae_at_10'][0])} → {num(f['iae_at_10'][1])}).")
        designed = [g for g in (f["gains"] or []) if g]    # None where the LMI was infeasible
        if len(designed) >= 2:
            first, last = designed[0], designed[-1]
            text += (f" The re-designed gain goes from [{', '.join(num(k) for k in first)}] at p = "
                     f"{num(f['p'][0])} % to [{', '.join(num(k) for k in last)}] at {num(f['p'][1])} %.")
        if f["max_real_at_p"] and fall > 0:
            text += (f" Its slowest linear mode at the worst vertex does not speed up (Re λ from "
                     f"{num(f['max_real_at_p'][0])} to {num(f['max_real_at_p'][1])} 1/s): the smaller IAE is the "
                     "larger gain acting on the step transients.")
        elif f["max_real_at_p"]:
            text += (f" Its slowest linear mode at the worst vertex: Re λ from {num(f['max_real_at_p'][0])} to "
                     f"{num(f['max_real_at_p'][1])} 1/s.")
        rows.append(text + "</li>")
    if not rows:
        return ""
    if not all(falls):
        return ('<h3 id="sweep-iae">How the worst-vertex IAE moves with p</h3><p>The sweep re-designs the gain at '
                "every p (the guaranteed-cost design for a wider polytope), and flies it, and the fixed 10 % gain, at "
                "the vertices of that p with the tuned outer gains and the fin servo of the set-up; the nonlinear "
                "IAE over the step schedule need not follow the linear design's cost:</p><ul>"
                + "".join(rows) + "</ul>")
    gains_note = ("" if any(f["gains"] for f in facts.values()) else
                  " (results.json does not record the re-designed gains per p; tests/test_report_explanations.py "
                  "re-solves the LMI at the end points of the sweep and checks that every entry of K grows in "
                  "magnitude)")
    return ('<h3 id="sweep-iae">Why the worst-vertex IAE falls as p rises</h3><p>Not a bug. The sweep re-designs '
            "the gain at every p, and the guaranteed-cost design for a wider polytope is a higher-gain loop"
            f"{gains_note}, whose error integral over the step schedule is smaller, although the vertices are "
            "further from the nominal model. With the gain held fixed the IAE hardly moves, so the plant at the "
            "vertices is not easier to control:</p><ul>" + "".join(rows) + "</ul>")


# ----------------------------------------------------------------------
def anfsmc_offset_facts(results: Mapping) -> dict | None:
    """ANFSMC's cross-track offset on the circle in the Monte Carlo, the nominal Drake run and the
    scenario run, with the outer loop's prediction χ tan(U/(R K_ψ)) for each K_ψ used."""

    section = results.get("robustness") or {}
    settings = (results.get("scenario_settings") or {}).get("fig9_circle_3d") or {}
    # The K_ψ the Monte Carlo's ANFSMC flew: its record (the ledger's tuned value), else the scenario's field.
    flown = ((setup_records(section).get("anfsmc") or {}).get("outer_gains") or {}).get("heading_gain_per_s")
    needed = [settings.get(k) for k in ("look_ahead_m", "radius_m", "speed_m_s")] + [
        flown if flown is not None else settings.get("heading_gain_per_s")]
    if any(v is None for v in needed):
        return None
    chi, radius, speed, default_gain = (float(v) for v in needed)
    key = "cross_track_rms_after_transient_m"
    draws = []
    for case in _cases(section.get("monte_carlo") or {}):
        stats = (case.get("controllers") or {}).get("anfsmc") or {}
        summary = stats.get(key)
        if case.get("mission") == "fig9_circle_3d" and isinstance(summary, Mapping):
            draws.append({"p": case.get("p_percent"), "median": summary.get("median"), "p95": summary.get("p95"),
                          "n": stats.get("n"), "success": stats.get("success_fraction")})
    nominal = ((((section.get("disturbances") or {}).get("cases") or {}).get("none") or {}).get("controllers")
               or {}).get("anfsmc", {}).get(key)
    return {"look_ahead": chi, "radius": radius, "speed": speed, "default_gain": default_gain,
            "gain_source": "tuned" if flown is not None else "scenario default",
            "predicted_default": chi * math.tan(speed / radius / default_gain), "monte_carlo": draws,
            "drake_nominal": nominal, "scenario": anfsmc_circle_offset(results)}


#: The explanation of ANFSMC's offset is shown when the data bear it out: at the smallest level the 95th
#: percentile within this fraction of the median (the same value in every draw), and the median within
#: :data:`PREDICTION_TOLERANCE` of the prediction.
SAME_IN_EVERY_DRAW = 0.01
PREDICTION_TOLERANCE = 0.03


def _offset_gap_text(first: Mapping | None, predicted: float) -> str:
    """Why the explanation is not shown: the spread over the draws and the gap to the prediction."""
    if first is None or first.get("median") is None:
        return "No Monte Carlo draw completed the circle, so the prediction cannot be checked."
    parts = []
    if first.get("p95") is not None:
        spread = 100.0 * (first["p95"] - first["median"]) / abs(first["median"])
        parts.append(f"at ±{num(first['p'])} % the 95th percentile is {num(spread, 2)} % above the median")
    gap = 100.0 * (first["median"] - predicted) / abs(predicted)
    parts.append(f"the median is {num(gap, 2)} % from the prediction")
    return ("Not the same offset in every draw at the predicted value (" + "; ".join(parts) + "), so this run "
            "does not show a coefficient-free offset.")


def _anfsmc_explanation(results: Mapping) -> str:
    facts = anfsmc_offset_facts(results)
    if not facts or not facts["monte_carlo"]:
        return ""
    draws = [d for d in facts["monte_carlo"] if d["median"] is not None]
    first = draws[0] if draws else None
    predicted = facts["predicted_default"]
    if first is None or first["p95"] is None or abs(first["p95"] - first["median"]) > SAME_IN_EVERY_DRAW * abs(
            first["median"]) or abs(first["median"] - predicted) > PREDICTION_TOLERANCE * abs(predicted):
        # The data do not show one offset for every draw at the predicted value: the numbers, no explanation.
        return ('<h3 id="anfsmc-offset">ANFSMC\'s cross-track offset on the circle</h3><p>The steady state of '
                "ANFSMC's outer loop with r tracking r<sub>D</sub> exactly would be the offset χ tan(U/(R "
                f"K<sub>ψ</sub>)) = {num(predicted)} m (K<sub>ψ</sub> = {num(facts['default_gain'])} 1/s, "
                f"{'tuned' if facts.get('gain_source') == 'tuned' else 'the scenario default'}). Measured: "
                + "; ".join(f"±{num(d['p'])} %: median {num(d['median'])} m, 95th percentile {num(d['p95'])} m"
                            for d in draws)
                + (f"; nominal vehicle in Drake's simulator {num(facts['drake_nominal'])} m"
                   if facts["drake_nominal"] is not None else "")
                + ". " + _offset_gap_text(first, predicted) + "</p>")
    mc = ""
    if first:
        mc = (f"±{num(first['p'])} %: median {num(first['median'])} m, 95th percentile {num(first['p95'])} m — "
              "the same in every draw, whatever the coefficients, as the prediction says")
        for d in draws[1:]:
            mc += (f"; ±{num(d['p'])} %: median {num(d['median'])} m again, while the 95th percentile, "
                   f"{num(d['p95'])} m, comes from the draws that fail (ANFSMC succeeds in {_pct(d['success'])} of "
                   "them)")
    text = ('<h3 id="anfsmc-offset">Why ANFSMC ends at the same offset from the circle in every draw</h3>'
            "<p>Not a bug: it is the steady state of ANFSMC's outer loop, and no plant coefficient enters it. "
            "ANFSMC's integral sliding surface drives the yaw rate r to r<sub>D</sub> exactly, and r<sub>D</sub> = "
            "−K<sub>ψ</sub> ψ<sub>E</sub> (law (29) without the ψ̇ feed-forward). Circling at the path's yaw rate "
            "ψ̇<sub>t</sub> = U/R therefore needs a heading error ψ<sub>E</sub> = −ψ̇<sub>t</sub>/K<sub>ψ</sub>, and "
            "the guidance law (35) holds that heading error only at the cross-track offset y = χ tan(ψ̇<sub>t</sub>/"
            f"K<sub>ψ</sub>). With the mission's χ = {num(facts['look_ahead'])} m, U = {num(facts['speed'])} m/s, "
            f"R = {num(facts['radius'])} m and the Monte Carlo's K<sub>ψ</sub> = {num(facts['default_gain'])} 1/s "
            + ("(ANFSMC's tuned value, the set-up flown)" if facts.get("gain_source") == "tuned" else
               "(the scenario's default)")
            + f", the prediction is {num(facts['predicted_default'])} m. Measured:</p><ul>"
            f"<li>Monte Carlo cross-track RMS after the transient, {mc};</li>")
    if facts["drake_nominal"] is not None:
        text += (f"<li>nominal vehicle in Drake's simulator (disturbance case “{esc(case_text('none'))}”): "
                 f"{num(facts['drake_nominal'])} m;</li>")
    scenario = facts["scenario"]
    if scenario:
        text += (f"<li>the Fig. 9 scenario run, with ANFSMC's tuned K<sub>ψ</sub> = {num(scenario['heading_gain'])} "
                 f"1/s: {num(scenario['measured'])} m against a prediction of {num(scenario['predicted'], 3)} m — "
                 "the offset follows 1/K<sub>ψ</sub>.</li>")
    text += ("</ul><p>The prediction neglects the sway of the vehicle on the circle, hence the percent-level "
             "difference. tests/test_report_explanations.py runs the circle with ANFSMC at two K<sub>ψ</sub> and "
             "with perturbed coefficients and checks both statements. The proposed loops, which do not integrate "
             "the yaw-rate error, settle at a larger offset that does depend on the plant.</p>")
    return text


# ----------------------------------------------------------------------
def _mc_discussion(monte_carlo: Mapping, mission: str) -> str:
    cases = sorted([c for c in _cases(monte_carlo) if c.get("mission") == mission],
                   key=lambda c: float(c.get("p_percent") or 0))
    if not cases:
        return ""
    parts = []
    for case in cases:
        stats = case.get("controllers") or {}
        items = []
        for controller, s in stats.items():
            items.append(f"{_cname(controller)} {_pct_ci(s, 'success_fraction')}"
                         + (f" ({num(s.get('n_completed'))} of {num(s.get('n'))} completed)"
                            if s.get("completed_fraction") != s.get("success_fraction") else ""))
        parts.append(f"At ±{num(case.get('p_percent'))} % the draws succeed for " + ", ".join(items) + ".")
    never = [c for c, s in (cases[0].get("controllers") or {}).items() if s.get("n_completed") == 0]
    if never:
        text = ", ".join(_cname(c) for c in never)
        parts.append(text[:1].upper() + text[1:] + " completes no draw, so it has no curve.")
    return " ".join(parts)


def _mc_medians(monte_carlo: Mapping, mission: str) -> str:
    metrics = list((monte_carlo.get("metrics") or {}).keys())
    cases = sorted([c for c in _cases(monte_carlo) if c.get("mission") == mission],
                   key=lambda c: float(c.get("p_percent") or 0))
    parts = []
    for metric in metrics:
        if not any(isinstance(s.get(metric), Mapping) for c in cases for s in (c.get("controllers") or {}).values()):
            continue
        for case in cases:
            items = [f"{_cname(c)} {num(s[metric]['median'])} ({num(s[metric]['p95'])})"
                     for c, s in (case.get("controllers") or {}).items()
                     if isinstance(s.get(metric), Mapping) and s[metric].get("median") is not None]
            if items:
                parts.append(f"{esc(metric_text(metric))[:1].upper()}{esc(metric_text(metric))[1:]}, median (95th "
                             f"percentile) at ±{num(case.get('p_percent'))} %: " + ", ".join(items) + ".")
        break       # the first metric the mission reports
    parts.append("A curve that ends below 1 is a controller with aborted draws.")
    return " ".join(parts)


def _disturbance_discussion(disturbances: Mapping) -> str:
    cases = disturbances.get("cases") or {}
    parts = []
    key = "cross_track_rms_after_transient_m"
    for name in ("none", "combined"):
        runs = (cases.get(name) or {}).get("controllers") or {}
        values = [f"{_cname(c)} {num(r[key])} m" for c, r in runs.items() if r.get(key) is not None]
        if values:
            parts.append(f"{esc(metric_text(key))[:1].upper()}{esc(metric_text(key))[1:].rsplit(' [', 1)[0]}, "
                         f"{esc(case_text(name))}: " + ", ".join(values) + ".")
    outcomes = disturbance_outcomes(disturbances)
    for name, case in cases.items():
        controllers = case.get("controllers") or {}
        ok = [c for c in controllers if outcomes[name][c] == "success"]
        outside = [c for c in controllers if outcomes[name][c] == "outside"]
        aborted = [(c, r.get("failure_time_s")) for c, r in controllers.items() if outcomes[name][c] == "aborted"]
        text = f"{esc(case_text(name)).capitalize()}: {len(ok)} of {len(controllers)} succeed" + (
            " (" + ", ".join(_cname(c) for c in ok) + ")" if ok else "")
        if outside:
            text += "; completed outside the success bounds: " + ", ".join(_cname(c) for c in outside)
        if aborted:
            text += "; aborted: " + ", ".join(f"{_cname(c)} at {num(t)} s" for c, t in aborted)
        parts.append(text + ".")
    return " ".join(parts)


def disturbance_outcome_caption(disturbances: Mapping) -> str:
    """What Fig. R6's markers mean and the success criterion, from results.json (HTML)."""
    bounds = str(disturbances.get("success_bounds") or "").replace("<=", "≤")
    outcomes = disturbance_outcomes(disturbances)
    runs = sum(len(v) for v in outcomes.values())
    succeeded = sum(o == "success" for v in outcomes.values() for o in v.values())
    return ("Outcome per run: ● success, the run completes"
            + (f" with {esc(bounds)}" if bounds else "") + "; a failure is ○, a run that completes outside "
            "these bounds, or ×, a run aborted on leaving the safety bounds. Under each case: how many of its "
            f"controllers succeed ({num(succeeded)} of {num(runs)} runs in all).")


def _figure_discussion(name: str, section: Mapping) -> str:
    mc = section.get("monte_carlo") or {}
    if name == "sweep":
        return _sweep_discussion(section.get("sweep") or {})
    if name.startswith("monte_carlo_box_"):
        return _mc_discussion(mc, name[len("monte_carlo_box_"):])
    if name.startswith("monte_carlo_ecdf_"):
        return _mc_medians(mc, name[len("monte_carlo_ecdf_"):])
    if name == "disturbances":
        return _disturbance_discussion(section.get("disturbances") or {})
    return ""


# ----------------------------------------------------------------------
def _mc_tables(monte_carlo: Mapping) -> str:
    parts = []
    metrics = list((monte_carlo.get("metrics") or {}).keys())
    for index, case in enumerate(_cases(monte_carlo)):
        controllers = case.get("controllers") or {}
        shown = [m for m in metrics if any(isinstance(s.get(m), Mapping) for s in controllers.values())]
        header = (["controller", label("n"), label("completed_fraction"), label("success_fraction")]
                  + [f"{esc(metric_text(m))}<br>median / 95th percentile"
                     + (" [95 % interval]" if any(isinstance((c.get(m) or {}), Mapping) and "median_ci95" in c.get(m)
                                                  for c in controllers.values()) else "") for m in shown]
                  + [label("failure_drivers") + " (correlation)"])
        rows = []
        for controller, s in controllers.items():
            row = [_cname(controller), num(s.get("n")), _pct_ci(s, "completed_fraction"),
                   _pct_ci(s, "success_fraction")]
            for m in shown:
                summary = s.get(m) or {}
                row.append("no draw completed" if summary.get("median") is None else
                           f"{_quantile_ci(summary, 'median')} / {_quantile_ci(summary, 'p95')}")
            drivers = s.get("failure_drivers") or []
            row.append(", ".join(f"{esc(d.get('coefficient', ''))} ({num(d.get('correlation'), 2)})"
                                 for d in drivers if isinstance(d, Mapping)) or "no failure")
            rows.append(row)
        parts.append(table_html(header, rows, f"robustness-mc-{index}",
                                f"Monte Carlo, {esc(label(case.get('mission', '')))}, ±{num(case.get('p_percent'))} %, "
                                f"{num(case.get('duration_s'))} s.", "metrics"))
    return "".join(parts)


def _sweep_table(sweep: Mapping) -> str:
    parts = []
    keys = ("percent", "feasible", "cost_bound", "worst_vertex_max_real", "gain_10_worst_vertex_max_real",
            "paper_gain_worst_vertex_max_real", "worst_vertex_iae", "gain_10_worst_vertex_iae", "vertex_failures",
            "gain_10_vertex_failures")
    for plane, data in sweep.items():
        if not isinstance(data, Mapping) or not data.get("percent"):
            continue
        columns = [k for k in keys if isinstance(data.get(k), list)]
        header = [esc(label(k)) + (f" ({esc(data.get('metric', ''))})" if k.endswith("_iae") else "")
                  for k in columns]
        rows = []
        for i in range(len(data["percent"])):
            row = []
            for k in columns:
                value = data[k][i] if i < len(data[k]) else None
                row.append(("infeasible" if k != "feasible" else "no") if value is None else num(value))
            rows.append(row)
        parts.append(table_html(header, rows, f"robustness-sweep-{plane}", f"Uncertainty sweep, {esc(label(plane))}: "
                                f"mission {esc(label(data.get('mission', '')))}.", "metrics"))
    return '<div id="robustness-sweep">' + "".join(parts) + "</div>"


def _disturbance_table(disturbances: Mapping) -> str:
    keys = ("cross_track_rms_after_transient_m", "max_depth_error_after_transient_m", "depth_iae", "control_energy")
    rows = []
    for name, case in (disturbances.get("cases") or {}).items():
        for controller, run in (case.get("controllers") or {}).items():
            outcome = ("success" if run.get("success") else "completed, outside the success bounds") \
                if run.get("completed") else f"aborted at {num(run.get('failure_time_s'))} s"
            rows.append([esc(case_text(name)), _cname(controller), outcome]
                        + ["aborted" if run.get(k) is None else num(run.get(k)) for k in keys])
    return table_html(["case", "controller", "outcome"] + [esc(label(k)) for k in keys], rows,
                      "robustness-disturbances", "Disturbance runs (nominal vehicle, Drake simulator).", "metrics")


def _claim_html(section: Mapping, results: Mapping) -> str:
    """What the study means for the paper's ±10 % claim."""
    mc = section.get("monte_carlo") or {}
    parts = []
    for mission in ("fig9_circle_3d", "fig5_depth_steps"):
        low = _case(mc, mission, 10.0)
        high = _case(mc, mission, 20.0)
        if not low:
            continue
        proposed = (low.get("controllers") or {}).get("proposed") or {}
        printed = (low.get("controllers") or {}).get("paper_gain") or {}
        text = (f"On the {esc(label(mission))}, at ±{num(low.get('p_percent'))} % our robust gain succeeds in "
                f"{_pct(proposed.get('success_fraction'))} of the draws, the printed gain in "
                f"{_pct(printed.get('success_fraction'))}")
        if high:
            text += (f"; at ±{num(high.get('p_percent'))} % ours in "
                     f"{_pct(((high.get('controllers') or {}).get('proposed') or {}).get('success_fraction'))}")
        parts.append(text + ".")
    sweep = section.get("sweep") or {}
    margins = [f"{esc(label(p))} {num(d.get('margin_percent'))} %" for p, d in sweep.items()
               if isinstance(d, Mapping) and d.get("margin_percent") is not None]
    if margins:
        parts.append("The robust LMI itself stays feasible far beyond ±10 % (" + ", ".join(margins) + "), so the "
                     "design method supports the claim; the printed gain does not carry it, as the audit and the "
                     "printed gain's runs show.")
    if not parts:
        return ""
    return '<h3 id="robustness-claim">What this means for the paper\'s ±10 % claim</h3><p>' + " ".join(parts) + "</p>"


def _figures_html(report, section: Mapping) -> str:

    figures = section.get("figures") or {}
    captions = section.get("figure_captions") or {}
    if not isinstance(figures, Mapping):
        items = figure_items(figures)
        return "".join(figure_html(i.get("id", ""), (report.results_path.parent / i["file"]).read_bytes(),
                                   "image/png", esc(i.get("caption", ""))) for i in items
                       if (report.results_path.parent / i.get("file", "")).is_file())
    numbered = {key: (number, title) for key, number, title in ROBUSTNESS_FIGURES}
    extra = [k for k in figures if k not in numbered]
    for index, key in enumerate(extra, start=len(ROBUSTNESS_FIGURES) + 1):
        numbered[key] = (f"R{index}", key.replace("_", " "))
    parts = []
    for key, (number, title) in numbered.items():
        if key not in figures:
            continue
        path = (report.results_path.parent / figures[key]).resolve()
        element_id = f"robustness-figure-{key}"
        if not path.is_file():
            parts.append(missing_file_html(report, "robustness figure file", figures[key]))
            continue
        mime = "image/svg+xml" if path.suffix.lower() == ".svg" else "image/png"
        outcome = (" " + disturbance_outcome_caption(section["disturbances"])
                   if key == "disturbances" and isinstance((section.get("disturbances") or {}).get("cases"), Mapping)
                   else "")
        caption = (f'<a class="figlink" href="#{esc(element_id)}"><b>Fig. {number}.</b></a> {esc(title)}. '
                   f"{esc(_labelled(captions.get(key, '')))}{outcome}" + discussion_html(_figure_discussion(key, section)))
        data = path.read_bytes()
        parts.append(png_figure(element_id, data, caption) if mime == "image/png"
                     else figure_html(element_id, data, mime, caption, "wide"))
    return "".join(parts)


def figure_items(figures, captions: Mapping | None = None) -> list[dict]:
    """Robustness figures as ``[{"id", "file", "caption"}]`` from either that list or ``{name: file}``
    (captions from ``captions[name]`` where given)."""
    captions = captions or {}
    if isinstance(figures, Mapping):
        return [{"id": f"robustness-figure-{name}", "file": file,
                 "caption": captions.get(name, name.replace("_", " ").capitalize() + ".")}
                for name, file in figures.items()]
    return list(figures or [])


def monte_carlo_samples_html(report: ReportData, monte_carlo: Mapping) -> str:
    """ECDF and interval plots of the per-draw ``samples`` a Monte Carlo case saves (if any)."""
    parts = []
    for index, case in enumerate(monte_carlo.get("cases", [])):
        controllers = case.get("controllers", {})
        case_label = f"{label(case.get('mission', ''))}, ±{num(case.get('p_percent'))} %"
        sample_metrics = sorted({m for s in controllers.values() for m in (s.get("samples") or {})})
        if not sample_metrics:
            continue
        parts.append('<div class="panels">')
        for metric in sample_metrics:
            samples = {c: s["samples"][metric] for c, s in controllers.items()
                       if metric in (s.get("samples") or {})}
            if not any(len(v) for v in samples.values()):
                continue
            label_text = metric_label(case.get("mission", ""), metric)
            medians = "; ".join(f"{esc(CONTROLLER_TEXT.get(c, c))} {num(s[metric]['median'])}"
                                for c, s in controllers.items() if isinstance(s.get(metric), Mapping)
                                and s[metric].get("median") is not None)
            note = discussion_html(f"Medians: {medians}." if medians else "")
            title = f"{label(case.get('mission', ''))}, ±{case.get('p_percent')} %"
            svg = figure_to_svg(ecdf_figure(samples, label_text, title)).encode()
            parts.append(figure_html(f"robustness-mc-{index}-{metric}-ecdf", svg, "image/svg+xml",
                                     f"ECDF of {esc(label_text)} over the completed draws ({esc(case_label)})." + note))
            svg = figure_to_svg(box_figure(samples, label_text, title)).encode()
            parts.append(figure_html(f"robustness-mc-{index}-{metric}-box", svg, "image/svg+xml",
                                     f"Median and 5 %-95 % interval of {esc(label_text)} ({esc(case_label)})." + note))
        parts.append("</div>")
    return "".join(parts)


def _is_scalar(value) -> bool:
    return value is None or isinstance(value, (str, bool, int, float))


def _columns(node: Mapping) -> tuple[list[str], int]:
    """Keys of equal-length lists of scalars (the columns of a sweep) and their length."""
    lengths = [len(v) for v in node.values() if isinstance(v, list) and len(v) > 1 and all(map(_is_scalar, v))]
    if not lengths:
        return [], 0
    n = len(node["percent"]) if isinstance(node.get("percent"), list) else max(set(lengths), key=lengths.count)
    keys = [k for k, v in node.items() if isinstance(v, list) and len(v) == n and all(map(_is_scalar, v))]
    return (keys, n) if len(keys) >= 2 else ([], 0)


def auto_tables(node: Mapping, element_id: str, caption: str) -> str:
    """Readable tables for a nested results entry: per-case/per-controller
    metrics become one row per (case, controller); equal-length lists (a
    sweep) become columns; nested mappings get their own tables; the rest is
    a two-column entry/value table."""
    parts = []
    cases = node.get("cases")
    if isinstance(cases, Mapping) and cases and all(isinstance(c, Mapping) and isinstance(c.get("controllers"), Mapping)
                                                    for c in cases.values()):
        metrics = []
        for case in cases.values():
            for stats in case["controllers"].values():
                metrics += [k for k, v in stats.items() if _is_scalar(v) and k not in metrics]
        rows = []
        for name, case in cases.items():
            for controller, stats in case["controllers"].items():
                rows.append([esc(name), esc(CONTROLLER_TEXT.get(controller, controller))]
                            + [value_html(stats.get(m)) if m in stats else "absent" for m in metrics])
        descriptions = "; ".join(f"<b>{esc(name)}</b>: {esc(case.get('description', ''))}"
                                 for name, case in cases.items() if case.get("description"))
        parts.append(table_html(["case", "controller"] + [esc(m.replace("_", " ")) for m in metrics], rows,
                                element_id, esc(caption) + (f". Cases: {descriptions}" if descriptions else ""),
                                "metrics"))
        rest = {k: v for k, v in node.items() if k != "cases"}
        if rest:
            parts.append(generic_table(rest, f"{element_id}-settings", esc(caption) + " (settings)"))
        return "".join(parts)
    columns, n = _columns(node)
    if columns:
        rows = [[value_html(node[k][i]) for k in columns] for i in range(n)]
        parts.append(table_html([esc(k.replace("_", " ")) for k in columns], rows, element_id, esc(caption), "metrics"))
        rest = {k: v for k, v in node.items() if k not in columns}
        if rest:
            parts.append(generic_table(rest, f"{element_id}-settings", esc(caption) + " (other entries)"))
        return "".join(parts)
    children = {k: v for k, v in node.items() if isinstance(v, Mapping) and v}
    if children and len(children) == len(node):
        for key, child in children.items():
            parts.append(auto_tables(child, f"{element_id}-{key}", f"{caption}.{key}"))
        # Keep the section's own id on the first table of the group.
        return f'<div id="{esc(element_id)}">' + "".join(parts) + "</div>"
    return generic_table(node, element_id, esc(caption))


def _labelled(text: str) -> str:
    """Caption text with raw mission keys replaced by their labels."""

    for key in ("fig5_depth_steps", "fig6_depth_sine", "fig7_yaw_steps", "fig8_spline", "fig9_circle_3d"):
        text = text.replace(key, LABELS[key])
    return text


def robustness_html(report) -> str:
    """The robustness section (see the module docstring)."""

    section = report.get("robustness")
    if section is None:
        return missing_html(report, "robustness")
    results = report.results
    parts = ["<p>Beyond the paper: how far the ±10 % robustness of Section 5 carries, for every controller — "
             "a Monte Carlo over all hydrodynamic coefficients, a sweep of the uncertainty the LMI is designed "
             "for, and disturbances the paper does not model.</p>", _method_html(section, results),
             '<h3 id="robustness-results">Results</h3>']
    parts.append(_figures_html(report, section))
    mc = section.get("monte_carlo") or {}
    if mc:
        parts.append("<details><summary>Monte Carlo: the numbers behind Figs. R2-R5 (per mission and p)</summary>"
                     + _mc_tables(mc) + "</details>" + monte_carlo_samples_html(report, mc))
    if section.get("sweep"):
        sweep = section["sweep"]
        parts.append("<details><summary>Uncertainty sweep: the numbers behind Fig. R1</summary>"
                     + (_sweep_table(sweep) if sweep_facts(sweep) else
                        auto_tables(sweep, "robustness-sweep", "Uncertainty sweep")) + "</details>")
    if section.get("disturbances"):
        disturbances = section["disturbances"]
        parts.append("<details><summary>Disturbances: the numbers behind Fig. R6</summary>" + (
            _disturbance_table(disturbances) if isinstance(disturbances.get("cases"), Mapping) else
            auto_tables(disturbances, "robustness-disturbances", "Disturbances")) + "</details>")
    gains = section.get("lqr_gains") or {}
    if gains:
        parts.append("<p>The nominal LQR (the proposed controller's tuned Q and R, nominal model only, flown with "
                     "the proposed controller's tuned outer gains) runs with K = "
                     + "; ".join(f"{esc(label(p))} [{', '.join(num(k) for k in K)}]" for p, K in gains.items())
                     + ".</p>")
    parts.append(_anfsmc_explanation(results))
    parts.append(_sweep_explanation(section.get("sweep") or {}))
    parts.append(_claim_html(section, results))
    timings = section.get("timings_s") or {}
    if timings:
        parts.append('<p class="caption-note">Run time of the robustness study: '
                     + ", ".join(f"{esc(label(k))} {num(v, 3)} s" for k, v in timings.items()) + ".</p>")
    known = {"monte_carlo", "sweep", "disturbances", "figures", "figure_captions", "lqr_gains", "timings_s",
             "setups", "condition"}
    for key, value in section.items():
        if key not in known and isinstance(value, Mapping) and value:
            parts.append(f"<h4>{esc(label(key)).capitalize()}</h4>"
                         + auto_tables(value, f"robustness-{key}", label(key)))
    return "".join(parts)
