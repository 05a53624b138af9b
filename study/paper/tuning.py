"""Equal tuning of every controller: ``python -m study.paper.tuning [--search]``.

The first round tuned the ANFSMC baseline with about 180 evaluations and left
the proposed controller's weights and every outer gain as hand-picked.  Here
every controller is tuned

* by the **same optimizer** (the centre of the search box, a scrambled Sobol
  sample of the box, then Nelder-Mead restarted from the best point until the
  budget is spent), on the logarithms of its parameters; every controller
  starts at the centre of its box, none from values tuned for it (the first
  round's ANFSMC gains, found with about 180 evaluations, are not used);
* with the **same effort per tuned parameter**: a plane with n tuned
  parameters gets :data:`EVALUATIONS_PER_DIMENSION` × (n + 1) closed-loop
  evaluations (:func:`budget`; one evaluation = every training scenario of
  the plane on the five training plants), so a controller with more knobs is
  not left further from its optimum by the same absolute count;
* on the **same objective** and the **same training scenarios**, those of
  :mod:`study.paper.tune_anfsmc` (depth steps 0 -> 5 -> 2 m; heading steps
  0 -> 0.6 -> -0.3 rad plus a straight line at 0.3 rad), none of Figs. 5-9,
  over the nominal plant and the four ±10 % vertices of the plane;
* **separately for each condition** of :mod:`study.paper.conditions` (the fins
  of the training scenarios are the condition's) and for each seed of
  :data:`SEEDS` (the seed scrambles the Sobol sample and orients every
  Nelder-Mead start simplex, so different seeds search differently even when
  no Sobol point beats the centre).

Each record keeps what a referee needs to judge the search: the start point
(the box centre) and the bounds, the best objective after each evaluation
(``best_objective_trace``), the parameters that ended on a bound
(``on_bound``), and ``all_evaluations_failed`` when every evaluation had a
failed run (a flat landscape: the "tuned" value is then the start point,
the box centre, and says nothing about the controller).

What each controller may change (the *parameters*, per plane):

=====================  ========================================  ==================
controller             vertical                                  horizontal
=====================  ========================================  ==================
proposed               Q diagonal (3, relative to the default;   Q diagonal (2), K_ψ
                       R fixed: only Q/R matters), K_p, θ_G
proposed_corrected     as proposed                               as proposed, and r_max
paper_gain             K_p, θ_G (K stays as printed)             K_ψ
anfsmc                 its 8 channel gains, K_p, θ_G              8 channel gains, K_ψ
=====================  ========================================  ==================

Objective, per plane (smaller is better; :func:`study.paper.tune_anfsmc.channel_cost`
with the fin rate of the condition's actuator, normalised by
:data:`FIN_RATE_SCALE` so that it is the same objective under both
conditions): the sum over the plane's training scenarios of the mean over the
five plants of

    J = (1/T) ∫ e² dt / e_0²  +  (1/T) ∫ δ² dt / δ_max²  +  (1/T) ∫ δ̇² dt / δ̇_0²

and :data:`study.paper.tune_anfsmc.FAILURE_COST` for a run that diverges.

r_max, the yaw-rate reference limit of the corrected laws
(:mod:`aurv_drake.model.corrected`, item 3), is tuned like any other parameter, in
a box from physics alone: the yaw rates whose steady rudder δr*(r) is 10 %
and 100 % of the fin travel on the nominal model
(:func:`aurv_drake.model.corrected.yaw_rate_at_rudder_fraction`), so no value is
read off Figs. 5-9.

Results are frozen in ``study/paper/tuning_results.json`` (written by
``--search``; the search is deterministic, so re-running it reproduces the
file bit for bit).  Without ``--search`` the command re-evaluates the frozen
parameters and checks their recorded objective.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from aurv_drake.loops import registry
from aurv_drake.model import paper
from aurv_drake.model.controllers import FinLimits
from aurv_drake.loops.scenarios import IntegratorSettings
from study.progress import plain_text

__all__ = [
    "CONTROLLERS", "SEEDS", "EVALUATIONS_PER_DIMENSION", "budget", "sobol_count", "FIN_RATE_SCALE", "TRAINING_INTEGRATOR",
    "RESULTS_PATH", "Parameter", "parameter_space", "robust_gain", "controller_and_overrides", "evaluate", "search",
    "load_frozen", "tuned_parameters", "tuning_section", "main",
]

#: The controllers tuned (all of the study's scenario controllers).
CONTROLLERS = ("proposed", "proposed_corrected", "paper_gain", "anfsmc")
#: Tuning seeds; the first one is the study's, the others feed the sensitivity grid.
SEEDS = (20230207, 20230208, 20230209)
#: Closed-loop evaluations per tuned parameter (plus one) and plane: B of the budget B × (n + 1).
EVALUATIONS_PER_DIMENSION = 8


def budget(dimension: int) -> int:
    """Closed-loop evaluations of a plane with ``dimension`` tuned parameters (the start point included)."""
    if dimension < 1:
        raise ValueError(f"budget: a search needs at least one parameter, got dimension {dimension}")
    return EVALUATIONS_PER_DIMENSION * (dimension + 1)


def sobol_count(dimension: int) -> int:
    """Sobol points of stage 1 (after the start point): 2 (n + 1), a quarter of the budget."""
    return 2 * (dimension + 1)

#: δ̇_0 of the objective's fin-rate term [rad/s]: the realistic servo's rate limit, for both conditions.
FIN_RATE_SCALE = 0.2
#: Integrator of the training runs: the figures' accuracy (converged for every controller, see
#: :class:`aurv_drake.loops.scenarios.IntegratorSettings`; at 1e-3 the ANFSMC fin-rate term of J was an
#: integration artefact), 0.2 s samples.
TRAINING_INTEGRATOR = IntegratorSettings(scheme="runge_kutta3", target_accuracy=1e-5, max_step_s=0.5,
                                         sample_period_s=0.2)
RESULTS_PATH = Path(__file__).with_name("tuning_results.json")

_DEFAULT_OUTER = {"depth_gain_per_m": 0.2, "approach_angle_rad": 0.35, "heading_gain_per_s": 0.5}


@dataclass(frozen=True)
class Parameter:
    """One tuned parameter, searched on log scale in [lo, hi].

    Every search starts at the geometric centre of its box, sqrt(lo hi), for
    every parameter of every controller: no controller starts from values
    tuned or hand-picked for it.  ``hand`` is the value the first round used
    (for the report only).
    """

    name: str
    lo: float
    hi: float
    hand: float
    unit: str

    @property
    def start(self) -> float:
        return math.sqrt(self.lo * self.hi)


def _outer(plane: str) -> list[Parameter]:
    if plane == "vertical":
        return [Parameter("depth_gain_per_m", 0.05, 1.0, _DEFAULT_OUTER["depth_gain_per_m"], "1/m"),
                Parameter("approach_angle_rad", 0.1, 0.7, _DEFAULT_OUTER["approach_angle_rad"], "rad")]
    return [Parameter("heading_gain_per_s", 0.1, 5.0, _DEFAULT_OUTER["heading_gain_per_s"], "1/s")]


def parameter_space(controller: str, plane: str) -> list[Parameter]:
    """The parameters ``controller`` may tune in ``plane`` (see the module docstring): the tunables the
    registry declares for it (:mod:`aurv_drake.loops.registry`, a built-in name or an external spec),
    then the plane's outer gains, then the tunables declared ``after_outer`` (the corrected laws' r_max).

    Raises
    ------
    ValueError
        An unknown controller, or a tunable whose bounds are not > 0 (the search is on log scale).
    """
    from aurv_drake.loops import registry

    tunables = registry.controller(controller).tunables_of(plane)
    for tunable in tunables:
        if tunable.low <= 0:
            raise ValueError(f"tunable {tunable.name!r} of {controller!r}: the tuning searches on a log scale, so "
                             f"its bounds must be > 0, got ({tunable.low:g}, {tunable.high:g})")

    def parameters(after: bool) -> list[Parameter]:
        return [Parameter(t.name, t.low, t.high, math.sqrt(t.low * t.high) if t.hand is None else t.hand, t.unit)
                for t in tunables if t.after_outer == after]

    return parameters(False) + _outer(plane) + parameters(True)


def controller_and_overrides(controller: str, plane: str, values: Mapping[str, float]):
    """The inner controller spec and the scenario field overrides of a parameter set.

    Returns
    -------
    (spec, overrides, corrected) : the controller spec for ``plane`` (the registry's factory with the
    plane's tuned values), ``{scenario field: value}`` of the outer gains, and whether the scenario must
    use the corrected yaw law.
    """
    from aurv_drake.loops import registry

    entry = registry.controller(controller)
    overrides = {p.name: float(values[p.name]) for p in _outer(plane)}
    own = {t.name: float(values[t.name]) for t in entry.tunables_of(plane)}
    spec = entry.factory(values={plane: own}) if own else entry.factory()
    return spec, overrides, entry.corrected_laws


def _training_scenario(name: str, fins: FinLimits, overrides: Mapping[str, float], corrected: bool):
    from study.paper.conditions import with_fins
    from study.paper.tune_anfsmc import TUNING_SCENARIOS

    scenario = dataclasses.replace(TUNING_SCENARIOS[name], integrator=TRAINING_INTEGRATOR)
    fields = {f.name for f in dataclasses.fields(scenario)}
    scenario = dataclasses.replace(scenario, **{k: v for k, v in overrides.items() if k in fields})
    if corrected:
        from aurv_drake.model.corrected import corrected_scenario

        scenario = corrected_scenario(scenario)
    return with_fins(scenario, fins)


def _cost(name: str, run, fins: FinLimits) -> float:
    from study.paper.tune_anfsmc import CONTROL_WEIGHT, ERROR_SERIES, RATE_WEIGHT, TUNING_SCENARIOS

    plane = "vertical" if TUNING_SCENARIOS[name].plane == "vertical" else "horizontal"
    fin_name, command_name = ("stern_angle", "stern_command") if plane == "vertical" else \
        ("rudder_angle", "rudder_command")
    error_name, error_scale = ERROR_SERIES[name]
    t = run.time
    duration = t[-1] - t[0]
    rate = fins.fin_rate(run[command_name], run[fin_name], t)
    ise = float(np.trapezoid(run[error_name] ** 2, t)) / duration / error_scale ** 2
    energy = float(np.trapezoid(run[fin_name] ** 2, t)) / duration / fins.max_angle_rad ** 2
    activity = float(np.trapezoid(rate ** 2, t)) / duration / FIN_RATE_SCALE ** 2
    return ise + CONTROL_WEIGHT[plane] * energy + RATE_WEIGHT[plane] * activity


def evaluate(controller: str, plane: str, values: Mapping[str, float], fins: FinLimits) -> float:
    """The objective J of one parameter set (one closed-loop evaluation of the budget)."""
    from aurv_drake.simulation import SimulationError, simulate
    from study.paper.tune_anfsmc import FAILURE_COST, PLANE_SCENARIOS, tuning_plants

    try:
        spec, overrides, corrected = controller_and_overrides(controller, plane, values)
    except (ValueError, RuntimeError):       # e.g. an SDP that fails its certificate
        return float(len(PLANE_SCENARIOS[plane]) * FAILURE_COST)
    total = 0.0
    for name in PLANE_SCENARIOS[plane]:
        scenario = _training_scenario(name, fins, overrides, corrected)
        costs = []
        for parameters in tuning_plants(plane).values():
            try:
                costs.append(_cost(name, simulate(scenario, spec, parameters=parameters, label="tuning"), fins))
            except (SimulationError, RuntimeError, ValueError) as error:
                costs.append(_failure_cost(error, scenario.duration_s))
        total += float(np.mean(costs))
    return total


def _failure_cost(error: Exception, duration_s: float) -> float:
    """Cost of a failed run: FAILURE_COST × (2 - fraction of the run survived), in [FAILURE_COST, 2 FAILURE_COST].

    Above every completed run's cost, and graded, so that the search can still tell
    a parameter set that fails late from one that fails at once.
    """
    import re

    from study.paper.tune_anfsmc import FAILURE_COST

    found = re.search(r"t = (-?[0-9.]+) s", str(error))
    survived = min(1.0, max(0.0, float(found.group(1)) / duration_s)) if found else 0.0
    return FAILURE_COST * (2.0 - survived)


class _BudgetSpent(Exception):
    pass


def search(controller: str, plane: str, fins: FinLimits, seed: int, *, evaluations: int | None = None,
           sobol_points: int | None = None, log: Callable[[str], None] | None = None) -> dict:
    """Tune one controller in one plane: exactly ``evaluations`` distinct closed-loop evaluations.

    Stage 0 evaluates the box centre; stage 1 a scrambled Sobol sample
    (``sobol_points``, default :func:`sobol_count`); stage 2 Nelder-Mead from
    the best point so far, restarted on a halved simplex whenever it
    converges onto a point already seen, the simplex's direction along each
    axis drawn from ``seed``; what the budget leaves after that goes to
    further Sobol points.  ``evaluations`` defaults to :func:`budget` of the
    number of parameters.

    Returns
    -------
    dict
        ``{"evaluations", "objective", "parameters", "seed", "start_objective",
        "start_parameters", "bounds", "best_objective_trace", "on_bound",
        "all_evaluations_failed"}`` (parameters in natural units; the trace
        holds the best objective after each evaluation).
    """
    from scipy.optimize import minimize
    from scipy.stats import qmc

    from study.paper.tune_anfsmc import FAILURE_COST

    space = parameter_space(controller, plane)
    evaluations = budget(len(space)) if evaluations is None else int(evaluations)
    n_sobol = sobol_count(len(space)) if sobol_points is None else int(sobol_points)
    lower = np.log([p.lo for p in space])
    upper = np.log([p.hi for p in space])
    rng = np.random.default_rng(seed)
    cache: dict[tuple, float] = {}
    evaluated: dict[tuple, np.ndarray] = {}     # the exact point behind each (rounded) cache key
    trace: list[float] = []

    def values_of(z):
        return {p.name: float(math.exp(zi)) for p, zi in zip(space, z)}

    def cost(z):
        z = np.clip(np.asarray(z, dtype=float), lower, upper)
        key = tuple(np.round(z, 9))
        if key not in cache:
            if len(cache) >= evaluations:
                raise _BudgetSpent
            cache[key] = evaluate(controller, plane, values_of(z), fins)
            evaluated[key] = z
            trace.append(min(cache[key], trace[-1]) if trace else cache[key])
            if log:
                log(f"[{controller} {plane} {len(cache):3d}] J = {cache[key]:.6g}")
        return cache[key]

    start = np.log([p.start for p in space])
    best_z, best_j = start, cost(start)
    start_j = best_j
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)     # Sobol balance warning for n != 2^m
        engine = qmc.Sobol(d=len(space), scramble=True, seed=seed)
        try:
            for z in lower + engine.random(n_sobol) * (upper - lower):
                j = cost(z)
                if j < best_j:
                    best_z, best_j = z, j
            step = 0.5   # half a log unit per coordinate (a factor of 1.65)
            while step >= 1e-3:
                signs = rng.choice((-1.0, 1.0), size=len(space))
                vertices = [best_z]
                for i in range(len(space)):
                    move = signs[i] * step
                    if not lower[i] <= best_z[i] + move <= upper[i]:
                        move = -move          # stay inside the box
                    vertices.append(best_z + move * np.eye(len(space))[i])
                before = len(cache)
                result = minimize(cost, best_z, method="Nelder-Mead",
                                  options={"initial_simplex": np.array(vertices), "xatol": 1e-3, "fatol": 1e-7,
                                           "maxfev": 10 * evaluations})
                z = np.clip(result.x, lower, upper)
                if cost(z) < best_j:
                    best_z, best_j = z, cost(z)
                if len(cache) == before:
                    step /= 2.0    # converged to a point already seen: restart on a smaller simplex
            # Nelder-Mead has converged for good: spend the rest of the budget on further Sobol points,
            # so that every controller gets exactly its budget.
            while True:
                z = lower + engine.random(1)[0] * (upper - lower)
                j = cost(z)
                if j < best_j:
                    best_z, best_j = z, j
        except _BudgetSpent:
            pass
    for key, j in cache.items():       # the budget may end inside a Nelder-Mead run
        if j < best_j:
            best_z, best_j = evaluated[key], j
    best_z = evaluated[tuple(np.round(np.clip(best_z, lower, upper), 9))]   # the point that was evaluated
    on_bound = [p.name for p, zi, lo, hi in zip(space, best_z, lower, upper)
                if abs(zi - lo) <= 1e-6 or abs(zi - hi) <= 1e-6]
    return {"evaluations": len(cache), "objective": float(best_j), "start_objective": float(start_j),
            "parameters": values_of(best_z), "seed": int(seed),
            "start_parameters": {p.name: p.start for p in space},
            "bounds": {p.name: [p.lo, p.hi] for p in space},
            "best_objective_trace": [float(v) for v in trace],
            "on_bound": on_bound,
            "all_evaluations_failed": bool(min(cache.values()) >= FAILURE_COST)}


# ---------------------------------------------------------------- frozen results
def _job(args):
    controller, plane, condition, seed = args
    from study.paper.conditions import CONDITIONS

    started = time.perf_counter()
    result = search(controller, plane, CONDITIONS[condition].fins, seed)
    result["wall_time_s"] = round(time.perf_counter() - started, 1)
    return (str(seed), condition, controller, plane), result


def run_search(controllers: Sequence[str] = CONTROLLERS, conditions: Sequence[str] = ("paper", "realistic"),
               seeds: Sequence[int] = SEEDS, processes: int = 2, path: Path = RESULTS_PATH) -> dict:
    """Run every search and write the frozen results (existing entries of other jobs are kept)."""
    from study.background import map_forked

    jobs = [(c, p, k, s) for s in seeds for k in conditions for c in controllers for p in ("vertical", "horizontal")]
    # The slowest first (ANFSMC), so the two workers finish together.
    jobs.sort(key=lambda job: -registry.controller(job[0]).cost_per_draw)      # the dearest first
    import sys

    from study.progress import Progress

    frozen = load_frozen(path) if path.exists() else {}
    meter = Progress("tuning searches", len(jobs), stream=sys.stderr, indent="")
    done = 0

    def finished(_: int, outcome) -> None:      # written as each search ends: an interrupted run keeps them
        nonlocal done
        (seed, condition, controller, plane), result = outcome
        frozen.setdefault(seed, {}).setdefault(condition, {}).setdefault(controller, {})[plane] = result
        print(json.dumps({"seed": seed, "condition": condition, "controller": controller, "plane": plane,
                          "objective": result["objective"], "evaluations": result["evaluations"],
                          "wall_time_s": result["wall_time_s"]}), flush=True)
        _write(frozen, path)
        done += 1
        meter.update(done)

    map_forked(_job, jobs, processes, on_result=finished)
    return frozen


def _write(frozen: Mapping, path: Path) -> None:
    ordered = {seed: {condition: {controller: dict(sorted(frozen[seed][condition][controller].items()))
                                  for controller in sorted(frozen[seed][condition])}
                      for condition in sorted(frozen[seed])} for seed in sorted(frozen)}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(ordered, indent=1, sort_keys=False) + "\n")
    tmp.replace(path)


def load_frozen(path: Path = RESULTS_PATH) -> dict:
    """The frozen tuning results ``{seed: {condition: {controller: {plane: record}}}}``."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no frozen tuning results; run python -m study.paper.tuning --search") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of seeds, got {type(data).__name__}")
    return data


