"""The simulated figures (Figs. 5-9, each panel with its discussion, metrics tables per condition) and
the generic tables and sample plots the robustness section uses."""

from __future__ import annotations

from typing import Mapping


from aurv_drake.model import paper
from study.paper.claims import metric_label
from study.report.format import ROUND_OFF_LEVEL, ReportError, _esc, _fixed, _num, _signed, angle_text  # noqa: F401
from study.report.base import (  # noqa: F401
    PRIMARY_CONDITION,
    REPLAY_FILE,
    ReportData,
    SpanCell,
    _CONTROLLER_TEXT,
    _condition_title,
    _controller_html,
    _discussion_html,
    _failed_runs,
    _figure,
    _generic_table,
    _missing,
    _ordered,
    _table,
    _value_html,
)


def _scenario_metrics_table(report: ReportData, scenario: str, element_id: str,
                            condition: str = PRIMARY_CONDITION) -> str:
    runs = report.get("scenarios", condition, scenario, default={}) or {}
    if not runs:
        return _missing(report, f"scenarios.{condition}.{scenario}")
    controllers = _ordered(runs)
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
        cells = [_esc(metric_label(scenario, metric))]
        for controller in controllers:
            if runs[controller].get("failed"):
                # One cell for the whole column of a failed run, with the reason.
                cells.append(SpanCell(f'<span class="beyond">failed run: {_esc(runs[controller].get("error", ""))}'
                                      "</span>", rows=len(metrics)) if index == 0 else None)
                continue
            value = runs[controller].get(metric, "not measured")
            if value is None:
                value = "never" if "time" in metric else "undefined"
            cells.append(_metric_cell(scenario, metric, value))
        rows.append(cells)
    table = _table(["metric"] + [_controller_html(c) for c in controllers], rows, element_id,
                   f"Metrics of our runs, {_esc(_condition_title(report, condition))} (results.json "
                   f"scenarios.{_esc(condition)}.{_esc(scenario)}; “after the transient” = after the scenario's "
                   "transient window).", "metrics")
    vertex_rows = []
    for controller in controllers:
        for run in runs[controller].get("vertex_runs") or []:
            vertex_rows.append((controller, run))
    if vertex_rows:
        keys = [k for k in vertex_rows[0][1] if k != "vertex"]
        vertex_rows = [[_controller_html(c), _esc(str(run.get("vertex", "")).replace("_", " "))]
                       + [("never" if "time" in k else "undefined") if run.get(k) is None else _value_html(run[k])
                          for k in keys] for c, run in vertex_rows]
        table += _table(["controller", "vertex"] + [_esc(metric_label(scenario, k)) for k in keys], vertex_rows,
                        f"{element_id}-vertices", f"The same scenario at each ±{_num(paper.UNCERTAINTY_PERCENT)} % "
                        f"vertex of the plane's polytope ({_esc(condition)} condition).", "metrics")
    return table


def _metric_cell(scenario: str, metric: str, value) -> str:
    """A metric for a table: angles in rad (as in results.json) with degrees in brackets; a value
    below :data:`study.report.format.ROUND_OFF_LEVEL` in magnitude prints as "0 (round-off)"."""
    if isinstance(value, str):
        return _esc(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool) and 0 < abs(value) < ROUND_OFF_LEVEL:
        return f'0 <small title="{_num(value)}">(round-off)</small>'
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        label = metric_label(scenario, metric)
        if label.endswith("[rad]"):
            return angle_text(value)
        if label.endswith("[rad/s]"):
            return angle_text(value, rate=True)
    return _num(value)


