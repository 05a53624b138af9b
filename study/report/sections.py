"""Report sections that are text and tables: header and contents, findings, study conditions, tuning,
controllers as run, the printed gain on the circle, the claims ledger, the sensitivity grid, the
assumptions and the environment."""

from __future__ import annotations

import re
from typing import Mapping, Sequence

import numpy as np

from aurv_drake.loops import registry
from aurv_drake.model import paper
from study.paper.claims import metric_label
from study.report.base import (PRIMARY_CONDITION, REPLAY_FILE, ReportData, compare_arrays, condition_names,
                               condition_title, controller_html, discussion_html, flatten, missing_html, number_list,
                               ordered_controllers, section_html, table_html, value_html)
from study.report.findings import bottom_line, findings, key_findings
from study.report.format import angle_text, esc, num
from study.report.timeseries import condition_file


# ----------------------------------------------------------------------
# Sections
def _source_citation() -> str:
    text = paper.__doc__ or ""
    match = re.search(r"Source:(.*?)(?:\n\s*\n|$)", text, re.S)
    return " ".join(match.group(1).split()) if match else ""


def header_html(report: ReportData) -> str:
    """Title, source, provenance, run summary, verdict counts and contents."""
    parts = ['<header id="top">',
             "<h1>Reproduction report: robust 3D path following of the INFANTE AURV in Drake</h1>",
             f'<p class="source">Paper: {esc(_source_citation())}</p>']
    if report.synthetic:
        parts.append('<p class="banner">SYNTHETIC TEST DATA: this page was rendered from a made-up '
                     "fixture, not from a run of the study. Its numbers and curves mean nothing.</p>")
    if report.problems:
        parts.append('<div class="missing"><b>Incomplete report</b> (rendered in non-strict mode):<ul>'
                     + "".join(f"<li>{esc(p)}</li>" for p in report.problems) + "</ul></div>")
    environment = report.get("environment", default={}) or {}
    facts = []
    if "run_seconds" in environment:
        facts.append(f"study run time {num(environment['run_seconds'])} s")
    if environment.get("quick"):
        facts.append("<b>quick mode</b> (short horizons, small samples)")
    if "seed" in environment:
        facts.append(f"seed {num(environment['seed'])}")
    claims = report.get("claims", default=[]) or []
    if claims:
        from study.paper.sensitivity import HEADLINE_CLASSES

        headlines: dict[str, int] = {}
        for claim in claims:
            headline = claim.get("headline_class") or claim.get("verdict", "")
            headlines[headline] = headlines.get(headline, 0) + 1
        order = [h for h in HEADLINE_CLASSES if h in headlines] + [h for h in headlines if h not in HEADLINE_CLASSES]
        facts.append(f"{len(claims)} claims, headline verdicts over the sensitivity grid: "
                     + ", ".join(f"{headlines[h]} {esc(h)}" for h in order)
                     + ' (<a href="#claims">ledger</a>)')
    if facts:
        parts.append("<p>" + "; ".join(facts) + ".</p>")
    if report.links_replay():
        parts.append(f'<p>Interactive 3D replay of Fig. 9a: <a href="{REPLAY_FILE}">{REPLAY_FILE}</a> '
                     "(standalone Meshcat page beside this report).</p>")
    contents = [("findings", "Findings"), ("conditions", "Study conditions"), ("tuning", "Tuning"),
                ("fig3", "Fig. 3 controller configuration"), ("linearization", "Linearization, Tables 2-3"),
                ("synthesis", "Gains P, Q, R, K"), ("audit", "Audit of the paper's gains"),
                ("controllers", "Controllers as run"), ("fig5", "Fig. 5"), ("fig6", "Fig. 6"),
                ("fig7", "Fig. 7"), ("fig8", "Fig. 8, Table 4"), ("fig9", "Fig. 9"),
                ("paper-gain-window", "Printed gain on the circle"), ("claims", "Claims ledger"),
                ("sensitivity", "Sensitivity grid"), ("robustness", "Robustness"),
                ("robustness-results", "Figs. R1-R6"), ("anfsmc-offset", "Two results explained"),
                ("assumptions", "Assumptions"), ("environment", "Environment")]
    links = " · ".join(f'<a href="#{i}">{esc(t)}</a>' for i, t in contents)
    if report.links_replay():
        links += f' · <a href="{REPLAY_FILE}">3D replay of Fig. 9 (separate page)</a>'
    parts.append(f'<nav id="contents"><b>Contents</b>: {links}</nav>')
    # The same contents, fixed at the top of the window while reading (no script: CSS position: fixed).
    parts.append(f'<nav class="toc" aria-label="contents (fixed)"><a href="#top">↑ top</a> · {links}</nav>'
                 "</header>")
    return "".join(parts)


