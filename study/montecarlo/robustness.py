"""Robustness beyond the paper (issue 7): uncertainty sweep, Monte Carlo, disturbances.

The paper designs for ±10 % on two added-mass coefficients per plane and
shows one nominal run per figure.  This module asks how far that goes.

Every run flies one set-up (:mod:`study.paper.setups`): the ledger's tuned
controllers of one condition, :data:`study.paper.setups.ROBUSTNESS_CONDITION`
(``"realistic"``: its fins are the missions' default fins), exactly as
Figs. 5-9 fly them under that condition -- tuned state-feedback gains, outer
gains K_p, θ_G, K_ψ, ANFSMC's channel gains, the corrected laws with their
tuned r_max.  The nominal LQR, not in the ledger, is designed with the
proposed controller's tuned Q and R and flown with its tuned outer gains.

1. **Uncertainty sweep** (:func:`sweep_section`).  For p = 0 ... the LMI
   margin (about 100 %, where an added mass would change sign) and each
   plane: whether the optimal robust LMI of
   :func:`aurv_drake.design.synthesis.design_robust_gain` is feasible, its cost
   bound, the worst-vertex closed-loop max real part, and the nonlinear
   closed-loop performance at the four vertex parameter sets (depth-step
   IAE, vertical; yaw-step IAE, horizontal) for the gain designed at p (with
   the proposed controller's tuned weights) and for the ledger's gain designed
   at 10 %, both with the proposed controller's tuned outer gains.
2. **Monte Carlo** (:func:`monte_carlo_section`).  N seeded draws of *all*
   hydrodynamic coefficients, each uniform in ±p % independently, on the 3D
   circle (Fig. 9) and depth-step (Fig. 5) missions, for five controllers:
   ``proposed`` (our robust gain), ``proposed_corrected`` (with the corrected
   laws), ``paper_gain`` (the printed gains), ``lqr`` (Drake's
   ``LinearQuadraticRegulator`` on the nominal linearization, same Q, R as
   the robust design) and ``anfsmc``.  All
   controllers and both uncertainty levels see the same unit draws (paired
   comparison).  Statistics are over the draws that completed the mission;
   the success fraction is over all draws, against :data:`study.montecarlo.missions.SUCCESS_BOUNDS`.
3. **Disturbances as systems** (:mod:`study.montecarlo.disturbances`, re-exported here): current,
   sensor noise and a slower fin servo, blocks of the Diagram, on the nominal 3D mission (Drake).

The Monte Carlo and the sweep run on :mod:`aurv_drake.fast.monte_carlo` (fixed-step numpy
batches of the loop compiled from the same Diagram) through the Dask engine of
:mod:`study.montecarlo.engine` (a local cluster sized to the machine; 95 % intervals of
every fraction and quantile, :mod:`study.montecarlo.summary`); the disturbance cases on
Drake's ``Simulator`` (the loop composed into one ``SymbolicVectorSystem``).
Both are tested against each other.

``python -m study.montecarlo.robustness --out DIR [--quick] [--seed S] [--n N] [--condition C]``
writes the figures and prints the JSON section.
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from aurv_drake.design.linearization import UNCERTAIN_COEFFICIENTS, VERTEX_ORDER, linearize_plane, polytope_vertices
from aurv_drake.fast.monte_carlo import BatchJob, unit_draws
from aurv_drake.loops import registry
from aurv_drake.model.parameters import HYDRODYNAMIC_COEFFICIENTS
from aurv_drake.design.synthesis import (InfeasibleDesignError, UncertaintyCapWarning, default_weights,
                                         design_robust_gain, max_feasible_uncertainty)
from study.jsonable import jsonable
from study.montecarlo.disturbances import (  # noqa: F401 (item 3, re-exported)
    DISTURBANCE_CASES, DisturbanceCase, disturbance_runs, disturbance_section, disturbed_circle_loop, simulate_loop,
)
from study.montecarlo.engine import DrawnJob, ExplicitJob, run_jobs
from study.montecarlo.figures import disturbance_figure, monte_carlo_figures, sweep_figure
from study.montecarlo.missions import (  # noqa: F401 (re-exported)
    DEFAULT_SEED, SUCCESS_BOUNDS, SuccessBounds, finite_or_none, metric_spec, mission_scenarios, mission_success,
    sweep_scenarios,
)
from study.montecarlo.names import CONTROLLERS, METRIC_TEXT, MISSIONS, REPORTED_METRICS  # noqa: F401 (re-exported)
from study.montecarlo.summary import metric_entry, proportion_entry
from study.paper.conditions import CONDITIONS
from study.paper.setups import LQR_REASON, ROBUSTNESS_CONDITION, as_condition_setup, batch_controller
from study.progress import plain_text

__all__ = ["DEFAULT_SEED", "CONTROLLERS", "PERCENTS", "SuccessBounds", "SUCCESS_BOUNDS", "DisturbanceCase",
           "DISTURBANCE_CASES", "disturbed_circle_loop", "simulate_loop", "disturbance_runs", "mission_scenarios",
           "metric_spec", "default_gains", "sweep_scenarios", "monte_carlo_jobs", "monte_carlo_draws",
           "monte_carlo_section", "sweep_section", "disturbance_section", "robustness_section", "main"]

#: Uncertainty levels of the Monte Carlo [%].
PERCENTS = (10.0, 20.0)
#: Chunks per job (the numbers depend neither on it nor on the number of cores).
CHUNKS = 2
#: Draws per task of the engine: chunks of one compiled loop share a numpy batch up to this size.
PACK = 3000


# ---------------------------------------------------------------- gains
def default_gains() -> dict[str, dict[str, np.ndarray]]:
    """``{"proposed", "paper_gain"}`` with the library's defaults: the Drake design at 10 % with the default
    weights, and the printed gains.

    Not what the study flies (its runs fly the ledger's tuned controllers, :mod:`study.paper.setups`); kept
    for the benchmarks and tests of the batch integrator, which need a fixed gain independent of the tuning.
    """
    from aurv_drake.model import paper

    proposed = {}
    for plane, printed in (("vertical", paper.VERTICAL), ("horizontal", paper.HORIZONTAL)):
        point = printed["equilibrium"]
        nominal = linearize_plane(plane, operating_point=point, speed=paper.SURGE_SPEED)
        vertices = polytope_vertices(plane, paper.UNCERTAINTY_PERCENT, operating_point=point, speed=paper.SURGE_SPEED)
        proposed[plane] = design_robust_gain(vertices, (nominal.H, nominal.G), weights=default_weights(plane)).K
    return {"proposed": proposed,
            "paper_gain": {"vertical": np.asarray(paper.VERTICAL["K"]), "horizontal": np.asarray(paper.HORIZONTAL["K"])}}


# ---------------------------------------------------------------- statistics
def _failure_drivers(unit: np.ndarray, failed: np.ndarray, top: int = 3) -> list[dict]:
    """Coefficients whose draw correlates most with failure (point-biserial correlation)."""
    failed = np.asarray(failed, dtype=float)
    if failed.sum() < 3 or failed.sum() > failed.size - 3:
        return []
    drivers = []
    for j, name in enumerate(HYDRODYNAMIC_COEFFICIENTS):
        column = unit[:, j]
        if np.std(column) == 0:
            continue
        correlation = float(np.corrcoef(column, failed)[0, 1])
        if math.isfinite(correlation):
            drivers.append({"coefficient": name, "correlation": correlation})
    drivers.sort(key=lambda d: -abs(d["correlation"]))
    return drivers[:top]


def controller_summary(mission: str, draws: Mapping[str, np.ndarray], unit: np.ndarray,
                       bounds: SuccessBounds = SUCCESS_BOUNDS, include_samples: bool = False) -> dict:
    """JSON-ready statistics of one controller on one Monte Carlo case, with 95 % intervals.

    Besides ``n``, ``n_completed``, ``success_fraction``, ``completed_fraction``
    and, per reported metric, ``{"median", "p95"}`` (as before), it holds the
    keys of :mod:`study.montecarlo.summary`: ``n_success``, ``success_fraction_ci95``,
    ``failure_probability`` (+ ``_ci95``), ``completed_fraction_ci95`` (Wilson
    intervals, each with its ``*_ci95_width``) and, in every metric's entry,
    ``median_ci95``, ``p95_ci95`` and their widths (exact percentile bootstrap).
    """
    failed = np.asarray(draws["failed"], dtype=bool)
    completed = ~failed
    success = mission_success(mission, draws, bounds)
    n = int(failed.size)
    entry: dict = {"n": n, "n_completed": int(completed.sum()), "n_success": int(success.sum())}
    for key, metric in REPORTED_METRICS.items():
        entry[key] = metric_entry(draws[metric], completed)
    entry.update(proportion_entry("success_fraction", int(success.sum()), n))
    entry["success_fraction"] = float(success.mean())
    low, high = entry["success_fraction_ci95"]
    entry["failure_probability"] = 1.0 - entry["success_fraction"]
    entry["failure_probability_ci95"] = [1.0 - high, 1.0 - low]
    entry["failure_probability_ci95_width"] = high - low
    entry.update(proportion_entry("completed_fraction", int(completed.sum()), n))
    entry["completed_fraction"] = float(completed.mean())
    entry["failure_drivers"] = _failure_drivers(unit, failed)
    if "step_s" in draws:
        entry["integration_steps_s"] = sorted({float(v) for v in np.asarray(draws["step_s"])})
    if include_samples:
        entry["samples"] = {key: [float(v) for v in np.asarray(draws[metric])[completed]]
                            for key, metric in REPORTED_METRICS.items() if not np.all(np.isnan(draws[metric]))}
    return entry


# ---------------------------------------------------------------- Monte Carlo
def monte_carlo_jobs(setup, *, n: int, percents: Sequence[float], seed: int,
                     quick: bool = False, missions: Sequence[str] = MISSIONS,
                     controllers: Sequence[str] = CONTROLLERS) -> list:
    """The engine's jobs (:class:`study.montecarlo.engine.DrawnJob`), one per (mission, controller, p), keyed
    ``"mission/controller/p<p>"``; every job sees the same draws 0 ... n - 1 of ``seed`` (paired).

    Each controller flies as ``setup`` has it (:class:`study.paper.setups.ConditionSetup`, or a condition
    name): its tuned gains (ANFSMC's channel gains, the corrected laws' r_max) and, in the mission
    scenario, its tuned outer gains and the condition's fins (:meth:`~study.paper.setups.ConditionSetup.scenario`).
    """
    setup = as_condition_setup(setup)
    scenarios = mission_scenarios(quick)
    jobs = []
    for mission in missions:
        spec = metric_spec(scenarios[mission])
        for controller in controllers:
            fields = batch_controller(setup[controller])
            scenario = setup.scenario(scenarios[mission], controller)
            kind = fields.pop("controller")
            for p in percents:
                # One step for the state feedbacks of a mission at every level (compared on one integrator);
                # corrected and ANFSMC: one per level.
                group = f"{mission}/state_feedback" if registry.controller(kind).batch_gains else None
                jobs.append(DrawnJob(f"{mission}/{controller}/p{float(p):g}", scenario, kind, spec, float(p), n, seed,
                                     step_group=group, **fields))
    return jobs


def monte_carlo_draws(setup, *, n: int = 1000,
                      percents: Sequence[float] = PERCENTS, seed: int = DEFAULT_SEED, quick: bool = False,
                      missions: Sequence[str] = MISSIONS, controllers: Sequence[str] = CONTROLLERS,
                      processes: int | None = None, progress: bool = False, scheduler: str | None = None,
                      chunk_size: int | None = None) -> dict:
    """Per-draw metrics of every (mission, p, controller), on the engine of :mod:`study.montecarlo.engine`.

    One job per (mission, controller, p) (:func:`monte_carlo_jobs`), each cut
    into :data:`CHUNKS` chunks (or chunks of ``chunk_size``); the numbers do
    not depend on the chunking, ``processes`` or ``scheduler``.

    Returns
    -------
    dict
        ``{"unit": (n, 20) draws, "results": {(mission, p, controller): {metric: (n,)}}}``.
    """
    jobs = monte_carlo_jobs(setup, n=n, percents=percents, seed=seed, quick=quick, missions=missions,
                            controllers=controllers)
    meter = None
    if progress:
        from study.progress import Progress

        meter = Progress("Monte Carlo draws", sum(job.count for job in jobs))
    outputs = run_jobs(jobs, chunk_size=chunk_size or -(-n // CHUNKS), pack=PACK, workers=processes, scheduler=scheduler,
                       progress=None if meter is None else lambda done, total: meter.update(done))
    results = {}
    for job in jobs:
        mission, controller, _ = job.key.split("/")
        results[(mission, job.percent, controller)] = {key: value for key, value in outputs[job.key].items()
                                                       if not key.startswith("u_")}
    return {"unit": unit_draws(n, seed), "results": results}


def monte_carlo_section(setup, *, n: int = 1000, percents: Sequence[float] = PERCENTS, seed: int = DEFAULT_SEED,
                        quick: bool = False, processes: int | None = None, include_samples: bool = False,
                        draws: dict | None = None) -> dict:
    """The ``monte_carlo`` entry of :func:`robustness_section` (see there).

    Every controller's entry of every case also holds the record of what it flew
    (:func:`study.paper.setups.setup_record`: ``gains``, ``outer_gains``, ``corrected_laws``, ``ledger``, ...).
    """
    setup = as_condition_setup(setup)
    draws = draws or monte_carlo_draws(setup, n=n, percents=percents, seed=seed, quick=quick, processes=processes)
    scenarios = mission_scenarios(quick)
    cases = []
    for mission in MISSIONS:
        for p in percents:
            controllers = {c: dict(controller_summary(mission, draws["results"][(mission, float(p), c)], draws["unit"],
                                                      include_samples=include_samples), **setup.record(c))
                           for c in CONTROLLERS if (mission, float(p), c) in draws["results"]}
            if not controllers:
                continue
            cases.append({"mission": mission, "p_percent": float(p), "duration_s": scenarios[mission].duration_s,
                          "controllers": controllers})
    return {
        "condition": setup.condition, "tuning_seed": int(setup.seed),
        "set_up": _set_up_text(setup),
        "seed": int(seed), "n": int(n), "coefficients": list(HYDRODYNAMIC_COEFFICIENTS),
        "distribution": "each coefficient x (1 + p/100 u), u ~ U(-1, 1) independent; the same u for every "
                        "controller and both p (paired); Yvv, Yrr, Nvv, Nrr are 0 in the model, so scaling "
                        "them changes nothing",
        "integration": f"fixed-step RK3/RK4 on numpy batches (or their bit-identical numba kernels, "
                       f"aurv_drake.fast.kernels) of the loop compiled from the Drake Diagram, one job "
                       f"per mission, controller and p, {CHUNKS} chunks per job on the Dask engine (study.montecarlo.engine); "
                       "the cheapest step dividing 0.5 s that damps every unresolved closed-loop mode of all the "
                       "draws of a step group (aurv_drake.fast.monte_carlo.job_step): the three state feedbacks of a "
                       "mission at both levels share one, corrected and ANFSMC have one per level; metrics on "
                       "the 0.5 s grid",
        "statistics": "median and 95th percentile over the draws that completed the mission",
        "intervals": {"confidence": 0.95,
                      "fractions": "Wilson score interval (scipy.stats.binomtest(...).proportion_ci): keys "
                                   "success_fraction_ci95, failure_probability_ci95, completed_fraction_ci95, "
                                   "each with its *_ci95_width",
                      "quantiles": "exact percentile bootstrap of the order statistic (study.montecarlo.stats."
                                   "quantile_interval): keys median_ci95, p95_ci95 in every metric's entry, "
                                   "each with its *_ci95_width"},
        "success_bounds": SUCCESS_BOUNDS.describe(),
        "metrics": {key: METRIC_TEXT[key] for key in REPORTED_METRICS},
        "cases": cases,
    }


# ---------------------------------------------------------------- sweep
_SWEEP_GRID = (0.0, 5.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 95.0, 99.0)
_SWEEP_GRID_QUICK = (0.0, 10.0, 50.0, 90.0)


def _vertex_factors(plane: str, percent: float) -> list[dict[str, float]]:
    names = UNCERTAIN_COEFFICIENTS[plane]
    return [{name: 1.0 + sign * percent / 100.0 for name, sign in zip(names, signs)}
            for signs in VERTEX_ORDER[plane]]


def _worst_real(K, vertices) -> float:
    K = np.asarray(K, dtype=float).reshape(1, -1)
    return float(max(np.linalg.eigvals(v.H - v.G.reshape(-1, 1) @ K).real.max() for v in vertices))


def sweep_section(setup, *, quick: bool = False, processes: int | None = None) -> dict:
    """LMI feasibility and closed-loop performance against p, both planes (module docstring, item 1).

    The gain designed at p uses the proposed controller's tuned weights
    (:func:`study.paper.setups.tuned_weights`); "the gain at 10 %" is the ledger's
    proposed gain; both fly the missions with the proposed controller's tuned
    outer gains and the condition's fins (``setup``: a
    :class:`study.paper.setups.ConditionSetup` or a condition name).

    Returns
    -------
    dict
        ``{"condition", "setup": record of "proposed" (study.paper.setups.setup_record),
        plane: {"margin_percent", "percent": [...], "feasible": [...], "cost_bound": [...],
        "worst_vertex_max_real": [...], "gain_10_worst_vertex_max_real": [...],
        "paper_gain_worst_vertex_max_real": [...], "mission", "metric",
        "worst_vertex_iae": [...], "gain_10_worst_vertex_iae": [...],
        "vertex_failures": [...], "gain_10_vertex_failures": [...]}}``; None where the
        LMI is infeasible or no vertex run completed.
    """
    setup = as_condition_setup(setup)
    feedback = setup.feedback_gains()
    grid = _SWEEP_GRID_QUICK if quick else _SWEEP_GRID
    scenarios = {plane: setup.scenario(scenario, "proposed") for plane, scenario in sweep_scenarios(quick).items()}
    section, jobs, plans = {}, [], []
    for plane in ("vertical", "horizontal"):
        nominal = linearize_plane(plane)
        weights = setup.weights[plane]
        vertices_at = lambda p, plane=plane: polytope_vertices(plane, p)  # noqa: E731
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UncertaintyCapWarning)
            margin = max_feasible_uncertainty(vertices_at, nominal=(nominal.H, nominal.G),
                                              step=25.0 if quick else 10.0, tol=0.5 if quick else 0.05)
        percents = [p for p in grid if margin is None or p <= margin]
        entry = {"margin_percent": margin, "margin_capped_by_model": bool(margin is not None and margin > 99.0),
                 "percent": percents, "feasible": [], "cost_bound": [], "worst_vertex_max_real": [],
                 "gain_10_worst_vertex_max_real": [], "paper_gain_worst_vertex_max_real": [],
                 "gain_10": [float(k) for k in feedback["proposed"][plane]], "gains": []}
        designed = []
        for p in percents:
            vertices = polytope_vertices(plane, p)
            try:
                design = design_robust_gain(vertices, (nominal.H, nominal.G), weights=weights)
            except InfeasibleDesignError:
                design = None
            entry["feasible"].append(design is not None)
            entry["cost_bound"].append(None if design is None else finite_or_none(design.cost_bound))
            entry["worst_vertex_max_real"].append(
                None if design is None else float(max(design.certificate.closed_loop_max_real)))
            entry["gain_10_worst_vertex_max_real"].append(_worst_real(feedback["proposed"][plane], vertices))
            entry["paper_gain_worst_vertex_max_real"].append(_worst_real(feedback["paper_gain"][plane], vertices))
            designed.append(feedback["proposed"][plane] if design is None else np.asarray(design.K))
            entry["gains"].append(None if design is None else [float(k) for k in np.ravel(design.K)])
        # Nonlinear runs: (p, gain designed at p | gain at 10 %, vertex) in one batch.
        columns, factor_columns, gain_columns = [], {n: [] for n in UNCERTAIN_COEFFICIENTS[plane]}, []
        for i, p in enumerate(percents):
            for which, K in (("at_p", designed[i]), ("at_10", feedback["proposed"][plane])):
                for factors in _vertex_factors(plane, p):
                    columns.append((i, which))
                    for name, value in factors.items():
                        factor_columns[name].append(value)
                    gain_columns.append(K)
        scenario = scenarios[plane]
        job_gains = {plane: np.array(gain_columns).T}
        jobs.append(BatchJob(scenario, "gains", {k: np.array(v) for k, v in factor_columns.items()},
                             metric_spec(scenario), gains=job_gains))
        plans.append((plane, columns, entry))
        section[plane] = entry
    engine_jobs = [ExplicitJob(f"sweep/{plane}", job) for job, (plane, _, _) in zip(jobs, plans)]
    ran = run_jobs(engine_jobs, chunk_size=max(-(-job.batch // CHUNKS) for job in jobs), workers=processes)
    outputs = [ran[job.key] for job in engine_jobs]
    for (plane, columns, entry), output in zip(plans, outputs):
        metric = "depth_iae" if plane == "vertical" else "heading_iae"
        entry["mission"] = scenarios[plane].name
        entry["metric"] = METRIC_TEXT[metric]
        entry["duration_s"] = scenarios[plane].duration_s
        for which, label in (("at_p", "worst_vertex_iae"), ("at_10", "gain_10_worst_vertex_iae")):
            worst, failures = [], []
            for i in range(len(entry["percent"])):
                mask = np.array([c == (i, which) for c in columns])
                failed = output["failed"][mask].astype(bool)
                values = output[metric][mask]
                failures.append(int(failed.sum()))
                worst.append(None if failed.all() else float(np.max(values[~failed])))
            if which == "at_p":
                worst = [w if feasible else None for w, feasible in zip(worst, entry["feasible"])]
            entry[label] = worst
            entry["vertex_failures" if which == "at_p" else "gain_10_vertex_failures"] = failures
    return {"condition": setup.condition, "setup": setup.record("proposed"), **section}


# ---------------------------------------------------------------- section
def robustness_section(setup, out_dir, *, quick: bool = False, seed: int = DEFAULT_SEED, n: int | None = None,
                       percents: Sequence[float] = PERCENTS, processes: int | None = None,
                       include_samples: bool = False, progress: bool = False,
                       scheduler: str | None = None, condition: str | None = None) -> dict:
    """The study's robustness section (issue 7), JSON-ready (every number finite, None where n/a).

    Every run (Monte Carlo, sweep, disturbances) flies the ledger's tuned
    controllers of one condition (:mod:`study.paper.setups`): state-feedback gains,
    outer gains, ANFSMC's channel gains, the corrected laws with their tuned
    r_max, the condition's fins; plus the nominal LQR (tuned Q, R and outer
    gains of ``"proposed"``, :func:`study.paper.setups.lqr_setup`).

    Parameters
    ----------
    setup : ConditionSetup, str or mapping
        What the runs fly: a :class:`study.paper.setups.ConditionSetup`; a condition
        name (the ledger's controllers of it); or the state-feedback gains
        ``{controller: {plane: K}}`` the caller expects, which must be those
        of the ledger under ``condition`` (ValueError otherwise).
    out_dir : path
        Where the PNG figures are written (created if needed).
    quick : bool
        20 draws and 120 s missions (tests).
    seed : int
    n : int, optional
        Draws per case (default 1000, or 20 with ``quick``).
    percents : sequence of float
        Monte Carlo uncertainty levels [%].
    processes : int, optional
        Workers of the engine's local cluster (default: one per core; 1: this process);
        the numbers do not depend on it.
    include_samples : bool
        Add the per-draw values (``samples``) for the report's own ECDF/box plots.
    progress : bool
        Show the Monte Carlo's progress (:class:`study.progress.Progress`).
    scheduler : str, optional
        Address of a Dask scheduler for the Monte Carlo (default: this machine, :mod:`study.montecarlo.engine`).
    condition : str, optional
        The condition of a ``setup`` given as gains (default :data:`study.paper.setups.ROBUSTNESS_CONDITION`).

    Returns
    -------
    dict
        ``{"condition", "setups": {name: record}, "sweep": {"condition", "setup", plane: ...},
        "monte_carlo": {"condition", "seed", "cases": [{"mission", "p_percent",
        "controllers": {name: {"n", "cross_track_rms_after_transient_m": {"median", "p95"} or None,
        "depth_iae", "control_energy", "success_fraction", ..., "gains", "outer_gains", ...}}}]},
        "disturbances": {"condition", ...}, "figures": {name: file name}, "timings_s": {...}}``; a
        record is :func:`study.paper.setups.setup_record`.

    Raises
    ------
    ValueError
        If ``setup`` is given as gains that are not the ledger's, or ``condition`` is unknown.
    TypeError
        If ``setup`` is none of the three.
    """
    setup = as_condition_setup(setup, condition)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n = n if n is not None else (20 if quick else 1000)
    timings = {}
    start = time.perf_counter()
    sweep = sweep_section(setup, quick=quick, processes=processes)
    timings["sweep"] = time.perf_counter() - start
    t0 = time.perf_counter()
    # The disturbance runs (one core) before the Monte Carlo (every core): in a study run the paper's
    # sections still use the other core then (study.background).
    runs = disturbance_runs(setup, quick=quick)
    disturbances = disturbance_section(setup, quick=quick, runs=runs)
    timings["disturbances"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sweep_png = sweep_figure(sweep, out_dir / "robustness_sweep.png").name
    disturbances_png = disturbance_figure(disturbances, runs, out_dir / "robustness_disturbances.png").name
    figure_seconds = time.perf_counter() - t0
    t0 = time.perf_counter()
    draws = monte_carlo_draws(setup, n=n, percents=percents, seed=seed, quick=quick, processes=processes,
                              progress=progress, scheduler=scheduler)
    monte_carlo = monte_carlo_section(setup, n=n, percents=percents, seed=seed, quick=quick,
                                      include_samples=include_samples, draws=draws)
    timings["monte_carlo"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    figures = {"sweep": sweep_png, **monte_carlo_figures(draws, percents, out_dir), "disturbances": disturbances_png}
    captions = {
        "sweep": "Uncertainty sweep, both planes: guaranteed-cost bound of the optimal robust LMI, worst-vertex "
                 "closed-loop max Re λ (gain designed at p, gain designed at 10 %, printed gain) and the nonlinear "
                 "worst-vertex IAE (depth steps, vertical; yaw steps, horizontal) against p.",
        "disturbances": "3D circle mission on the nominal vehicle under each disturbance case (ocean current, "
                        "sensor noise, fin rate limit, combined), per controller; × marks an aborted run.",
    }
    for mission in MISSIONS:
        captions[f"monte_carlo_box_{mission}"] = (
            f"Monte Carlo, {mission}: violin and 5-95 % box of each metric per controller over the draws that "
            "completed (log scale), for each uncertainty level.")
        captions[f"monte_carlo_ecdf_{mission}"] = (
            f"Monte Carlo, {mission}: empirical CDFs over all draws (a curve ending below 1 = aborted draws).")
    timings["figures"] = figure_seconds + time.perf_counter() - t0
    timings["total"] = time.perf_counter() - start
    return jsonable({"condition": setup.condition, "setups": {name: setup.record(name) for name in setup},
                      "sweep": sweep, "monte_carlo": monte_carlo, "disturbances": disturbances,
                      "lqr_gains": setup["lqr"].gains,
                      "figures": figures,
                      "figure_captions": {name: captions[name] for name in figures if name in captions},
                      "timings_s": timings}, where="the robustness section")


def _set_up_text(setup) -> str:
    """One line on what the runs fly (results.json ``monte_carlo.set_up``)."""
    return (f"the ledger's tuned controllers of condition {setup.condition!r} (study/paper/tuning_results.json, tuning "
            f"seed {setup.seed}; fins: {setup.fins.describe()}): state-feedback gains, outer gains K_p, θ_G, K_ψ, "
            f"ANFSMC's channel gains and the corrected laws with their tuned r_max, as results.json controllers."
            f"{setup.condition} records them; lqr: {LQR_REASON}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m study.montecarlo.robustness", description=plain_text(__doc__.splitlines()[0]))
    parser.add_argument("--out", type=Path, default=Path("report"), help="directory for the figures")
    parser.add_argument("--quick", action="store_true", help="20 draws, 120 s missions")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--n", type=int, default=None, help="draws per case")
    parser.add_argument("--condition", choices=tuple(CONDITIONS), default=ROBUSTNESS_CONDITION,
                        help="whose tuned controllers and fins the runs fly (default %(default)s)")
    args = parser.parse_args(argv)
    section = robustness_section(args.condition, args.out, quick=args.quick, seed=args.seed, n=args.n)
    print(json.dumps(section, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
