"""Regenerate every result of the study into ``report/``.

``python -m study.reproduce`` runs the sections in order, prints one line per
step with its elapsed time, writes ``report/results.json`` and renders the
HTML report from it.

Flags: ``--quick`` (short horizons and small samples, for tests), ``--only
SECTION`` (repeatable; ``paper`` selects every section that reproduces the
paper, ``robustness`` the study beyond it), ``--out DIR``.
"""

from __future__ import annotations

import signal
import sys

if __name__ == "__main__":      # a signal during the imports below: exit quietly, nothing was written
    def _early_exit(signum, frame):
        # os._exit, not SystemExit: an exception inside an extension module's initialization
        # would become an ImportError traceback.  Nothing is open, written or started yet.
        import os
        os.write(2, f"interrupted ({signal.Signals(signum).name}) while starting: nothing written\n".encode())
        os._exit(128 + signum)

    signal.signal(signal.SIGINT, _early_exit)
    signal.signal(signal.SIGTERM, _early_exit)

import argparse
import dataclasses
import json
import os
import platform
import re
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from aurv_drake.design.linearization import linearize_plane, polytope_vertices
from study.jsonable import jsonable
from study.paper.plane_synthesis import synthesis_section as plane_synthesis_section
from study.progress import Ticker, plain_text
from study.sections import (
    JsonResult,
    Results,
    ScenarioSettingsResult,
    ScenariosResult,
    Section,
    SensitivityResult,
    SynthesisResult,
)
from aurv_drake.model import paper

__all__ = ["RunConfig", "SECTIONS", "run", "main", "linearization_section"]


@dataclass(frozen=True)
class RunConfig:
    """Settings of one study run."""

    out: Path = Path("report")
    quick: bool = False
    seed: int = 20230277


# ---------------------------------------------------------------- sections
def linearization_section(config: RunConfig, results: Results) -> JsonResult:
    """Nominal Jacobians and polytope vertices of both planes (issue 2, Section 5)."""
    section = {}
    for plane, printed in (("vertical", paper.VERTICAL), ("horizontal", paper.HORIZONTAL)):
        model = linearize_plane(plane, operating_point=printed["equilibrium"], speed=paper.SURGE_SPEED)
        vertices = polytope_vertices(plane, paper.UNCERTAINTY_PERCENT,
                                     operating_point=printed["equilibrium"], speed=paper.SURGE_SPEED)
        section[plane] = {
            "equilibrium": list(model.operating_point),
            "H": model.H, "G": model.G, "C": model.C,
            "vertices": [{"parameters": v.parameters, "H": v.H, "G": v.G} for v in vertices],
        }
    return JsonResult(section)


def synthesis_section(config: RunConfig, results: Results) -> SynthesisResult:
    """Robust gains of both planes from both stacks, the audit and the margins (issue 3)."""
    import warnings

    from aurv_drake.design.synthesis import UncertaintyCapWarning, default_weights

    section = {}
    for plane, printed in (("vertical", paper.VERTICAL), ("horizontal", paper.HORIZONTAL)):
        point = printed["equilibrium"]
        nominal = linearize_plane(plane, operating_point=point, speed=paper.SURGE_SPEED)
        vertices = polytope_vertices(plane, paper.UNCERTAINTY_PERCENT, operating_point=point,
                                     speed=paper.SURGE_SPEED)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UncertaintyCapWarning)
            data = plane_synthesis_section(
                plane, vertices, (nominal.H, nominal.G),
                lambda percent, plane=plane, point=point: polytope_vertices(
                    plane, percent, operating_point=point, speed=paper.SURGE_SPEED),
                printed=printed)
        # The model itself ends at 100 % (an added mass would change sign).
        data["uncertainty_search_capped"] = any(issubclass(w.category, UncertaintyCapWarning) for w in caught)
        cascade = data["paper"].get("cascade_stable_K_psi_range")
        if cascade is not None:
            lo, hi = cascade
            data["paper"]["cascade_stable_K_psi_range"] = [lo, None if not np.isfinite(hi) else hi]
            data["paper"]["cascade_K_psi_unbounded_above"] = not np.isfinite(hi)
        weights = default_weights(plane)
        for stack in ("drake", "cvxpy"):
            data[stack]["Q"] = weights.Q
            data[stack]["R"] = weights.R
            data[stack]["weights_rationale"] = weights.rationale
        section[plane] = data
    return SynthesisResult(section)


