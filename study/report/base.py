"""The report's data and building blocks: constants, :class:`ReportData` (results.json and the time
series, checked), comparisons with the paper's printed values, and the HTML helpers (tables, embedded
figures, missing-part notes) every section uses."""

from __future__ import annotations

import base64
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from aurv_drake.model import paper
from study.paper.claims import VERDICTS
from study.report.figures import (CONTROLLER_STYLES, FIGURES, figure_to_svg, load_panels, load_timeseries,
                                  missing_signals, panel_figure)
from study.report.format import ReportError, esc, num
from study.report.timeseries import PRIMARY_CONDITION, condition_file

#: Top-level sections of results.json the published report needs.
REQUIRED_SECTIONS = ("linearization", "synthesis", "conditions", "tuning", "controllers", "scenarios",
                     "scenario_settings", "paper_gain_window", "sensitivity", "claims", "assumptions",
                     "robustness", "environment")


#: Order of the controllers in tables.
CONTROLLER_ORDER = ("proposed", "proposed_corrected", "paper_gain", "anfsmc", "lqr")


#: The replay written beside index.html.
REPLAY_FILE = "replay_fig9.html"


#: The notebook twin of the report.
NOTEBOOK = Path(__file__).with_name("notebook.py")


REPO = Path(__file__).resolve().parents[2]


#: Factor printed in front of each matrix of Section 5 ("P = 1 × 10^3 × (...)");
#: entries are printed with four decimals after that factor.
PRINTED_SCALE = {
    "vertical": {"H": 1.0, "G": 1.0, "C": 1.0, "P": 1e3, "Q": 1e3, "R": 1e3, "K": 1.0},
    "horizontal": {"H": 1.0, "G": 1.0, "C": 1.0, "P": 1e-8, "Q": 1.0, "R": 1e-10, "K": 1.0},
}


PLANE_TEXT = {"vertical": "vertical (diving) plane", "horizontal": "horizontal (steering) plane"}


PLANE_PRINTED = {"vertical": paper.VERTICAL, "horizontal": paper.HORIZONTAL}


PLANE_TABLE = {"vertical": ("table2", 2, paper.TABLE2), "horizontal": ("table3", 3, paper.TABLE3)}


COEFFICIENT_TEXT = {"Zwdot": "C<sub>Zẇ</sub>", "Mqdot": "C<sub>Mq̇</sub>", "Yvdot": "C<sub>Yv̇</sub>",
                    "Nrdot": "C<sub>Nṙ</sub>"}


#: Controller names on the page: the labels of the figures' legends (one name and colour per controller).
CONTROLLER_TEXT = {name: style["label"] for name, style in CONTROLLER_STYLES.items()}


def scale_text(scale: float) -> str:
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


#: Colours of the palette of a PNG figure on the page (the files beside the page keep every colour).
PAGE_PNG_COLOURS = 32
#: Widest a figure can be shown [CSS px]: the page's body (max-width 1180 px less its 2 × 20 px padding).
PAGE_CONTENT_WIDTH_PX = 1140


