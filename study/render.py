"""Render the HTML report from ``results.json`` by executing its notebook twin.

The report's source is the jupytext notebook ``study/report_notebook.py``
(py:percent; open it in Jupyter as a notebook).  :func:`render_report`

1. loads and checks ``results.json`` and the time series (:class:`ReportData`);
2. writes the 3D replay ``replay_fig9.html`` beside the report (Meshcat);
3. executes the notebook with nbclient, its parameters injected in a cell
   after the one tagged ``parameters`` (papermill style);
4. exports the outputs with nbconvert (``HTMLExporter``, template
   ``basic``, no input cells) into one page with an inline stylesheet;
5. refuses to write a page that references any external script, stylesheet
   or image, or that contains ``NaN``.

Every section of the page is built by a ``*_html(report)`` function of this
module from the loaded data, so the notebook stays a readable outline and
every number on the page comes from ``results.json`` (ours), the time series
(curves) or :mod:`aurv_drake.paper` (the paper's printed values).

Command line: ``python -m study.render [--results report/results.json] [--out report]``.
"""

from __future__ import annotations

import argparse
import base64
import html
import json
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from aurv_drake import paper
from study.atomic import write_text
from study.claims import VERDICTS, metric_label
from study.figures import CONTROLLER_STYLES

__all__ = [
    "REQUIRED_SECTIONS",
    "REPLAY_FILE",
    "NOTEBOOK",
    "ReportError",
    "ReportData",
    "render_report",
    "check_self_contained",
    "printed_tolerance",
    "compare_arrays",
    "header_html",
    "findings_html",
    "conditions_html",
    "tuning_html",
    "controllers_html",
    "paper_gain_window_html",
    "sensitivity_html",
    "fig3_html",
    "tables23_html",
    "linearization_html",
    "synthesis_html",
    "audit_html",
    "scenario_figure_html",
    "table4_html",
    "claims_html",
    "robustness_html",
    "assumptions_html",
    "environment_html",
    "wrap_page",
    "main",
]

#: Top-level sections of results.json the published report needs.
REQUIRED_SECTIONS = ("linearization", "synthesis", "conditions", "tuning", "controllers", "scenarios",
                     "scenario_settings", "paper_gain_window", "sensitivity", "claims", "assumptions",
                     "robustness", "environment")
#: The condition drawn first (timeseries.npz); the others are in timeseries_<condition>.npz.
PRIMARY_CONDITION = "paper"
#: Order of the controllers in tables.
CONTROLLER_ORDER = ("proposed", "proposed_corrected", "paper_gain", "anfsmc", "lqr")
#: The replay written beside index.html.
REPLAY_FILE = "replay_fig9.html"
#: The notebook twin of the report.
NOTEBOOK = Path(__file__).with_name("report_notebook.py")
_REPO = Path(__file__).resolve().parent.parent

#: Factor printed in front of each matrix of Section 5 ("P = 1 × 10^3 × (...)");
#: entries are printed with four decimals after that factor.
PRINTED_SCALE = {
    "vertical": {"H": 1.0, "G": 1.0, "C": 1.0, "P": 1e3, "Q": 1e3, "R": 1e3, "K": 1.0},
    "horizontal": {"H": 1.0, "G": 1.0, "C": 1.0, "P": 1e-8, "Q": 1.0, "R": 1e-10, "K": 1.0},
}
_PLANE_TEXT = {"vertical": "vertical (diving) plane", "horizontal": "horizontal (steering) plane"}
_PLANE_PRINTED = {"vertical": paper.VERTICAL, "horizontal": paper.HORIZONTAL}
_PLANE_TABLE = {"vertical": ("table2", 2, paper.TABLE2), "horizontal": ("table3", 3, paper.TABLE3)}
_COEFFICIENT_TEXT = {"Zwdot": "C<sub>Zẇ</sub>", "Mqdot": "C<sub>Mq̇</sub>", "Yvdot": "C<sub>Yv̇</sub>",
                     "Nrdot": "C<sub>Nṙ</sub>"}
#: Controller names on the page: the labels of the figures' legends (one name and colour per controller).
_CONTROLLER_TEXT = {name: style["label"] for name, style in CONTROLLER_STYLES.items()}


from study.report_format import ReportError, _esc, _fixed, _num, _signed, angle_text  # noqa: E402 (re-exported)


def _scale_text(scale: float) -> str:
    if scale == 1.0:
        return ""
    exponent = int(round(math.log10(scale)))
    return f" (printed as 1 × 10<sup>{exponent}</sup> × …)"


def printed_tolerance(value: float) -> float:
    """Half a unit of the last digit of a number as transcribed from the paper.

    ``value`` must be the transcribed number itself (its shortest ``repr``
    has the printed digits), e.g. -5079.25 -> 0.005, 1.3e-05 -> 5e-07,
    -0.018 -> 0.0005, 0.0 -> 0.5.
    """
    text = repr(float(value)).lower()
    mantissa, _, exponent = text.partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    if mantissa.endswith(".0"):
        decimals = 0
    return 0.5 * 10.0 ** (-decimals + (int(exponent) if exponent else 0))


@dataclass(frozen=True)
class Comparison:
    """Entrywise comparison of a printed and a computed array."""

    printed: np.ndarray
    ours: np.ndarray
    tolerance: np.ndarray

    @property
    def difference(self) -> np.ndarray:
        return self.ours - self.printed

    @property
    def beyond(self) -> np.ndarray:
        return np.abs(self.difference) > self.tolerance

    @property
    def max_abs_difference(self) -> float:
        return float(np.max(np.abs(self.difference))) if self.difference.size else 0.0


def compare_arrays(printed, ours, tolerance) -> Comparison:
    """Compare ``ours`` with the paper's ``printed`` entries, flagging ``|Δ| > tolerance``.

    Raises
    ------
    ReportError
        If the shapes differ or a value is not finite.
    """
    printed = np.asarray(printed, dtype=float)
    ours = np.asarray(ours, dtype=float)
    if printed.size == ours.size and printed.shape != ours.shape:
        ours = ours.reshape(printed.shape)
    if printed.shape != ours.shape:
        raise ReportError(f"shape mismatch: paper {printed.shape}, ours {ours.shape}")
    if not (np.all(np.isfinite(printed)) and np.all(np.isfinite(ours))):
        raise ReportError("non-finite value in a compared array")
    tolerance = np.broadcast_to(np.asarray(tolerance, dtype=float), printed.shape)
    return Comparison(printed, ours, tolerance)


# ----------------------------------------------------------------------
# Embedding
def _data_uri(payload: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(payload).decode('ascii')}"


def _figure(element_id: str, image: bytes, mime: str, caption_html: str, css_class: str = "") -> str:
    cls = f' class="{css_class}"' if css_class else ""
    return (f'<figure id="{_esc(element_id)}"{cls}><img alt="{_esc(element_id)}" '
            f'src="{_data_uri(image, mime)}"><figcaption>{caption_html}</figcaption></figure>')


def _discussion_html(text: str) -> str:
    """The discussion paragraph of a figure's caption (HTML)."""
    return f'<p class="discussion">{text}</p>' if text else ""


def _table(header: Sequence[str], rows: Iterable[Sequence[str]], element_id: str = "",
           caption: str = "", css_class: str = "") -> str:
    """An HTML table; header and cells are HTML (escape before)."""
    attributes = (f' id="{_esc(element_id)}"' if element_id else "") + (f' class="{css_class}"' if css_class else "")
    parts = [f"<table{attributes}>"]
    if caption:
        parts.append(f"<caption>{caption}</caption>")
    parts.append("<thead><tr>" + "".join(f"<th>{h}</th>" for h in header) + "</tr></thead><tbody>")
    for row in rows:
        parts.append("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>")
    parts.append("</tbody></table>")
    return "".join(parts)


def check_self_contained(page: str) -> list[str]:
    """External resources an HTML page would load (``src``/``href`` of scripts,
    stylesheets, images, frames; ``url(...)`` and ``@import`` in CSS); empty if none."""
    problems = []
    for match in re.finditer(r"<(script|img|iframe|link|source|video|audio|embed|object)\b[^>]*>", page, re.I):
        tag = match.group(0)
        for attribute in re.finditer(r"\b(src|href|data)\s*=\s*[\"']?([^\"'\s>]+)", tag, re.I):
            target = attribute.group(2)
            if target.startswith("data:") or target.startswith("#"):
                continue
            if match.group(1).lower() == "link" or re.match(r"^(https?:)?//", target) or attribute.group(1) == "src":
                problems.append(f"<{match.group(1)}> loads {target[:80]}")
    for match in re.finditer(r"url\(\s*[\"']?(?!data:|#)([^\"')]+)", page):
        problems.append(f"CSS url({match.group(1)[:80]})")
    if re.search(r"@import", page):
        problems.append("CSS @import")
    return problems