def gains_used(results: Results) -> dict:
    """The state-feedback gains the robustness study flies, ``{controller: {plane: K}}``: the ledger's tuned
    controllers of :data:`study.paper.setups.ROBUSTNESS_CONDITION` and the nominal LQR (:mod:`study.paper.setups`).

    ``results`` is not read: the gains come from the ledger (study/paper/tuning_results.json), as in Figs. 5-9.
    """
    from study.paper.setups import ROBUSTNESS_CONDITION, condition_setup

    return condition_setup(ROBUSTNESS_CONDITION).feedback_gains()


def conditions_section(config: RunConfig, results: Results) -> JsonResult:
    """The two study conditions (``paper``: ideal fins; ``realistic``: a slow servo) and their actuators."""
    from study.paper.conditions import CONDITIONS

    return JsonResult({name: condition.to_dict() for name, condition in CONDITIONS.items()})


def tuning_section(config: RunConfig, results: Results) -> JsonResult:
    """``tuning[condition][controller]``: the frozen equal-budget tuning of :mod:`study.paper.tuning`."""
    from study.paper.tuning import EVALUATIONS_PER_DIMENSION, SEEDS, load_frozen, tuning_section as frozen_section

    section = frozen_section(load_frozen(), SEEDS[0])
    section["_budget"] = {"evaluations_per_dimension": EVALUATIONS_PER_DIMENSION,
                          "rule": f"{EVALUATIONS_PER_DIMENSION} × (n + 1) closed-loop evaluations per plane for n "
                                  "tuned parameters, the same for every controller",
                          "seeds": list(SEEDS),
                          "optimizer": "the centre of the box, a scrambled Sobol sample of 2 (n + 1) points, then "
                                       "Nelder-Mead restarted from the best point on halving simplices whose "
                                       "orientation the seed draws (scipy), log-scale parameters",
                          "training": "depth steps 0 -> 5 -> 2 m; heading steps 0 -> 0.6 -> -0.3 rad; "
                                      "straight line at 0.3 rad from 14 m off; nominal plant and the four "
                                      "±10 % vertices of each plane (none of Figs. 5-9)"}
    return JsonResult(section)


def _base_setting(condition: str):
    from study.paper.conditions import CONDITIONS
    from study.paper.paper_runs import RunSetting
    from study.paper.tuning import SEEDS

    return RunSetting(condition=condition, fins=CONDITIONS[condition].fins, seed=SEEDS[0])


def _condition_runs(condition: str):
    """Every scenario and controller of one condition (a worker of :func:`scenarios_section`)."""
    from study.paper.paper_runs import run_setting
    from study.paper.tuning import load_frozen

    metrics, runs, setups = run_setting(_base_setting(condition), load_frozen(), keep_runs=True)
    # Exceptions and results cross the process boundary; specs (closures) stay behind.
    setups = {label: dataclasses.replace(setup, spec=None) for label, setup in setups.items()}
    return metrics, runs, setups


def scenarios_section(config: RunConfig, results: Results) -> ScenariosResult:
    """``scenarios[condition][scenario][controller]``: Figs. 5-9 for every controller under both conditions.

    Saves ``timeseries.npz`` (condition ``paper``) and ``timeseries_realistic.npz`` beside
    results.json; what each controller ran with goes to ``results.json`` ``controllers``.
    """
    from aurv_drake import simulation
    from study.background import map_forked
    from study.report.figures import save_timeseries, timeseries_from_runs
    from study.paper.paper_runs import study_scenarios

    scenarios = study_scenarios()
    section, controllers = {}, {}

    conditions = ("paper", "realistic")
    # One condition per core (forked workers, killed on any exception here, a signal's included).
    outcomes = map_forked(_condition_runs, conditions, 2)
    for condition, (metrics, runs, setups) in zip(conditions, outcomes):
        section[condition] = metrics
        controllers[condition] = {label: {"gains": setup.gains, "outer_gains": dict(setup.overrides),
                                          "corrected_laws": setup.corrected}
                                  for label, setup in setups.items()}
        paths = {}
        for name, scenario in scenarios.items():
            any_run = next((r for r in runs[name].values() if not isinstance(r, BaseException)), None)
            geometry = simulation.path_geometry(scenario, any_run if name == "fig8_spline" else None)
            if geometry is not None:
                paths[name] = geometry
        file = "timeseries.npz" if condition == "paper" else f"timeseries_{condition}.npz"
        save_timeseries(config.out / file, timeseries_from_runs(runs, rate_hz=2.0, paths=paths),
                        condition=condition)
    return ScenariosResult(section, controllers)