def findings_html(report: ReportData) -> str:
    """The findings, for a busy reader: the bottom line and the key findings (:func:`study.report.findings.
    key_findings`, under 400 words), then every finding (:func:`study.report.findings.findings`) behind an
    "All findings" disclosure.  Every number is read from results.json."""
    paragraphs = findings(report.results)
    if not paragraphs:
        return section_html("findings", "Findings",
                            missing_html(report, "the claims and scenarios the findings summarize"))

    def items(entries, prefix: str) -> str:
        return "".join(f'<li id="{prefix}-{esc(p["topic"]).replace(" ", "-")}"><b>'
                       f'{esc(p["topic"][:1].upper() + p["topic"][1:])}.</b> {esc(p["text"])}</li>' for p in entries)

    bottom = bottom_line(report.results)
    bottom_html = f'<p id="bottom-line"><b>Bottom line.</b> {esc(bottom)}</p>' if bottom else ""
    key = key_findings(report.results)
    key_html = f'<ul class="findings" id="key-findings">{items(key, "key")}</ul>' if key else ""
    note = ('<p class="caption-note">Generated from results.json by <code>study.report.findings</code>: every number '
            "is read from this run (nothing is typed in); the sections that follow give the details.</p>")
    everything = (f'<details id="all-findings"><summary>All findings</summary>{note}'
                  f'<ul class="findings">{items(paragraphs, "finding")}</ul></details>')
    return section_html("findings", "Findings", bottom_html + key_html + everything)


def _fins_cell(value, unit: str, none_text: str) -> str:
    if value is None:
        return none_text
    if unit in ("rad", "rad/s"):
        return angle_text(value, rate=unit == "rad/s")
    return f"{num(value)} {unit}"


def conditions_html(report: ReportData) -> str:
    """The study conditions (results.json "conditions") and their actuator models."""
    conditions = report.get("conditions")
    if not conditions:
        return section_html("conditions", "Study conditions", missing_html(report, "conditions"))
    rows = []
    for name in condition_names(report.results):
        entry = conditions.get(name, {})
        fins = entry.get("fins", {}) or {}
        series = condition_file("timeseries.npz", name).name
        rows.append([f"<b>{esc(name)}</b>", esc(entry.get("description", "")), esc(entry.get("fins_text", "")),
                     _fins_cell(fins.get("max_angle_rad"), "rad", "no saturation"),
                     _fins_cell(fins.get("time_constant_s"), "s", "no servo (ideal: fin = saturated command)"),
                     _fins_cell(fins.get("max_rate_rad_s"), "rad/s", "no rate limit"), esc(series)])
    body = ('<p>Every scenario of Figs. 5-9 runs under each condition, for every controller; the paper states no '
            "servo, rate limit or saturation, so the condition is a choice the paper leaves open. The figures show "
            f"the {esc(PRIMARY_CONDITION)} condition; the others are under each figure.</p>"
            + table_html(["condition", "description", "fins", "saturation |δ|", "servo time constant",
                          "rate limit |δ̇|", "time series"], rows, "conditions-table",
                         f"Study conditions ({len(rows)}), from results.json conditions."))
    return section_html("conditions", "Study conditions", body)


#: Outer-loop gains by their symbol in the paper (every other parameter is spelled out).
_PARAMETER_TEXT = {"heading_gain_per_s": "K<sub>ψ</sub> [1/s]", "depth_gain_per_m": "K<sub>p</sub> [1/m]",
                   "approach_angle_rad": "θ<sub>G</sub> [rad]"}


def _parameter_name(key: str) -> str:
    return _PARAMETER_TEXT.get(key) or esc(key.replace("_", " "))


def _parameters_html(parameters: Mapping | None) -> str:
    if not parameters:
        return "no parameter"
    return '<div class="left">' + "<br>".join(f"{_parameter_name(k)} = {num(v)}"
                                              for k, v in parameters.items()) + "</div>"


def _value_key_text(key: str) -> str:
    """A check's value name with metric keys replaced by their labels (``settling_time_s`` -> "settling time")."""
    def replace(match):
        token = match.group(0)
        text = metric_label("", token)
        return token.replace("_", " ") if text == token.replace("_", " ") else text.rsplit(" [", 1)[0]
    return re.sub(r"\b[a-z]+(?:_[a-z0-9]+)+\b", replace, str(key))


