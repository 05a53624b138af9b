"""Disturbances as systems of the Diagram (item 3 of :mod:`study.montecarlo.robustness`, re-exported there).

An ocean current block (constant and slowly varying, horizontal and
vertical), band-limited measurement noise on depth and heading inserted
between the vehicle and its consumers, and a slower fin servo (rate limit),
each a block of the Diagram, on the nominal 3D mission, simulated by Drake's
``Simulator`` (the loop composed into one ``SymbolicVectorSystem``).  The same
systems compile into the Monte Carlo batch (``python -m study.monte_carlo
--disturbance NAME``).  Every controller flies the set-up of the robustness
study (:mod:`study.paper.setups`): the ledger's tuned controllers of one condition,
with their outer gains and that condition's fins; the fin-rate cases replace
the fins' rate limit only.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from aurv_drake.fast.monte_carlo import METRIC_NAMES, metrics_from_series, safety_bounds_function
from aurv_drake.loops.scenarios import CircleScenario
from study.montecarlo.missions import (DEFAULT_SEED, SUCCESS_BOUNDS, finite_or_none, metric_spec,
                                       mission_scenarios, mission_success)
from study.montecarlo.names import CONTROLLERS
from study.paper.setups import as_condition_setup

__all__ = ["DisturbanceCase", "DISTURBANCE_CASES", "disturbed_circle_loop", "simulate_loop", "disturbance_runs",
           "disturbance_section"]


@dataclass(frozen=True)
class DisturbanceCase:
    """One disturbance case of the 3D mission (our choice of magnitudes; the paper has none).

    ``current`` is a :class:`~aurv_drake.model.disturbances.CurrentSettings` (or None),
    ``noise_std`` the (depth [m], heading [rad]) standard deviations of the
    band-limited measurement noise (or None), ``fin_rate_rad_s`` the fin
    servo's rate limit (None: the set-up's fins, 0.2 rad/s under the
    ``realistic`` condition).
    """

    name: str
    description: str
    current: object = None
    noise_std: tuple[float, float] | None = None
    fin_rate_rad_s: float | None = None

    def applied(self, scenario, noise_seed: int = DEFAULT_SEED) -> tuple:
        """``(scenario with the case's fin rate, current settings, noise settings or None)``."""
        from aurv_drake.model.disturbances import NoiseSettings

        if self.fin_rate_rad_s is not None:
            scenario = replace(scenario, fins=replace(scenario.fins, max_rate_rad_s=self.fin_rate_rad_s))
        noise = None if self.noise_std is None else NoiseSettings(
            std=(self.noise_std[1], self.noise_std[0]), indices=(5, 8), seed=noise_seed)
        return scenario, self.current, noise


def _disturbance_cases() -> tuple[DisturbanceCase, ...]:
    from aurv_drake.model.disturbances import CurrentSettings

    constant = CurrentSettings(constant=(0.2, 0.2, 0.0))
    varying = CurrentSettings(constant=(0.2, 0.2, 0.05), amplitude=(0.1, 0.1, 0.05), period_s=300.0)
    return (
        DisturbanceCase("none", "no disturbance (nominal Fig. 9)"),
        DisturbanceCase("current_constant", "constant current 0.28 m/s towards north-east", current=constant),
        DisturbanceCase("current_varying", "current (0.2, 0.2, 0.05) m/s + (0.1, 0.1, 0.05) m/s sinusoid of "
                        "period 300 s, horizontal and vertical", current=varying),
        DisturbanceCase("sensor_noise", "depth noise 0.1 m and heading noise 0.01 rad (std), band-limited to 1 Hz",
                        noise_std=(0.1, 0.01)),
        DisturbanceCase("fin_rate_limit", "fin servo rate limit 0.05 rad/s instead of 0.2 rad/s",
                        fin_rate_rad_s=0.05),
        DisturbanceCase("combined", "varying current + sensor noise + 0.05 rad/s fin rate", current=varying,
                        noise_std=(0.1, 0.01), fin_rate_rad_s=0.05),
    )


#: The disturbance cases of :func:`disturbance_section`.
DISTURBANCE_CASES = _disturbance_cases()


def disturbed_circle_loop(case: DisturbanceCase, controller, scenario: CircleScenario | None = None,
                          parameters=None, noise_seed: int | None = None):
    """The Fig. 9 loop with the disturbances of ``case`` as Drake systems.

    * current: an :class:`~aurv_drake.model.disturbances.OceanCurrent_` ``current``
      driving the vehicle's ``current`` input;
    * sensor noise: a :class:`~aurv_drake.model.disturbances.MeasurementNoise_`
      ``sensor_noise`` between ``vehicle.state`` and the plane selector
      (noise on ψ, index 5, and z, index 8);
    * fin rate: the scenario's :class:`~aurv_drake.model.controllers.FinLimits`.

    Returns
    -------
    ScenarioLoop
        ``series`` names as in the Fig. 9 loop; ``depth`` is the true depth
        (``vehicle.state``), not the measured one.
    """
    from aurv_drake.loops.diagrams import scenario_loop

    scenario, current, noise = case.applied(scenario or CircleScenario(),
                                            DEFAULT_SEED if noise_seed is None else noise_seed)
    return scenario_loop(scenario, controller, parameters, current=current, noise=noise)


def simulate_loop(loop, *, check_interval_s: float = 5.0) -> dict:
    """Run a ScenarioLoop's compiled loop as the fast path does (:func:`aurv_drake.simulation.run_compiled`:
    its mission kernel or Drake's ``Simulator``, the same samples).

    The scenario's integrator settings; health checks every
    ``check_interval_s`` on the scenario's safety bounds.

    Returns
    -------
    dict
        ``{"time", "series", "failed", "failure_time", "steps"}``; a run that
        left the bounds stops there (``failed`` True).
    """
    from aurv_drake.fast.compiled import compile_loop
    from aurv_drake.simulation import chunk_ends, run_compiled

    scenario = loop.scenario
    compiled = compile_loop(loop)
    valid = safety_bounds_function(compiled, scenario.bounds)
    times, states, outcome = run_compiled(compiled, scenario, chunk_ends(scenario.duration_s, check_interval_s),
                                          lambda x, t, steps: not valid(x.reshape(-1, 1))[0])
    failed = outcome.stopped_at is not None or outcome.error is not None
    failure_time = outcome.stopped_at if outcome.stopped_at is not None else outcome.error_time
    outputs = compiled.outputs(times, states)
    series = {name: np.broadcast_to(np.asarray(outputs[port][index], dtype=float), times.shape).copy()
              for name, (port, index) in loop.series.items()}
    return {"time": times, "series": series, "failed": failed, "failure_time": failure_time,
            "steps": outcome.steps}


def disturbance_runs(setup, *, quick: bool = False, cases: Sequence[DisturbanceCase] = DISTURBANCE_CASES,
                     controllers: Sequence[str] = CONTROLLERS) -> dict:
    """``{case name: {controller: run dict of simulate_loop}}`` on the nominal vehicle.

    Each controller flies as ``setup`` has it (a :class:`study.paper.setups.ConditionSetup` or a condition
    name): its inner controller and, in the circle scenario, its tuned outer gains, corrected-law flag and
    the condition's fins; a case's fin rate limit then replaces the fins' rate.
    """
    setup = as_condition_setup(setup)
    mission = mission_scenarios(quick)["fig9_circle_3d"]
    runs = {}
    for case in cases:
        runs[case.name] = {}
        for controller in controllers:
            scenario = setup.scenario(mission, controller)
            runs[case.name][controller] = simulate_loop(disturbed_circle_loop(case, setup[controller].spec, scenario))
    return runs


def disturbance_section(setup, *, quick: bool = False, runs: dict | None = None) -> dict:
    """Metrics of the 3D mission per disturbance case and controller (Drake ``Simulator``).

    Returns
    -------
    dict
        ``{"condition", "cases": {name: {"description", "blocks", "controllers": {controller:
        {"completed", "failure_time_s", "cross_track_rms_after_transient_m", "depth_iae", "control_energy",
        "max_depth_error_after_transient_m", "success", "gains", "outer_gains", ...}}}}, "success_bounds", ...}``;
        each controller's entry also holds the record of what it flew (:func:`study.paper.setups.setup_record`).
    """
    setup = as_condition_setup(setup)
    runs = runs if runs is not None else disturbance_runs(setup, quick=quick)
    scenario = mission_scenarios(quick)["fig9_circle_3d"]
    spec = metric_spec(scenario)
    cases = {}
    for case in DISTURBANCE_CASES:
        if case.name not in runs:
            continue
        blocks = (["current (OceanCurrent)"] if case.current is not None else []) + \
                 (["sensor_noise (MeasurementNoise)"] if case.noise_std is not None else []) + \
                 ([f"stern_servo, rudder_servo (FinServo, {case.fin_rate_rad_s:g} rad/s)"]
                  if case.fin_rate_rad_s is not None else [])
        entry = {"description": case.description, "blocks": blocks, "controllers": {}}
        for controller, run in runs[case.name].items():
            values = metrics_from_series(run["time"], run["series"], spec) if not run["failed"] else {}
            draws = {key: np.array([values.get(key, np.nan)]) for key in METRIC_NAMES}
            draws["failed"] = np.array([run["failed"]])
            entry["controllers"][controller] = {
                "completed": not run["failed"],
                "failure_time_s": None if not run["failed"] else float(run["failure_time"]),
                "cross_track_rms_after_transient_m": finite_or_none(values.get("cross_track_rms_after_transient_m", np.nan)),
                "depth_iae": finite_or_none(values.get("depth_iae", np.nan)),
                "control_energy": finite_or_none(values.get("control_energy", np.nan)),
                "max_depth_error_after_transient_m": finite_or_none(values.get("window_depth_error_max_m", np.nan)),
                "success": bool(mission_success("fig9_circle_3d", draws, SUCCESS_BOUNDS)[0]),
                "integrator_steps": int(run["steps"]),
                **setup.record(controller),
            }
        cases[case.name] = entry
    return {"condition": setup.condition, "mission": scenario.name, "duration_s": scenario.duration_s,
            "simulator": "Drake Simulator, the Diagram with its disturbance systems compiled into one "
                         "SymbolicVectorSystem (the scenario's RK3 settings)",
            "success_bounds": SUCCESS_BOUNDS.describe()["fig9_circle_3d"], "cases": cases}
