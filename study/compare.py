"""Your controller beside the paper's, on the paper's scenarios: ``python -m study.compare``.

::

    python -m study.compare --controller path/to/own.py:make [--controller pkg.mod:make ...] [--tune] --out DIR

Each ``--controller`` is an external spec of :mod:`aurv_drake.loops.registry` (the callable is the
factory ``plane -> System``).  It flies Figs. 5-9 (and our variant of Fig. 9 that the claims read)
beside the study's controllers (proposed, corrected laws, printed gain, ANFSMC) under both conditions
of :mod:`study.paper.conditions`, with the same tuned set-ups as the report
(:func:`study.paper.paper_runs.run_setting`) and the same metrics.  Without ``--tune`` it flies its
factory's defaults and the proposed controller's tuned outer gains; with ``--tune`` the equal-effort
search of :mod:`study.paper.tuning` (the same budget per parameter and the same objective as the
built-ins) tunes its declared ``tunables`` and the outer gains per plane and condition.

The paper's claims are then checked with each controller in the proposed controller's place (the
subject of :mod:`study.paper.claims`).  ``DIR`` gets

* ``comparison.json``: ``[condition][scenario][controller]`` -> the scenario metrics, as in
  ``results.json``;
* ``claims.json``: the set-ups flown, the tuning records and the claims' verdicts per condition and
  subject;
* ``index.html``: one self-contained page with the verdict table and a figure per scenario.

``--quick`` shortens every mission but the step scenarios (Figs. 5, 7) to its transient plus 60 s, for a
first look (the numbers are then not those of the report).  ``DIR`` follows the study's output rules
(:mod:`study.atomic`): new, empty or written by this command; a failed or interrupted run leaves it as it was.
"""

from __future__ import annotations

import argparse
import dataclasses
import html
import io
import json
import sys
import time
from pathlib import Path
from typing import Callable, Mapping, Sequence

__all__ = ["QUICK_AFTER_TRANSIENT_S", "compare", "parser", "main"]

#: ``--quick``: every mission lasts its transient plus this long [s].
QUICK_AFTER_TRANSIENT_S = 60.0
#: The study's controllers flown beside yours (report order).
BUILTINS = ("proposed", "proposed_corrected", "paper_gain", "anfsmc")
#: The tracking error each scenario's figure shows first (the first series the scenario has).
_ERRORS = ("depth_error", "heading_error", "cross_track_error")


class UsageError(ValueError):
    """A bad command line (one line, exit status 2)."""


def _scenarios(quick: bool) -> dict[str, object]:
    from study.paper.paper_runs import study_scenarios

    scenarios = study_scenarios()
    if quick:       # step scenarios keep their schedules (their settling metrics read every step)
        scenarios = {name: s if hasattr(s, "depth_steps") or hasattr(s, "heading_steps") else dataclasses.replace(
            s, duration_s=min(s.duration_s, s.transient_s + QUICK_AFTER_TRANSIENT_S)) for name, s in scenarios.items()}
    return scenarios


def _tuned_setup(spec: str, condition: str, seed: int, log: Callable[[str], None]):
    """The external controller tuned by the study's search in each plane under ``condition``:
    ``(ControllerSetup, {plane: tuning record})``."""
    from aurv_drake.loops import registry
    from study.paper.conditions import CONDITIONS
    from study.paper.paper_runs import ControllerSetup
    from study.paper.tuning import search

    entry = registry.controller(spec)
    records, overrides, values = {}, {}, {}
    for plane in ("vertical", "horizontal"):
        record = search(spec, plane, CONDITIONS[condition].fins, seed)
        records[plane] = record
        own = {t.name for t in entry.tunables_of(plane)}
        plane_values = {k: float(v) for k, v in record["parameters"].items() if k in own}
        overrides.update({k: float(v) for k, v in record["parameters"].items() if k not in own})
        values[plane] = plane_values
        log(f"tuned {entry.name} ({condition}, {plane}): J = {record['objective']:.4g} after "
            f"{record['evaluations']} evaluations, {plane_values or 'outer gains only'}")
    spec_values = {plane: own for plane, own in values.items() if own}
    factory = entry.factory(values=spec_values) if spec_values else entry.factory()
    return ControllerSetup(entry.name, factory, overrides, False, None, external=entry.spec, values=values), records


def _check_interface(entry) -> None:
    """Build the controller for both planes once and check its ports, before any run (one line if wrong)."""
    from aurv_drake.loops.diagrams import controller_systems
    from aurv_drake.loops.scenarios import CircleScenario

    try:
        controller_systems(CircleScenario(), entry.factory())
    except (ValueError, TypeError, KeyError) as error:
        raise UsageError(f"--controller {entry.name}: {error}") from None