def tuning_html(report: ReportData) -> str:
    """Equal-budget tuning (results.json "tuning"): budget, and per condition and controller the
    evaluations, objective per plane (start and tuned) and tuned parameters."""
    tuning = report.get("tuning")
    if not tuning:
        return section_html("tuning", "Tuning", missing_html(report, "tuning"))
    parts = []
    budget = tuning.get("_budget") or {}
    if budget:
        rows = [[esc(k.replace("_", " ")), value_html(v)] for k, v in budget.items()]
        parts.append(table_html(["entry", "value"], rows, "tuning-budget",
                                "The tuning budget, the same for every controller (results.json tuning._budget).",
                                "generic"))
    for condition in condition_names(report.results):
        by_controller = tuning.get(condition) or {}
        if not by_controller:
            parts.append(missing_html(report, f"tuning.{condition}"))
            continue
        planes = sorted({p for e in by_controller.values() for p in (e.get("parameters") or {})},
                        key=lambda p: (p != "vertical", p))
        rows = []
        for controller in ordered_controllers(by_controller):
            entry = by_controller[controller]
            per_plane = entry.get("evaluations_per_plane") or {}
            counts = entry.get("tuned_parameter_count") or {}
            row = [controller_html(controller),
                   num(entry.get("evaluations")) + (" (" + ", ".join(
                       f"{esc(p)} {num(n)}" + (f" = {num(n / (counts[p] + 1))} × ({num(counts[p])} + 1)"
                                               if counts.get(p) else "")
                       for p, n in per_plane.items()) + ")" if per_plane else "")
                   + _tuning_flags_html(entry)]
            for plane in planes:
                start = (entry.get("start_objective_per_plane") or {}).get(plane)
                tuned = (entry.get("objective_per_plane") or {}).get(plane)
                row.append(f"{num(start)} → {num(tuned)}")
            row.append(num(entry.get("objective")))
            row += [_parameters_html((entry.get("parameters") or {}).get(plane)) for plane in planes]
            row.append(num(entry.get("seed")))
            rows.append(row)
        ratios = {round(n / (e["tuned_parameter_count"][p] + 1), 9) for e in by_controller.values()
                  for p, n in (e.get("evaluations_per_plane") or {}).items() if (e.get("tuned_parameter_count") or {}).get(p)}
        equal = (f"every controller and plane used {num(next(iter(ratios)))} × (n + 1) evaluations for its n tuned "
                 "parameters" if len(ratios) == 1 else
                 '<span class="beyond">the evaluations per tuned parameter differ between controllers</span>')
        header = (["controller", "evaluations"] + [f"objective, {esc(p)} (start → tuned)" for p in planes]
                  + ["objective (sum)"] + [f"tuned parameters, {esc(p)}" for p in planes] + ["seed"])
        parts.append(f"<h3>{esc(condition_title(report, condition)).capitalize()}</h3>")
        parts.append(table_html(header, rows, f"tuning-{condition}",
                                f"Tuning under the {esc(condition)} condition: {equal}; objective smaller is better "
                                "(start: the centre of each parameter's box, recorded with the box in results.json "
                                "tuning).", "metrics"))
        parts.append(_tuning_convergence_html(condition, by_controller, budget.get("evaluations_per_dimension")))
    return section_html("tuning", "Tuning (equal budget for every controller)", "".join(parts))


def _tuning_flags_html(entry: Mapping) -> str:
    """Warnings of a tuning record: a flat landscape, parameters on a bound, seeds that change nothing."""
    flags = []
    for plane, flat in (entry.get("all_evaluations_failed") or {}).items():
        if flat:
            flags.append(f"{esc(plane)}: <b>flat landscape</b>, every evaluation had a failed run, so the "
                         "tuned values are the start point (the box centre) and say nothing about the controller")
    for plane, names in (entry.get("on_bound") or {}).items():
        if names:
            flags.append(f"{esc(plane)}: on a bound of its box: " + ", ".join(esc(n) for n in names))
    for plane, seeds in (entry.get("seeds_giving_other_tunings") or {}).items():
        if seeds == []:
            flags.append(f"{esc(plane)}: every seed gives the same tuning")
    return ('<br><small class="beyond">' + "; ".join(flags) + "</small>") if flags else ""


def _tuning_convergence_html(condition: str, by_controller: Mapping, per_dimension=None) -> str:
    """Best objective against evaluations, per controller and plane (results.json tuning best_objective_trace)."""
    traces = {c: e.get("best_objective_trace") or {} for c, e in by_controller.items() if isinstance(e, Mapping)}
    planes = sorted({p for t in traces.values() for p in t if t.get(p)}, key=lambda p: (p != "vertical", p))
    if not planes:
        return ""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from study.report.figures import figure_to_svg, report_style

    with report_style():         # drawn and saved in the report's complete settings (figure_to_svg)
        fig, axes = plt.subplots(1, len(planes), figsize=(4.2 * len(planes), 3.0), squeeze=False)
        for ax, plane in zip(axes[0], planes):
            for controller in ordered_controllers(traces):
                trace = traces[controller].get(plane)
                if trace:
                    ax.step(range(1, len(trace) + 1), trace, where="post", label=controller)
            ax.set_yscale("log")
            ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())     # labels at the decades only
            ax.set_xlabel("closed-loop evaluations")
            ax.set_ylabel("best objective J so far")
            ax.set_title(f"{plane} plane", fontsize=10)
            ax.grid(True, which="both", alpha=0.3)
        axes[0][0].legend(fontsize=8)
        fig.tight_layout()
    svg = figure_to_svg(fig)
    return (f'<figure id="tuning-convergence-{esc(condition)}">{svg}<figcaption>Tuning under the '
            f"{esc(condition)} condition: the best objective after each closed-loop evaluation, per controller "
            f"and plane (each search ends at its own budget, {num(per_dimension)} × (n + 1) for n tuned "
            "parameters; a flat line at "
            "the top is a landscape where every evaluation had a failed run)."
            + discussion_html(_tuning_discussion(by_controller, planes)) + "</figcaption></figure>")


