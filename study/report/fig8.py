"""The report's block under Fig. 8: the proposed gain's Fig. 8 runs diagnosed (``results.json``
``fig8_diagnosis``, :mod:`study.paper.fig8_diagnosis`).

:func:`fig8_diagnosis_html` gives the figure (``fig8_divergence.png``), a diagnosis paragraph
generated from the section, the abort time and bound of each condition, the checks (each tuning
behind each actuator, the K_ψ boundary) and the linear analysis.  Every number comes from
results.json.  A results.json without the section (an older run) gets a one-line note instead.
"""

from __future__ import annotations

from typing import Mapping

from study.paper.fig8_diagnosis import CONDITION_NAMES, condition_phrase, explanation_sentence
from study.report.base import ReportData, discussion_html, missing_file_html, png_figure, table_html
from study.report.format import esc, num

__all__ = ["fig8_diagnosis_html", "diagnosis_paragraph"]

_QUANTITY_TEXT = {"heading_error": "|ψ<sub>E</sub>|", "yaw_rate": "|r|", "sway": "|v|",
                  "rudder_command": "|δ<sub>cmd</sub>|"}


def _eigen_text(values) -> str:
    parts = []
    for v in values or []:
        re_, im = v["re"], v["im"]
        parts.append(num(re_, 3) if abs(im) < 1e-12 else f"{num(re_, 3)} ± {num(abs(im), 3)}j")
    # a conjugate pair appears twice: keep one
    seen, out = set(), []
    for p in parts:
        if p not in seen:
            seen.add(p)
            out.append(p)
    return ", ".join(out)


def diagnosis_paragraph(entry: Mapping) -> str:
    """The diagnosis as HTML prose (longer than :func:`study.paper.fig8_diagnosis.diagnosis_sentence`)."""

    conditions = entry.get("conditions") or {}
    plant = entry.get("plant") or {}
    linear = entry.get("linear") or {}
    names = [n for n in CONDITION_NAMES if n in conditions]
    parts = ["On the Fig. 8 spline the proposed gain, "
             + "; ".join(esc(condition_phrase(n, conditions[n], plant, detail=True)) for n in names) + "."]
    lam = plant.get("unstable_eigenvalue_per_s")
    if lam is not None:
        equilibrium = plant.get("full_rudder_equilibrium") or {}
        parts.append(
            f"Why a pinned rudder is fatal: H<sub>T</sub> of eq. (19) has the eigenvalues "
            f"{_eigen_text(plant.get('open_loop_eigenvalues'))} 1/s; its unstable sway-yaw mode "
            f"(λ<sub>u</sub> = {num(lam, 3)} 1/s, doubling in {num(plant.get('doubling_time_s'), 3)} s, "
            f"v/r = {num(plant.get('unstable_eigenvector_v_over_r'), 3)} along it) has the modal coordinate z with "
            f"ż = λ<sub>u</sub> z + δ, so once |z| &gt; δ<sub>max</sub>/λ<sub>u</sub> = "
            f"{num(plant.get('no_return_bound_rad_s'), 3)} rad·s no rudder within "
            f"±{num(plant.get('max_angle_rad'), 3)} rad "
            f"brings it back; from z = 0 a rudder held on the limit of the sign of z gets there in one doubling time. "
            f"The steady state at full rudder (v = {num(equilibrium.get('v_m_s'), 3)} m/s, "
            f"r = {num(equilibrium.get('r_rad_s'), 3)} rad/s) is a saddle"
            + ("" if plant.get("plant_linear_in_v_r") else
               " (the (v, r) plant is not linear: the bound is then only the linearization's)") + ".")
    for name in names:
        c = conditions[name]
        pushed = c.get("longest_outward_pinned")
        if pushed:
            parts.append(f"{esc(name)}: the longest stretch with the rudder on the limit of the sign of z lasts "
                         f"{num(pushed['duration_s'], 3)} s (t = {num(pushed['start_s'], 3)}-"
                         f"{num(pushed['end_s'], 3)} s); the yaw law (29) asks for |r<sub>D</sub>| up to "
                         f"{num(c.get('max_abs_desired_yaw_rate_rad_s'), 3)} rad/s.")
    small = []
    for name in names:
        lin = linear.get(name) or {}
        if not lin:
            continue
        small.append(
            f"{esc(name)} tuning (K = [{', '.join(num(k, 4) for k in lin['K'])}], K<sub>ψ</sub> = "
            f"{num(lin['heading_gain_per_s'], 3)} 1/s): H<sub>T</sub> − G<sub>T</sub>K "
            f"{_eigen_text(lin['inner_eigenvalues'])}; with (29) {_eigen_text(lin['cascade_eigenvalues'])}; with "
            f"(29) and a τ = {num(lin['cascade_lag_time_constant_s'], 3)} s lag "
            f"{_eigen_text(lin['cascade_lag_eigenvalues'])}; the whole Fig. 8 loop with guidance (35)-(36) on a "
            f"straight path max Re λ = {num(lin['path_loop_ideal_max_real_per_s'], 3)} 1/s (ideal fins), "
            f"{num(lin['path_loop_fins_max_real_per_s'], 3)} 1/s (its condition's fins)")
    if small:
        parts.append("Every small-signal loop is stable, so the abort is a large-signal effect: "
                     + "; ".join(small) + ".")
    df = []
    for name in names:
        lin = linear.get(name) or {}
        c = conditions[name]
        if lin.get("critical_saturation_gain") is None:
            continue
        first = (c.get("describing_function") or {}).get("first_window_max_command_rad")
        df.append(f"{esc(name)}: N ≥ {num(lin['critical_saturation_gain'], 3)}, i.e. a command amplitude below "
                  f"{num(lin['critical_command_amplitude_rad'], 3)} rad (oscillation period there "
                  f"{num(lin.get('critical_period_s'), 3)} s); the run's command peaks at {num(first, 3)} rad in "
                  f"its first {num(entry.get('window_s'), 3)} s"
                  + _prediction_text(c.get("describing_function") or {}))
    if df:
        parts.append("Describing-function view of the rudder saturation (δ = N δ<sub>cmd</sub>; the path-following "
                     "loop is unstable below a critical N, and N falls as the command amplitude grows): "
                     + "; ".join(df) + ".")
    explanation = explanation_sentence(entry)
    if explanation:
        parts.append(esc(explanation))
    return " ".join(parts)