def tuned_parameters(condition: str, controller: str, seed: int = SEEDS[0], frozen: Mapping | None = None
                     ) -> dict[str, dict[str, float]]:
    """``{plane: {parameter: value}}`` of a frozen tuning."""
    frozen = frozen if frozen is not None else load_frozen()
    try:
        entry = frozen[str(seed)][condition][controller]
    except KeyError:
        raise KeyError(f"no frozen tuning for seed {seed}, condition {condition!r}, controller {controller!r}; "
                       f"run python -m study.paper.tuning --search") from None
    return {plane: dict(entry[plane]["parameters"]) for plane in ("vertical", "horizontal")}


def tuning_section(frozen: Mapping | None = None, seed: int = SEEDS[0]) -> dict:
    """``tuning[condition][controller]`` = {evaluations, objective, parameters, seed} (planes summed/merged)."""
    frozen = frozen if frozen is not None else load_frozen()
    section = {}
    for condition, by_controller in frozen[str(seed)].items():
        section[condition] = {}
        for controller, planes in by_controller.items():
            section[condition][controller] = {
                "evaluations": sum(planes[p]["evaluations"] for p in ("vertical", "horizontal")),
                "evaluations_per_plane": {p: planes[p]["evaluations"] for p in ("vertical", "horizontal")},
                "objective": sum(planes[p]["objective"] for p in ("vertical", "horizontal")),
                "objective_per_plane": {p: planes[p]["objective"] for p in ("vertical", "horizontal")},
                "start_objective_per_plane": {p: planes[p]["start_objective"] for p in ("vertical", "horizontal")},
                "parameters": {p: planes[p]["parameters"] for p in ("vertical", "horizontal")},
                "seed": int(seed),
            }
            for key in ("start_parameters", "bounds", "best_objective_trace", "on_bound",
                        "all_evaluations_failed"):
                section[condition][controller][key] = {p: planes[p].get(key) for p in ("vertical", "horizontal")}
            section[condition][controller]["tuned_parameter_count"] = {
                p: len(parameter_space(controller, p)) for p in ("vertical", "horizontal")}
            section[condition][controller]["seeds_giving_other_tunings"] = _seeds_differing(
                frozen, condition, controller, seed)
    return section