#: K_ψ values of the printed-gain window on the Fig. 9 circle [1/s].
WINDOW_HEADING_GAINS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)


def paper_gain_window_section(config: RunConfig, results: Results) -> JsonResult:
    """The printed K (both planes) on the Fig. 9 circle over K_ψ, under both conditions' actuators.

    Outer gains other than K_ψ are the scenario defaults.  Shows where the printed
    horizontal gain follows the circle at all (a narrow K_ψ window with ideal fins).
    Each completed row reports the cross-track error (final, and largest after the
    transient) and the depth error |z - z_D| (``depth_error`` series: final, and
    largest after the transient), so a K_ψ that follows the circle in the horizontal
    plane but not in depth shows.
    """
    import dataclasses

    from aurv_drake.loops.diagrams import gain_controllers
    from aurv_drake.loops.scenarios import CircleScenario
    from aurv_drake.simulation import SimulationError, paper_gains, simulate
    from study.paper.conditions import CONDITIONS, with_fins

    printed = gain_controllers(paper_gains())
    rows = []
    for condition, setup in CONDITIONS.items():
        for heading_gain in WINDOW_HEADING_GAINS:
            scenario = with_fins(dataclasses.replace(CircleScenario(), heading_gain_per_s=heading_gain), setup.fins)
            row = {"condition": condition, "heading_gain_per_s": heading_gain}
            try:
                run = simulate(scenario, printed, label="paper_gain")
            except SimulationError as error:
                row.update(failed=True, error=str(error))
            else:
                after = run.time >= scenario.transient_s
                row.update(failed=False, final_cross_track_error_m=float(abs(run["cross_track_error"][-1])),
                           max_cross_track_after_transient_m=float(np.max(np.abs(run["cross_track_error"][after]))),
                           final_depth_error_m=float(abs(run["depth_error"][-1])),
                           max_depth_error_after_transient_m=float(np.max(np.abs(run["depth_error"][after]))),
                           max_abs_rudder_rad=float(np.max(np.abs(run["rudder_angle"]))))
            rows.append(row)
    return JsonResult({"rows": rows, "note": "printed K in both planes; K_p, θ_G at the scenario defaults"})


def fig8_diagnosis_section(config: RunConfig, results: Results) -> JsonResult:
    """Why the proposed gain aborts or completes on Fig. 8 under each condition (:mod:`study.paper.fig8_diagnosis`).

    Runs its own Fig. 8 missions (the scenarios section keeps its runs in its workers; these cost a few
    seconds) and draws ``fig8_divergence.png`` beside results.json.
    """
    from study.paper.fig8_diagnosis import fig8_diagnosis_section as diagnose

    return JsonResult(diagnose(config.out, quick=config.quick))


def sensitivity_section(config: RunConfig, results: Results) -> SensitivityResult:
    """Each claim's verdict over the grid of open choices (:mod:`study.paper.sensitivity`)."""
    from study.paper.paper_runs import SUBJECTS
    from study.paper.sensitivity import grid_points, run_grid, sensitivity_section as build
    from study.paper.tuning import load_frozen

    points = grid_points(quick=config.quick)
    from study.progress import Progress

    meter: list = []
    started = time.perf_counter()

    def progress(done: int, total: int) -> None:
        if not meter:
            meter.append(Progress("sensitivity runs", total, start=started))
        meter[0].update(done)

    reuse = results.typed("scenarios", ScenariosResult).metrics if "scenarios" in results else None
    metrics = run_grid(points, load_frozen(), reuse=reuse, progress=progress)
    settings = results.typed("scenario_settings", ScenarioSettingsResult).to_dict()
    return SensitivityResult(build(points, metrics, settings, SUBJECTS))