def _prediction_text(df: Mapping) -> str:
    if df.get("predicts_divergence") is None:
        return ""
    verdict = "divergence" if df["predicts_divergence"] else "recovery"
    return (f" (the describing function predicts {verdict}, "
            + ("as the run shows)" if df.get("agrees_with_run") else "which the run contradicts)"))


def _condition_rows(entry: Mapping) -> tuple[list[str], list[list[str]]]:

    conditions = entry.get("conditions") or {}
    names = [n for n in CONDITION_NAMES if n in conditions]
    plant = entry.get("plant") or {}

    def cell(name, fn):
        try:
            return fn(conditions[name])
        except (KeyError, TypeError):
            return "—"

    def abort(c, key, digits=4):
        return num(c["abort"][key], digits) if c.get("abort") else "—"

    def growth(c, key):
        g = (c.get("growth") or {}).get(key)
        if not g or g.get("rate_per_s") is None:
            return "—"
        return f"{num(g['rate_per_s'], 3)} 1/s ({esc(g['method'])}, {g['points']} points)"

    rows = [
        ("actuator", lambda c: esc(c["fins_text"])),
        ("K (tuned for the condition)", lambda c: "[" + ", ".join(num(k, 4) for k in c["K"]) + "]"),
        ("K<sub>ψ</sub> [1/s]", lambda c: num(c["heading_gain_per_s"], 4)),
        ("run", lambda c: "completes" if c["completed"] else '<span class="beyond">aborts</span>'),
        ("abort time [s] (check every 5 s)", lambda c: abort(c, "time_s")),
        ("bound", lambda c: esc(c["abort"]["bound"]) if c.get("abort") else "—"),
        ("value at the abort: message / trace", lambda c: (f"{num(c['abort']['value'], 4)} / "
                                                           f"{num(c['abort']['value_from_trace'], 4)}")
         if c.get("abort") else "—"),
        ("first sample beyond the bound [s]", lambda c: abort(c, "first_crossing_time_s")),
        ("grows first (×{} its first-window max) [s]".format(num(entry.get("onset_factor"), 2)),
         lambda c: ", ".join(f"{_QUANTITY_TEXT.get(k, esc(k))} {num(v, 4)}" for k, v in sorted(
             ((k, v) for k, v in c["onset_s"].items() if v is not None), key=lambda kv: kv[1])) or "none"),
        ("time on a fin limit [%]", lambda c: num(100 * c["saturated_fraction"], 3)),
        ("longest stretch on a limit pushing z outward [s]",
         lambda c: num(c["longest_outward_pinned"]["duration_s"], 3) if c.get("longest_outward_pinned") else "0"),
        ("max |z| / (δ<sub>max</sub>/λ<sub>u</sub>)", lambda c: num(c["unstable_mode"]["max_ratio"], 3)),
        ("point of no return passed at [s]", lambda c: num(c["unstable_mode"]["no_return_time_s"], 4)),
        ("final stretch on the limit [s]", lambda c: (f"{num(c['final_pinned']['start_s'], 4)}-"
                                                      f"{num(c['final_pinned']['end_s'], 4)}")
         if c.get("final_pinned") else "—"),
        ("growth of the envelope of |r| (whole trace)", lambda c: growth(c, "yaw_rate_envelope")),
        ("growth of |r| on the final limit", lambda c: growth(c, "yaw_rate_runaway")),
        ("growth of z − z<sub>eq</sub> on the final limit (λ<sub>u</sub> = "
         f"{num(plant.get('unstable_eigenvalue_per_s'), 4)} 1/s)", lambda c: growth(c, "unstable_mode_runaway")),
        ("(v − v<sub>eq</sub>)/(r − r<sub>eq</sub>) at the end (eigenvector "
         f"{num(plant.get('unstable_eigenvector_v_over_r'), 4)})",
         lambda c: num(c.get("final_direction_v_over_r"), 4)),
    ]
    header = ["", *[f"{esc(n)} condition" for n in names]]
    return header, [[label, *[cell(n, fn) for n in names]] for label, fn in rows]