# ----------------------------------------------------------------------
@dataclass
class ReportData:
    """Everything the report shows, loaded once.

    Attributes
    ----------
    results : dict
        Parsed results.json.
    series : dict
        Time series of the primary condition (``paper``, ``timeseries.npz``):
        ``{scenario: {controller: {signal: array}}}`` (see :mod:`study.figures`).
    timeseries_meta : dict
    out_dir : Path
        Where index.html (and the replay) go.
    strict : bool
        If true (the published report), anything missing raises :class:`ReportError`.
    problems : list of str
        What is missing (non-strict only); shown at the top of the page.
    condition_series : dict
        ``{condition: series}`` for every study condition whose time series
        were found (``timeseries_<condition>.npz`` beside ``timeseries.npz``).
    """

    results: dict
    results_path: Path
    series: dict
    timeseries_meta: dict
    out_dir: Path
    strict: bool = True
    problems: list = field(default_factory=list)
    condition_series: dict = field(default_factory=dict)

    @classmethod
    def load(cls, results_path, timeseries_path=None, out_dir=None, strict: bool = True) -> "ReportData":
        """Load results.json and the time series (default: ``timeseries.npz`` beside it,
        ``timeseries_<condition>.npz`` for the other conditions).

        Raises
        ------
        ReportError
            In strict mode, listing every missing section, condition, scenario,
            metric, claim verdict or time series; in any mode if results.json
            is not valid JSON (NaN is refused).
        """
        from study.figures import FIGURES, load_timeseries, missing_signals

        results_path = Path(results_path)
        try:
            results = json.loads(results_path.read_text(), parse_constant=_refuse_constant)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ReportError(f"cannot read {results_path}: {error}") from None
        _check_results(results, results_path)
        timeseries_path = Path(timeseries_path) if timeseries_path else results_path.with_name("timeseries.npz")
        problems = [f"results.json has no {name!r} section" for name in REQUIRED_SECTIONS if name not in results]
        conditions = _conditions(results)
        if PRIMARY_CONDITION not in conditions:
            problems.append(f"results.json scenarios has no {PRIMARY_CONDITION!r} condition")
        series_by_condition, meta = {}, {}
        for condition in conditions:
            path = timeseries_path if condition == PRIMARY_CONDITION else \
                timeseries_path.with_name(f"timeseries_{condition}.npz")
            if path.exists():
                try:
                    loaded = load_timeseries(path)
                except Exception as error:      # truncated or corrupted: BadZipFile, EOFError, zlib, ValueError
                    raise ReportError(f"{path}: unreadable time series ({type(error).__name__}: "
                                      f"{str(error).splitlines()[0] if str(error) else 'no detail'})") from None
                series_by_condition[condition] = loaded.series
                if condition == PRIMARY_CONDITION or not meta:
                    meta = loaded.meta
            else:
                problems.append(f"no time series file {path.name} (condition {condition})")
        failed = _failed_runs(results)
        for condition in conditions:
            scenarios = (results.get("scenarios") or {}).get(condition) or {}
            series = series_by_condition.get(condition)
            for key, spec in FIGURES.items():
                for controller in spec.controllers:
                    if controller not in scenarios.get(spec.scenario, {}):
                        problems.append(f"results.json scenarios.{condition}.{spec.scenario} has no "
                                        f"{controller!r} metrics")
                if series:
                    problems += [f"time series ({condition}) lack {entry}"
                                 for entry in missing_signals(series, key)
                                 if f"{condition}/" + "/".join(entry.split("/")[:2]) not in failed]
        for claim in results.get("claims", []):
            for condition, entry in (claim.get("conditions") or {"": claim}).items():
                outcomes = [c.get("outcome") for c in entry.get("checks", [])]
                if "missing" in outcomes or (not outcomes and entry.get("verdict") not in VERDICTS[:3]):
                    problems.append(f"claim {claim.get('id')!r} lacks a metric"
                                    + (f" under {condition}" if condition else "") + f" ({entry.get('metric', '')})")
            if "headline" not in claim:
                problems.append(f"claim {claim.get('id')!r} has no headline verdict (sensitivity)")
        out_dir = Path(out_dir) if out_dir else results_path.parent
        if strict and problems:
            raise ReportError("the report is incomplete:\n  " + "\n  ".join(problems))
        return cls(results, results_path, series_by_condition.get(PRIMARY_CONDITION, {}), meta, out_dir, strict,
                   problems, series_by_condition)

    @property
    def synthetic(self) -> bool:
        return bool(self.results.get("synthetic") or self.timeseries_meta.get("synthetic"))

    @property
    def conditions(self) -> list[str]:
        """The study conditions, primary first."""
        return _conditions(self.results)

    def series_for(self, condition: str) -> dict:
        return self.condition_series.get(condition, {})

    def get(self, *keys, default=None):
        node: Any = self.results
        for key in keys:
            if not isinstance(node, Mapping) or key not in node:
                return default
            node = node[key]
        return node


#: Top-level sections that are lists (every other one is an object).
_LIST_SECTIONS = ("claims", "assumptions")
#: Text fields of a run's metrics in results.json "scenarios" (every other field is a number, a flag or null).
_METRIC_TEXT_FIELDS = ("error", "vertex")


def _check_results(results, path) -> None:
    """Refuse a results.json whose structure or metric values are not what the study writes.

    Raises
    ------
    ReportError
        One line naming the file and the field.
    """
    if not isinstance(results, dict):
        raise ReportError(f"{path}: the top level is a {type(results).__name__}, not an object of sections")
    for name, value in results.items():
        expected = list if name in _LIST_SECTIONS else dict
        if name in REQUIRED_SECTIONS and not isinstance(value, expected):
            raise ReportError(f"{path}: section {name!r} is a {type(value).__name__}, not "
                              f"{'a list' if expected is list else 'an object'}")
    for condition, by_scenario in (results.get("scenarios") or {}).items():
        if not isinstance(by_scenario, dict):
            raise ReportError(f"{path}: scenarios.{condition} is not an object")
        for scenario, runs in by_scenario.items():
            if not isinstance(runs, dict):
                raise ReportError(f"{path}: scenarios.{condition}.{scenario} is not an object")
            for controller, metrics in runs.items():
                if not isinstance(metrics, dict):
                    raise ReportError(f"{path}: scenarios.{condition}.{scenario}.{controller} is not an object")
                for key, value in metrics.items():
                    _check_metric(value, f"scenarios.{condition}.{scenario}.{controller}.{key}", key, path)


def _check_metric(value, where: str, key: str, path) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _check_metric(v, f"{where}.{k}", k, path)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_metric(v, f"{where}[{i}]", key, path)
    elif isinstance(value, str):
        if key not in _METRIC_TEXT_FIELDS:
            raise ReportError(f"{path}: {where} is {value[:40]!r}, not a number")
    elif value is not None and not isinstance(value, (bool, int, float)):
        raise ReportError(f"{path}: {where} is a {type(value).__name__}, not a number")


def _conditions(results: Mapping) -> list[str]:
    """Condition names (results.json "conditions", else the keys of "scenarios"), primary first."""
    names = list(results.get("conditions") or {}) or list(results.get("scenarios") or {})
    return sorted(names, key=lambda n: (n != PRIMARY_CONDITION, names.index(n)))


def _condition_title(report: "ReportData", condition: str) -> str:
    entry = report.get("conditions", condition, default={}) or {}
    fins = entry.get("fins_text")
    return f"{condition} condition" + (f" ({fins})" if fins else "")


def _failed_runs(results: Mapping) -> dict[str, str]:
    """``{"condition/scenario/controller": error}`` of the runs results.json records as failed."""
    failed = {}
    for condition, by_scenario in (results.get("scenarios") or {}).items():
        for scenario, runs in (by_scenario or {}).items():
            for controller, metrics in (runs or {}).items():
                if isinstance(metrics, Mapping) and metrics.get("failed"):
                    failed[f"{condition}/{scenario}/{controller}"] = str(metrics.get("error", ""))
    return failed


def _ordered(controllers: Iterable[str]) -> list[str]:
    controllers = list(controllers)
    return [c for c in CONTROLLER_ORDER if c in controllers] + [c for c in controllers if c not in CONTROLLER_ORDER]


#: Short controller names for narrow cells.
_CONTROLLER_SHORT = {"proposed": "our gain", "proposed_corrected": "corrected laws", "paper_gain": "printed K",
                     "anfsmc": "ANFSMC", "lqr": "LQR"}


def _controller_html(controller: str, short: bool = False) -> str:
    """A controller's name with its colour swatch (the colour of its curves)."""
    colour = (CONTROLLER_STYLES.get(controller) or {}).get("color")
    swatch = f'<span class="swatch" style="background:{colour}"></span>' if colour else ""
    names = _CONTROLLER_SHORT if short else _CONTROLLER_TEXT
    return swatch + _esc(names.get(controller, controller))


def _refuse_constant(name: str):
    raise ReportError(f"results.json contains {name}, which the report refuses")


def _missing(report: ReportData, what: str) -> str:
    """A visible note for a missing part (non-strict only)."""
    message = f"{what} is not in results.json"
    if report.strict:
        raise ReportError(message)
    return f'<p class="missing">Missing: {_esc(message)}.</p>'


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
             f'<p class="source">Paper: {_esc(_source_citation())}</p>']
    if report.synthetic:
        parts.append('<p class="banner">SYNTHETIC TEST DATA: this page was rendered from a made-up '
                     "fixture, not from a run of the study. Its numbers and curves mean nothing.</p>")
    if report.problems:
        parts.append('<div class="missing"><b>Incomplete report</b> (rendered in non-strict mode):<ul>'
                     + "".join(f"<li>{_esc(p)}</li>" for p in report.problems) + "</ul></div>")
    environment = report.get("environment", default={}) or {}
    facts = []
    if "run_seconds" in environment:
        facts.append(f"study run time {_num(environment['run_seconds'])} s")
    if environment.get("quick"):
        facts.append("<b>quick mode</b> (short horizons, small samples)")
    if "seed" in environment:
        facts.append(f"seed {_num(environment['seed'])}")
    claims = report.get("claims", default=[]) or []
    if claims:
        headlines: dict[str, int] = {}
        for claim in claims:
            headline = claim.get("headline") or claim.get("verdict", "")
            headlines[headline] = headlines.get(headline, 0) + 1
        facts.append(f"{len(claims)} claims, headline verdicts: "
                     + ", ".join(f"{n} {_esc(h)}" for h, n in sorted(headlines.items(), key=lambda i: -i[1])))
    if facts:
        parts.append("<p>" + "; ".join(facts) + ".</p>")
    if (report.out_dir / REPLAY_FILE).exists():
        parts.append(f'<p>Interactive 3D replay of Fig. 9a: <a href="{REPLAY_FILE}">{REPLAY_FILE}</a> '
                     "(standalone Meshcat page beside this report).</p>")
    contents = [("findings", "Findings"), ("conditions", "Study conditions"), ("tuning", "Tuning"),
                ("fig3", "Fig. 3 controller configuration"), ("linearization", "Linearization, Tables 2-3"),
                ("synthesis", "Gains P, Q, R, K"), ("audit", "Audit of the paper's gains"),
                ("controllers", "Controllers as run"), ("fig5", "Fig. 5"), ("fig6", "Fig. 6"),
                ("fig7", "Fig. 7"), ("fig8", "Fig. 8, Table 4"), ("fig9", "Fig. 9"),
                ("paper-gain-window", "Printed gain on the circle"), ("claims", "Claims ledger"),
                ("sensitivity", "Sensitivity grid"), ("robustness", "Robustness"),
                ("assumptions", "Assumptions"), ("environment", "Environment")]
    links = " · ".join(f'<a href="#{i}">{_esc(t)}</a>' for i, t in contents)
    parts.append(f'<nav id="contents"><b>Contents</b>: {links}</nav>')
    # The same contents, fixed at the top of the window while reading (no script: CSS position: fixed).
    parts.append(f'<nav class="toc" aria-label="contents (fixed)"><a href="#top">↑ top</a> · {links}</nav>'
                 "</header>")
    return "".join(parts)