def scenario_settings_section(config: RunConfig, results: Results) -> ScenarioSettingsResult:
    """Every field of every scenario as defined (outer gains: see ``controllers``; fins: see ``conditions``)."""
    from aurv_drake.loops.scenario_files import scenario_to_dict
    from study.paper.paper_runs import study_scenarios

    return ScenarioSettingsResult({name: scenario_to_dict(scenario) for name, scenario in study_scenarios().items()})


def claims_section(config: RunConfig, results: Results | dict) -> JsonResult:
    """Every claim under both conditions, with its sensitivity and headline verdict (issue 10)."""
    from study.paper.claims import evaluate_claims
    from study.paper.paper_runs import SUBJECTS

    if not isinstance(results, Results):     # a results.json layout (a saved file, a test fixture)
        results = Results.from_json(results)
    scenarios = results.typed("scenarios", ScenariosResult)
    sensitivity_result = results.typed("sensitivity", SensitivityResult)
    view = results.as_json()      # the claims read results.json's layout (also from a saved file)
    by_condition = {condition: {c["id"]: c for c in evaluate_claims(view, condition=condition, subjects=SUBJECTS)}
                    for condition in scenarios.conditions}
    claims = []
    for claim_id, paper_entry in by_condition["paper"].items():
        sensitivity = sensitivity_result.claim(claim_id)
        primary = sensitivity[SUBJECTS[0]]
        claims.append({
            **{key: paper_entry[key] for key in ("id", "figure", "statement", "paper", "metric")},
            "headline": primary["headline"],
            "headline_class": primary["headline_class"],
            "fraction_reproduced": primary["fraction_reproduced"],
            "reproduced_points": primary["reproduced_points"],
            "points": primary["points"],
            "untestable": paper_entry["untestable"],
            "ours": paper_entry["ours"],
            "flipping_choices": primary["flipping_choices"],
            "verdict": paper_entry["verdict"],            # condition "paper", primary subject
            "verdicts": paper_entry["verdicts"],
            "checks": paper_entry["checks"],
            "measured": paper_entry["measured"],
            "conditions": {condition: {key: entries[claim_id][key] for key in
                                       ("verdict", "verdicts", "checks", "measured", "metric")}
                           for condition, entries in by_condition.items()},
            "sensitivity": {subject: {key: value for key, value in sensitivity[subject].items() if key != "verdicts"}
                            for subject in SUBJECTS},
        })
    return JsonResult(claims)


def robustness_section(config: RunConfig, results: Results) -> JsonResult:
    """Beyond the paper: uncertainty sweep, Monte Carlo, disturbances (issue 7), flying the ledger's tuned
    controllers of :data:`study.paper.setups.ROBUSTNESS_CONDITION` (:func:`gains_used`, checked there)."""
    from study.montecarlo.robustness import robustness_section as run_robustness
    from study.paper.setups import ROBUSTNESS_CONDITION

    return JsonResult(run_robustness(gains_used(results), config.out, quick=config.quick, seed=config.seed,
                                     progress=True, condition=ROBUSTNESS_CONDITION))


def model_error_section(config: RunConfig, results: Results) -> JsonResult:
    """The corrected laws' exact zeros against a plant that differs from their model (:mod:`study.paper.model_error`)."""
    from study.paper.model_error import model_error_section as run_model_error
    from study.paper.tuning import load_frozen

    return JsonResult(run_model_error(load_frozen(), quick=config.quick))


def assumptions_section(config: RunConfig, results: Results) -> JsonResult:
    """Every unstated parameter and corrected equation, with our choice and the reason (:mod:`study.paper.assumptions`)."""
    from study.paper.assumptions import assumption_records

    return JsonResult(assumption_records())


def environment_section(config: RunConfig, results: Results) -> dict:
    """Package versions and machine (timings are added by :func:`run`).

    ``lock``: every package pinned by ``constraints.txt`` with its pin, its installed version and
    whether they match (``matches_lock``, per package and overall, with the ``mismatches``), so a
    report made on an unpinned machine says so (:func:`study.lock.status`)."""
    from importlib.metadata import PackageNotFoundError, version

    from study import lock

    packages = {}
    for name in ("drake", "numpy", "scipy", "cvxpy", "clarabel", "matplotlib", "jupytext", "nbclient"):
        try:
            packages[name] = version(name)
        except PackageNotFoundError:
            packages[name] = "not installed"
    import os
    return {
        "packages": packages,
        "lock": lock.status(),
        "python": platform.python_version(),
        "machine": {"platform": platform.platform(), "processor": platform.machine(),
                    "cpus": os.cpu_count()},
        "quick": config.quick,
        "seed": config.seed,
    }