def _checks_table(entry: Mapping) -> str:
    checks = entry.get("checks") or {}
    runs = checks.get("runs") or []
    if not runs:
        return ""
    tunings = list(dict.fromkeys(r["tuning"] for r in runs))
    actuators = list(dict.fromkeys(r["actuator"] for r in runs))
    texts = {name: a.get("text", name) for name, a in (checks.get("actuators") or {}).items()}
    by = {(r["tuning"], r["actuator"]): r for r in runs}
    rows = []
    for tuning in tunings:
        gain = by[(tuning, actuators[0])]["heading_gain_per_s"]
        cells = [f"{esc(tuning)}-tuned (K<sub>ψ</sub> = {num(gain, 3)} 1/s)"]
        for actuator in actuators:
            r = by.get((tuning, actuator))
            if r is None:
                cells.append("—")
            elif r["completed"]:
                cells.append("completes")
            else:
                cells.append(f'<span class="beyond">aborts at {num(r["abort_time_s"], 4)} s</span> '
                             f"({esc(r['abort_quantity'])})")
        rows.append(cells)
    table = table_html(["tuning"] + [f"{esc(a)}<br><small>{esc(texts.get(a, a))}</small>" for a in actuators], rows,
                       "fig8-diagnosis-checks", "Each condition's tuned proposed gain flown on Fig. 8 behind each "
                       "actuator (results.json fig8_diagnosis.checks.runs).", "metrics")
    boundary = checks.get("heading_gain_boundary") or []
    if boundary:
        rows = [[f"{esc(b['tuning'])}-tuned K", esc(b["actuator"]), num(b["tuned_heading_gain_per_s"], 4),
                 num(b["completes_at_per_s"], 4), num(b["aborts_at_per_s"], 4), num(b["runs"])] for b in boundary]
        table += table_html(["gain", "actuator", "tuned K<sub>ψ</sub> [1/s]", "completes at K<sub>ψ</sub> [1/s]",
                             "aborts at K<sub>ψ</sub> [1/s]", "runs"], rows, "fig8-diagnosis-boundary",
                            "The K<sub>ψ</sub> of eq. (29) at which Fig. 8 stops completing, by bisection from the "
                            "tuned value (other gains as tuned).", "metrics")
    return table


def _windows_table(entry: Mapping) -> str:
    parts = []
    for name, c in (entry.get("conditions") or {}).items():
        if c.get("completed") or not c.get("windows"):
            continue
        rows = [[f"{num(w['start_s'], 4)}-{num(w['end_s'], 4)}", num(w["max_abs_heading_error_rad"], 3),
                 num(w["max_abs_yaw_rate_rad_s"], 3), num(w["max_abs_sway_m_s"], 3),
                 num(w["max_abs_rudder_command_rad"], 3), num(100 * w["saturated_fraction"], 3),
                 num(w["max_unstable_mode_ratio"], 3)] for w in c["windows"]]
        parts.append(table_html(["window [s]", "max |ψ<sub>E</sub>| [rad]", "max |r| [rad/s]", "max |v| [m/s]",
                                 "max |δ<sub>cmd</sub>| [rad]", "on a fin limit [%]",
                                 "max |z|/(δ<sub>max</sub>/λ<sub>u</sub>)"],
                                rows, f"fig8-diagnosis-windows-{name}",
                                f"{esc(name)} condition: growth in windows of {num(entry.get('window_s'), 3)} s "
                                "up to the abort.", "metrics"))
    if not parts:
        return ""
    return "<details><summary>The windows before the abort</summary>" + "".join(parts) + "</details>"