def _tuning_discussion(by_controller: Mapping, planes: Sequence[str]) -> str:
    """From the box centre to the end of the search, J per controller and plane (results.json tuning)."""
    parts = []
    for plane in planes:
        moves = []
        for controller in ordered_controllers(by_controller):
            entry = by_controller[controller]
            start = (entry.get("start_objective_per_plane") or {}).get(plane)
            end = (entry.get("objective_per_plane") or {}).get(plane)
            if start is None or end is None:
                continue
            flat = (entry.get("all_evaluations_failed") or {}).get(plane)
            moves.append(f"{esc(controller)} {num(start)} → {num(end)}" + (" (flat: every evaluation failed)"
                                                                          if flat else ""))
        if moves:
            parts.append(f"{plane} plane: " + ", ".join(moves))
    return ("J from the centre of the box to the end of the search, " + "; ".join(parts) + ".") if parts else ""


def _gain_html(values) -> str:
    return "none" if values is None else number_list(values)


def controllers_html(report: ReportData) -> str:
    """What each controller ran with in the scenarios (results.json "controllers")."""
    controllers = report.get("controllers")
    if not controllers:
        return section_html("controllers", "Controllers as run in the scenarios", missing_html(report, "controllers"))
    rows = []
    notes = []
    for condition in condition_names(report.results):
        for controller in ordered_controllers(controllers.get(condition) or {}):
            entry = controllers[condition][controller]
            gains = entry.get("gains") or {}
            outer = entry.get("outer_gains") or {}
            rows.append([esc(condition), controller_html(controller),
                         _gain_html(gains.get("vertical")) if entry.get("gains") is not None else
                         "its own law (no state-feedback K)",
                         _gain_html(gains.get("horizontal")) if entry.get("gains") is not None else "",
                         "<br>".join(f"{_parameter_name(k)} = {num(v)}" for k, v in outer.items()) or "no outer gain",
                         num(bool(entry.get("corrected_laws")))])
            designed = controller in registry.BUILTINS and registry.BUILTINS[controller].designed
            if designed and entry.get("gains"):
                deltas = []
                for plane in ("vertical", "horizontal"):
                    design = report.get("synthesis", plane, "drake", "K")
                    if design is not None and gains.get(plane) is not None:
                        difference = compare_arrays(np.ravel(design), np.ravel(gains[plane]), 0.0)
                        deltas.append(f"{plane} {num(difference.max_abs_difference)}")
                if deltas:
                    notes.append(f"{esc(condition)}, {controller_html(controller)}: max |K<sub>run</sub> − "
                                 "K<sub>synthesis</sub>| = " + ", ".join(deltas))
    body = ("<p>The gains of our robust gain and of the corrected laws in the scenarios come from the LMI synthesis "
            "with their <i>tuned</i> Q weights (see Tuning), so they differ from the default-weight design shown in "
            "the synthesis tables above" + (" (" + "; ".join(notes) + ")" if notes else "") + ". The printed K is the paper's, "
            "only its outer gains are tuned.</p>"
            + table_html(["condition", "controller", "K, vertical (w, q, θ)", "K, horizontal (v, r)", "outer gains",
                          "corrected laws"], rows, "controllers-table",
                         "Gains each controller ran with (results.json controllers).", "metrics left"))
    return section_html("controllers", "Controllers as run in the scenarios", body)


def paper_gain_window_html(report: ReportData) -> str:
    """The printed gain on the Fig. 9 circle over a range of yaw gains K_ψ, per condition."""
    window = report.get("paper_gain_window")
    if not window:
        return section_html("paper-gain-window", "The printed gain on the Fig. 9 circle",
                            missing_html(report, "paper_gain_window"))
    rows = []
    for row in window.get("rows", []):
        if row.get("failed"):
            outcome = f'<div class="left"><span class="beyond">failed: {esc(row.get("error", ""))}</span></div>'
            values = ["", "", "", "", ""]
        else:
            outcome = "completed"
            values = [num(row.get("final_cross_track_error_m")), num(row.get("max_cross_track_after_transient_m")),
                      num(row.get("final_depth_error_m")), num(row.get("max_depth_error_after_transient_m")),
                      angle_text(row["max_abs_rudder_rad"]) if row.get("max_abs_rudder_rad") is not None else "—"]
        rows.append([esc(row.get("condition", "")), num(row.get("heading_gain_per_s")), outcome] + values)
    saturations = {name: (entry.get("fins") or {}).get("max_angle_rad")
                   for name, entry in (report.get("conditions", default={}) or {}).items()}
    shared = (f" Every condition has the same fin saturation, ±{num(next(iter(saturations.values())))} rad, so a "
              "difference between the conditions comes from the servo, not from the rudder's travel."
              if len(set(saturations.values())) == 1 and None not in saturations.values() else "")
    body = ("<p>The paper's printed K in both planes, with the yaw gain K<sub>ψ</sub> varied, under each "
            f"condition.{shared}</p>"
            + table_html(["condition", "K<sub>ψ</sub> [1/s]", "run", "final cross-track [m]",
                          "max cross-track after the transient [m]", "final |depth error| [m]",
                          "max |depth error| after the transient [m]", "max |δr|"], rows, "paper-gain-window-table",
                         "Printed gain on the Fig. 9 circle (results.json paper_gain_window"
                         + (f"; {esc(window['note'])}" if window.get("note") else "") + ").", "metrics"))
    return section_html("paper-gain-window", "The printed gain on the Fig. 9 circle", body)


