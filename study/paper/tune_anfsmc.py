"""Tune the ANFSMC baseline (issue 5): ``python -m study.paper.tune_anfsmc``.

The paper prints no gains for its comparison controller (ref. [40]), so the
gains of :class:`aurv_drake.model.anfsmc.AnfsmcGains` are tuned here, by a
documented and deterministic procedure, on scenarios that are **none** of the
paper's Figs. 5-9:

* diving (``depth_steps``): depth steps 0 -> 5 m at t = 0 and -> 2 m at
  t = 150 s, 300 s (Fig. 5 steps 4 -> 8 -> 6 m every 200 s; Fig. 6 is a sine);
* steering, two scenarios whose costs are added:
  ``heading_steps``, heading steps 0 -> 0.6 rad at t = 0 and -> -0.3 rad at
  t = 120 s, 240 s (Fig. 7: steps of 0.2, 0.4, 0.3 rad every 200 s), and
  ``line_following``, the guidance of eqs. (35)-(36) on a straight line
  through the origin at 0.3 rad (x = c cos 0.3, y = c sin 0.3) from
  (0, 15) m heading north (14 m to starboard of the line, a turn to port
  of 0.6 rad to begin with), 150 s (Figs. 8, 9 follow the Table 4 quartic
  and the circle, both turning to starboard).
  Heading steps alone let the search pick gains that fail under the
  guidance loop (a sway-yaw spin on the Fig. 8 start); the line exercises
  that loop on a path that is not the paper's.

Each closed loop is the proposed controller's, with the ANFSMC in place of the
state feedback: the same outer backstepping loops (θ_G, K_p, K_ψ of
:mod:`aurv_drake.loops.scenarios`), the same fin servo and limits
(:class:`~aurv_drake.model.controllers.FinLimits`), built by
:mod:`aurv_drake.loops.diagrams` and integrated on the fast path (one
``SymbolicVectorSystem``, Drake ``Simulator``, the scenario's integrator
settings and health checks: :func:`aurv_drake.simulation.simulate`, as for
the figures).  The controller always uses the *nominal* model; the plant is the
nominal one and each of the four ±10 % polytope corners of the plane's two
added-mass coefficients (Tables 2 and 3), so the baseline is tuned for the
same uncertainty the proposed design is robust to.

Objective (per plane, smaller is better), the mean over the five plants of

    J = (1/T) ∫ e² dt / e_0²  +  ρ_E (1/T) ∫ δ² dt / δ_max²  +  ρ_R (1/T) ∫ δ̇² dt / δ̇_max²

with e the outer tracking error (depth error z - z_D, e_0 = 1 m; heading
error ψ - ψ_D, e_0 = 0.1 rad; cross-track error y_f/t, e_0 = 10 m), δ the fin angle after the servo, δ_max and
δ̇_max its angle and rate limits, ρ_E = :data:`CONTROL_WEIGHT` (control
energy) and ρ_R = :data:`RATE_WEIGHT` (fin activity: without it the search
prefers a thin boundary layer whose fin keeps oscillating, which the paper's
"smooth control input" rules out).  δ̇ is the servo's own rate
clip((clip(δ_cmd) - δ)/τ, ±δ̇_max) at the samples, not a difference of
samples.  A run that diverges, leaves the scenario's safety bounds or stalls
the integrator scores :data:`FAILURE_COST`.

Search, on the logarithms of the eight gains of
:class:`~aurv_drake.model.anfsmc.ChannelGains` in the box :data:`aurv_drake.model.anfsmc_search.SEARCH_BOX`
(ϑ_max is fixed at the fin limit: a correction beyond the fin's travel is
meaningless):

1. :data:`SEARCH_START`, :data:`PREVIOUS_TUNING` (the gains tuned by the
   previous revision of this procedure, at coarser integrator settings)
   and :data:`SOBOL_POINTS` points of a scrambled Sobol sequence
   (``scipy.stats.qmc.Sobol``, seed :data:`SEED`);
2. Nelder-Mead (``scipy.optimize.minimize``, at most :data:`NELDER_MEAD_EVALUATIONS`
   evaluations) from the best of them.

Everything is deterministic (fixed seed, deterministic integrator), so
``python -m study.paper.tune_anfsmc --search`` reproduces the values frozen in
:data:`aurv_drake.model.anfsmc.TUNED_PITCH` / :data:`~aurv_drake.model.anfsmc.TUNED_YAW`;
without ``--search`` it only evaluates the frozen gains (and, for scale, the
proposed and the paper's printed state feedback gains on the same tuning
scenarios) and prints the objective.  The search takes about 10 minutes per
plane (about 182 evaluations of 5 or 10 closed loops).

Result (J, smaller is better; same scenarios, plants and objective):

=========================  ==========  ============
controller                 vertical    horizontal
=========================  ==========  ============
ANFSMC, frozen gains       0.7048      2.1265
proposed (robust SDP K)    0.9641      2.2958
paper's printed K          2.4840      diverges
ANFSMC, search start       1.0294      186.4
=========================  ==========  ============
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from aurv_drake.model.anfsmc import AnfsmcGains, ChannelGains, anfsmc_controller_factory
from aurv_drake.model.anfsmc_search import SEARCH_BOX, SEARCH_START

from aurv_drake.model.controllers import FinLimits
from aurv_drake.loops.diagrams import ControllerSpec, gain_controllers
from aurv_drake.design.linearization import UNCERTAIN_COEFFICIENTS, VERTEX_ORDER
from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.loops.scenarios import DepthStepsScenario, IntegratorSettings, SplineScenario, YawStepsScenario
from aurv_drake.simulation import simulate
from aurv_drake.model import paper
from study.progress import plain_text

__all__ = ["TUNING_SCENARIOS", "TUNING_INTEGRATOR", "CONTROL_WEIGHT", "RATE_WEIGHT", "SEARCH_START", "PREVIOUS_TUNING",
           "PLANE_SCENARIOS", "ERROR_SERIES", "FAILURE_COST", "SEARCH_BOX", "SEED", "RECORDED_COST", "SOBOL_POINTS",
           "NELDER_MEAD_EVALUATIONS", "TuningResult", "tuning_plants", "run_tuning_scenario", "channel_cost",
           "objective", "tune_channel", "proposed_gains", "main"]

#: The tuning scenarios (none of Figs. 5-9; see the module docstring).  The integrator settings are
#: fixed here, not taken from the scenario defaults, so that the recorded J stays reproducible: an
#: accuracy of 1e-4 and 0.1 s samples keep J (and the fin rate in it) to about 1e-3 relative.
TUNING_INTEGRATOR = IntegratorSettings(scheme="runge_kutta3", target_accuracy=1e-4, max_step_s=0.5,
                                       sample_period_s=0.1)
TUNING_SCENARIOS = {
    "depth_steps": DepthStepsScenario(duration_s=300.0, depth_steps=((0.0, 150.0, 5.0), (150.0, 300.0, 2.0)),
                                      initial_depth_m=0.0, integrator=TUNING_INTEGRATOR),
    "heading_steps": YawStepsScenario(duration_s=240.0,
                                      heading_steps=((0.0, 120.0, 0.6), (120.0, 240.0, -0.3)),
                                      initial_heading_rad=0.0, integrator=TUNING_INTEGRATOR),
    "line_following": SplineScenario(duration_s=150.0, x_coefficients=(0.0, math.cos(0.3)),
                                     y_coefficients=(0.0, math.sin(0.3)), start_xy_m=(0.0, 15.0),
                                     initial_heading_rad=0.0, initial_path_parameter=0.0,
                                     integrator=TUNING_INTEGRATOR),
}
#: Tuning scenarios of each plane.
PLANE_SCENARIOS = {"vertical": ("depth_steps",), "horizontal": ("heading_steps", "line_following")}
#: (error series, its normalisation e_0 [m or rad]) of each tuning scenario.
ERROR_SERIES = {"depth_steps": ("depth_error", 1.0), "heading_steps": ("heading_error", 0.1),
                "line_following": ("cross_track_error", 10.0)}
#: (fin angle, fin command) series of each plane.
_FIN_SERIES = {"vertical": ("stern_angle", "stern_command"), "horizontal": ("rudder_angle", "rudder_command")}
#: Plant rate whose bound is checked on the samples.
_RATE_SERIES = {"vertical": "pitch_rate", "horizontal": "yaw_rate"}
#: Weight ρ_E of the normalised control energy (dimensionless).
CONTROL_WEIGHT = {"vertical": 1.0, "horizontal": 1.0}
#: Weight ρ_R of the normalised mean-square fin rate (dimensionless).
RATE_WEIGHT = {"vertical": 1.0, "horizontal": 1.0}
#: Cost of a diverged run (far above any stable run's).
FAILURE_COST = 1e3
#: Gains of the previous tuning revision (accuracy 1e-3, 0.5 s samples), a candidate of stage 1:
#: the objective has several local minima, and a Nelder-Mead run from the best Sobol point of
#: the current settings ends in a worse one (J = 0.7067 and 2.1444 against 0.7055 and 2.1314).
PREVIOUS_TUNING = {
    "vertical": ChannelGains(
        surface_slope=1.214888773485679, surface_boundary=0.4355320953555506,
        surface_rate_boundary=1.4790477851805355, switching_gain=0.4, adaptation_rate=0.0010000000000000002,
        consequent_bound=0.4, reference_filter_time=1.3879814679358042, reference_limit=0.649207984126883,
        surface_filter_time=1.7994081808558824),
    "horizontal": ChannelGains(
        surface_slope=4.1545804516892835, surface_boundary=0.01646373581116731,
        surface_rate_boundary=1.434377954672641, switching_gain=0.05019115331680626,
        adaptation_rate=0.07177529062268646, consequent_bound=0.4, reference_filter_time=0.7219741553609429,
        reference_limit=0.10973834923153677, surface_filter_time=0.3665064400563241),
}
#: J of the frozen gains as printed by ``--search`` (the search reproduces the gains bit for bit).
RECORDED_COST = {"vertical": 0.7048376206970612, "horizontal": 2.1265026582697097}
SEED = 20230207
SOBOL_POINTS = 32
NELDER_MEAD_EVALUATIONS = 150


# ---------------------------------------------------------------- plants
def tuning_plants(plane: str, percent: float = paper.UNCERTAINTY_PERCENT,
                  parameters: InfanteParameters | None = None) -> dict[str, InfanteParameters]:
    """Nominal plant and the four polytope corners of ``plane`` (±``percent`` on Tables 2/3 coefficients)."""
    base = parameters or InfanteParameters()
    names = UNCERTAIN_COEFFICIENTS[plane]
    plants = {"nominal": base}
    for index, signs in enumerate(VERTEX_ORDER[plane], start=1):
        plants[f"vertex_{index}"] = base.scaled({n: 1.0 + s * percent / 100.0 for n, s in zip(names, signs)})
    return plants


# ---------------------------------------------------------------- simulation
def run_tuning_scenario(name: str, controller: ControllerSpec, parameters: InfanteParameters | None = None,
                        scenario=None) -> dict[str, np.ndarray]:
    """Simulate tuning scenario ``name`` (a key of :data:`TUNING_SCENARIOS`) on the study's fast path.

    :func:`aurv_drake.simulation.simulate`, i.e. exactly how the figures are
    run (one ``SymbolicVectorSystem``, the scenario's integrator settings,
    its health checks).  ``scenario`` overrides the scenario data.

    Returns
    -------
    ``{"time", <error series>, <fin angle>, <fin command>, <plant rate>}`` sampled arrays.

    Raises
    ------
    aurv_drake.simulation.SimulationError
        (a ``RuntimeError``) if the run diverges, leaves the scenario's bounds or stalls the integrator.
    """
    scenario = scenario or TUNING_SCENARIOS[name]
    plane = "vertical" if scenario.plane == "vertical" else "horizontal"
    result = simulate(scenario, controller, parameters=parameters, label="tuning")
    return {"time": result.time, **{series: result[series] for series in (
        ERROR_SERIES[name][0], *_FIN_SERIES[plane], _RATE_SERIES[plane])}}


def channel_cost(name: str, run: Mapping[str, np.ndarray], fins: FinLimits | None = None) -> dict[str, float]:
    """Normalised ISE, control energy, fin activity and their weighted sum J of one run (module docstring)."""
    scenario = TUNING_SCENARIOS[name]
    plane = "vertical" if scenario.plane == "vertical" else "horizontal"
    fins = fins or scenario.fins
    error_name, error_scale = ERROR_SERIES[name]
    fin_name, command_name = _FIN_SERIES[plane]
    t, fin = run["time"], run[fin_name]
    duration = t[-1] - t[0]
    target = np.clip(run[command_name], -fins.max_angle_rad, fins.max_angle_rad)
    rate = np.clip((target - fin) / fins.time_constant_s, -fins.max_rate_rad_s, fins.max_rate_rad_s)
    ise = float(np.trapezoid(run[error_name] ** 2, t)) / duration / error_scale ** 2
    energy = float(np.trapezoid(fin ** 2, t)) / duration / fins.max_angle_rad ** 2
    activity = float(np.trapezoid(rate ** 2, t)) / duration / fins.max_rate_rad_s ** 2
    return {"ise": ise, "energy": energy, "fin_rate": activity,
            "cost": ise + CONTROL_WEIGHT[plane] * energy + RATE_WEIGHT[plane] * activity}


def _controller(plane: str, channel: ChannelGains) -> Callable[[str], object]:
    gains = AnfsmcGains(**{("pitch" if plane == "vertical" else "yaw"): channel})
    return anfsmc_controller_factory(gains)


def objective(plane: str, controller: ControllerSpec, plants: Mapping[str, InfanteParameters] | None = None
              ) -> dict[str, object]:
    """J of ``plane``: the sum over its tuning scenarios of the mean over the tuning plants.

    Returns
    -------
    ``{"cost": J, "runs": {scenario: {plant: {"ise", "energy", "fin_rate", "cost"[, "error"]}}}}``
    """
    plants = plants or tuning_plants(plane)
    runs, cost = {}, 0.0
    for name in PLANE_SCENARIOS[plane]:
        runs[name] = {}
        for label, parameters in plants.items():
            try:
                runs[name][label] = channel_cost(name, run_tuning_scenario(name, controller, parameters))
            except RuntimeError as error:
                runs[name][label] = {"ise": math.nan, "energy": math.nan, "fin_rate": math.nan,
                                     "cost": FAILURE_COST, "error": str(error)}
        cost += float(np.mean([v["cost"] for v in runs[name].values()]))
    return {"cost": cost, "runs": runs}


# ---------------------------------------------------------------- search
@dataclass(frozen=True)
class TuningResult:
    """Best gains of one channel and how they were found."""

    plane: str
    gains: ChannelGains
    cost: float
    evaluations: int
    wall_time_s: float


def _to_gains(z: np.ndarray, base: ChannelGains, box: Mapping[str, tuple[float, float]]) -> ChannelGains:
    values = {}
    for (name, (lo, hi)), zi in zip(box.items(), z):
        values[name] = float(np.clip(math.exp(zi), lo, hi))
    values["consequent_bound"] = max(base.consequent_bound, values["switching_gain"])
    return dataclasses.replace(base, **values)


def _to_vector(gains: ChannelGains, box: Mapping[str, tuple[float, float]]) -> np.ndarray:
    return np.array([math.log(float(np.clip(getattr(gains, n), lo, hi))) for n, (lo, hi) in box.items()])


def tune_channel(plane: str, start: ChannelGains | None = None, *, previous: ChannelGains | None = None,
                 sobol_points: int = SOBOL_POINTS,
                 nelder_mead_evaluations: int = NELDER_MEAD_EVALUATIONS, seed: int = SEED,
                 log: Callable[[str], None] | None = print) -> TuningResult:
    """Run the two-stage search of the module docstring for one plane."""
    from scipy.optimize import minimize
    from scipy.stats import qmc

    fin_limit = TUNING_SCENARIOS[PLANE_SCENARIOS[plane][0]].fins.max_angle_rad
    base = dataclasses.replace(start or SEARCH_START[plane], consequent_bound=fin_limit)
    box = SEARCH_BOX[plane]
    plants = tuning_plants(plane)
    lower = np.log([lo for lo, _ in box.values()])
    upper = np.log([hi for _, hi in box.values()])
    cache: dict[tuple, float] = {}
    started = time.perf_counter()

    def cost(z):
        z = np.clip(np.asarray(z, dtype=float), lower, upper)
        key = tuple(np.round(z, 10))
        if key not in cache:
            gains = _to_gains(z, base, box)
            cache[key] = objective(plane, _controller(plane, gains), plants)["cost"]
            if log:
                log(f"[{plane} {len(cache):4d}] J = {cache[key]:.6g}  "
                    + " ".join(f"{k}={v:.4g}" for k, v in gains.as_dict().items()))
        return cache[key]

    candidates = [_to_vector(base, box)]
    if previous is not None:
        candidates.append(_to_vector(previous, box))
    if sobol_points:
        sample = qmc.Sobol(d=len(box), scramble=True, seed=seed).random(sobol_points)
        candidates += list(lower + sample * (upper - lower))
    scores = [cost(z) for z in candidates]
    best = candidates[int(np.argmin(scores))]
    if nelder_mead_evaluations:
        simplex_step = 0.5  # half a log unit per coordinate (a factor of 1.65)
        simplex = [best] + [best + simplex_step * np.eye(len(best))[i] for i in range(len(best))]
        result = minimize(cost, best, method="Nelder-Mead",
                          options={"maxfev": nelder_mead_evaluations, "initial_simplex": np.array(simplex),
                                   "xatol": 1e-3, "fatol": 1e-6})
        if result.fun < min(scores):
            best = np.clip(result.x, lower, upper)
    best_gains = _to_gains(best, base, box)
    return TuningResult(plane=plane, gains=best_gains, cost=cost(best), evaluations=len(cache),
                        wall_time_s=time.perf_counter() - started)


# ---------------------------------------------------------------- command line
def proposed_gains() -> dict[str, np.ndarray]:
    """The proposed robust state feedback gains, as the study designs them (for scale only)."""
    from aurv_drake.simulation import proposed_gains as designed_gains

    return designed_gains(paper.UNCERTAINTY_PERCENT)


def _report(plane: str, label: str, controller: ControllerSpec) -> dict:
    result = objective(plane, controller)
    return {"controller": label, "plane": plane, "cost": result["cost"], "runs": result["runs"]}


def main(argv: Sequence[str] | None = None) -> int:
    """Evaluate (default) or re-tune (``--search``) the ANFSMC gains; prints JSON lines."""
    parser = argparse.ArgumentParser(description=plain_text(__doc__.splitlines()[0]))
    parser.add_argument("--search", action="store_true",
                        help="rerun the Sobol + Nelder-Mead search (a few minutes per plane)")
    parser.add_argument("--plane", choices=("vertical", "horizontal", "both"), default="both")
    parser.add_argument("--quiet", action="store_true", help="do not print every evaluation of the search")
    parser.add_argument("--no-reference", action="store_true",
                        help="do not evaluate the proposed and printed state feedback gains for scale")
    args = parser.parse_args(argv)
    planes = ("vertical", "horizontal") if args.plane == "both" else (args.plane,)
    frozen = AnfsmcGains()
    references = {} if args.no_reference else {
        "proposed": gain_controllers(proposed_gains()),
        "paper_gain": gain_controllers({"vertical": paper.VERTICAL["K"], "horizontal": paper.HORIZONTAL["K"]})}
    for plane in planes:
        channel = frozen.pitch if plane == "vertical" else frozen.yaw
        if args.search:
            result = tune_channel(plane, SEARCH_START[plane], previous=PREVIOUS_TUNING[plane],
                                  log=None if args.quiet else print)
            print(json.dumps({"plane": plane, "tuned": result.gains.as_dict(), "cost": result.cost,
                              "evaluations": result.evaluations, "wall_time_s": round(result.wall_time_s, 1)}))
        print(json.dumps(_report(plane, "anfsmc", _controller(plane, channel))))
        for label, controller in references.items():
            print(json.dumps(_report(plane, label, controller)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