def _figure_discussion(entry: Mapping) -> str:
    """What the figure shows, per condition, with its numbers (HTML)."""
    parts = []
    for name, c in (entry.get("conditions") or {}).items():
        mode = c.get("unstable_mode") or {}
        on_limit = f"the rudder on a limit {num(100 * c['saturated_fraction'], 3)} % of the time"
        if c.get("completed"):
            parts.append(f"<b>{esc(name)}</b>: completes; z peaks at {num(100 * mode.get('max_ratio', 0.0), 3)} % "
                         f"of the point of no return (t = {num(mode.get('time_of_max_s'), 4)} s), {on_limit}.")
            continue
        abort = c["abort"]
        crossing = abort.get("first_crossing_time_s")
        text = f"<b>{esc(name)}</b>: "
        if crossing is not None:
            text += f"|r| passes {num(abort['limit'], 3)} rad/s at t = {num(crossing, 4)} s and "
        text += f"the check at t = {num(abort['time_s'], 4)} s aborts the run"
        if mode.get("no_return_time_s") is not None:
            text += f"; z is past the point of no return from t = {num(mode['no_return_time_s'], 4)} s"
        parts.append(text + f"; {on_limit}.")
    return " ".join(parts)


def fig8_diagnosis_html(report: ReportData) -> str:
    """The Fig. 8 diagnosis block (module docstring)."""
    entry = report.get("fig8_diagnosis")
    if not isinstance(entry, Mapping) or not entry.get("conditions"):
        return ('<p class="caption-note">No diagnosis of the proposed gain\'s Fig. 8 runs in this results.json '
                "(section fig8_diagnosis; run python -m study.reproduce).</p>")
    conditions = entry["conditions"]
    aborted = [n for n, c in conditions.items() if not c.get("completed")]
    title = ("Fig. 8: the proposed gain's aborted run, diagnosed" if aborted
             else "Fig. 8: the proposed gain's runs, diagnosed (both complete)")
    parts = [f'<section id="fig8-diagnosis"><h3>{esc(title)}</h3>']
    summary = []
    for name, c in conditions.items():
        if c.get("completed"):
            summary.append(f"<b>{esc(name)}</b>: completes the {num(c['duration_s'], 4)} s mission")
        else:
            summary.append(f"<b>{esc(name)}</b>: aborts at t = {num(c['abort']['time_s'], 4)} s on "
                           f"{esc(c['abort']['bound'])}")
    parts.append(f"<p>{'; '.join(summary)}.</p>")
    parts.append(f'<p class="discussion">{diagnosis_paragraph(entry)}</p>')
    figure = entry.get("figure")
    if figure:
        path = (report.results_path.parent / figure)
        if path.is_file():
            data = path.read_bytes()
            caption = ('<a class="figlink" href="#fig8-divergence"><b>Fig. 8 diagnosis.</b></a> The proposed gain on '
                       "the Fig. 8 spline under each condition, up to its abort (dotted line, × on r): heading error, "
                       "yaw rate with the abort bound, sway, rudder command (dashed) and fin angle (solid) with the "
                       "fin limits (shaded: on a limit), cross-track error, and the unstable sway-yaw mode z of "
                       "H<sub>T</sub> relative to its point of no return (±1; ○ where it is passed). Sampled at "
                       f"{num(entry.get('report_rate_hz'), 3)} Hz.")
            parts.append(png_figure("fig8-divergence", data, caption + discussion_html(_figure_discussion(entry))))
        else:

            parts.append(missing_file_html(report, "the Fig. 8 diagnosis figure file", figure))
    header, rows = _condition_rows(entry)
    parts.append(table_html(header, rows, "fig8-diagnosis-table",
                            "The proposed gain on Fig. 8 per condition (results.json fig8_diagnosis.conditions).",
                            "metrics"))
    parts.append(_checks_table(entry))
    parts.append(_windows_table(entry))
    parts.append("</section>")
    return "".join(parts)