def _seeds_differing(frozen: Mapping, condition: str, controller: str, seed: int) -> dict[str, list[int]]:
    """Per plane, the other seeds of ``frozen`` whose tuned parameters differ from ``seed``'s."""
    base = frozen[str(seed)][condition][controller]
    differing: dict[str, list[int]] = {}
    for plane in ("vertical", "horizontal"):
        differing[plane] = sorted(int(other) for other, by_condition in frozen.items() if other != str(seed)
                                  and controller in by_condition.get(condition, {})
                                  and by_condition[condition][controller][plane]["parameters"] != base[plane]["parameters"])
    return differing


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m study.paper.tuning", description=plain_text(__doc__.splitlines()[0]))
    parser.add_argument("--search", action="store_true",
                        help="rerun every search and rewrite study/paper/tuning_results.json (about 7 min on 2 cores)")
    parser.add_argument("--controller", action="append", choices=CONTROLLERS, default=[])
    parser.add_argument("--condition", action="append", choices=("paper", "realistic"), default=[])
    parser.add_argument("--seed", action="append", type=int, default=[])
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--results", type=Path, default=RESULTS_PATH,
                        help="frozen results file to write (--search) or check (default: %(default)s)")
    args = parser.parse_args(argv)
    controllers = tuple(args.controller) or CONTROLLERS
    conditions = tuple(args.condition) or ("paper", "realistic")
    seeds = tuple(args.seed) or SEEDS
    if args.search:
        run_search(controllers, conditions, seeds, processes=args.processes, path=args.results)
        return 0
    from study.paper.conditions import CONDITIONS

    frozen = load_frozen(args.results)
    worst = 0.0
    for seed in seeds:
        for condition in conditions:
            for controller in controllers:
                for plane, values in tuned_parameters(condition, controller, seed, frozen).items():
                    recorded = frozen[str(seed)][condition][controller][plane]["objective"]
                    now = evaluate(controller, plane, values, CONDITIONS[condition].fins)
                    worst = max(worst, abs(now - recorded) / max(1.0, abs(recorded)))
                    print(json.dumps({"seed": seed, "condition": condition, "controller": controller,
                                      "plane": plane, "recorded": recorded, "now": now}))
    print(f"largest relative difference from the recorded objective: {worst:.3g}")
    return 0 if worst <= 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