def _figure_panels_html(report: ReportData, figure: str, condition: str, suffix: str) -> str:
    from study.report.figures import FIGURES, missing_signals
    from study.report.discussion import panel_discussion

    spec = FIGURES[figure]
    series = report.series_for(condition)
    failed = {key: error for key, error in _failed_runs(report.results).items()
              if key.startswith(f"{condition}/{spec.scenario}/")}
    parts = []
    for key, error in failed.items():
        controller = key.split("/")[-1]
        parts.append(f'<p class="failed"><b>{_controller_html(controller)}: the run failed</b> '
                     f"({_esc(condition)} condition: {_esc(error)}); it is recorded as such and not drawn.</p>")
    missing = missing_signals(series, figure) if series else [f"{spec.scenario} ({condition}: no file)"]
    missing = [m for m in missing if f"{condition}/" + "/".join(m.split("/")[:2]) not in failed]
    if missing and report.strict:
        raise ReportError(f"Fig. {spec.number} ({condition}): missing time series {missing}")
    parts.append('<div class="panels">')
    note = "" if condition == PRIMARY_CONDITION else condition
    for panel in spec.panels:
        element_id = f"{spec.id}{panel.letter}{suffix}"
        title = (f'<a class="figlink" href="#{element_id}"><b>Fig. {spec.number}{panel.letter}.</b></a> '
                 f"{_esc(panel.title)}" + (" (ours, not a panel of the paper)" if panel.ours else "")
                 + (f" ({_esc(condition)} condition)" if note else ""))
        try:
            svg = report.panel_svg(figure, panel.letter, condition, note)
        except KeyError as error:
            parts.append(f'<figure id="{element_id}"><figcaption>{title}</figcaption>'
                         + _missing(report, f"time series for {element_id} ({error})") + "</figure>")
            continue
        discussion = panel_discussion(report, figure, panel.letter, condition)
        parts.append(_figure(element_id, svg, "image/svg+xml", title + _discussion_html(discussion)))
    parts.append("</div>")
    if missing:
        parts.append(_missing(report, f"time series ({condition}) " + ", ".join(missing)))
    return "".join(parts)


def paper_caption(spec) -> str:
    """The paper's caption of a figure, as printed: its title and its own panels (ours left out)."""
    caption = spec.caption.format(p=_num(paper.UNCERTAINTY_PERCENT))
    panels = ", ".join(f"({p.letter}) {p.title}" for p in spec.panels if not p.ours)
    return f"Figure {spec.number}. {caption} {panels}."


def scenario_figure_html(report: ReportData, figure: str) -> str:
    """A paper figure (Figs. 5-9): its panels under the primary condition with every controller, its
    metrics table, and the other conditions' panels and metrics in a collapsible block."""
    from study.report.figures import FIGURES

    spec = FIGURES[figure]
    caption = spec.caption.format(p=_num(paper.UNCERTAINTY_PERCENT))
    parts = [f'<section id="{spec.id}"><h2>Fig. {spec.number}: {_esc(caption)}</h2>']
    compared = "; ".join(_CONTROLLER_TEXT.get(c, c) for c in spec.controllers)
    added = [p for p in spec.panels if p.ours]
    parts.append(f"<p class='caption-note'><b>Paper's caption.</b> {_esc(paper_caption(spec))} "
                 + (" ".join(f"<b>Panel ({p.letter}) is ours</b> ({_esc(p.title)}), not the paper's."
                             for p in added) + " " if added else "")
                 + f"<b>Ours</b>, from the saved time series of the {_esc(_condition_title(report, PRIMARY_CONDITION))}"
                 f": {_esc(compared)}.</p>")
    if spec.number == 9 and (report.out_dir / REPLAY_FILE).exists():
        parts.append(f'<p>The 3D circle mission can be replayed interactively (Meshcat, a separate page): '
                     f'<a href="{REPLAY_FILE}">{REPLAY_FILE}</a>.</p>')
    parts.append(_figure_panels_html(report, figure, PRIMARY_CONDITION, ""))
    parts.append(_scenario_metrics_table(report, spec.scenario, f"metrics-{spec.id}", PRIMARY_CONDITION))
    for condition in report.conditions:
        if condition == PRIMARY_CONDITION:
            continue
        parts.append(f'<details id="{spec.id}-{_esc(condition)}"><summary>Fig. {spec.number} under the '
                     f"{_esc(_condition_title(report, condition))}: panels and metrics</summary>"
                     + _figure_panels_html(report, figure, condition, f"-{condition}")
                     + _scenario_metrics_table(report, spec.scenario, f"metrics-{spec.id}-{condition}", condition)
                     + "</details>")
    parts.append("</section>")
    return "".join(parts)