#: The study's sections in run order (:class:`study.sections.Section`: name, group, function, needs).
SECTIONS: tuple[Section, ...] = (
    Section("linearization", "paper", linearization_section),
    Section("synthesis", "paper", synthesis_section),
    Section("conditions", "paper", conditions_section),
    Section("tuning", "paper", tuning_section),
    Section("scenario_settings", "paper", scenario_settings_section),
    Section("scenarios", "paper", scenarios_section),
    Section("paper_gain_window", "paper", paper_gain_window_section),
    Section("fig8_diagnosis", "paper", fig8_diagnosis_section),
    Section("sensitivity", "paper", sensitivity_section, ("scenario_settings", "scenarios")),
    Section("claims", "paper", claims_section, ("scenario_settings", "scenarios", "sensitivity")),
    Section("model_error", "paper", model_error_section),
    Section("assumptions", "paper", assumptions_section),
    Section("robustness", "robustness", robustness_section, ("synthesis",)),
)


#: Sections run in their own process (:mod:`study.background`) beside the sections that follow, once
#: the sections they need have run, and collected when a section needs them: the scenarios from the
#: start (they read no other section; the sensitivity grid needs them), the robustness section as
#: soon as the synthesis has run.
BACKGROUND = ("scenarios", "robustness")


def _selected(only: tuple[str, ...]) -> list[tuple[str, Callable]]:
    """The sections to run for ``only`` (all if empty), with every section they need, in order."""
    wanted = {s.name for s in SECTIONS if not only or s.name in only or s.group in only}
    needs = {s.name: set(s.needs) for s in SECTIONS}
    changed = True
    while changed:
        extra = set().union(*(needs[n] for n in wanted)) - wanted
        changed = bool(extra)
        wanted |= extra
    return [(s.name, s.run) for s in SECTIONS if s.name in wanted]


class Interrupted(BaseException):
    """SIGINT or SIGTERM reached the study (a BaseException: no section's ``except Exception`` stops it)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum
        self.name = signal.Signals(signum).name
        self.exit_code = 128 + signum


#: Signals :func:`_raise_interrupted` has seen, also those whose exception was swallowed: a signal that lands
#: in an import lock's weakref callback prints "Exception ignored in ..." and the run would go on.  Checked
#: after every section and, signals blocked, just before the output swap (:func:`_check_signalled`).
_SIGNALLED: list[int] = []


def _raise_interrupted(signum, frame):
    _SIGNALLED.append(signum)
    raise Interrupted(signum)


def _check_signalled() -> None:
    """Raise :class:`Interrupted` if a signal reached the study, even one whose exception was swallowed."""
    if _SIGNALLED:
        raise Interrupted(_SIGNALLED[0])


#: Files a run writes whatever its sections (the figures it draws are named in results.json).
_FIXED_OUTPUTS = ("results.json", "index.html", "replay_fig9.html", "timeseries.npz", "timeseries_realistic.npz")


def _legacy_output(directory: Path) -> set[str] | None:
    """An output directory written before the ownership marker (:data:`study.atomic.MARKER`): the names a run
    wrote in it (the fixed outputs and every file its results.json names), if it holds a complete study's
    results.json; else None (the directory is not ours)."""
    try:
        data = json.loads((directory / "results.json").read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    environment = data.get("environment") if isinstance(data, dict) else None
    if not (isinstance(environment, dict) and environment.get("complete") is True and "packages" in environment):
        return None
    names, stack = set(_FIXED_OUTPUTS), [data]
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)
        elif isinstance(node, str) and node and "/" not in node and len(node) < 200 and (directory / node).is_file():
            names.add(node)
    return names


def _sections_in(directory: Path) -> set[str]:
    """The study's sections in ``directory``'s results.json (none if it has none or it does not read)."""
    try:
        data = json.loads((directory / "results.json").read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return set()
    return {section.name for section in SECTIONS if isinstance(data, dict) and section.name in data}


def _user_paths(text: str, out) -> str:
    """``text`` with the hidden staging directory of ``out`` (``.<name>.staging-<pid>``) named as ``out``."""
    try:
        real = Path(os.path.realpath(Path(str(out)).expanduser()))
    except (OSError, ValueError):
        return text
    pattern = re.escape(str(real.parent / f".{real.name}.staging-")) + r"\d+(?:-old)?"
    return re.sub(pattern, lambda match: str(out).rstrip("/") or str(out), text)


def _interrupt_in(error: BaseException | None) -> "Interrupted | None":
    """The :class:`Interrupted` in ``error``'s chain of causes and contexts, if any."""
    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, Interrupted):
            return error
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return None