def _section(element_id: str, title: str, body: str) -> str:
    return f'<section id="{_esc(element_id)}"><h2>{title}</h2>{body}</section>'


def findings_html(report: ReportData) -> str:
    """The findings summary (:func:`study.findings.findings`), every number read from results.json."""
    from study.findings import findings

    paragraphs = findings(report.results)
    if not paragraphs:
        return _section("findings", "Findings", _missing(report, "the claims and scenarios the findings summarize"))
    items = "".join(f'<li id="finding-{_esc(p["topic"]).replace(" ", "-")}"><b>{_esc(p["topic"][:1].upper() + p["topic"][1:])}.</b> '
                    f'{_esc(p["text"])}</li>' for p in paragraphs)
    note = ('<p class="caption-note">Generated from results.json by <code>study.findings</code>: every number '
            "below is read from this run (nothing is typed in); the sections that follow give the details.</p>")
    return _section("findings", "Findings", note + f'<ul class="findings">{items}</ul>')


def _fins_cell(value, unit: str, none_text: str) -> str:
    return none_text if value is None else f"{_num(value)} {unit}"


def conditions_html(report: ReportData) -> str:
    """The study conditions (results.json "conditions") and their actuator models."""
    conditions = report.get("conditions")
    if not conditions:
        return _section("conditions", "Study conditions", _missing(report, "conditions"))
    rows = []
    for name in _conditions(report.results):
        entry = conditions.get(name, {})
        fins = entry.get("fins", {}) or {}
        series = "timeseries.npz" if name == PRIMARY_CONDITION else f"timeseries_{name}.npz"
        rows.append([f"<b>{_esc(name)}</b>", _esc(entry.get("description", "")), _esc(entry.get("fins_text", "")),
                     _fins_cell(fins.get("max_angle_rad"), "rad", "no saturation"),
                     _fins_cell(fins.get("time_constant_s"), "s", "no servo (ideal: fin = saturated command)"),
                     _fins_cell(fins.get("max_rate_rad_s"), "rad/s", "no rate limit"), _esc(series)])
    body = ('<p>Every scenario of Figs. 5-9 runs under each condition, for every controller; the paper states no '
            "servo, rate limit or saturation, so the condition is a choice the paper leaves open. The figures show "
            f"the {_esc(PRIMARY_CONDITION)} condition; the others are under each figure.</p>"
            + _table(["condition", "description", "fins", "saturation |δ|", "servo time constant", "rate limit |δ̇|",
                      "time series"], rows, "conditions-table",
                     f"Study conditions ({len(rows)}), from results.json conditions."))
    return _section("conditions", "Study conditions", body)


#: Outer-loop gains by their symbol in the paper (every other parameter is spelled out).
_PARAMETER_TEXT = {"heading_gain_per_s": "K<sub>ψ</sub> [1/s]", "depth_gain_per_m": "K<sub>p</sub> [1/m]",
                   "approach_angle_rad": "θ<sub>G</sub> [rad]"}


def _parameter_name(key: str) -> str:
    return _PARAMETER_TEXT.get(key) or _esc(key.replace("_", " "))