#: CSS class of each verdict word (claims under one condition, and headline classes over the grid).
_VERDICT_CSS = {"reproduced": "ok", "reproduced (robust)": "ok", "mostly reproduced": "ok",
                "mixed": "partly", "rarely reproduced": "no", "not reproduced": "no",
                "not reproduced (robust)": "no", "not distinguished": "tie", "not distinguished (robust)": "tie",
                "not testable as set up": "none", "not evaluated": "none"}


def _verdict_html(verdict: str, title: str = "") -> str:
    """A verdict, coloured by its class: the longest verdict word it starts with (a headline adds "(k of N; …)").
    Its classes are ``verdict``, the colour (``ok``, ``tie``, ``partly``, ``no``, ``none``) and the word itself
    (``v-reproduced``, ``v-not-distinguished``, ``v-mixed``, ``v-not-reproduced``, ``v-not-testable-as-set-up``,
    ``v-mostly-reproduced`` …)."""
    word = max((w for w in _VERDICT_CSS if verdict.startswith(w)), key=len, default="")
    css = _VERDICT_CSS.get(word, "none")
    slug = re.sub(r"[^a-z]+", "-", word.lower()).strip("-") or "unknown"
    attribute = f' title="{esc(title)}"' if title else ""
    return f'<span class="verdict {css} v-{slug}"{attribute}>{esc(verdict)}</span>'


def _grid_count(entry: Mapping) -> str:
    """"k of N grid points" from a sensitivity entry (fraction reproduced, points)."""
    points = entry.get("points")
    fraction = entry.get("fraction_reproduced")
    if points is None or fraction is None:
        return "grid: absent"
    return f"{int(round(fraction * points))} of {num(points)} grid points reproduced"


_OUTCOME_CSS = {"pass": "ok", "fail": "no", "tie": "tie"}


def _checks_html(checks: Sequence[Mapping]) -> str:
    items = []
    for check in checks:
        outcome = check.get("outcome", "")
        values = "; ".join(f"{esc(_value_key_text(k))} = {esc(v) if isinstance(v, str) else num(v)}"
                           for k, v in (check.get("values") or {}).items())
        items.append(f'<li><span class="verdict {_OUTCOME_CSS.get(outcome, "none")}">{esc(outcome)}</span> '
                     f'{esc(check.get("check", ""))}<br><small>{values}</small></li>')
    return "<ul class='measured'>" + "".join(items) + "</ul>"


#: The most words of the paper the ledger shows in its row (the whole quote is in the quote's ``title`` and
#: behind the disclosure); a quote at most :data:`_QUOTE_GRACE` words longer is shown whole rather than cut a
#: word or two short of its end.
_QUOTE_WORDS = 25
_QUOTE_GRACE = 3


def _short_quote(quote: str, limit: int = _QUOTE_WORDS) -> str:
    """The paper's words in at most ``limit`` words: the whole quote if it fits (with
    :data:`_QUOTE_GRACE`), else as many of its sentences as fit counted from the last (the paper names the
    figure first and makes its claim last: "Figure 6b indicates … It depicts that the energy consumption is
    more …"), marked "… " in front; a last sentence longer than ``limit`` is cut after ``limit`` words and
    marked " …"."""
    words = quote.split()
    if len(words) <= limit + _QUOTE_GRACE:
        return " ".join(words)
    sentences = [s for s in re.split(r"(?<=[.!?])\s+(?=[A-Z“\"(])", " ".join(words)) if s]
    kept: list[str] = []
    for sentence in reversed(sentences):
        if len(" ".join([sentence, *kept]).split()) > limit:
            break
        kept.insert(0, sentence)
    if kept:
        return "… " + " ".join(kept)
    return " ".join(sentences[-1].split()[:limit]) + " …"


def _claim_name(claim: Mapping) -> tuple[str, str]:
    """(figure, short name) of a claim: "Fig. 5d", "error to zero" from figure "5d" and id
    "fig5d_error_to_zero"; "Figs. 6, 8, 9", "conclusion: effort" from "6, 8, 9" and "conclusion_effort"."""
    figure = str(claim.get("figure", ""))
    figure_text = (("Figs. " if "," in figure else "Fig. ") + figure) if figure else ""
    tokens = [t for t in str(claim.get("id", "")).split("_") if t]
    if tokens and re.fullmatch(r"fig\w*", tokens[0]):
        name = " ".join(tokens[1:])
    elif len(tokens) > 1:
        name = f"{tokens[0]}: " + " ".join(tokens[1:])
    else:
        name = " ".join(tokens)
    return figure_text, name


_COMPARISON = re.compile(r"^(?P<scenario>[^:]+): (?P<label>.+), (?P<subject>[^,]+?) (?P<sign>[<>]) (?P<other>[^(]+?) "
                         r"\(tie if [^()]*(?:\([^()]*\)[^()]*)*\)$")
_LIMIT = re.compile(r"^(?P<scenario>[^:]+): (?P<label>.+) of (?P<subject>[^≤]+?) ≤ (?P<what>.+) "
                    r"= (?P<value>[^=]+)$")