def page_png(data: bytes) -> tuple[bytes, int]:
    """A PNG figure for the page and the width it is shown at most [CSS px].

    The figure keeps 2 pixels per CSS pixel at its widest (sharp on a 2x screen): it is shown at most
    half its pixels wide and never wider than :data:`PAGE_CONTENT_WIDTH_PX`, so pixels beyond twice that
    are dropped (Lanczos); its colours go on a palette of :data:`PAGE_PNG_COLOURS` (plots have few),
    written with the PNG encoder's ``optimize`` (lossless). The files beside the page keep their full
    resolution and colours.
    """
    import io

    from PIL import Image

    with Image.open(io.BytesIO(data)) as image:
        width = min(image.width, 2 * PAGE_CONTENT_WIDTH_PX)
        height = max(1, round(image.height * width / image.width))
        palette = image.convert("RGB").resize((width, height), Image.Resampling.LANCZOS).quantize(
            colors=PAGE_PNG_COLOURS, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    buffer = io.BytesIO()
    palette.save(buffer, format="PNG", optimize=True)   # lossless: zlib's best compression, ~11 % smaller
    return buffer.getvalue(), width // 2 - 4       # less the border


def png_figure(element_id: str, data: bytes, caption_html: str, css_class: str = "wide") -> str:
    """A PNG figure on the page (:func:`page_png`)."""
    image, shown = page_png(data)
    html = figure_html(element_id, image, "image/png", caption_html, css_class)
    return html.replace("<img ", f'<img style="max-width:min(100%,{shown}px)" ', 1)


def figure_html(element_id: str, image: bytes, mime: str, caption_html: str, css_class: str = "") -> str:
    cls = f' class="{css_class}"' if css_class else ""
    return (f'<figure id="{esc(element_id)}"{cls}><img alt="{esc(element_id)}" '
            f'src="{_data_uri(image, mime)}"><figcaption>{caption_html}</figcaption></figure>')


def discussion_html(text: str) -> str:
    """The discussion paragraph of a figure's caption (HTML)."""
    return f'<p class="discussion">{text}</p>' if text else ""


@dataclass(frozen=True)
class SpanCell:
    """A table cell over ``rows`` rows and ``columns`` columns (HTML content)."""

    html: str
    rows: int = 1
    columns: int = 1


def table_html(header: Sequence[str], rows: Iterable[Sequence[str]], element_id: str = "",
               caption: str = "", css_class: str = "") -> str:
    """An HTML table; header and cells are HTML (escape before).

    A cell may also be a :class:`SpanCell` (one cell over several rows or columns), or None where an
    earlier :class:`SpanCell` covers it.
    """
    attributes = (f' id="{esc(element_id)}"' if element_id else "") + (f' class="{css_class}"' if css_class else "")
    parts = [f"<table{attributes}>"]
    if caption:
        parts.append(f"<caption>{caption}</caption>")
    parts.append("<thead><tr>" + "".join(f"<th>{h}</th>" for h in header) + "</tr></thead><tbody>")
    for row in rows:
        cells = []
        for c in row:
            if c is None:
                continue
            if isinstance(c, SpanCell):
                span = (f' rowspan="{c.rows}"' if c.rows > 1 else "") + (f' colspan="{c.columns}"' if c.columns > 1 else "")
                cells.append(f'<td{span} class="span">{c.html}</td>')
            else:
                cells.append(f"<td>{c}</td>")
        parts.append("<tr>" + "".join(cells) + "</tr>")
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
        ``{scenario: {controller: {signal: array}}}`` (see :mod:`study.report.figures`).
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
    panel_svgs: dict = field(default_factory=dict)
    #: True: the render writes :data:`REPLAY_FILE` beside the page (:func:`study.report.render.render_report`,
    #: in a thread while the notebook runs, so the file may not be there yet); None: link it if it is there.
    replay: bool | None = None

    def links_replay(self) -> bool:
        """Whether the page links :data:`REPLAY_FILE` (:attr:`replay`, else whether the file is there)."""
        return bool(self.replay) if self.replay is not None else (self.out_dir / REPLAY_FILE).exists()

    @classmethod
    def load(cls, results_path, timeseries_path=None, out_dir=None, strict: bool = True,
             panels=None, replay: bool | None = None) -> "ReportData":
        """Load results.json and the time series (default: ``timeseries.npz`` beside it,
        ``timeseries_<condition>.npz`` for the other conditions).

        ``panels``: a file of :func:`study.report.figures.draw_panels`, the figure panels already drawn
        from these time series (used where its digests match the files loaded here).  ``replay``:
        :attr:`replay`.

        Raises
        ------
        ReportError
            In strict mode, listing every missing section, condition, scenario,
            metric, claim verdict or time series; in any mode if results.json
            is not valid JSON (NaN is refused).
        """
        results_path = Path(results_path)
        try:
            results = json.loads(results_path.read_text(), parse_constant=_refuse_constant)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ReportError(f"cannot read {results_path}: {error}") from None
        _check_results(results, results_path)
        timeseries_path = Path(timeseries_path) if timeseries_path else results_path.with_name("timeseries.npz")
        problems = [f"results.json has no {name!r} section" for name in REQUIRED_SECTIONS if name not in results]
        conditions = condition_names(results)
        if PRIMARY_CONDITION not in conditions:
            problems.append(f"results.json scenarios has no {PRIMARY_CONDITION!r} condition")
        series_by_condition, meta, files = {}, {}, {}
        for condition in conditions:
            path = condition_file(timeseries_path, condition)
            files[condition] = path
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
        failed = failed_runs(results)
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
        drawn = load_panels(panels, {c: p for c, p in files.items() if c in series_by_condition}) if panels else {}
        return cls(results, results_path, series_by_condition.get(PRIMARY_CONDITION, {}), meta, out_dir, strict,
                   problems, series_by_condition, drawn, replay)

    def panel_svg(self, figure: str, letter: str, condition: str, note: str = "") -> bytes:
        """The SVG of a panel of ``figure`` drawn from ``condition``'s time series (already drawn if in
        :attr:`panel_svgs`); ``KeyError`` if its series are absent."""
        drawn = self.panel_svgs.get((figure, letter, condition, note))
        if drawn is not None:
            return drawn
        return figure_to_svg(panel_figure(self.series_for(condition), figure, letter, title_note=note)).encode()

    @property
    def synthetic(self) -> bool:
        return bool(self.results.get("synthetic") or self.timeseries_meta.get("synthetic"))

    @property
    def conditions(self) -> list[str]:
        """The study conditions, primary first."""
        return condition_names(self.results)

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


def condition_names(results: Mapping) -> list[str]:
    """Condition names (results.json "conditions", else the keys of "scenarios"), primary first."""
    names = list(results.get("conditions") or {}) or list(results.get("scenarios") or {})
    return sorted(names, key=lambda n: (n != PRIMARY_CONDITION, names.index(n)))


def condition_title(report: "ReportData", condition: str) -> str:
    entry = report.get("conditions", condition, default={}) or {}
    fins = entry.get("fins_text")
    return f"{condition} condition" + (f" ({fins})" if fins else "")


def failed_runs(results: Mapping) -> dict[str, str]:
    """``{"condition/scenario/controller": error}`` of the runs results.json records as failed."""
    failed = {}
    for condition, by_scenario in (results.get("scenarios") or {}).items():
        for scenario, runs in (by_scenario or {}).items():
            for controller, metrics in (runs or {}).items():
                if isinstance(metrics, Mapping) and metrics.get("failed"):
                    failed[f"{condition}/{scenario}/{controller}"] = str(metrics.get("error", ""))
    return failed


def ordered_controllers(controllers: Iterable[str]) -> list[str]:
    controllers = list(controllers)
    return [c for c in CONTROLLER_ORDER if c in controllers] + [c for c in controllers if c not in CONTROLLER_ORDER]


#: Short controller names for narrow cells.
_CONTROLLER_SHORT = {"proposed": "our gain", "proposed_corrected": "corrected laws", "paper_gain": "printed K",
                     "anfsmc": "ANFSMC", "lqr": "LQR"}


def controller_html(controller: str, short: bool = False) -> str:
    """A controller's name with its colour swatch (the colour of its curves)."""
    colour = (CONTROLLER_STYLES.get(controller) or {}).get("color")
    swatch = f'<span class="swatch" style="background:{colour}"></span>' if colour else ""
    names = _CONTROLLER_SHORT if short else CONTROLLER_TEXT
    return swatch + esc(names.get(controller, controller))


def _refuse_constant(name: str):
    raise ReportError(f"results.json contains {name}, which the report refuses")


def missing_html(report: ReportData, what: str) -> str:
    """A visible note for a missing part (non-strict only)."""
    message = f"{what} is not in results.json"
    if report.strict:
        raise ReportError(message)
    return f'<p class="missing">Missing: {esc(message)}.</p>'


def missing_file_html(report, what: str, name: str) -> str:
    """A file results.json names that is not beside it: a visible note, or (strict) a :class:`ReportError`
    saying that the file is what is missing (results.json names it)."""
    message = f"{what} {name}, named in results.json, is missing from {report.results_path.parent}"
    if report.strict:
        raise ReportError(message)
    return f'<p class="missing">Missing: {esc(message)}.</p>'


def section_html(element_id: str, title: str, body: str) -> str:
    return f'<section id="{esc(element_id)}"><h2>{title}</h2>{body}</section>'


def number_list(values, digits: int = 4) -> str:
    return "[" + ", ".join(num(v, digits) for v in values) + "]"


def flatten(node, prefix: str = "") -> list[tuple[str, Any]]:
    items = []
    if isinstance(node, Mapping):
        for key, value in node.items():
            items += flatten(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(node, list) and node and all(isinstance(v, Mapping) for v in node):
        for index, value in enumerate(node):
            items += flatten(value, f"{prefix}[{index}]")
    else:
        items.append((prefix, node))
    return items


def value_html(value) -> str:
    if isinstance(value, list):
        if len(value) > 12:
            head = ", ".join(num(v) if not isinstance(v, str) else esc(v) for v in value[:12])
            return f"[{head}, … ({len(value)} values)]"
        return "[" + ", ".join(num(v) if not isinstance(v, (str, list)) else esc(v) for v in value) + "]"
    if isinstance(value, str):
        return esc(value)
    return num(value)


def generic_table(node: Mapping, element_id: str, caption: str) -> str:
    rows = [[esc(key), value_html(value)] for key, value in flatten(node)]
    return table_html(["entry", "value"], rows, element_id, caption, "generic")