def _verdict_subjects(names: Sequence[str]) -> tuple[str, ...]:
    from study.paper.paper_runs import SUBJECTS

    return tuple(names) + tuple(SUBJECTS)


def compare(specs: Sequence[str], out, *, tune: bool = False, quick: bool = False,
            conditions: Sequence[str] = ("paper", "realistic"), seed: int | None = None,
            log: Callable[[str], None] | None = None) -> dict:
    """Run the comparison (module docstring) and write ``out``; returns the content of ``claims.json``
    with ``"comparison"`` (the content of ``comparison.json``) added.

    Raises
    ------
    aurv_drake.loops.registry.ControllerSpecError
        A spec that does not resolve (before any run).
    study.atomic.OutputError
        ``out`` is not new, empty or ours.
    """
    from aurv_drake.loops import registry
    from aurv_drake.loops.scenario_files import scenario_to_dict
    from study.atomic import StagedDirectory, write_text
    from study.jsonable import jsonable
    from study.paper.claims import CLAIMS, evaluate_claims_on
    from study.paper.conditions import CONDITIONS
    from study.paper.paper_runs import RunSetting, run_setting
    from study.paper.setups import setup_record
    from study.paper.tuning import SEEDS, load_frozen
    from study.progress import Progress

    log = log or (lambda text: print(text, file=sys.stderr))
    entries = [registry.controller(spec) for spec in specs]
    if not entries:
        raise UsageError("give at least one --controller")
    names = [entry.name for entry in entries]
    clash = sorted({n for n in names if names.count(n) > 1} | (set(names) & set(BUILTINS)))
    if clash:
        raise UsageError(f"--controller: two controllers named {clash[0]!r}; rename one of the callables")
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown:
        raise UsageError(f"condition {unknown[0]!r}: allowed {', '.join(CONDITIONS)}")
    seed = SEEDS[0] if seed is None else int(seed)
    for entry in entries:
        _check_interface(entry)
    staged = StagedDirectory(out, tool="study.compare")
    try:
        start = time.perf_counter()
        scenarios, frozen = _scenarios(quick), load_frozen()
        comparison, verdicts, setups_flown, tuning = {}, {}, {}, {}
        runs_kept = {}
        meter = Progress("compare runs", len(conditions) * len(scenarios), stream=sys.stderr, indent="")
        done = 0
        for condition in conditions:
            extra = {}
            if tune:
                for entry in entries:
                    extra[entry.name], tuning.setdefault(condition, {})[entry.name] = \
                        _tuned_setup(entry.spec, condition, seed, log)
            setting = RunSetting(condition=condition, fins=CONDITIONS[condition].fins, seed=seed)
            controllers = BUILTINS + tuple(entry.spec for entry in entries if entry.name not in extra)
            comparison[condition], runs_kept[condition] = {}, {}
            for name, scenario in scenarios.items():
                metrics, runs, setups = run_setting(setting, frozen, {name: scenario}, controllers, keep_runs=True,
                                                    extra_setups=extra)
                comparison[condition][name] = metrics[name]
                runs_kept[condition][name] = runs[name]
                done += 1
                meter.update(done)
            setups_flown[condition] = {label: setup_record(setup) for label, setup in setups.items()}
            settings = {name: scenario_to_dict(s) for name, s in scenarios.items()}
            verdicts[condition] = evaluate_claims_on(comparison[condition], settings, CLAIMS,
                                                     _verdict_subjects(names))
        claims = {"controllers": {entry.name: {"spec": entry.spec, "label": entry.label,
                                               "tunables": [dataclasses.asdict(t) for t in entry.tunables]}
                                  for entry in entries},
                  "tuned": bool(tune), "quick": bool(quick), "seed": seed, "setups": setups_flown,
                  "tuning": tuning, "subjects": list(_verdict_subjects(names)),
                  "claims": {c: [{k: row[k] for k in ("id", "figure", "statement", "verdict", "verdicts")}
                                 for row in rows] for c, rows in verdicts.items()},
                  "elapsed_s": time.perf_counter() - start}
        comparison = jsonable(comparison, non_finite="none", where="comparison.json")
        claims = jsonable(claims, non_finite="none", where="claims.json")
        write_text(staged.path / "comparison.json", json.dumps(comparison, indent=1, allow_nan=False))
        write_text(staged.path / "claims.json", json.dumps(claims, indent=1, allow_nan=False))
        write_text(staged.path / "index.html", _page(claims, comparison, runs_kept, names, scenarios))
        staged.commit({"controllers": [entry.spec for entry in entries], "tune": bool(tune), "quick": bool(quick)})
    except BaseException:
        staged.discard()
        raise
    log(f"wrote {out}/index.html, comparison.json and claims.json in {time.perf_counter() - start:.0f} s")
    return dict(claims, comparison=comparison)