def _short_subject(subject: str) -> str:
    return re.sub(r"\s*\([^()]*\)$", "", subject.strip())


def _short_metric(checks: Sequence[Mapping]) -> str:
    """What a claim's checks measure, short (HTML): "settling time [s] ≤ 200; final |error| [m] ≤ 0.1",
    "IAE of the tracking error after the transient [m·s]: proposed < ANFSMC".  The subject, the limit's name
    and the tie tolerances are left to the checks behind the disclosure; the scenario is named when it is
    not one plain figure ("Fig. 9 from 2 m above (ours): …") or the checks span several ("… in Figs. 6, 8, 9").
    A check text of another form is shown whole, without its tie tolerance."""
    entries: list[dict] = []
    for check in checks:
        text = " ".join(str(check.get("check", "")).split())
        match = _COMPARISON.match(text)
        if match:
            relation = (f"{_short_subject(match['subject'])} {match['sign']} {_short_subject(match['other'])}", True)
        else:
            match = _LIMIT.match(text)
            if not match:
                return esc("; ".join(" ".join(str(c.get("check", "")).split()).split(" (tie if")[0] for c in checks))
            relation = (f"≤ {match['value'].strip()}", False)
        label, scenario = match["label"].strip(), match["scenario"].strip()
        same = next((e for e in entries if e["label"] == label and e["relation"] == relation), None)
        if same is None:
            entries.append({"label": label, "relation": relation, "scenarios": [scenario]})
        elif scenario not in same["scenarios"]:
            same["scenarios"].append(scenario)
    if not entries:
        return ""
    scenarios = {tuple(e["scenarios"]) for e in entries}
    common = next(iter(scenarios)) if len(scenarios) == 1 and len(next(iter(scenarios))) == 1 else None

    def where(names: Sequence[str]) -> str:
        figures = [re.fullmatch(r"Fig\. (\S+)", n) for n in names]
        if all(figures) and len(names) > 1:
            return "Figs. " + ", ".join(f[1] for f in figures)
        return ", ".join(names)

    prefix = f"{esc(common[0])}: " if common and not re.fullmatch(r"Fig\. \S+", common[0]) else ""
    groups: list[tuple[list[str], tuple[str, bool]]] = []
    for entry in entries:
        label = esc(entry["label"]) + ("" if common else f" in {esc(where(entry['scenarios']))}")
        if entry["relation"][1] and groups and groups[-1][1] == entry["relation"]:
            groups[-1][0].append(label)
        else:
            groups.append(([label], entry["relation"]))
    parts = [("; ".join(labels) + f": {esc(relation)}") if comparison else f"{labels[0]} {esc(relation)}"
             for labels, (relation, comparison) in groups]
    return prefix + "; ".join(parts)


def _ledger_details(claim: Mapping, primary: str, subjects: Sequence[str], conditions: Sequence[str],
                    by_condition: Mapping, quote: str) -> str:
    """Behind a claim's disclosure: the paper's whole quote (if the row shows it shortened), our reading of
    it, why it is not testable as set up, the headline over the grid and what flips it, every subject's
    verdicts (its headline class over the grid, the whole headline in the ``title``), every check with its
    values and tie tolerance under every condition."""
    headline = claim.get("headline") or claim.get("verdict", "")
    sensitivity = claim.get("sensitivity") or {}
    flips = (sensitivity.get(primary) or {}).get("flips") or []
    flipping = claim.get("flipping_choices") or []
    parts = [f"<p><b>The paper</b>: <q>{esc(quote)}</q></p>"] if _short_quote(quote) != quote else []
    if claim.get("statement"):
        parts.append(f"<p><b>Our reading</b>: {esc(claim['statement'])}</p>")
    if claim.get("untestable"):
        parts.append(f"<p><b>Not testable as set up</b>: {esc(claim['untestable'])}</p>")
    parts.append(f"<p><b>Over the grid</b> ({controller_html(primary)}): {esc(headline)}; flipped by: "
                 + (esc(", ".join(flipping)) if flipping else "no choice of the grid") + "</p>")
    if flips:
        parts.append("<ul class='measured'>" + "".join(
            f"<li>{esc(f.get('point', ''))}: {esc(f.get('verdict', ''))} (base {esc(f.get('base_verdict', ''))})</li>"
            for f in flips) + "</ul>")
    per_subject = []
    for subject in subjects:
        cells = [controller_html(subject, short=True)]
        for condition in conditions:
            verdict = ((by_condition.get(condition) or {}).get("verdicts") or {}).get(subject)
            cells.append(_verdict_html(verdict) if verdict else "absent")
        entry = sensitivity.get(subject) or {}
        cells.append((_verdict_html(entry.get("headline_class") or entry["headline"], entry["headline"])
                      + f"<br><small>{_grid_count(entry)}</small>"
                      + (f"<br><small>flipped by {esc(', '.join(entry.get('flipping_choices') or []))}</small>"
                         if entry.get("flipping_choices") else "")) if entry.get("headline") else "absent")
        per_subject.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    parts.append('<div class="inner-wrap"><table class="inner"><thead><tr><th>subject</th>'
                 + "".join(f"<th>{esc(c)}</th>" for c in conditions)
                 + "<th>sensitivity grid</th></tr></thead><tbody>" + "".join(per_subject) + "</tbody></table></div>")
    for condition in conditions:
        if condition in by_condition:
            parts.append(f"<p><b>Checks under the {esc(condition)} condition</b></p>"
                         + _checks_html(by_condition[condition].get("checks", [])))
    return "".join(parts)