def run(config: RunConfig, only: tuple[str, ...] = (), render: bool = True, replace: bool = False) -> dict:
    """Run the selected sections, write ``results.json`` and render the report.

    Every output is written into a fresh sibling directory of ``config.out``, which is
    swapped in only once all of them are written (:class:`study.atomic.StagedDirectory`):
    a failed or interrupted run leaves the previous ``config.out`` complete and unchanged.
    ``results["environment"]["complete"]`` is true in every results.json that is swapped in.
    A partial run (``only``) renders a non-strict report that lists what is missing.

    ``config.out`` must be new, empty or an output of this study (it holds the marker
    :data:`study.atomic.MARKER`, written with the outputs: the run's identity and the files it
    wrote; or a complete results.json of a version before the marker); only the files a previous
    run wrote are replaced, anything else in it is carried over.  A run that would drop sections
    of the output it replaces (``--only`` into a fuller output) is refused unless ``replace``.

    Raises
    ------
    ValueError
        An unknown section; :class:`study.atomic.OutputError` (a ValueError) for an unusable
        ``config.out``, one that is not ours, or one a partial run would shrink without
        ``replace``; :class:`study.report.render.ReportError` (a ValueError) for the report.
    Interrupted
        SIGINT or SIGTERM (also one whose exception was swallowed): the previous output is kept.
    """
    import shutil
    import tempfile

    from study.atomic import StagedDirectory, write_text
    from study.background import BackgroundSection

    known = {section.name for section in SECTIONS} | {"paper", "robustness"}
    unknown = sorted(set(only) - known)
    if unknown:
        raise ValueError(f"unknown section(s) {unknown}; choose from {sorted(known)}")
    selected = _selected(only)
    running: list = []      # study.background.BackgroundSection
    panels = None           # the report's figure panels, drawn ahead (study.report.figures.draw_panels)
    kernel = None           # the report's kernel, started ahead (study.report.kernel.ReportKernel)
    staged = StagedDirectory(config.out, tool="study.reproduce", legacy=_legacy_output)
    target = config.out
    existed = staged.target.exists()
    try:
        dropped = sorted(_sections_in(staged.target) - {name for name, _ in selected}) if staged.owned else []
        if dropped and not replace:
            from study.atomic import OutputError

            raise OutputError(f"--out {target}: holds {len(dropped)} section(s) this run does not make "
                              f"({', '.join(dropped[:3])}{', ...' if len(dropped) > 3 else ''}), which it would "
                              "replace by a partial output: pass --replace to do so, or choose another --out")
        config = dataclasses.replace(config, out=staged.path)
        start = time.perf_counter()
        results = Results()
        timings = {}

        def done(name: str) -> None:
            print(f"[{time.perf_counter() - start:7.2f} s] {name:14s} done in {timings[name]:.2f} s", flush=True)
            _check_signalled()

        needs = {section.name: section.needs for section in SECTIONS}
        foreground = [(name, function) for name, function in selected if name not in BACKGROUND]
        waiting = [(name, function) for name, function in selected if name in BACKGROUND]

        def run_here(name: str, function: Callable) -> None:
            t0 = time.perf_counter()
            with Ticker(name, start):
                results.add(name, function(config, results))
            timings[name] = time.perf_counter() - t0
            done(name)

        def collect(section) -> None:
            with Ticker(section.name, start):
                value, timings[section.name] = section.result()
            results.add(section.name, value)
            running.remove(section)
            done(section.name)

        for name, function in foreground:
            for item in [item for item in waiting if all(need in results for need in needs[item[0]])]:
                waiting.remove(item)        # its needs have run and other sections follow: beside them
                running.append(BackgroundSection(item[0], item[1], config, results))
            for section in [section for section in running if section.name in needs[name]]:
                collect(section)
            for item in [item for item in waiting if item[0] in needs[name]]:
                waiting.remove(item)        # needed before it could start beside the others
                run_here(*item)
            run_here(name, function)
        for item in waiting:
            run_here(*item)
        if running and render:      # while they run: start the report's kernel, draw its figure panels
            from study.report.figures import draw_panels
            from study.report.render import warm_up as render_warm_up
            from study.report.kernel import ReportKernel

            kernel = ReportKernel(warm=True)
            panels = Path(tempfile.mkdtemp(prefix="aurv-panels-")) / "panels.json"
            draw_panels(config.out / "timeseries.npz", panels)
            render_warm_up()
        for section in list(running):
            collect(section)
        ordered = Results()         # results.json and the timings in the sections' order
        for name, _ in selected:
            ordered.add(name, results[name])
        results, timings = ordered, {name: timings[name] for name, _ in selected}
        environment = environment_section(config, results)
        environment["section_seconds"] = timings
        environment["run_seconds"] = time.perf_counter() - start
        environment["complete"] = True     # the last field: every selected section ran
        data = results.as_json()
        data["environment"] = environment
        path = config.out / "results.json"
        write_text(path, json.dumps(jsonable(data), indent=1) + "\n")
        print(f"[{time.perf_counter() - start:7.2f} s] wrote {target / 'results.json'}", flush=True)
        if render:
            from study.report.render import render_report

            t0 = time.perf_counter()
            render_report(path, config.out, strict=not only, panels=panels, kernel=kernel)
            kernel = None
            print(f"[{time.perf_counter() - start:7.2f} s] report         done in {time.perf_counter() - t0:.2f} s"
                  f" -> {target / 'index.html'}", flush=True)
        import uuid

        identity = {"run": uuid.uuid4().hex, "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                    "sections": [name for name, _ in selected], "only": list(only), "quick": config.quick,
                    "seed": config.seed, "rendered": bool(render)}
        staged.commit(identity, check=_check_signalled)
    except BaseException as error:
        for section in running:
            section.stop()
        if not staged.committed:
            staged.discard()
        # A signal that lands inside an import surfaces as ImportError("initialization failed")
        # chained to our Interrupted: it is still the interruption.
        interrupt = _interrupt_in(error)
        if interrupt is not None and interrupt is not error:
            interrupt.committed, interrupt.existed = staged.committed, existed
            raise interrupt from None
        if isinstance(error, Interrupted):
            error.committed = staged.committed
            error.existed = existed
        elif isinstance(error, OSError) and error.filename and str(error.filename).startswith(str(staged.path)):
            # Name the file as the user knows it, not its staging copy.
            name = str(target) + str(error.filename)[len(str(staged.path)):]
            raise OSError(error.errno, error.strerror or str(error), name) from error
        raise
    finally:
        if kernel is not None:
            kernel.close()
        if panels is not None:
            shutil.rmtree(panels.parent, ignore_errors=True)
    return results


