"""The simulated figures: Figs. 5-9, each panel with its discussion, and their metrics tables per condition."""

from __future__ import annotations

from aurv_drake.model import paper
from study.paper.claims import metric_label
from study.report.base import (CONTROLLER_TEXT, PRIMARY_CONDITION, REPLAY_FILE, ReportData, SpanCell,
                               condition_title, controller_html, discussion_html, failed_runs, figure_html,
                               missing_html, ordered_controllers, table_html, value_html)
from study.report.discussion import panel_discussion
from study.report.figures import DIFFERENCE_BASELINE, FIGURES, missing_signals
from study.report.format import ROUND_OFF_LEVEL, ReportError, esc, labelled_value, num


def _scenario_metrics_table(report: ReportData, scenario: str, element_id: str,
                            condition: str = PRIMARY_CONDITION) -> str:
    runs = report.get("scenarios", condition, scenario, default={}) or {}
    if not runs:
        return missing_html(report, f"scenarios.{condition}.{scenario}")
    controllers = ordered_controllers(runs)
    metrics = []
    for controller in controllers:
        for metric, value in runs[controller].items():
            if metric not in metrics and metric != "failed" and (value is None or (
                    isinstance(value, (int, float)) and not isinstance(value, bool))):
                metrics.append(metric)
    rows = []
    if not metrics:
        metrics = ["run"]
    for index, metric in enumerate(metrics):
        cells = [esc(metric_label(scenario, metric))]
        for controller in controllers:
            if runs[controller].get("failed"):
                # One cell for the whole column of a failed run, with the reason.
                cells.append(SpanCell(f'<span class="beyond">failed run: {esc(runs[controller].get("error", ""))}'
                                      "</span>", rows=len(metrics)) if index == 0 else None)
                continue
            value = runs[controller].get(metric, "not measured")
            if value is None:
                value = "never" if "time" in metric else "undefined"
            cells.append(_metric_cell(scenario, metric, value))
        rows.append(cells)
    table = table_html(["metric"] + [controller_html(c) for c in controllers], rows, element_id,
                       f"Metrics of our runs, {esc(condition_title(report, condition))} (results.json "
                       f"scenarios.{esc(condition)}.{esc(scenario)}; “after the transient” = after the scenario's "
                       "transient window).", "metrics")
    vertex_rows = []
    for controller in controllers:
        for run in runs[controller].get("vertex_runs") or []:
            vertex_rows.append((controller, run))
    if vertex_rows:
        keys = [k for k in vertex_rows[0][1] if k != "vertex"]
        vertex_rows = [[controller_html(c), esc(str(run.get("vertex", "")).replace("_", " "))]
                       + [("never" if "time" in k else "undefined") if run.get(k) is None else value_html(run[k])
                          for k in keys] for c, run in vertex_rows]
        table += table_html(["controller", "vertex"] + [esc(metric_label(scenario, k)) for k in keys], vertex_rows,
                            f"{element_id}-vertices", f"The same scenario at each ±{num(paper.UNCERTAINTY_PERCENT)} % "
                            f"vertex of the plane's polytope ({esc(condition)} condition).", "metrics")
    return table


def _metric_cell(scenario: str, metric: str, value) -> str:
    """A metric for a table: angles in rad (as in results.json) with degrees in brackets; a value
    below :data:`study.report.format.ROUND_OFF_LEVEL` in magnitude prints as "0 (round-off)"."""
    if isinstance(value, str):
        return esc(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool) and 0 < abs(value) < ROUND_OFF_LEVEL:
        return f'0 <small title="{num(value)}">(round-off)</small>'
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return labelled_value(value, metric_label(scenario, metric))
    return num(value)


def _difference_condition(report: ReportData, spec, panel) -> str | None:
    """The condition whose difference panel ``panel`` of figure ``spec`` the page shows (None: no condition
    has both runs)."""
    ordered = [PRIMARY_CONDITION] + [c for c in report.conditions if c != PRIMARY_CONDITION]
    for condition in ordered:
        runs = ((report.series_for(condition) or {}).get(spec.scenario)) or {}
        if all(panel.signal in (runs.get(c) or {}) for c in (DIFFERENCE_BASELINE, "proposed")):
            return condition
    return None