def claims_html(report: ReportData) -> str:
    """The claims ledger (results.json "claims", computed by :mod:`study.paper.claims` and
    :mod:`study.paper.sensitivity`), one row per claim: the claim (figure and short name), the paper's
    words (at most 25, or the whole quote if it has at most 28: :func:`_short_quote`; the whole quote in the
    ``title`` and behind the disclosure), what we measured (short),
    the verdict under each condition and the headline over the sensitivity grid with k of N points
    reproduced.  Behind the row's ``<details>``: our reading of the claim, the headline and the flipping
    choices, every subject's base verdict under each condition, and the checks with their values and
    tie tolerances."""
    claims = report.get("claims")
    if not claims:
        return missing_html(report, "claims")
    conditions = report.conditions
    subjects = list(report.get("sensitivity", "subjects", default=[]) or []) or \
        list((claims[0].get("verdicts") or {}).keys())
    primary = subjects[0] if subjects else "proposed"
    rows = []
    for claim in claims:
        headline = claim.get("headline") or claim.get("verdict", "")
        sensitivity = claim.get("sensitivity") or {}
        by_condition = claim.get("conditions") or {PRIMARY_CONDITION: claim}
        untestable = str(claim.get("untestable") or "")
        per_condition = []
        for condition in conditions:
            entry = by_condition.get(condition) or {}
            verdict = (entry.get("verdicts") or {}).get(primary) or entry.get("verdict")
            per_condition.append(_verdict_html(verdict, untestable if verdict.startswith("not testable") else "")
                                 if verdict else "absent")
        points = claim.get("points")
        reproduced = claim.get("reproduced_points")
        if points is None or reproduced is None:
            grid_entry = sensitivity.get(primary) or {}
            points, fraction = grid_entry.get("points"), grid_entry.get("fraction_reproduced")
            reproduced = None if points is None or fraction is None else int(round(fraction * points))
        count = (f"{num(reproduced)} of {num(points)}" if points is not None and reproduced is not None
                 else "grid: absent")
        grid = (_verdict_html(claim.get("headline_class") or headline, headline)
                + f'<span class="count">{count}</span>')
        quote = " ".join(str(claim.get("paper", "")).split())
        short = _short_quote(quote)
        figure, name = _claim_name(claim)
        statement = str(claim.get("statement") or "")
        primary_checks = by_condition.get(PRIMARY_CONDITION, claim).get("checks", [])
        n_checks = len(primary_checks)
        summary = f"{n_checks} check{'s' if n_checks != 1 else ''}, controllers, grid"
        claim_cell = (f'<span id="claim-{esc(claim.get("id", ""))}" class="claim-name"'
                      + (f' title="{esc(statement)}"' if statement else "") + f"><b>{esc(figure)}</b> "
                      f"{esc(name)}</span>")
        quote_cell = f'<q title="{esc(quote)}">{esc(short)}</q>' if short != quote else f"<q>{esc(quote)}</q>"
        measured_cell = (f'<span class="metric" title="{esc(claim.get("metric", ""))}">{_short_metric(primary_checks)}'
                         "</span>"
                         f'<details class="ledger-more"><summary>{summary}</summary>'
                         + _ledger_details(claim, primary, subjects, conditions, by_condition, quote) + "</details>")
        rows.append((claim_cell, quote_cell, measured_cell, per_condition, grid))
    n_points = len(report.get("sensitivity", "grid", default=[]) or [])
    caption = (f"Claims ledger ({len(claims)} claims): every qualitative claim of Section 5 and the conclusion, "
               "the checks that test it and their values (behind each row's disclosure). Verdict under one condition "
               f"(study.paper.claims, for {controller_html(primary)}): every check passes → "
               + _verdict_html("reproduced") + "; none fails and at least one ties → "
               + _verdict_html("not distinguished")
               + "; passes and fails → " + _verdict_html("mixed") + "; a fail and no pass → "
               + _verdict_html("not reproduced") + "; a claim the paper's set-up cannot test → "
               + _verdict_html("not testable as set up") + " (tested instead on our variant, marked “ours”). Ties "
               "use the absolute and relative tolerances printed in each check. The headline is that of "
               f"{controller_html(primary)} over the {n_points} points of the sensitivity grid, with f the "
               "fraction of points where the claim is reproduced: reproduced (robust) f = 1; mostly "
               "reproduced f ≥ 2/3; mixed 1/3 ≤ f < 2/3; rarely reproduced 0 < f < 1/3; not reproduced "
               "(robust) f = 0 with a fail; not distinguished (robust) when every point ties; each headline "
               "gives k of N and the base-point verdict per condition.")
    columns = (['<col class="c-claim">', '<col class="c-paper">', '<col class="c-measured">']
               + ['<col class="c-verdict">'] * len(conditions) + ['<col class="c-grid">'])
    header = (["claim", "the paper's words", "what we measured"]
              + [f'<span title="{esc(condition_title(report, c))}">verdict, {esc(c)}</span>' for c in conditions]
              + [f"over the grid (k of {num(n_points)})" if n_points else "over the grid"])
    body = []
    for claim_cell, quote_cell, measured_cell, per_condition, grid in rows:
        cells = ([f'<td class="claim">{claim_cell}</td>', f'<td class="paper-words">{quote_cell}</td>',
                  f'<td class="measured">{measured_cell}</td>']
                 + [f'<td class="verdict-cell">{v}</td>' for v in per_condition]
                 + [f'<td class="grid-cell">{grid}</td>'])
        body.append("<tr>" + "".join(cells) + "</tr>")
    return ('<div class="ledger-wrap"><table id="claims-table" class="claims ledger">'
            f"<caption>{caption}</caption><colgroup>{''.join(columns)}</colgroup>"
            "<thead><tr>" + "".join(f"<th>{h}</th>" for h in header) + "</tr></thead><tbody>"
            + "".join(body) + "</tbody></table></div>")