_EPILOG = """\
sections (in run order; --only runs a section with every section it needs):
  linearization      nominal Jacobians H, G, C and the ±10 % polytope vertices of both planes (Tables 2-3)
  synthesis          robust gains from the LMIs (Drake and cvxpy), the audit of the printed gains, margins
  conditions         the two study conditions: 'paper' (ideal fins) and 'realistic' (slow fin servo)
  tuning             the frozen equal-budget tuning of every controller (study/paper/tuning_results.json)
  scenario_settings  every field of every scenario (Figs. 5-9)
  scenarios          Figs. 5-9 for every controller under both conditions (writes timeseries*.npz)
  paper_gain_window  the printed gain on the Fig. 9 circle over K_psi
  fig8_diagnosis     why the proposed gain aborts or completes on Fig. 8 under each condition
                     (writes fig8_divergence.png)
  sensitivity        each claim's verdict over the grid of open choices
                     (needs scenario_settings, scenarios)
  claims             the claims ledger with verdicts (needs scenario_settings, scenarios, sensitivity)
  model_error        the corrected laws on a plant off their nominal model (Fig. 9 circle)
  assumptions        every unstated parameter and corrected equation, our choice and why
  robustness         beyond the paper: uncertainty sweep, Monte Carlo, disturbances (needs synthesis;
                     the longest step, minutes in a full run)

group:
  paper              every section above except robustness: the reproduction of the paper

--out defaults to report/, the committed report: a run replaces it (only once the run has
completed; an interrupted or failed run leaves it unchanged). To try the study without
touching report/, write elsewhere, e.g.:
  python -m study.reproduce --quick --out /tmp/try
--out must be new, empty or an output of this study (it holds the marker .aurv-drake-output,
written with the outputs); any other non-empty directory is refused. Files in it that no run
wrote are kept. A partial run (--only) into an output with other sections is refused unless
--replace is given (it would replace the whole output by a partial one).

Exit codes: 0 done; 2 a bad argument, an unusable --out, an OS error or an incomplete report;
130 / 143 interrupted by SIGINT / SIGTERM (the previous output directory is kept).
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m study.reproduce", description=plain_text(__doc__.splitlines()[0]),
                                     epilog=plain_text(_EPILOG), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="short horizons and small samples (minutes -> seconds)")
    parser.add_argument("--only", action="append", default=[], metavar="SECTION",
                        help="run only this section or group, with what it needs (repeatable); see below")
    parser.add_argument("--out", default="report", metavar="DIR",
                        help="output directory (default: report/, the committed report; try --out /tmp/try)")
    parser.add_argument("--no-render", action="store_true", help="write results.json and the time series only")
    parser.add_argument("--replace", action="store_true",
                        help="let a partial run (--only) replace an output that holds sections it does not make")
    args = parser.parse_args(argv)
    _SIGNALLED.clear()
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            handlers[signum] = signal.signal(signum, _raise_interrupted)
    out = Path(args.out) if args.out.strip() else args.out
    try:
        run(RunConfig(out=out, quick=args.quick), tuple(args.only), render=not args.no_render, replace=args.replace)
    except Interrupted as interrupt:
        _restore(handlers)
        if getattr(interrupt, "committed", False):
            print(f"interrupted ({interrupt.name}) after the run completed: {out} holds the new output",
                  file=sys.stderr, flush=True)
        else:
            kept = "kept as it was" if getattr(interrupt, "existed", True) else "not created"
            print(f"interrupted ({interrupt.name}): {out} {kept} (the partial run was discarded)",
                  file=sys.stderr, flush=True)
        return interrupt.exit_code
    except ValueError as error:
        print(_user_paths(f"error: {_one_line(error)}", out), file=sys.stderr)
        return 2
    except OSError as error:
        where = error.filename or out
        print(_user_paths(f"error: {where}: {error.strerror or error}; {out} kept as it was", out), file=sys.stderr)
        return 2
    except RuntimeError as error:
        # A forked helper (study.background.map_forked: figures drawn on both cores) that failed on an OS
        # error (a full disk) sends its traceback: its last line is the error, said as for any OS error.
        import builtins

        from study.background import BackgroundSectionError

        last = ([line.strip() for line in str(error).splitlines() if line.strip()] or [""])[-1]
        match = re.fullmatch(r"(\w+): \[Errno (\d+)\] ([^:]+)(?:: '(.*)')?", last)
        kind = getattr(builtins, match.group(1), None) if match else None
        if not (isinstance(error, BackgroundSectionError) and isinstance(kind, type) and issubclass(kind, OSError)):
            raise
        where = match.group(4) or out
        print(_user_paths(f"error: {where}: {match.group(3)}; {out} kept as it was", out), file=sys.stderr)
        return 2
    finally:
        _restore(handlers)
    return 0


def _restore(handlers: dict) -> None:
    for signum, handler in handlers.items():
        signal.signal(signum, handler)
    handlers.clear()


def _one_line(error: BaseException) -> str:
    """The error's message on one line (a multi-line report error keeps its first lines, joined)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    if len(lines) > 4:
        lines = lines[:4] + [f"... ({len(lines) - 4} more)"]
    return "; ".join(lines)


if __name__ == "__main__":
    exit_code = main()
    # The interpreter's final collections would go through every object of the run (pydrake Diagrams,
    # compiled kernels, results): 0.7-0.8 s of its exit, 0.13-0.15 s frozen (gc.freeze: they are left
    # to the OS; every file is closed and every child process has ended by now).
    import gc

    gc.freeze()
    sys.exit(exit_code)