def _parameters_html(parameters: Mapping | None) -> str:
    if not parameters:
        return "no parameter"
    return '<div class="left">' + "<br>".join(f"{_parameter_name(k)} = {_num(v)}"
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
        return _section("tuning", "Tuning", _missing(report, "tuning"))
    parts = []
    budget = tuning.get("_budget") or {}
    if budget:
        rows = [[_esc(k.replace("_", " ")), _value_html(v)] for k, v in budget.items()]
        parts.append(_table(["entry", "value"], rows, "tuning-budget",
                            "The tuning budget, the same for every controller (results.json tuning._budget).",
                            "generic"))
    for condition in _conditions(report.results):
        by_controller = tuning.get(condition) or {}
        if not by_controller:
            parts.append(_missing(report, f"tuning.{condition}"))
            continue
        planes = sorted({p for e in by_controller.values() for p in (e.get("parameters") or {})},
                        key=lambda p: (p != "vertical", p))
        rows = []
        for controller in _ordered(by_controller):
            entry = by_controller[controller]
            per_plane = entry.get("evaluations_per_plane") or {}
            row = [_controller_html(controller),
                   _num(entry.get("evaluations")) + (" (" + ", ".join(f"{_esc(p)} {_num(n)}" for p, n in
                                                                      per_plane.items()) + ")" if per_plane else "")]
            for plane in planes:
                start = (entry.get("start_objective_per_plane") or {}).get(plane)
                tuned = (entry.get("objective_per_plane") or {}).get(plane)
                row.append(f"{_num(start)} → {_num(tuned)}")
            row.append(_num(entry.get("objective")))
            row += [_parameters_html((entry.get("parameters") or {}).get(plane)) for plane in planes]
            row.append(_num(entry.get("seed")))
            rows.append(row)
        evaluations = {e.get("evaluations") for e in by_controller.values()}
        equal = (f"every controller used {_num(next(iter(evaluations)))} evaluations" if len(evaluations) == 1
                 else '<span class="beyond">the controllers used different numbers of evaluations</span>')
        header = (["controller", "evaluations"] + [f"objective, {_esc(p)} (start → tuned)" for p in planes]
                  + ["objective (sum)"] + [f"tuned parameters, {_esc(p)}" for p in planes] + ["seed"])
        parts.append(f"<h3>{_esc(_condition_title(report, condition)).capitalize()}</h3>")
        parts.append(_table(header, rows, f"tuning-{condition}",
                            f"Tuning under the {_esc(condition)} condition: {equal}; objective smaller is better "
                            "(start: the untuned design).", "metrics"))
    return _section("tuning", "Tuning (equal budget for every controller)", "".join(parts))


def _gain_html(values) -> str:
    return "none" if values is None else _list(values)


def controllers_html(report: ReportData) -> str:
    """What each controller ran with in the scenarios (results.json "controllers")."""
    controllers = report.get("controllers")
    if not controllers:
        return _section("controllers", "Controllers as run in the scenarios", _missing(report, "controllers"))
    rows = []
    notes = []
    for condition in _conditions(report.results):
        for controller in _ordered(controllers.get(condition) or {}):
            entry = controllers[condition][controller]
            gains = entry.get("gains") or {}
            outer = entry.get("outer_gains") or {}
            rows.append([_esc(condition), _controller_html(controller),
                         _gain_html(gains.get("vertical")) if entry.get("gains") is not None else
                         "its own law (no state-feedback K)",
                         _gain_html(gains.get("horizontal")) if entry.get("gains") is not None else "",
                         "<br>".join(f"<code>{_esc(k)}</code> = {_num(v)}" for k, v in outer.items()) or "none",
                         _num(bool(entry.get("corrected_laws")))])
            if controller == "proposed" and entry.get("gains"):
                deltas = []
                for plane in ("vertical", "horizontal"):
                    design = report.get("synthesis", plane, "drake", "K")
                    if design is not None and gains.get(plane) is not None:
                        difference = compare_arrays(np.ravel(design), np.ravel(gains[plane]), 0.0)
                        deltas.append(f"{plane} {_num(difference.max_abs_difference)}")
                if deltas:
                    notes.append(f"{_esc(condition)}: max |K<sub>run</sub> − K<sub>synthesis</sub>| = "
                                 + ", ".join(deltas))
    body = ("<p>The proposed controller's gains in the scenarios come from the LMI synthesis with the <i>tuned</i> "
            "Q weights (see Tuning), so they differ from the default-weight design shown in the synthesis tables "
            "above" + (" (" + "; ".join(notes) + ")" if notes else "") + ". The printed K is the paper's, "
            "only its outer gains are tuned.</p>"
            + _table(["condition", "controller", "K, vertical (w, q, θ)", "K, horizontal (v, r)", "outer gains",
                      "corrected laws"], rows, "controllers-table",
                     "Gains each controller ran with (results.json controllers).", "metrics left"))
    return _section("controllers", "Controllers as run in the scenarios", body)


def paper_gain_window_html(report: ReportData) -> str:
    """The printed gain on the Fig. 9 circle over a range of yaw gains K_ψ, per condition."""
    window = report.get("paper_gain_window")
    if not window:
        return _section("paper-gain-window", "The printed gain on the Fig. 9 circle", _missing(report,
                                                                                           "paper_gain_window"))
    rows = []
    for row in window.get("rows", []):
        if row.get("failed"):
            outcome = f'<div class="left"><span class="beyond">failed: {_esc(row.get("error", ""))}</span></div>'
            values = ["", "", ""]
        else:
            outcome = "completed"
            values = [_num(row.get("final_cross_track_error_m")), _num(row.get("max_cross_track_after_transient_m")),
                      _num(row.get("max_abs_rudder_rad"))]
        rows.append([_esc(row.get("condition", "")), _num(row.get("heading_gain_per_s")), outcome] + values)
    saturations = {name: (entry.get("fins") or {}).get("max_angle_rad")
                   for name, entry in (report.get("conditions", default={}) or {}).items()}
    shared = (f" Every condition has the same fin saturation, ±{_num(next(iter(saturations.values())))} rad, so a "
              "difference between the conditions comes from the servo, not from the rudder's travel."
              if len(set(saturations.values())) == 1 and None not in saturations.values() else "")
    body = ("<p>The paper's printed K in both planes, with the yaw gain K<sub>ψ</sub> varied, under each "
            f"condition.{shared}</p>"
            + _table(["condition", "K<sub>ψ</sub> [1/s]", "run", "final cross-track [m]",
                      "max cross-track after the transient [m]", "max |δr| [rad]"], rows, "paper-gain-window-table",
                     "Printed gain on the Fig. 9 circle (results.json paper_gain_window"
                     + (f"; {_esc(window['note'])}" if window.get("note") else "") + ").", "metrics"))
    return _section("paper-gain-window", "The printed gain on the Fig. 9 circle", body)


def fig3_html(report: ReportData, diagram=None) -> str:
    """Fig. 3 drawn from the live Drake Diagram of the Fig. 9 mission (our gains)."""
    import tempfile

    from study.diagram_figure import diagram_graph, draw_diagram

    if diagram is None:
        from aurv_drake.diagrams import MakeCircle3DDiagram, gain_controllers
        gains = {}
        for plane in ("vertical", "horizontal"):
            K = report.get("synthesis", plane, "drake", "K")
            if K is None:
                return _missing(report, f"synthesis.{plane}.drake.K (needed to build the Fig. 3 diagram)")
            gains[plane] = np.asarray(K, dtype=float)
        diagram, _ = MakeCircle3DDiagram(gain_controllers(gains))

    def describe(system):
        block = getattr(system, "block", None) or getattr(system, "_block", None)
        text = getattr(block, "description", "") if block is not None else ""
        return text or str(getattr(system, "description", "") or "")

    with tempfile.TemporaryDirectory() as tmp:
        # Descriptions go under the drawing as text: inside the blocks they would widen the drawing
        # and shrink its text below 9 px at the page's width.
        svg = draw_diagram(diagram, Path(tmp) / "fig3.svg", show_types=False, rows=2).read_bytes()
    described = diagram_graph(diagram, describe)
    blocks = [(n.name, n.description) for n in described.systems if n.description]
    graph = diagram_graph(diagram)
    caption = (f'<a class="figlink" href="#fig3"><b>Fig. 3.</b></a> Controller Configuration in 3D Plane (paper). '
               f"Ours: the Drake <code>Diagram</code> <code>{_esc(diagram.get_name())}</code> of the Fig. 9 mission, "
               f"drawn from the live system ({len(graph.systems)} blocks, {len(graph.edges)} wires), laid out with "
               "grandalf in two rows (the second row continues the first) and drawn with matplotlib (no Graphviz).")
    parts = ["The same cascade as the paper's Fig. 3: the Serret-Frenet guidance and the backstepping laws "
             "(kinematics) turn the path into yaw-rate and pitch references, which the state-feedback laws "
             "(dynamics) of the two planes track through the fin servos."]
    gains = [f"{_esc(plane)} K = {_list(report.get('synthesis', plane, 'drake', 'K'))}"
             for plane in ("vertical", "horizontal") if report.get("synthesis", plane, "drake", "K") is not None]
    if gains:
        parts.append("The controller blocks carry our gains (" + "; ".join(gains) + ", results.json synthesis).")
    settings = report.get("scenario_settings", "fig9_circle_3d", default={}) or {}
    if settings.get("look_ahead_m") is not None and settings.get("heading_gain_per_s") is not None:
        parts.append(f"The guidance uses the look-ahead χ = {_num(settings['look_ahead_m'])} m and the yaw "
                     f"backstepping K<sub>ψ</sub> = {_num(settings['heading_gain_per_s'])} 1/s, the scenario's "
                     "settings; the wire from the vehicle's state back to the plane selector closes the loop.")
    caption += _discussion_html(" ".join(parts))
    if blocks:
        caption += ('<details class="blocks"><summary>What each block computes</summary><dl>'
                    + "".join(f"<dt><code>{_esc(name)}</code></dt><dd>{_esc(text)}</dd>" for name, text in blocks)
                    + "</dl></details>")
    return ('<section id="fig3-section">' + _figure("fig3", svg, "image/svg+xml", caption, "diagram")
            + "</section>")


def tables23_html(report: ReportData) -> str:
    """Tables 2 and 3: coefficient ranges of the polytope, paper vs ours."""
    parts = []
    for plane in ("vertical", "horizontal"):
        element_id, number, printed = _PLANE_TABLE[plane]
        vertices = report.get("linearization", plane, "vertices")
        if not vertices:
            parts.append(_missing(report, f"linearization.{plane}.vertices"))
            continue
        rows = []
        for name, (lo, hi) in printed.items():
            values = [float(v["parameters"][name]) for v in vertices if name in v.get("parameters", {})]
            if not values:
                parts.append(_missing(report, f"linearization.{plane}.vertices[*].parameters.{name}"))
                continue
            ours = compare_arrays([lo, hi], [min(values), max(values)],
                                  [printed_tolerance(lo), printed_tolerance(hi)])
            flags = ["beyond" if b else "" for b in ours.beyond]
            rows.append([_COEFFICIENT_TEXT.get(name, _esc(name)), f"±{_num(paper.UNCERTAINTY_PERCENT)} %",
                         f"{_num(lo, 6)} ≤ · ≤ {_num(hi, 6)}",
                         f"{_num(min(values), 6)} ≤ · ≤ {_num(max(values), 6)}",
                         f'<span class="{flags[0]}">{_signed(ours.difference[0], 2)}</span>, '
                         f'<span class="{flags[1]}">{_signed(ours.difference[1], 2)}</span>'])
        caption = (f"<b>Table {number}.</b> Ranges of the uncertain added-mass coefficients in the "
                   f"{_PLANE_TEXT[plane]} [kg, kg m²]: paper, ours (from the polytope vertices of "
                   "results.json) and the difference (flagged where beyond the printed precision).")
        parts.append(_table(["coefficient", "uncertainty", "paper", "ours", "Δ (lower, upper)"], rows,
                            element_id, caption))
    return "".join(parts)


def _matrix_html(title: str, comparison: Comparison, scale: float, column: bool = False) -> str:
    """A matrix as a grid of cells 'ours / paper / Δ', in the paper's printed scale (a vector as a
    column with ``column``, as the paper prints G_T)."""
    shape = (lambda a: np.reshape(a, (-1, 1))) if column else np.atleast_2d
    printed = shape(comparison.printed) / scale
    ours = shape(comparison.ours) / scale
    diff = ours - printed
    beyond = shape(comparison.beyond)
    rows = []
    for i in range(printed.shape[0]):
        cells = []
        for j in range(printed.shape[1]):
            cls = "cell beyond" if beyond[i, j] else "cell"
            cells.append(f'<td class="{cls}"><span class="ours">{_fixed(ours[i, j])}</span>'
                         f'<span class="paper">{_fixed(printed[i, j])}</span>'
                         f'<span class="diff">Δ {_signed(diff[i, j])}</span></td>')
        rows.append("<tr>" + "".join(cells) + "</tr>")
    flagged = int(np.count_nonzero(beyond))
    summary = (f"max |Δ| = {_num(comparison.max_abs_difference / scale)}"
               f"{' (printed units)' if scale != 1.0 else ''}; "
               + (f'<span class="beyond">{flagged} of {beyond.size} entries beyond the printed precision</span>'
                  if flagged else ("within the printed precision" if beyond.size == 1 else
                                   "all entries within the printed precision")))
    return (f'<div class="matrix"><div class="matrix-title">{title}{_scale_text(scale)}</div>'
            f'<table class="grid">{"".join(rows)}</table><div class="matrix-note">{summary}</div></div>')


def _printed_comparison(printed, ours, scale: float) -> Comparison:
    return compare_arrays(printed, ours, 0.5 * 10.0 ** (-paper.PRINTED_DECIMALS) * scale)


def linearization_html(report: ReportData) -> str:
    """Nominal (H, G, C) and vertex (H_i, G_i) of both planes: paper vs ours."""
    parts = ['<p class="legend">Each cell: <span class="ours">ours</span> / <span class="paper">paper</span> / '
             f"Δ = ours − paper; cells beyond the printed precision (0.5×10<sup>−{paper.PRINTED_DECIMALS}</sup> "
             "in the printed scale) are flagged.</p>"]
    for plane in ("vertical", "horizontal"):
        section = report.get("linearization", plane)
        printed = _PLANE_PRINTED[plane]
        if section is None:
            parts.append(_missing(report, f"linearization.{plane}"))
            continue
        point = ", ".join(_num(v) for v in section.get("equilibrium", []))
        parts.append(f"<details open id=\"linearization-{plane}\"><summary>{_esc(_PLANE_TEXT[plane]).capitalize()} "
                     f"(operating point [{point}], u = {_num(paper.SURGE_SPEED)} m/s)</summary><div class='matrices'>")
        for name in ("H", "G", "C"):
            if name in section:
                scale = PRINTED_SCALE[plane][name]
                parts.append(_matrix_html(f"{name}<sub>T</sub> (nominal)",
                                          _printed_comparison(printed[name], section[name], scale), scale,
                                          column=name == "G"))
        for index, (ours, theirs) in enumerate(zip(section.get("vertices", []), printed["vertices"]), start=1):
            for name in ("H", "G"):
                parts.append(_matrix_html(f"{name}<sub>T{index}</sub>",
                                          _printed_comparison(theirs[name], ours[name], 1.0), 1.0,
                                          column=name == "G"))
        parts.append("</div></details>")
    return "".join(parts)


def _weights(report: ReportData, plane: str):
    """Our Q and R if results.json records them (synthesis.<plane>.drake or .weights)."""
    for path in (("synthesis", plane, "drake"), ("synthesis", plane, "weights")):
        node = report.get(*path, default={}) or {}
        if "Q" in node and "R" in node:
            return node["Q"], node["R"]
    return None


def _plain_matrix_html(title: str, values, scale: float | None = None, note: str = "") -> str:
    """A matrix in its own engineering notation (``scale`` None: ours) or as the paper prints it
    (divided by the factor printed in front of it, four decimals)."""
    matrix = np.atleast_2d(np.asarray(values, dtype=float))
    rows = []
    for row in matrix:
        cells = "".join(f'<td class="cell"><span class="{"ours" if scale is None else "paper"}">'
                        f"{_num(v) if scale is None else _fixed(v / scale)}</span></td>" for v in row)
        rows.append(f"<tr>{cells}</tr>")
    return (f'<div class="matrix"><div class="matrix-title">{title}{_scale_text(scale or 1.0)}</div>'
            f'<table class="grid">{"".join(rows)}</table>'
            + (f'<div class="matrix-note">{note}</div>' if note else "") + "</div>")


def _horizontal_sign_note(report: ReportData) -> str:
    """The sign of our horizontal K against the printed one, with the audit's evidence."""
    ours = report.get("synthesis", "horizontal", "drake", "K")
    if ours is None:
        return ""
    ours = np.ravel(np.asarray(ours, dtype=float))
    printed = np.ravel(paper.HORIZONTAL["K"])
    if ours.shape != printed.shape:
        return ""
    names = ("v", "r")
    differ = [names[i] for i in range(len(ours)) if np.sign(ours[i]) != np.sign(printed[i])]
    sign = lambda k: "(" + ", ".join("+" if v > 0 else "−" for v in k) + ")"  # noqa: E731
    if not differ:
        return (f"<p class=\"legend\">Our horizontal K has the printed sign pattern {sign(printed)}.</p>")
    text = (f"<p class=\"legend\"><b>Sign of the horizontal K.</b> Ours is {_list(ours)}, sign pattern "
            f"{sign(ours)}; the printed K is {_list(printed)}, {sign(printed)}: the {', '.join(differ)} "
            f"entr{'y' if len(differ) == 1 else 'ies'} differ in sign.")
    closed = report.get("synthesis", "horizontal", "paper", "closed_loop_max_real")
    if closed:
        worst = max([closed["nominal"]] + list(closed["vertices"]))
        text += (f" The printed K on our linearization (whose G<sub>T</sub> matches the printed column, see "
                 f"above) gives a largest closed-loop real part of {_num(closed['nominal'])} 1/s at the nominal "
                 f"model and {_num(worst)} 1/s over the vertices"
                 + (": with the printed sign the steering loop is unstable, ours is stable." if worst > 0 else "."))
    return text + "</p>"


def synthesis_html(report: ReportData) -> str:
    """P, Q, R, K of both planes: ours in our own notation next to the paper's as printed, with no Δ
    (the two designs solve different programs, see the assumptions); the cvxpy cross-check of K."""
    parts = ['<p class="legend">Our P, Q, R come from the corrected, well-posed synthesis (guaranteed-cost '
             "robust LQR, see the assumptions): a different program from the paper's, so P, Q, R and K are "
             "not expected to agree and no difference is flagged. Ours are in their own engineering notation, "
             "the paper's as printed (with its factor in front).</p>"]
    for plane in ("vertical", "horizontal"):
        design = report.get("synthesis", plane, "drake")
        if design is None:
            parts.append(_missing(report, f"synthesis.{plane}.drake"))
            continue
        printed = _PLANE_PRINTED[plane]
        scales = PRINTED_SCALE[plane]
        parts.append(f"<details open id=\"synthesis-{plane}\"><summary>{_esc(_PLANE_TEXT[plane]).capitalize()}"
                     "</summary>")
        weights = _weights(report, plane)
        for name, ours in (("P", design.get("P")), ("Q", weights[0] if weights else None),
                           ("R", weights[1] if weights else None),
                           ("K", design.get("K"))):
            title = "K<sub>TR</sub>" if name == "K" else name
            parts.append("<div class='matrices'>")
            if ours is not None:
                solver = f" (Drake, {_esc(design.get('solver', ''))})" if name == "K" else ""
                parts.append(_plain_matrix_html(f"{title}, ours{solver}", ours))
            else:
                parts.append(_missing(report, f"synthesis.{plane}.drake.{name} (our design)"))
            parts.append(_plain_matrix_html(f"{title}, paper", printed[name], scales[name]))
            parts.append("</div>")
        cvx = report.get("synthesis", plane, "cvxpy")
        if cvx is not None:
            cross = compare_arrays(design["K"], cvx["K"], 0.0)
            parts.append(f'<div class="matrix-note">cvxpy cross-check ({_esc(cvx.get("solver", ""))}): '
                         f"max |K<sub>Drake</sub> − K<sub>cvxpy</sub>| = {_num(cross.max_abs_difference)}"
                         f"; solve times {_num(design.get('seconds'))} s (Drake), "
                         f"{_num(cvx.get('seconds'))} s (cvxpy).</div>")
        if plane == "horizontal":
            parts.append(_horizontal_sign_note(report))
        parts.append("</details>")
    return "".join(parts)


def _list(values, digits: int = 4) -> str:
    return "[" + ", ".join(_num(v, digits) for v in values) + "]"


def audit_html(report: ReportData) -> str:
    """Audit of the paper's printed gains and our certificates (results.json "synthesis")."""
    rows = []
    for plane in ("vertical", "horizontal"):
        section = report.get("synthesis", plane)
        if section is None:
            return _missing(report, f"synthesis.{plane}")
        audit = section.get("paper", {})
        name = _esc(_PLANE_TEXT[plane])
        printed = _PLANE_PRINTED[plane]
        if "K_recomputed" in audit:
            recomputed = compare_arrays(printed["K"], audit["K_recomputed"], 0.5e-4)
            rows.append([name, "K recomputed from the printed P, R as R⁻¹ G<sub>T</sub><sup>T</sup> P (eq. 53)",
                         _list(printed["K"]), _list(audit["K_recomputed"]),
                         f"max |Δ| = {_num(recomputed.max_abs_difference)}"])
        if "P_eigenvalues" in audit:
            smallest = min(audit["P_eigenvalues"])
            rows.append([name, "eigenvalues of the printed P", "P > 0 claimed", _list(audit["P_eigenvalues"]),
                         "positive definite" if smallest > 0 else '<span class="beyond">not positive definite</span>'])
        if "common_lyapunov" in audit:
            ok = bool(audit["common_lyapunov"])
            rows.append([name, "printed P is a common Lyapunov matrix for the printed K at every vertex",
                         "claimed (Theorem 4)", "yes" if ok else "no",
                         "confirmed" if ok else '<span class="beyond">refuted</span>'])
        closed = audit.get("closed_loop_max_real")
        if closed:
            worst = max([closed["nominal"]] + list(closed["vertices"]))
            rows.append([name, "largest real part of the closed-loop eigenvalues with the printed K [1/s] "
                               "(nominal; vertices 1-4)", "stable claimed",
                         f"{_num(closed['nominal'])}; {_list(closed['vertices'])}",
                         "Hurwitz" if worst < 0 else '<span class="beyond">unstable</span>'])
        if "cascade_stable_K_psi_range" in audit:
            interval = audit["cascade_stable_K_psi_range"]
            # An unbounded range is stored with hi = null (JSON has no infinity).
            upper = "∞" if interval and (interval[1] is None or audit.get("cascade_K_psi_unbounded_above")) \
                else (_num(interval[1]) if interval else "")
            text = "empty" if not interval else f"({_num(interval[0])}, {upper})"
            rows.append([name, "yaw gain K<sub>ψ</sub> [1/s] for which the yaw cascade (Theorem 2) with the "
                               "printed K is stable at the nominal model and every vertex",
                         "any K<sub>ψ</sub> > 0 (Theorem 2)", text,
                         "restricts K<sub>ψ</sub>" if interval else '<span class="beyond">no stable gain</span>'])
        if "paper_gain_max_uncertainty_percent" in section:
            rows.append([name, "largest ±p % on the plane's two added-mass coefficients: printed K, every "
                               "vertex closed loop Hurwitz (vertex eigenvalues only: necessary, not a "
                               "certificate for the polytope) / our synthesis, LMI feasible (a common "
                               "Lyapunov function certifies the whole polytope)",
                         f"±{_num(paper.UNCERTAINTY_PERCENT)} %",
                         f"{_num(section['paper_gain_max_uncertainty_percent'])} % / "
                         f"{_num(section.get('max_uncertainty_percent'))} %", ""])
        for stack in ("drake", "cvxpy"):
            design = section.get(stack)
            if design and "certificate" in design:
                c = design["certificate"]
                valid = (c["P_min_eig"] > 0 and max(c["lyapunov_max_eig"]) < 0
                         and max(c["closed_loop_max_real"]) < 0)
                rows.append([name, f"certificate of our {stack} design ({_esc(design.get('solver', ''))}): "
                                   "λ<sub>min</sub>(P); λ<sub>max</sub> of the vertex Lyapunov matrices; "
                                   "closed-loop max Re λ [1/s]", "",
                             f"{_num(c['P_min_eig'])}; {_list(c['lyapunov_max_eig'])}; "
                             f"{_list(c['closed_loop_max_real'])}",
                             "valid" if valid else '<span class="beyond">invalid</span>'])
    return _table(["plane", "check", "paper", "ours", "verdict"], rows, "audit-table",
                  "Audit of the printed designs of Section 5 and the certificates of ours, recomputed "
                  "from (K, P) after each solve.")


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
    if any(runs[c].get("failed") for c in controllers):
        rows.append(["run"] + [f'<span class="beyond">failed: {_esc(runs[c].get("error", ""))}</span>'
                               if runs[c].get("failed") else "completed" for c in controllers])
    for metric in metrics:
        cells = [_esc(metric_label(scenario, metric))]
        for controller in controllers:
            value = runs[controller].get(metric, "failed run" if runs[controller].get("failed") else "not measured")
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
    """A metric for a table: angles in rad (as in results.json) with degrees in brackets."""
    if isinstance(value, str):
        return _esc(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        label = metric_label(scenario, metric)
        if label.endswith("[rad]"):
            return angle_text(value)
        if label.endswith("[rad/s]"):
            return angle_text(value, rate=True)
    return _num(value)


def _figure_panels_html(report: ReportData, figure: str, condition: str, suffix: str) -> str:
    from study.figures import FIGURES, figure_to_svg, missing_signals, panel_figure
    from study.report_discussion import panel_discussion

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
            svg = figure_to_svg(panel_figure(series, figure, panel.letter, title_note=note)).encode()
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


def scenario_figure_html(report: ReportData, figure: str) -> str:
    """A paper figure (Figs. 5-9): its panels under the primary condition with every controller, its
    metrics table, and the other conditions' panels and metrics in a collapsible block."""
    from study.figures import FIGURES

    spec = FIGURES[figure]
    caption = spec.caption.format(p=_num(paper.UNCERTAINTY_PERCENT))
    parts = [f'<section id="{spec.id}"><h2>Fig. {spec.number}: {_esc(caption)}</h2>']
    compared = "; ".join(_CONTROLLER_TEXT.get(c, c) for c in spec.controllers)
    parts.append(f"<p class='caption-note'><b>Paper's caption.</b> Figure {spec.number}. {_esc(caption)} "
                 + " ".join(f"({p.letter}) {_esc(p.title)}," for p in spec.panels).rstrip(",")
                 + f". <b>Ours</b>, from the saved time series of the {_esc(_condition_title(report, PRIMARY_CONDITION))}"
                 f": {_esc(compared)}.</p>")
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


def table4_html(report: ReportData) -> str:
    """Table 4: the spline coefficients, paper vs the scenario the study ran."""
    settings = report.get("scenario_settings", "fig8_spline")
    if not settings or "x_coefficients" not in settings or "y_coefficients" not in settings:
        return _missing(report, "scenario_settings.fig8_spline.x_coefficients / y_coefficients")
    rows = []
    for symbol, key, printed in (("p", "x_coefficients", paper.TABLE4["p"]),
                                 ("q", "y_coefficients", paper.TABLE4["q"])):
        ours = list(settings[key])
        width = max(len(printed), len(ours))
        printed_full = list(printed) + [0.0] * (width - len(printed))
        ours_full = ours + [0.0] * (width - len(ours))
        comparison = compare_arrays(printed_full, ours_full, [printed_tolerance(v) for v in printed_full])
        for i in range(width):
            flag = ' class="beyond"' if comparison.beyond[i] else ""
            rows.append([f"{symbol}<sub>{i}</sub>", _num(printed_full[i]), _num(ours_full[i]),
                         f"<span{flag}>{_num(comparison.difference[i])}</span>"])
    return _table(["coefficient", "paper", "ours", "Δ"], rows, "table4",
                  "<b>Table 4.</b> Spline Path Parameter Values: x<sub>D</sub>(c) = Σ p<sub>i</sub> c<sup>i</sup>, "
                  "y<sub>D</sub>(c) = Σ q<sub>i</sub> c<sup>i</sup> [m]; ours from results.json "
                  "scenario_settings.fig8_spline.")


def _measured_html(measured: Mapping) -> str:
    items = []
    for label, value in measured.items():
        text = _esc(value) if isinstance(value, str) else ("absent" if value is None else _num(value))
        items.append(f"<li>{_esc(label)}: {text}</li>")
    return "<ul class='measured'>" + "".join(items) + "</ul>"


_VERDICT_CSS = {"reproduced": "ok", "partly reproduced": "partly", "not reproduced": "no"}


def _verdict_html(verdict: str) -> str:
    css = _VERDICT_CSS.get(verdict, "none")
    if verdict.startswith("reproduced (depends"):
        css = "partly"
    elif verdict == "reproduced (robust)":
        css = "ok"
    elif verdict == "not reproduced (robust)":
        css = "no"
    return f'<span class="verdict {css}">{_esc(verdict)}</span>'


def _grid_count(entry: Mapping) -> str:
    """"k of N grid points" from a sensitivity entry (fraction reproduced, points)."""
    points = entry.get("points")
    fraction = entry.get("fraction_reproduced")
    if points is None or fraction is None:
        return "grid: absent"
    return f"{int(round(fraction * points))} of {_num(points)} grid points reproduced"


_OUTCOME_CSS = {"pass": "ok", "fail": "no", "tie": "partly"}


def _checks_html(checks: Sequence[Mapping]) -> str:
    items = []
    for check in checks:
        outcome = check.get("outcome", "")
        values = "; ".join(f"{_esc(_value_key_text(k))} = {_esc(v) if isinstance(v, str) else _num(v)}"
                           for k, v in (check.get("values") or {}).items())
        items.append(f'<li><span class="verdict {_OUTCOME_CSS.get(outcome, "none")}">{_esc(outcome)}</span> '
                     f'{_esc(check.get("check", ""))}<br><small>{values}</small></li>')
    return "<ul class='measured'>" + "".join(items) + "</ul>"


def claims_html(report: ReportData) -> str:
    """The claims ledger (results.json "claims", computed by :mod:`study.claims` and
    :mod:`study.sensitivity`): per claim the headline verdict over the sensitivity grid, the
    fraction of the grid reproduced, the flipping choices, every subject's base verdict under
    each condition, and the checks with their values and tie tolerances."""
    claims = report.get("claims")
    if not claims:
        return _missing(report, "claims")
    conditions = report.conditions
    subjects = list(report.get("sensitivity", "subjects", default=[]) or []) or \
        list((claims[0].get("verdicts") or {}).keys())
    primary = subjects[0] if subjects else "proposed"
    rows = []
    for claim in claims:
        headline = claim.get("headline") or claim.get("verdict", "")
        sensitivity = claim.get("sensitivity") or {}
        flips = (sensitivity.get(primary) or {}).get("flips") or []
        flipping = claim.get("flipping_choices") or []
        head = [_verdict_html(headline),
                f"<small>{_controller_html(primary)}: "
                f"{_grid_count(sensitivity.get(primary) or {'points': None})}</small>"]
        head.append("<small>flipped by: " + (_esc(", ".join(flipping)) if flipping else "no choice of the grid")
                    + "</small>")
        if flips:
            head.append("<small>" + "; ".join(f"{_esc(f.get('point', ''))}: {_esc(f.get('verdict', ''))} "
                                              f"(base {_esc(f.get('base_verdict', ''))})" for f in flips)
                        + "</small>")
        per_subject = []
        for subject in subjects:
            cells = [_controller_html(subject, short=True)]
            for condition in conditions:
                verdict = (((claim.get("conditions") or {}).get(condition) or {}).get("verdicts") or {}).get(subject)
                cells.append(_verdict_html(verdict) if verdict else "absent")
            entry = sensitivity.get(subject) or {}
            cells.append((_verdict_html(entry["headline"]) + f"<br><small>{_grid_count(entry)}</small>"
                          + (f"; flipped by {_esc(', '.join(entry.get('flipping_choices') or []))}"
                             if entry.get("flipping_choices") else "")) if entry.get("headline") else "absent")
            per_subject.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
        subject_table = ('<table class="inner"><thead><tr><th>subject</th>'
                         + "".join(f"<th>{_esc(c)}</th>" for c in conditions)
                         + "<th>sensitivity grid</th></tr></thead><tbody>" + "".join(per_subject) + "</tbody></table>")
        by_condition = claim.get("conditions") or {PRIMARY_CONDITION: claim}
        checks = [_checks_html(by_condition.get(PRIMARY_CONDITION, claim).get("checks", []))]
        for condition in conditions:
            if condition != PRIMARY_CONDITION and condition in by_condition:
                checks.append(f"<details><summary>checks under the {_esc(condition)} condition</summary>"
                              + _checks_html(by_condition[condition].get("checks", [])) + "</details>")
        rows.append([f'<span id="claim-{_esc(claim.get("id", ""))}">{_esc(claim.get("figure", ""))}</span>',
                     f"<q>{_esc(claim.get('paper', ''))}</q><br><i>Read as:</i> {_esc(claim.get('statement', ''))}",
                     "<br>".join(head), subject_table, "".join(checks)])
    n_points = len(report.get("sensitivity", "grid", default=[]) or [])
    return _table(["Fig.", "claim (paper) and our reading", "headline verdict (sensitivity grid)",
                   "base verdict per subject and condition; headline per subject", f"checks ({_esc(PRIMARY_CONDITION)} condition)"], rows,
                  "claims-table",
                  f"Claims ledger ({len(claims)} claims): every qualitative claim of Section 5 and the conclusion, "
                  "the checks that test it and their values. The headline verdict is that of "
                  f"{_controller_html(primary)} over the {n_points} points of the sensitivity grid: "
                  "“reproduced (robust)” if reproduced at every point, “not reproduced (robust)” at none, "
                  "otherwise “reproduced (depends on …)”, naming the choices that change the verdict. Base "
                  "verdicts (study.claims): all checks pass → reproduced, none → not reproduced, otherwise "
                  "partly; ties use the absolute and relative tolerances printed in each check.", "claims")


def sensitivity_html(report: ReportData) -> str:
    """The sensitivity grid (results.json "sensitivity"): its points and, per point and subject,
    how many claims are reproduced there."""
    section = report.get("sensitivity")
    if not section or not section.get("grid"):
        return _section("sensitivity", "Sensitivity grid", _missing(report, "sensitivity.grid"))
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
        rows.append([_num(index + 1), _esc(point.get("label", "")), _esc(point.get("condition", "")),
                     _esc(point.get("axis", "")), _esc(point.get("value", "")) or "—", _esc(point.get("actuator", "")),
                     _num(point.get("saturation_rad")), _num(point.get("gain_scale")), _num(point.get("seed"))]
                    + counts)
    header = (["#", "point", "condition", "axis varied", "value", "actuator", "saturation [rad]",
               "outer-gain scale", "tuning seed"] + [f"claims reproduced, {_controller_html(s)}" for s in subjects])
    body = ("<p>The choices the paper leaves open, varied one at a time around each condition's base point; every "
            "claim's verdict is recomputed at every point (the ledger's headline verdicts and flipping choices "
            "come from this grid).</p>"
            + _table(header, rows, "sensitivity-grid", f"Sensitivity grid ({len(grid)} points; results.json "
                     "sensitivity.grid).", "metrics"))
    return _section("sensitivity", "Sensitivity grid", body)


def _flatten(node, prefix: str = "") -> list[tuple[str, Any]]:
    items = []
    if isinstance(node, Mapping):
        for key, value in node.items():
            items += _flatten(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(node, list) and node and all(isinstance(v, Mapping) for v in node):
        for index, value in enumerate(node):
            items += _flatten(value, f"{prefix}[{index}]")
    else:
        items.append((prefix, node))
    return items


def _value_html(value) -> str:
    if isinstance(value, list):
        if len(value) > 12:
            head = ", ".join(_num(v) if not isinstance(v, str) else _esc(v) for v in value[:12])
            return f"[{head}, … ({len(value)} values)]"
        return "[" + ", ".join(_num(v) if not isinstance(v, (str, list)) else _esc(v) for v in value) + "]"
    if isinstance(value, str):
        return _esc(value)
    return _num(value)


def _generic_table(node: Mapping, element_id: str, caption: str) -> str:
    rows = [[_esc(key), _value_html(value)] for key, value in _flatten(node)]
    return _table(["entry", "value"], rows, element_id, caption, "generic")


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
    from study.figures import box_figure, ecdf_figure, figure_to_svg

    parts = []
    for index, case in enumerate(monte_carlo.get("cases", [])):
        controllers = case.get("controllers", {})
        label = f"{case.get('mission', '')}, ±{_num(case.get('p_percent'))} %"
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
            svg = figure_to_svg(ecdf_figure(samples, label_text, f"{label}: {metric}")).encode()
            parts.append(_figure(f"robustness-mc-{index}-{metric}-ecdf", svg, "image/svg+xml",
                                 f"ECDF of {_esc(label_text)} over the completed draws ({_esc(label)})." + note))
            svg = figure_to_svg(box_figure(samples, label_text, f"{label}: {metric}")).encode()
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
    """The robustness section as prose (:mod:`study.report_robustness`)."""
    from study.report_robustness import robustness_html as section_html

    return section_html(report)


def assumptions_html(report: ReportData) -> str:
    """The assumptions table (results.json "assumptions": item, paper, ours, reason)."""
    assumptions = report.get("assumptions")
    if not assumptions:
        return _missing(report, "assumptions")
    rows = [[_esc(a.get("item", "")), _esc(a.get("paper", "")), _esc(a.get("ours", "")), _esc(a.get("reason", ""))]
            for a in assumptions]
    return _table(["item", "paper", "ours", "reason"], rows, "assumptions-table",
                  f"Assumptions and corrections ({len(rows)} entries): where the paper is silent, ambiguous or "
                  "wrong, what we do instead and why.", "assumptions")


def environment_html(report: ReportData, render_seconds: float | None = None) -> str:
    """Package versions, solver, machine and run time (results.json "environment")."""
    environment = report.get("environment")
    if environment is None:
        return _missing(report, "environment")
    rows = []
    for key, value in _flatten(environment):
        rows.append([_esc(key.replace("_", " ").replace(".", " › ")), _value_html(value)])
    solvers = sorted({str(report.get("synthesis", plane, stack, "solver"))
                      for plane in ("vertical", "horizontal") for stack in ("drake", "cvxpy")
                      if report.get("synthesis", plane, stack, "solver")})
    if solvers:
        rows.append(["SDP solvers (synthesis)", _esc(", ".join(solvers))])
    if render_seconds is not None:
        rows.append(["report render time [s]", _num(render_seconds)])
    return _table(["entry", "value"], rows, "environment-table", "Environment of the study run.", "generic")


# ----------------------------------------------------------------------
_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;max-width:1180px;margin:0 auto;
padding:12px 20px 60px;color:#1b1b1b;line-height:1.45;font-size:15px}
h1{font-size:1.6em;margin:.3em 0}h2{font-size:1.3em;border-bottom:1px solid #ccd;margin-top:1.6em;padding-bottom:3px}
h3{font-size:1.08em;margin:1.1em 0 .4em}
nav{background:#f3f5f9;padding:6px 10px;border-radius:4px;font-size:.92em}
html{scroll-padding-top:64px}body{padding-top:52px!important}
nav.toc{position:fixed;top:0;left:0;right:0;z-index:10;border-radius:0;margin:0;padding:4px 14px;
font-size:12px;line-height:1.5;background:rgba(243,245,249,.97);border-bottom:1px solid #ccd}
a.figlink{color:inherit;text-decoration:none}a.figlink:hover{text-decoration:underline}
p.discussion{margin:.35em 0 0;color:#222;font-size:1em}
details.blocks dl{display:grid;grid-template-columns:max-content 1fr;gap:2px 12px;margin:.3em 0}
details.blocks dd{margin:0}
a{color:#1f5fa8}code{font-size:.92em}
.banner{background:#ffe08a;border:2px solid #c79a00;padding:8px;font-weight:bold}
.missing{background:#fde2e1;border-left:4px solid #c0392b;padding:4px 8px}
.failed{background:#fff1d6;border-left:4px solid #c77d00;padding:4px 8px}
.source{color:#444;font-size:.92em}
table{border-collapse:collapse;margin:.6em 0 1em;font-size:.9em}
caption{caption-side:top;text-align:left;font-size:.95em;padding:3px 0;color:#333}
th,td{border:1px solid #c9cfd8;padding:3px 6px;vertical-align:top;text-align:left}
th{background:#eef1f6}
table.metrics td:not(:first-child){text-align:right;font-variant-numeric:tabular-nums}
.matrices{display:flex;flex-wrap:wrap;gap:10px 22px;align-items:flex-start}
.matrix{margin:4px 0}.matrix-title{font-weight:600;font-size:.92em}
.matrix-note,.legend,.caption-note{font-size:.85em;color:#444}
table.grid{margin:2px 0}table.grid td{text-align:right;padding:2px 6px;font-variant-numeric:tabular-nums}
td.cell span{display:block;line-height:1.2}.ours{font-weight:600}.paper{color:#555}.diff{color:#777;font-size:.85em}
.beyond{color:#b0281d;font-weight:600}td.cell.beyond{background:#fdecea}
.panels{display:flex;flex-wrap:wrap;gap:8px}
figure{margin:6px 0;flex:1 1 540px;max-width:100%}figure img{max-width:100%;height:auto;border:1px solid #e3e6eb}
figure.wide{flex-basis:100%}figure.wide img{width:100%}
figure.diagram{flex-basis:100%}figure.diagram img{width:900px;max-width:100%;display:block;margin:0 auto}
figcaption{font-size:.88em;color:#333;margin-top:2px}
.verdict{font-weight:600;overflow-wrap:anywhere}.verdict.ok{color:#1e7b34}.verdict.partly{color:#a66a00}
.verdict.no{color:#b0281d}.verdict.none{color:#777}
table.claims td{max-width:330px}table.claims q{font-style:italic;color:#333}
table.claims>tbody>tr>td:nth-child(4){max-width:none;min-width:380px}
table.claims>tbody>tr>td:nth-child(5){max-width:400px}table.claims>tbody>tr>td:nth-child(2){min-width:240px}
table.claims>tbody>tr>td:nth-child(3){max-width:190px}
table.inner{margin:0;font-size:.85em}table.inner td,table.inner th{padding:2px 4px}
table.inner td .verdict{white-space:normal}
table.left td{text-align:left!important}.left{text-align:left}
ul.measured{margin:0;padding-left:1.1em;font-size:.92em}
table.generic td:first-child{font-family:ui-monospace,monospace;font-size:.9em}
.cell.border-box-sizing,.output_wrapper,.output,.output_area,.output_subarea{margin:0;padding:0}
.text_cell_render{margin:0}.anchor-link{display:none}
pre{white-space:pre-wrap;font-size:.85em;background:#f6f7f9;padding:6px}
.swatch{display:inline-block;width:16px;height:4px;margin:0 4px 3px 0;vertical-align:middle}
ul.findings{padding-left:1.2em}ul.findings li{margin:.35em 0}
#findings{background:#f6f8fb;border:1px solid #d5dbe5;border-radius:4px;padding:2px 14px 8px}
details{margin:.5em 0;border:1px solid #e0e4ea;border-radius:4px;padding:3px 8px}
summary{cursor:pointer;font-weight:600;font-size:.95em}
"""


def wrap_page(body: str, title: str = "aurv-drake reproduction report") -> str:
    """A complete, self-contained HTML page around ``body``."""
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{_esc(title)}</title><style>{_CSS}</style></head><body>\n{body}\n</body></html>\n")


# ----------------------------------------------------------------------
def _write_replay(report: ReportData) -> Path | None:
    """The Fig. 9 replay from the time series (None if the series lack it)."""
    from study.figures import PATH_ENTRY
    from study.replay import write_replay

    runs = report.series.get("fig9_circle_3d", {})
    main_run = runs.get("proposed")
    needed = ("t", "x", "y", "depth", "pitch", "heading")
    if not main_run or not all(k in main_run for k in needed):
        if report.strict:
            raise ReportError(f"the Fig. 9 replay needs fig9_circle_3d/proposed/{{{', '.join(needed)}}}")
        return None

    def track(run):
        position = np.column_stack([run["x"], run["y"], run["depth"]])
        attitude = np.column_stack([np.zeros_like(run["t"]), run["pitch"], run["heading"]])
        return position, attitude

    others = {}
    for controller in ("proposed_corrected", "anfsmc", "paper_gain"):
        run = runs.get(controller)
        if run and all(k in run for k in needed) and np.array_equal(run["t"], main_run["t"]):
            others[controller] = track(run)
    if PATH_ENTRY in runs:
        path = runs[PATH_ENTRY]
        path_xyz = np.column_stack([path["x"], path["y"], path.get("z", np.zeros_like(path["x"]))])
    elif "path_x" in main_run:
        depth = main_run.get("desired_depth", np.zeros_like(main_run["t"]))
        path_xyz = np.column_stack([main_run["path_x"], main_run["path_y"], depth])
    else:
        return None
    position, attitude = track(main_run)
    title = "Fig. 9a replay: 3D circle" + (" (SYNTHETIC TEST DATA)" if report.synthetic else "")
    import os

    target = report.out_dir / REPLAY_FILE
    tmp = target.with_name(f".{target.name}.tmp-{os.getpid()}.html")
    # "Meshcat listening for connections at ...": the local server only records the replay, there is
    # nothing to connect to.  Drake's C++ log level (spdlog) is set directly: a Python setLevel on the
    # "drake" logger does not always reach it.
    try:
        from pydrake.common import _set_log_level
    except ImportError:     # pragma: no cover - another Drake version
        _set_log_level = None
    level = _set_log_level("warn") if _set_log_level else None
    try:
        write_replay(main_run["t"], position, attitude, path_xyz, tmp,
                     label="proposed", others=others, title=title,
                     colours={c: s["color"] for c, s in CONTROLLER_STYLES.items() if s.get("color")},
                     names=_CONTROLLER_TEXT)
        os.replace(tmp, target)               # atomic: never a partial replay page
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        if level is not None:
            _set_log_level(level)
    return target


def _inject_parameters(notebook, parameters: Mapping[str, Any]) -> None:
    import nbformat
    source = "# Parameters injected by study.render.render_report\n" + "".join(
        f"{name} = {value!r}\n" for name, value in parameters.items())
    cell = nbformat.v4.new_code_cell(source, metadata={"tags": ["injected-parameters"]})
    index = next((i for i, c in enumerate(notebook.cells) if "parameters" in c.get("metadata", {}).get("tags", [])),
                 None)
    if index is None:
        raise ReportError(f"{NOTEBOOK.name} has no cell tagged 'parameters'")
    notebook.cells.insert(index + 1, cell)


def render_report(results_path, out_dir, *, timeseries_path=None, strict: bool = True, replay: bool = True,
                  timeout: float = 600.0, notebook_path=None) -> Path:
    """Render ``out_dir/index.html`` (and ``out_dir/replay_fig9.html``) from ``results.json``.

    Parameters
    ----------
    results_path : str or Path
        The study's results.json.
    out_dir : str or Path
        Output directory (created).
    timeseries_path : str or Path, optional
        Default ``timeseries.npz`` beside results.json.
    strict : bool
        Refuse an incomplete report (default; the published report).  With
        ``False`` missing parts are listed at the top of the page instead.
    replay : bool
        Write the Meshcat replay of Fig. 9a.
    timeout : float
        Per-cell execution timeout [s].
    notebook_path : str or Path, optional
        Also save the executed notebook (``.ipynb``, with its outputs) there.

    Returns
    -------
    Path
        ``out_dir/index.html``.

    Raises
    ------
    ReportError
        Incomplete inputs (strict), a notebook cell failing, or a page that
        is not self-contained or contains NaN.
    """
    import tempfile

    import jupytext
    import nbformat
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, DeadKernelError
    from nbconvert import HTMLExporter

    start = time.perf_counter()
    results_path = Path(results_path).resolve()
    out_dir = Path(out_dir).resolve()
    timeseries_path = Path(timeseries_path).resolve() if timeseries_path else results_path.with_name("timeseries.npz")
    report = ReportData.load(results_path, timeseries_path, out_dir, strict)   # fail fast, before the kernel
    if report.synthetic and out_dir == (_REPO / "report").resolve():
        raise ReportError("synthetic (test) data must not be rendered into the published report/ directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    if replay:
        _write_replay(report)
    notebook = jupytext.read(NOTEBOOK)
    _inject_parameters(notebook, {"RESULTS_PATH": str(results_path), "TIMESERIES_PATH": str(timeseries_path),
                                  "OUT_DIR": str(out_dir), "STRICT": bool(strict), "REPO_ROOT": str(_REPO),
                                  "RENDER_START": time.time() - (time.perf_counter() - start)})
    notebook.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    with tempfile.TemporaryDirectory(prefix="aurv-report-") as sockets:
        # IPC sockets in a private directory: no TCP port, nothing left behind.
        manager = KernelManager(kernel_name="python3", transport="ipc", ip=str(Path(sockets) / "kernel"))
        client = NotebookClient(notebook, km=manager, timeout=timeout, kernel_name="python3",
                                resources={"metadata": {"path": str(_REPO)}})
        # The kernel's own log (e.g. "Parent appears to have exited" if this process is killed) goes to a
        # file, never to the terminal after the command has returned; it is quoted if the kernel dies.
        kernel_log = Path(sockets) / "kernel.log"
        try:
            with open(kernel_log, "w") as log:
                _keep_signal_handlers()
                client.execute(stderr=log, stdout=log)
        except CellExecutionError as error:
            raise ReportError(f"the report notebook failed:\n{error}") from None
        except DeadKernelError as error:
            tail = "; ".join(kernel_log.read_text(errors="replace").strip().splitlines()[-3:])
            raise ReportError(f"the report kernel died ({error}){': ' + tail if tail else ''}") from None
        finally:
            _stop_kernel(client, manager)
    if notebook_path is not None:
        write_text(notebook_path, nbformat.writes(notebook))
    exporter = HTMLExporter(template_name="basic")
    exporter.exclude_input = True
    exporter.exclude_input_prompt = True
    exporter.exclude_output_prompt = True
    body, _ = exporter.from_notebook_node(notebook)
    page = wrap_page(body)
    problems = check_self_contained(page)
    if problems:
        raise ReportError("the page is not self-contained: " + "; ".join(problems))
    if re.search(r"\bNaN\b", re.sub(r"data:[^\"']+", "", page)):
        raise ReportError("the page contains NaN")
    path = out_dir / "index.html"
    write_text(path, page)
    return path


def _keep_signal_handlers() -> None:
    """Keep the caller's SIGINT/SIGTERM handlers while nbclient runs.

    nbclient installs event-loop signal handlers that only shut the kernel down and
    swallow the signal; the study's handlers (``study.reproduce``) must see it instead.
    """
    from jupyter_core.utils import ensure_event_loop

    loop = ensure_event_loop()

    def refuse(*args, **kwargs):
        raise RuntimeError("signals are handled by the caller")

    loop.add_signal_handler = refuse


def _stop_kernel(client, manager) -> None:
    """Stop the client's channels and the kernel now (nbclient leaves a kernel it does not own running,
    which later prints "Parent appears to have exited"); kill it if that fails."""
    import atexit

    with _suppressed():
        atexit.unregister(client._cleanup_kernel)
    with _suppressed():
        if client.kc is not None:
            client.kc.stop_channels()
    try:
        if manager.has_kernel:
            manager.shutdown_kernel(now=True)
    except Exception:
        process = getattr(getattr(manager, "provisioner", None), "process", None)
        if process is not None:
            with _suppressed():
                process.kill()
                process.wait(timeout=5)
    with _suppressed():
        manager.cleanup_resources()
    with _suppressed():
        manager.context.destroy(linger=0)


def _suppressed():
    import contextlib

    return contextlib.suppress(Exception)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m study.render", description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("report/results.json"))
    parser.add_argument("--timeseries", type=Path, default=None)
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: beside results.json)")
    parser.add_argument("--allow-incomplete", action="store_true", help="list missing parts instead of failing")
    parser.add_argument("--no-replay", action="store_true")
    parser.add_argument("--save-notebook", type=Path, default=None, metavar="IPYNB",
                        help="also save the executed notebook")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    import signal

    def terminate(signum, frame):
        raise KeyboardInterrupt(signum)

    previous = signal.signal(signal.SIGTERM, terminate)     # the kernel is stopped on the way out
    try:
        path = render_report(args.results, args.out or args.results.parent, timeseries_path=args.timeseries,
                             strict=not args.allow_incomplete, replay=not args.no_replay,
                             notebook_path=args.save_notebook)
    except KeyboardInterrupt as interrupt:
        signum = interrupt.args[0] if interrupt.args else signal.SIGINT
        print(f"interrupted ({signal.Signals(signum).name}): the files already in "
              f"{args.out or args.results.parent} are complete (each is replaced atomically)", file=sys.stderr)
        return 128 + signum
    except ReportError as error:
        lines = [line.strip() for line in str(error).splitlines() if line.strip()]
        print("error: " + "; ".join(lines[:4] + ([f"... ({len(lines) - 4} more)"] if len(lines) > 4 else [])),
              file=sys.stderr)
        return 2
    except OSError as error:
        print(f"error: {error.filename or args.out}: {error.strerror or error}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(f"wrote {path} in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