def sensitivity_html(report: ReportData) -> str:
    """The sensitivity grid (results.json "sensitivity"): its points and, per point and subject,
    how many claims are reproduced there."""
    section = report.get("sensitivity")
    if not section or not section.get("grid"):
        return section_html("sensitivity", "Sensitivity grid", missing_html(report, "sensitivity.grid"))
    grid = section["grid"]
    subjects = list(section.get("subjects") or [])
    per_claim = section.get("claims") or {}
    rows = []
    for index, point in enumerate(grid):
        counts = []
        for subject in subjects:
            verdicts = [(entry.get(subject) or {}).get("verdicts") or [] for entry in per_claim.values()]
            reproduced = sum(1 for v in verdicts if index < len(v) and v[index] == "reproduced")
            counts.append(f"{reproduced} of {len(verdicts)}")
        rows.append([num(index + 1), esc(point.get("label", "")), esc(point.get("condition", "")),
                     esc(point.get("axis", "")), esc(point.get("value", "")) or "—", esc(point.get("actuator", "")),
                     num(point.get("saturation_rad")), num(point.get("gain_scale")), num(point.get("seed"))]
                    + counts)
    header = (["#", "point", "condition", "axis varied", "value", "actuator", "saturation [rad]",
               "outer-gain scale", "tuning seed"] + [f"claims reproduced, {controller_html(s)}" for s in subjects])
    body = ("<p>The choices the paper leaves open, varied one at a time around each condition's base point; every "
            "claim's verdict is recomputed at every point (the ledger's headline verdicts and flipping choices "
            "come from this grid).</p>"
            + table_html(header, rows, "sensitivity-grid", f"Sensitivity grid ({len(grid)} points; results.json "
                         "sensitivity.grid).", "metrics"))
    return section_html("sensitivity", "Sensitivity grid", body)


def assumptions_html(report: ReportData) -> str:
    """The assumptions table (results.json "assumptions": item, paper, ours, reason)."""
    assumptions = report.get("assumptions")
    if not assumptions:
        return missing_html(report, "assumptions")
    rows = [[esc(a.get("item", "")), esc(a.get("paper", "")), esc(a.get("ours", "")), esc(a.get("reason", ""))]
            for a in assumptions]
    return table_html(["item", "paper", "ours", "reason"], rows, "assumptions-table",
                      f"Assumptions and corrections ({len(rows)} entries): where the paper is silent, ambiguous or "
                      "wrong, what we do instead and why.", "assumptions")


def environment_html(report: ReportData, render_seconds: float | None = None) -> str:
    """Package versions, solver, machine and run time (results.json "environment")."""
    environment = report.get("environment")
    if environment is None:
        return missing_html(report, "environment")
    rows = []
    for key, value in flatten(environment):
        if key.startswith("lock.packages."):
            continue        # every pin: in constraints.txt; the table shows the match and any mismatch
        rows.append([esc(key.replace("_", " ").replace(".", " › ")), value_html(value)])
    pins = (environment.get("lock") or {}).get("packages") or {}
    if pins:
        rows.append(["lock › packages", f"{len(pins)} pinned in constraints.txt, "
                     f"{sum(1 for v in pins.values() if (v or {}).get('matches_lock'))} installed as pinned"])
    solvers = sorted({str(report.get("synthesis", plane, stack, "solver"))
                      for plane in ("vertical", "horizontal") for stack in ("drake", "cvxpy")
                      if report.get("synthesis", plane, stack, "solver")})
    if solvers:
        rows.append(["SDP solvers (synthesis)", esc(", ".join(solvers))])
    integration = report.get("robustness", "monte_carlo", "integration", default=None)
    if integration:
        rows.append(["Monte Carlo integration (implementation)", esc(integration)])
    if render_seconds is not None:
        rows.append(["report render time [s]", num(render_seconds)])
    return table_html(["entry", "value"], rows, "environment-table", "Environment of the study run.", "generic")