def _figure_panels_html(report: ReportData, figure: str, condition: str, suffix: str) -> str:
    spec = FIGURES[figure]
    series = report.series_for(condition)
    failed = {key: error for key, error in failed_runs(report.results).items()
              if key.startswith(f"{condition}/{spec.scenario}/")}
    parts = []
    for key, error in failed.items():
        controller = key.split("/")[-1]
        parts.append(f'<p class="failed"><b>{controller_html(controller)}: the run failed</b> '
                     f"({esc(condition)} condition: {esc(error)}); it is recorded as such and not drawn.</p>")
    missing = missing_signals(series, figure) if series else [f"{spec.scenario} ({condition}: no file)"]
    missing = [m for m in missing if f"{condition}/" + "/".join(m.split("/")[:2]) not in failed]
    if missing and report.strict:
        raise ReportError(f"Fig. {spec.number} ({condition}): missing time series {missing}")
    parts.append('<div class="panels">')
    note = "" if condition == PRIMARY_CONDITION else condition
    for panel in spec.panels:
        # A difference panel (ours - ANFSMC) is drawn once per figure (the page has a size budget): under the
        # primary condition, where the paper's comparisons are read, or, where a run of the two failed
        # there (Fig. 8: ANFSMC aborts with the ideal fins), under the first condition with both runs.
        if panel.kind == "difference" and _difference_condition(report, spec, panel) != condition:
            continue
        element_id = f"{spec.id}{panel.letter}{suffix}"
        title = (f'<a class="figlink" href="#{element_id}"><b>Fig. {spec.number}{panel.letter}.</b></a> '
                 f"{esc(panel.title)}" + (" (ours, not a panel of the paper)" if panel.ours else "")
                 + (f" ({esc(condition)} condition)" if note else ""))
        try:
            svg = report.panel_svg(figure, panel.letter, condition, note)
        except KeyError as error:
            parts.append(f'<figure id="{element_id}"><figcaption>{title}</figcaption>'
                         + missing_html(report, f"time series for {element_id} ({error})") + "</figure>")
            continue
        discussion = panel_discussion(report, figure, panel.letter, condition)
        parts.append(figure_html(element_id, svg, "image/svg+xml", title + discussion_html(discussion)))
    parts.append("</div>")
    if missing:
        parts.append(missing_html(report, f"time series ({condition}) " + ", ".join(missing)))
    return "".join(parts)


def paper_caption(spec) -> str:
    """The paper's caption of a figure, as printed: its title and its own panels (ours left out)."""
    caption = spec.caption.format(p=num(paper.UNCERTAINTY_PERCENT))
    panels = ", ".join(f"({p.letter}) {p.title}" for p in spec.panels if not p.ours)
    return f"Figure {spec.number}. {caption} {panels}."


def scenario_figure_html(report: ReportData, figure: str) -> str:
    """A paper figure (Figs. 5-9): its panels under the primary condition with every controller, its
    metrics table, and the other conditions' panels and metrics in a collapsible block."""
    spec = FIGURES[figure]
    caption = spec.caption.format(p=num(paper.UNCERTAINTY_PERCENT))
    parts = [f'<section id="{spec.id}"><h2>Fig. {spec.number}: {esc(caption)}</h2>']
    compared = "; ".join(CONTROLLER_TEXT.get(c, c) for c in spec.controllers)
    added = [p for p in spec.panels if p.ours]
    parts.append(f"<p class='caption-note'><b>Paper's caption.</b> {esc(paper_caption(spec))} "
                 + (" ".join(f"<b>Panel ({p.letter}) is ours</b> ({esc(p.title)}), not the paper's."
                             for p in added) + " " if added else "")
                 + f"<b>Ours</b>, from the saved time series of the {esc(condition_title(report, PRIMARY_CONDITION))}"
                 f": {esc(compared)}.</p>")
    if spec.number == 9 and report.links_replay():
        parts.append(f'<p>The 3D circle mission can be replayed interactively (Meshcat, a separate page): '
                     f'<a href="{REPLAY_FILE}">{REPLAY_FILE}</a>.</p>')
    parts.append(_figure_panels_html(report, figure, PRIMARY_CONDITION, ""))
    parts.append(_scenario_metrics_table(report, spec.scenario, f"metrics-{spec.id}", PRIMARY_CONDITION))
    for condition in report.conditions:
        if condition == PRIMARY_CONDITION:
            continue
        parts.append(f'<details id="{spec.id}-{esc(condition)}"><summary>Fig. {spec.number} under the '
                     f"{esc(condition_title(report, condition))}: panels and metrics</summary>"
                     + _figure_panels_html(report, figure, condition, f"-{condition}")
                     + _scenario_metrics_table(report, spec.scenario, f"metrics-{spec.id}-{condition}", condition)
                     + "</details>")
    parts.append("</section>")
    return "".join(parts)