# ---------------------------------------------------------------- the page
_COLOURS = {"reproduced": "#1a7f37", "not distinguished": "#6e7781", "mixed": "#9a6700",
            "not reproduced": "#cf222e"}


def _verdict_cell(verdict: str) -> str:
    colour = _COLOURS.get(verdict, "#57606a")
    return f'<td style="color:{colour};font-weight:600">{html.escape(verdict)}</td>'


def _short_statement(statement: str, words: int = 22) -> str:
    """The claim's first clause (at most ``words`` words) as HTML, the whole statement behind a disclosure."""
    head = statement.split(" (")[0].split(": ")[0]
    cut = head.split()
    short = " ".join(cut[:words]) + (" ..." if len(cut) > words else "")
    if short == statement:
        return html.escape(statement)
    return f"{html.escape(short)}<details><summary>whole claim</summary>{html.escape(statement)}</details>"


def _figure(scenario_name: str, runs: Mapping[str, Mapping[str, object]], order: Sequence[str]) -> str:
    """SVG: the scenario's tracking error (top) and fin angle (bottom) of every controller, per condition."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conditions = list(runs)
    fig, axes = plt.subplots(2, len(conditions), figsize=(5.2 * len(conditions), 4.6), sharex=True, squeeze=False)
    for column, condition in enumerate(conditions):
        completed = {c: r for c, r in runs[condition].items() if hasattr(r, "series")}
        if not completed:
            continue
        sample = next(iter(completed.values()))
        error = next((e for e in _ERRORS if e in sample.series), None)
        fin = "stern_angle" if "stern_angle" in sample.series else "rudder_angle"
        for controller in order:
            run = completed.get(controller)
            if run is None:
                continue
            step = max(1, run.time.size // 800)
            width = 1.6 if controller not in BUILTINS else 1.0
            if error is not None:
                axes[0, column].plot(run.time[::step], run[error][::step], lw=width, label=controller)
            axes[1, column].plot(run.time[::step], run[fin][::step], lw=width, label=controller)
        axes[0, column].set_title(f"{condition} condition", fontsize=10)
        axes[0, column].set_ylabel(f"{error} [{'rad' if error == 'heading_error' else 'm'}]")
        axes[1, column].set_ylabel(f"{fin} [rad]")
        axes[1, column].set_xlabel("t [s]")
        failed = sorted(set(runs[condition]) - set(completed))
        if failed:
            axes[0, column].text(0.01, 0.02, "failed: " + ", ".join(failed), transform=axes[0, column].transAxes,
                                 fontsize=8, color="#cf222e")
    axes[0, 0].legend(fontsize=8, frameon=False)
    fig.suptitle(scenario_name, fontsize=11)
    fig.tight_layout()
    buffer = io.StringIO()
    fig.savefig(buffer, format="svg")
    plt.close(fig)
    text = buffer.getvalue()
    return text[text.index("<svg"):]


def _page(claims: Mapping, comparison: Mapping, runs: Mapping, names: Sequence[str], scenarios: Mapping) -> str:
    from study.paper.paper_runs import SCENARIO_CONTROLLERS

    subjects = claims["subjects"]
    conditions = list(claims["claims"])
    head = "".join(f'<th colspan="{len(subjects)}">{html.escape(c)}</th>' for c in conditions)
    sub = "".join(f"<th>{html.escape(s)}</th>" for _ in conditions for s in subjects)
    rows = []
    by_id = {c: {row["id"]: row for row in claims["claims"][c]} for c in conditions}
    for row in claims["claims"][conditions[0]]:
        cells = "".join(_verdict_cell(by_id[c][row["id"]]["verdicts"][s]) for c in conditions for s in subjects)
        rows.append(f'<tr id="{html.escape(row["id"])}"><td>{html.escape(row["figure"])}</td>'
                    f'<td class="claim">{_short_statement(row["statement"])}</td>{cells}</tr>')
    setups = []
    for condition, records in claims["setups"].items():
        for label, record in records.items():
            outer = ", ".join(f"{k} = {v:.4g}" for k, v in record["outer_gains"].items())
            what = record.get("spec") or ("ledger" if record.get("ledger") else record.get("reason", ""))
            values = record.get("values") or {}
            setups.append(f"<tr><td>{html.escape(condition)}</td><td>{html.escape(label)}</td>"
                          f"<td>{html.escape(str(what))}</td><td>{html.escape(outer)}</td>"
                          f"<td>{html.escape(json.dumps(values))}</td></tr>")
    order = list(names) + list(SCENARIO_CONTROLLERS)
    metric_rows = []
    for condition in conditions:
        for scenario, by_controller in comparison[condition].items():
            for controller in order:
                metrics = by_controller.get(controller, {})
                if metrics.get("failed"):
                    text = "failed: " + str(metrics.get("error", ""))[:160]
                else:
                    keys = [k for k in ("iae_after_transient", "rms_after_transient", "control_energy",
                                        "settling_time_s") if k in metrics]
                    text = ", ".join(f"{k} = {metrics[k]:.4g}" for k in keys if isinstance(metrics[k], (int, float)))
                metric_rows.append(f"<tr><td>{html.escape(condition)}</td><td>{html.escape(scenario)}</td>"
                                   f"<td>{html.escape(controller)}</td><td>{html.escape(text)}</td></tr>")
    figures = "".join(f"<figure>{_figure(name, {c: runs[c][name] for c in conditions}, order)}"
                      f"<figcaption>{html.escape(name)}: tracking error and fin angle of every controller "
                      f"(every run as in comparison.json).</figcaption></figure>" for name in scenarios)
    quick = ("<p><b>Quick run</b>: missions shortened to their transient plus "
             f"{QUICK_AFTER_TRANSIENT_S:g} s; not the report's numbers.</p>") if claims["quick"] else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">
<title>aurv-drake: {html.escape(', '.join(names))} beside the paper's controllers</title>
<style>body{{font-family:system-ui,sans-serif;max-width:1360px;margin:1em auto;padding:0 1em;line-height:1.4}}
table{{border-collapse:collapse;font-size:13px;display:block;overflow-x:auto}}td,th{{border:1px solid #d0d7de;
padding:3px 6px;vertical-align:top}}td.claim{{min-width:18em}}summary{{color:#57606a;font-size:12px}}
figure{{margin:1.5em 0}}figure>svg{{max-width:100%;height:auto}}</style>
</head><body>
<h1>{html.escape(', '.join(names))} beside the paper's controllers</h1>
{quick}<p>Every controller flew the paper's scenarios (Figs. 5-9 and our Fig. 9 variant) under both conditions
with the study's tuned set-ups; yours {'were tuned with the same budget and objective as the built-ins'
if claims['tuned'] else "flew its factory's defaults and the proposed controller's tuned outer gains"}.
The claims of the paper are checked with each subject in the proposed controller's place (the rules of
study.paper.claims: ties within the claims' absolute tolerances).</p>
<h2>1. Verdicts of the paper's claims</h2>
<table><tr><th rowspan="2">figure</th><th rowspan="2">claim</th>{head}</tr><tr>{sub}</tr>{''.join(rows)}</table>
<h2>2. Set-ups flown</h2>
<table><tr><th>condition</th><th>controller</th><th>source</th><th>outer gains</th><th>tuned values</th></tr>
{''.join(setups)}</table>
<h2>3. Figures</h2>{figures}
<h2>4. Metrics</h2>
<table><tr><th>condition</th><th>scenario</th><th>controller</th><th>metrics (all in comparison.json)</th></tr>
{''.join(metric_rows)}</table>
</body></html>
"""


