"""Render the HTML report from ``results.json`` by executing its notebook twin.

The report's source is the jupytext notebook ``study/report/notebook.py``
(py:percent; open it in Jupyter as a notebook).  :func:`render_report`

1. loads and checks ``results.json`` and the time series (:class:`ReportData`);
2. writes the 3D replay ``replay_fig9.html`` beside the report (Meshcat);
3. executes the notebook with nbclient, its parameters injected in a cell
   after the one tagged ``parameters`` (papermill style);
4. exports the outputs with nbconvert (``HTMLExporter``, template
   ``basic``, no input cells) into one page with an inline stylesheet;
5. refuses to write a page that references any external script, stylesheet
   or image, or that contains ``NaN``.

Every section of the page is built by a ``*_html(report)`` function from the
loaded data, so the notebook stays a readable outline and every number on the
page comes from ``results.json`` (ours), the time series (curves) or
:mod:`aurv_drake.model.paper` (the paper's printed values).  The functions live in
modules by concern and are re-exported here (``render.fig3_html`` etc.):

* :mod:`study.report.base` -- constants, :class:`ReportData`, comparisons, HTML helpers;
* :mod:`study.report.format` -- number formatting; :mod:`study.report.labels` -- human labels;
* :mod:`study.report.sections` -- header, findings, conditions, tuning, ledger, assumptions, environment;
* :mod:`study.report.tables` -- Fig. 3, Tables 2-4, linearization, P/Q/R/K, audit;
* :mod:`study.report.panels` -- Figs. 5-9 with their metrics; :mod:`study.report.discussion` -- the
  discussion under each panel;
* :mod:`study.report.robustness` -- the robustness section as prose (Figs. R1-R6);
* :mod:`study.report.browser` -- measure and screenshot the page in headless Chromium.

This module keeps the page (stylesheet), the replay and the notebook execution.

Command line: ``python -m study.report.render [--results report/results.json] [--out report]``.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from study.atomic import write_text
from study.report.figures import CONTROLLER_STYLES
from study.report.kernel import ReportKernel
from study.report.base import (  # noqa: F401 (re-exported: the report's API)
    CONTROLLER_TEXT, NOTEBOOK, REPLAY_FILE, REPO, REQUIRED_SECTIONS, ReportData, check_self_contained, compare_arrays,
    printed_tolerance,
)
from study.report.format import ReportError, esc
from study.report.panels import scenario_figure_html  # noqa: F401 (re-exported)
from study.report.robustness import robustness_html  # noqa: F401 (re-exported)
from study.report.sections import (  # noqa: F401 (re-exported)
    assumptions_html, claims_html, conditions_html, controllers_html, environment_html, findings_html, header_html,
    paper_gain_window_html, sensitivity_html, tuning_html,
)
from study.report.tables import (  # noqa: F401 (re-exported)
    audit_html, fig3_html, linearization_html, synthesis_html, table4_html, tables23_html,
)
from study.progress import plain_text

__all__ = ["REQUIRED_SECTIONS", "REPLAY_FILE", "NOTEBOOK", "ReportError", "ReportData", "render_report",
           "check_self_contained", "printed_tolerance", "compare_arrays", "header_html", "findings_html",
           "conditions_html", "tuning_html", "controllers_html", "paper_gain_window_html", "sensitivity_html",
           "fig3_html", "tables23_html", "linearization_html", "synthesis_html", "audit_html", "scenario_figure_html",
           "table4_html", "claims_html", "robustness_html", "assumptions_html", "environment_html", "wrap_page",
           "main"]


# ----------------------------------------------------------------------
# On a narrow screen (<= 760 px) an SVG figure keeps the width it is drawn for (its text >= 9 px; shrunk to
# a 390 px phone it was 4.5-6.5 px) and scrolls sideways inside its <figure>, the caption kept in view;
# the page itself does not scroll sideways (python -m study.report.browser PAGE --width 390).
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
body{counter-reset:section}h2{counter-increment:section}h2::before{content:counter(section) ". "}
@media (max-width:760px){nav.toc{display:none}html{scroll-padding-top:8px}body{padding-top:12px!important}
table{display:block;overflow-x:auto;max-width:100%}}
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
figure{margin:6px 0;flex:1 1 540px;max-width:100%}figure img{max-width:100%;height:auto;border:1px solid #e3e6eb}figure>svg{max-width:100%;height:auto}
figure.wide{flex-basis:100%}figure.wide img{width:100%}
figure.diagram{flex-basis:100%}figure.diagram img{width:900px;max-width:100%;display:block;margin:0 auto}
figcaption{font-size:.88em;color:#333;margin-top:2px}
@media (max-width:760px){figure{overflow-x:auto;min-width:0}figure>figcaption{position:sticky;left:0}
figure.diagram img[src^="data:image/svg"],figure img[src^="data:image/svg"],figure>svg{max-width:none}}
.verdict{font-weight:600;overflow-wrap:anywhere}.verdict.ok{color:#1e7b34}.verdict.partly{color:#a66a00}
.verdict.no{color:#b0281d}.verdict.none{color:#777}.verdict.tie{color:#3a5a9b}
div.ledger-wrap{max-width:100%;overflow-x:auto;margin:.6em 0 1em}
div.ledger-wrap>table.ledger{display:table;width:100%;table-layout:fixed;margin:0;overflow:visible}
table.ledger col.c-claim{width:11%}table.ledger col.c-paper{width:24%}table.ledger col.c-measured{width:30%}
table.ledger col.c-verdict{width:11%}table.ledger col.c-grid{width:13%}
table.ledger>tbody>tr>td,table.ledger>thead>tr>th{overflow-wrap:break-word;hyphens:manual}
table.ledger>tbody>tr:nth-child(even)>td{background:#fafbfd}
table.ledger>tbody>tr:has(:target)>td{background:#fff6d5}
table.ledger q{font-style:italic;color:#333}
table.ledger .claim-name b{display:block}
table.ledger .metric{display:block}
table.ledger .verdict{overflow-wrap:normal;word-break:normal}
table.ledger td.verdict-cell .verdict,table.ledger td.grid-cell>.verdict{display:inline-block;padding:0 4px;
border-radius:3px;line-height:1.3}
table.ledger :is(td.verdict-cell,td.grid-cell)>.verdict.ok{background:#e5f3e8}
table.ledger :is(td.verdict-cell,td.grid-cell)>.verdict.tie{background:#e8eef9}
table.ledger :is(td.verdict-cell,td.grid-cell)>.verdict.partly{background:#fcf0d9}
table.ledger :is(td.verdict-cell,td.grid-cell)>.verdict.no{background:#fbe6e4}
table.ledger :is(td.verdict-cell,td.grid-cell)>.verdict.none{background:#eeeeee}
table.ledger .count{display:block;font-size:.9em;color:#444;font-variant-numeric:tabular-nums}
table.ledger details.ledger-more{margin:.3em 0 0;padding:1px 6px;font-size:.95em}
table.ledger details.ledger-more>summary{font-weight:600;font-size:.92em;color:#1f5fa8}
table.ledger details.ledger-more p{margin:.35em 0}
table.inner{margin:.3em 0;font-size:.8em;width:100%}table.inner td,table.inner th{padding:2px 4px}
table.inner td .verdict{white-space:normal;overflow-wrap:normal;word-break:normal}
table.ledger div.inner-wrap{max-width:100%;overflow-x:auto}
@media (max-width:1120px){div.ledger-wrap>table.ledger{font-size:.84em;min-width:740px}
table.ledger col.c-claim{width:11%}table.ledger col.c-paper{width:22%}table.ledger col.c-measured{width:27%}
table.ledger col.c-verdict{width:13%}table.ledger col.c-grid{width:14%}
table.ledger>tbody>tr>td,table.ledger>thead>tr>th{padding:3px 4px}
table.ledger td.verdict-cell .verdict,table.ledger td.grid-cell>.verdict{padding:0 2px}}
@media (max-width:900px){table.ledger col.c-paper{width:18%}table.ledger col.c-verdict{width:15%}}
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


def warm_up() -> None:
    """Import what :func:`render_report` uses and run the page export (:func:`_export`) once on a
    two-cell notebook (its lazy imports: templates, Markdown, HTML parsing), so that a later render
    starts warm; ``python -m study.reproduce`` calls it while the robustness section still runs."""
    import jupytext  # noqa: F401
    import nbformat
    from jupyter_client.manager import KernelManager  # noqa: F401
    from nbclient import NotebookClient  # noqa: F401

    notebook = nbformat.v4.new_notebook()
    notebook.cells = [nbformat.v4.new_markdown_cell("*warm-up*"),
                      nbformat.v4.new_code_cell("", outputs=[nbformat.v4.new_output(
                          "display_data", data={"text/html": "<p>warm-up</p>"})])]
    _export(notebook)


def wrap_page(body: str, title: str = "aurv-drake reproduction report") -> str:
    """A complete, self-contained HTML page around ``body``."""
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>\n{body}\n</body></html>\n")


# ----------------------------------------------------------------------
#: What the Fig. 9 replay needs of the proposed controller's run.
_REPLAY_SIGNALS = ("t", "x", "y", "depth", "pitch", "heading")


def _replay_possible(report: ReportData) -> bool:
    """Whether :func:`_write_replay` writes the replay: the proposed Fig. 9 run with :data:`_REPLAY_SIGNALS`
    and a desired path (decided before the notebook runs, which links the page to it)."""
    from study.report.figures import PATH_ENTRY

    runs = report.series.get("fig9_circle_3d", {})
    main_run = runs.get("proposed")
    return bool(main_run) and all(k in main_run for k in _REPLAY_SIGNALS) and (PATH_ENTRY in runs
                                                                                or "path_x" in main_run)


def _write_replay(report: ReportData) -> Path | None:
    """The Fig. 9 replay from the time series (None if the series lack it, :func:`_replay_possible`)."""
    from study.report.figures import PATH_ENTRY
    from study.report.replay import write_replay

    runs = report.series.get("fig9_circle_3d", {})
    main_run = runs.get("proposed")
    needed = _REPLAY_SIGNALS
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
                     names=CONTROLLER_TEXT)
        os.replace(tmp, target)               # atomic: never a partial replay page
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        if level is not None:
            _set_log_level(level)
    return target


def _export(notebook) -> str:
    """The outputs of the executed ``notebook`` as HTML (nbconvert's ``HTMLExporter``, template ``basic``,
    no inputs, no prompts).

    The exporter parses its whole result with BeautifulSoup to add what its JupyterLab templates need
    (alt text for images without one, ``tabindex`` on ``jp-`` cells) and writes it out again: 0.8 s of
    CPU of every render on the report's 5.7 MB.  Each ``text/html`` output goes in as a short
    placeholder element and is put back in the exporter's result: the same document
    (``tests/test_report.py`` checks that BeautifulSoup reads it as exactly the exporter's own page), in
    0.13 s (medians of 7 interleaved exports of the report's executed notebook).  Only public
    interfaces are involved (the notebook's outputs and ``HTMLExporter.from_notebook_node``); an export
    that loses or repeats a placeholder is refused.
    """
    from nbconvert import HTMLExporter

    exporter = HTMLExporter(template_name="basic")
    exporter.exclude_input = True
    exporter.exclude_input_prompt = True
    exporter.exclude_output_prompt = True
    outputs: dict[str, str] = {}
    held = []
    for cell in notebook.cells:
        for output in cell.get("outputs", []):
            html = output.get("data", {}).get("text/html")
            if html is not None:
                token = f'<div data-aurv-output="{len(outputs)}"></div>'
                outputs[token] = html if isinstance(html, str) else "".join(html)
                held.append((output, html))
                output["data"]["text/html"] = token
    try:
        body, _ = exporter.from_notebook_node(notebook)
    finally:
        for output, html in held:
            output["data"]["text/html"] = html
    if outputs:
        pattern = re.compile("|".join(re.escape(token) for token in outputs))
        found = pattern.findall(body)
        if sorted(found) != sorted(outputs):
            raise ReportError("the page export lost or repeated a notebook output")
        body = pattern.sub(lambda match: outputs[match.group(0)], body)
    return body


def _inject_parameters(notebook, parameters: Mapping[str, Any]) -> None:
    import nbformat
    source = "# Parameters injected by study.report.render.render_report\n" + "".join(
        f"{name} = {value!r}\n" for name, value in parameters.items())
    cell = nbformat.v4.new_code_cell(source, metadata={"tags": ["injected-parameters"]})
    index = next((i for i, c in enumerate(notebook.cells) if "parameters" in c.get("metadata", {}).get("tags", [])),
                 None)
    if index is None:
        raise ReportError(f"{NOTEBOOK.name} has no cell tagged 'parameters'")
    notebook.cells.insert(index + 1, cell)


def render_report(results_path, out_dir, *, timeseries_path=None, strict: bool = True, replay: bool = True,
                  timeout: float = 600.0, notebook_path=None, panels=None, kernel=None) -> Path:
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
    panels : str or Path, optional
        The panels of Figs. 5-9 already drawn from these time series (:func:`study.report.figures.draw_panels`);
        the notebook draws any it does not find there (or all, if their time series differ).
    kernel : study.report.kernel.ReportKernel, optional
        A kernel started ahead (``ReportKernel(warm=True)``) to run the notebook in; it is closed
        afterwards, whatever happens.  Default: one started now.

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
    try:
        return _render(results_path, out_dir, timeseries_path, strict, replay, timeout, notebook_path, panels, kernel)
    finally:
        if kernel is not None:
            kernel.close()      # also when the render failed before the notebook ran


def _render(results_path, out_dir, timeseries_path, strict, replay, timeout, notebook_path, panels, kernel) -> Path:
    start = time.perf_counter()
    results_path = Path(results_path).resolve()
    out_dir = Path(out_dir).resolve()
    timeseries_path = Path(timeseries_path).resolve() if timeseries_path else results_path.with_name("timeseries.npz")
    report = ReportData.load(results_path, timeseries_path, out_dir, strict)   # fail fast, before the kernel
    if report.synthetic and out_dir == (REPO / "report").resolve():
        raise ReportError("synthetic (test) data must not be rendered into the published report/ directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    replaying = None
    if replay:      # Meshcat records the replay in this process while the kernel runs the notebook
        replay_thread = ThreadPoolExecutor(1, thread_name_prefix="aurv-replay")
        replaying = replay_thread.submit(_write_replay, report)
        replay_thread.shutdown(wait=False)
    try:
        # The page links the replay when this render writes it (not when the file happens to be there yet:
        # it is written beside the notebook's run).
        page = _execute_and_export(report, results_path, timeseries_path, out_dir, strict, timeout, notebook_path,
                                   panels, start, kernel, True if replay and _replay_possible(report) else None)
    except BaseException:
        if replaying is not None:
            wait([replaying])       # not left writing; the page's error is the one raised
        raise
    if replaying is not None:
        replaying.result()          # written (or its error raised) before the page is returned
    return page


def _execute_and_export(report, results_path, timeseries_path, out_dir, strict, timeout, notebook_path, panels,
                        start, kernel, links_replay=None) -> Path:
    """The rest of :func:`render_report`: execute the notebook, export and check the page, write it."""
    import jupytext
    import nbformat
    from nbclient.exceptions import CellExecutionError, DeadKernelError

    notebook = jupytext.read(NOTEBOOK)
    _inject_parameters(notebook, {"RESULTS_PATH": str(results_path), "TIMESERIES_PATH": str(timeseries_path),
                                  "OUT_DIR": str(out_dir), "STRICT": bool(strict), "REPO_ROOT": str(REPO),
                                  "PANELS_PATH": str(Path(panels).resolve()) if panels else "",
                                  "RENDER_START": time.time() - (time.perf_counter() - start),
                                  "REPLAY": links_replay})
    notebook.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    for index, cell in enumerate(notebook.cells):
        # nbformat gives new cells random ids, which end up in the page: number them instead, so two
        # runs of the same study give the same index.html apart from the timings it reports.
        cell["id"] = f"cell-{index}"
    kernel = kernel.ready() if kernel is not None else ReportKernel()
    try:
        kernel.execute(notebook, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(REPO)}})
    except CellExecutionError as error:
        raise ReportError(f"the report notebook failed:\n{error}") from None
    except DeadKernelError as error:
        tail = kernel.log_tail()
        raise ReportError(f"the report kernel died ({error}){': ' + tail if tail else ''}") from None
    finally:
        kernel.close()
    if notebook_path is not None:
        write_text(notebook_path, nbformat.writes(notebook))
    page = wrap_page(_export(notebook))
    problems = check_self_contained(page)
    if problems:
        raise ReportError("the page is not self-contained: " + "; ".join(problems))
    if re.search(r"\bNaN\b", re.sub(r"data:[^\"']+", "", page)):
        raise ReportError("the page contains NaN")
    path = out_dir / "index.html"
    write_text(path, page)
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m study.report.render", description=plain_text(__doc__.splitlines()[0]))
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