def _figure_items(figures, captions: Mapping | None = None) -> list[dict]:
    """Robustness figures as ``[{"id", "file", "caption"}]`` from either that list or ``{name: file}``
    (captions from ``captions[name]`` where given)."""
    captions = captions or {}
    if isinstance(figures, Mapping):
        return [{"id": f"robustness-figure-{name}", "file": file,
                 "caption": captions.get(name, name.replace("_", " ").capitalize() + ".")}
                for name, file in figures.items()]
    return list(figures or [])


def _drivers_html(drivers) -> str:
    if not drivers:
        return "none"
    parts = []
    for driver in drivers:
        if isinstance(driver, Mapping):
            parts.append(", ".join(f"{_esc(k)} {_value_html(v)}" for k, v in driver.items()))
        else:
            parts.append(_value_html(driver))
    return "; ".join(parts)


def _monte_carlo_samples_html(report: ReportData, monte_carlo: Mapping) -> str:
    """ECDF and interval plots of the per-draw ``samples`` a Monte Carlo case saves (if any)."""
    from study.report.figures import box_figure, ecdf_figure, figure_to_svg

    parts = []
    for index, case in enumerate(monte_carlo.get("cases", [])):
        controllers = case.get("controllers", {})
        from study.report.labels import label as key_label
        label = f"{key_label(case.get('mission', ''))}, ±{_num(case.get('p_percent'))} %"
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
            medians = "; ".join(f"{_esc(_CONTROLLER_TEXT.get(c, c))} {_num(s[metric]['median'])}"
                                for c, s in controllers.items() if isinstance(s.get(metric), Mapping)
                                and s[metric].get("median") is not None)
            note = _discussion_html(f"Medians: {medians}." if medians else "")
            title = f"{key_label(case.get('mission', ''))}, ±{case.get('p_percent')} %"
            svg = figure_to_svg(ecdf_figure(samples, label_text, title)).encode()
            parts.append(_figure(f"robustness-mc-{index}-{metric}-ecdf", svg, "image/svg+xml",
                                 f"ECDF of {_esc(label_text)} over the completed draws ({_esc(label)})." + note))
            svg = figure_to_svg(box_figure(samples, label_text, title)).encode()
            parts.append(_figure(f"robustness-mc-{index}-{metric}-box", svg, "image/svg+xml",
                                 f"Median and 5 %-95 % interval of {_esc(label_text)} ({_esc(label)})." + note))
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


def _auto_tables(node: Mapping, element_id: str, caption: str) -> str:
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
                rows.append([_esc(name), _esc(_CONTROLLER_TEXT.get(controller, controller))]
                            + [_value_html(stats.get(m)) if m in stats else "absent" for m in metrics])
        descriptions = "; ".join(f"<b>{_esc(name)}</b>: {_esc(case.get('description', ''))}"
                                 for name, case in cases.items() if case.get("description"))
        parts.append(_table(["case", "controller"] + [_esc(m.replace("_", " ")) for m in metrics], rows,
                            element_id, _esc(caption) + (f". Cases: {descriptions}" if descriptions else ""),
                            "metrics"))
        rest = {k: v for k, v in node.items() if k != "cases"}
        if rest:
            parts.append(_generic_table(rest, f"{element_id}-settings", _esc(caption) + " (settings)"))
        return "".join(parts)
    columns, n = _columns(node)
    if columns:
        rows = [[_value_html(node[k][i]) for k in columns] for i in range(n)]
        parts.append(_table([_esc(k.replace("_", " ")) for k in columns], rows, element_id, _esc(caption), "metrics"))
        rest = {k: v for k, v in node.items() if k not in columns}
        if rest:
            parts.append(_generic_table(rest, f"{element_id}-settings", _esc(caption) + " (other entries)"))
        return "".join(parts)
    children = {k: v for k, v in node.items() if isinstance(v, Mapping) and v}
    if children and len(children) == len(node):
        for key, child in children.items():
            parts.append(_auto_tables(child, f"{element_id}-{key}", f"{caption}.{key}"))
        # Keep the section's own id on the first table of the group.
        return f'<div id="{_esc(element_id)}">' + "".join(parts) + "</div>"
    return _generic_table(node, element_id, _esc(caption))


def robustness_html(report: ReportData) -> str:
    """The robustness section as prose (:mod:`study.report.robustness`)."""
    from study.report.robustness import robustness_html as section_html

    return section_html(report)