# ---------------------------------------------------------------- command line
def _spec(text: str) -> str:
    from aurv_drake.loops import registry

    try:
        entry = registry.controller(text)
    except registry.ControllerSpecError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    if not entry.external:
        raise argparse.ArgumentTypeError(f"{text!r} is a built-in, flown anyway; give your own controller as "
                                         "path/to/file.py:factory or module:factory")
    return entry.spec


def parser() -> argparse.ArgumentParser:
    from study.progress import plain_text

    p = argparse.ArgumentParser(
        prog="python -m study.compare",
        description=plain_text("Your controller beside the paper's: it flies Figs. 5-9 (and our Fig. 9 variant) "
                               "beside proposed, proposed_corrected, paper_gain and anfsmc under both study "
                               "conditions, with the report's set-ups and metrics, and the paper's claims are "
                               "checked with it in the proposed controller's place."),
        epilog=plain_text("Writes OUT/comparison.json ([condition][scenario][controller] -> metrics, as in "
                          "results.json), OUT/claims.json (set-ups, tuning, verdicts) and OUT/index.html. "
                          "A controller is a factory make(plane) -> Drake system with inputs plane_state, "
                          "reference and output fin_command; see examples/own_controller.py."))
    p.add_argument("--controller", action="append", type=_spec, required=True, metavar="SPEC",
                   help="your controller, path/to/file.py:factory or module:factory (repeat for more)")
    p.add_argument("--tune", action="store_true",
                   help="tune its declared tunables and the outer gains with the built-ins' budget and objective")
    p.add_argument("--quick", action="store_true",
                   help=f"shorten the missions but the step scenarios to their transient + {QUICK_AFTER_TRANSIENT_S:g} s "
                        "(a first look)")
    p.add_argument("--out", required=True, help="output directory (new, empty or written by this command)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from study.atomic import OutputError

    args = parser().parse_args(argv)
    try:
        compare(args.controller, Path(args.out), tune=args.tune, quick=args.quick)
    except (UsageError, OutputError) as error:
        print(f"python -m study.compare: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
