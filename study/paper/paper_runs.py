"""The closed loops of Figs. 5-9 for every controller under one *setting*.

A :class:`RunSetting` fixes what the paper leaves open: the fin actuator, the
tuning (condition and seed of :mod:`study.paper.tuning`) and a common scale of the
tuned outer gains.  :func:`run_setting` then runs every scenario of Figs. 5-9
with every controller, each with its own tuned parameters:

* ``proposed``: the robust guaranteed-cost gain designed
  (:func:`aurv_drake.design.synthesis.design_robust_gain`, ±10 % polytope) with the
  tuned Q, and the tuned outer gains K_p, θ_G, K_ψ;
* ``proposed_corrected``: the same kind of design with its own tuning, the
  corrected yaw law r_D = ψ̇_D - K_ψ ψ_E and the trim feed-forward of
  :mod:`aurv_drake.model.corrected`;
* ``paper_gain``: the printed K of Section 5 with tuned outer gains;
* ``anfsmc``: the baseline with its tuned gains and outer gains.

For the robustness claim (the paper's ±10 % on the two coefficients of each
plane), the step scenarios (Figs. 5, 7) are also run at the four polytope
vertices of their plane for the subject controllers, giving
``worst_vertex_settling_time_s`` and ``worst_vertex_final_abs_error``.

The study's ``scenarios`` section (:func:`study.reproduce.scenarios_section`)
and the sensitivity grid (:mod:`study.paper.sensitivity`) both call
:func:`run_setting`; nothing here writes files.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Mapping, Sequence

import numpy as np

from aurv_drake.model import paper
from aurv_drake.model.controllers import FinLimits, PLANE_STATE_NAMES

__all__ = ["SCENARIO_CONTROLLERS", "SUBJECTS", "VERTEX_SCENARIOS", "DEPTH_APPROACH", "RunSetting",
           "ControllerSetup", "our_variants", "study_scenarios", "controller_setups", "external_setup", "scenario_for",
           "run_setting",
           "vertex_metrics"]

#: Every controller of the scenarios, in the report's order.
SCENARIO_CONTROLLERS = ("proposed", "proposed_corrected", "paper_gain", "anfsmc")
#: The controllers standing for the paper's method (subjects of the claims).
SUBJECTS = ("proposed", "paper_gain", "proposed_corrected")
#: Step scenarios also run at the polytope vertices, and the plane of each.
VERTEX_SCENARIOS = {"fig5_depth_steps": "vertical", "fig7_yaw_steps": "horizontal"}

#: Name of our variant of Fig. 9 that starts 2 m above the circle's depth (:func:`our_variants`).
DEPTH_APPROACH = "ours_fig9_depth_approach"


def our_variants() -> dict[str, object]:
    """Our variants of the paper's scenarios, run beside them for claims the paper's set-up cannot test.

    ``ours_fig9_depth_approach``: the Fig. 9 circle started 2 m above its
    depth (z = z_D - 2 m; z is positive down), so that "the time to reach the
    desired depth" and the stern-plane movement are measurable: the paper's
    Fig. 9 starts at the desired depth ([0, 0, 10], Section 5.2), where both
    are the same for every controller.
    """
    from aurv_drake.loops.scenarios import CircleScenario

    circle = CircleScenario()
    x, y, _ = circle.start_xyz_m
    return {DEPTH_APPROACH: dataclasses.replace(circle, start_xyz_m=(x, y, circle.depth_m - 2.0))}


def study_scenarios() -> dict[str, object]:
    """``{key: scenario}``: the paper's Figs. 5-9 (:func:`aurv_drake.loops.scenarios.default_scenarios`) and :func:`our_variants`."""
    from aurv_drake.loops.scenarios import default_scenarios

    return {**default_scenarios(), **our_variants()}


_OUTER_FIELDS = {"vertical": ("depth_gain_per_m", "approach_angle_rad"), "horizontal": ("heading_gain_per_s",)}
_MAX_APPROACH = 1.2   # rad: a scaled θ_G stays below the |θ| abort bound of the scenarios


@dataclass(frozen=True)
class RunSetting:
    """One point of the study's open choices.

    Attributes
    ----------
    condition : whose tuning is used (``"paper"`` or ``"realistic"``).
    fins : the fin actuator of every scenario.
    seed : tuning seed (:data:`study.paper.tuning.SEEDS`).
    gain_scale : factor on every tuned outer gain (K_p, θ_G, K_ψ).
    """

    condition: str
    fins: FinLimits
    seed: int
    gain_scale: float = 1.0


@dataclass(frozen=True)
class ControllerSetup:
    """A controller as run: inner controller spec, outer-gain overrides and the corrected-law flag."""

    label: str
    spec: object
    overrides: Mapping[str, float]
    corrected: bool
    gains: Mapping[str, list] | None     # state feedback gains per plane (None for ANFSMC)
    #: ANFSMC only: both channels' gains as flown (an :class:`aurv_drake.model.anfsmc.AnfsmcGains`), else None.
    anfsmc: object = None
    #: Corrected laws only: r_max of the yaw-rate reference limit as flown [rad/s], else None.
    max_yaw_rate: float | None = None
    #: An external controller only: its spec as :mod:`aurv_drake.loops.registry` resolves it in any
    #: process (a file's absolute path), else None.
    external: str | None = None
    #: An external controller only: the values of its tunables as flown (``{}``: the factory's defaults).
    values: Mapping[str, float] = dataclasses.field(default_factory=dict)
    #: Why a controller outside the ledger flies what it flies (its record's ``reason``), else None.
    reason: str | None = None


def external_setup(spec: str, overrides: Mapping[str, float], values: Mapping[str, float] | None = None
                   ) -> ControllerSetup:
    """An external controller (a spec of :mod:`aurv_drake.loops.registry`) as flown: its factory with
    ``values`` of its tunables (default: the factory's own defaults) and the outer gains ``overrides``
    (the study gives it the proposed controller's tuned ones, :func:`controller_setups`)."""
    from aurv_drake.loops import registry

    entry = registry.controller(spec)
    values = {k: float(v) for k, v in (values or {}).items()}
    return ControllerSetup(entry.name, entry.factory(values=values), dict(overrides), False, None,
                           external=entry.spec, values=values)


def controller_setups(setting: RunSetting, frozen: Mapping, controllers: Sequence[str] = SCENARIO_CONTROLLERS
                      ) -> dict[str, ControllerSetup]:
    """The tuned controllers of ``setting`` (see the module docstring).

    A controller may also be an external spec (``file.py:callable``, :mod:`aurv_drake.loops.registry`):
    it flies the proposed controller's tuned outer gains with its factory's defaults, keyed by the
    registry's short name of the spec."""
    from aurv_drake.loops import registry
    from study.paper.tuning import tuned_parameters

    setups = {}
    external = [name for name in controllers if name not in SCENARIO_CONTROLLERS and registry.is_spec(name)]
    if external:
        proposed = controller_setups(setting, frozen, ("proposed",))["proposed"]
        for spec in external:
            setup = external_setup(spec, proposed.overrides)
            setups[setup.label] = setup
    for label in controllers:
        if label in external:
            continue
        if label not in SCENARIO_CONTROLLERS:
            raise ValueError(f"unknown controller {label!r}; choose from {SCENARIO_CONTROLLERS} or an external spec")
        entry = registry.controller(label)
        tuned = tuned_parameters(setting.condition, label, setting.seed, frozen)
        overrides = {}
        for plane, fields in _OUTER_FIELDS.items():
            for name in fields:
                value = tuned[plane][name] * setting.gain_scale
                overrides[name] = min(value, _MAX_APPROACH) if name == "approach_angle_rad" else value
        values = {plane: {t.name: float(tuned[plane][t.name]) for t in entry.tunables_of(plane)}
                  for plane in _OUTER_FIELDS}
        values = {plane: own for plane, own in values.items() if own}
        spec = entry.factory(values=values) if values else entry.factory()
        setups[label] = ControllerSetup(label, spec, overrides, entry.corrected_laws, _flown_gains(entry, spec),
                                        anfsmc=_flown_anfsmc_gains(spec) if "anfsmc" in entry.reads else None,
                                        max_yaw_rate=values.get("horizontal", {}).get("max_yaw_rate_rad_s"))
    order = [registry.controller(name).name if name in external else name for name in controllers]
    return {name: setups[name] for name in order}


def _flown_gains(entry, spec) -> dict[str, list[float]] | None:
    """``{plane: K}`` that a state feedback (a controller that reads ``gains``) flies, read from each built
    system's gain parameter (numeric parameter 0); None for the others."""
    from aurv_drake.loops.diagrams import resolve_controller

    if "gains" not in entry.reads:
        return None
    return {plane: [float(k) for k in resolve_controller(spec, plane).CreateDefaultContext()
                    .get_numeric_parameter(0).CopyToVector()] for plane in _OUTER_FIELDS}


def _flown_anfsmc_gains(spec):
    """The :class:`~aurv_drake.model.anfsmc.AnfsmcGains` that the per-plane ANFSMC factories of ``spec`` fly, read
    from each built channel's gain parameter (numeric parameter 0, :data:`aurv_drake.model.anfsmc.GAIN_NAMES`)."""
    from aurv_drake.model.anfsmc import GAIN_NAMES, AnfsmcGains, ChannelGains

    channels = {}
    from aurv_drake.loops.diagrams import resolve_controller

    for plane, key in (("vertical", "pitch"), ("horizontal", "yaw")):
        values = resolve_controller(spec, plane).CreateDefaultContext().get_numeric_parameter(0).CopyToVector()
        channels[key] = ChannelGains(**{name: float(v) for name, v in zip(GAIN_NAMES, values)})
    return AnfsmcGains(**channels)


def scenario_for(scenario, setup: ControllerSetup, fins: FinLimits):
    """``scenario`` as run by ``setup`` under ``fins`` (outer gains, corrected law, actuator)."""
    from study.paper.conditions import with_fins

    names = {f.name for f in dataclasses.fields(scenario)}
    scenario = dataclasses.replace(scenario, **{k: v for k, v in setup.overrides.items() if k in names})
    if setup.corrected:
        from aurv_drake.model.corrected import corrected_scenario

        scenario = corrected_scenario(scenario)
    return with_fins(scenario, fins)


def vertex_metrics(scenario, setup: ControllerSetup, fins: FinLimits) -> dict:
    """Step-scenario metrics at the four ±10 % polytope vertices of its plane.

    Returns
    -------
    ``{"worst_vertex_settling_time_s": float or None, "worst_vertex_final_abs_error": float,
    "vertex_runs": [{"vertex", "settling_time_s", "final_abs_error"} or {"vertex", "failed", "error"}]}``
    """
    from aurv_drake.loops.mission_metrics import scenario_metrics
    from aurv_drake.simulation import SimulationError, simulate
    from study.paper.tune_anfsmc import tuning_plants

    plane = VERTEX_SCENARIOS[scenario.name]
    run_scenario = scenario_for(scenario, setup, fins)
    rows, settling, final = [], [], []
    for label, parameters in tuning_plants(plane, paper.UNCERTAINTY_PERCENT).items():
        if label == "nominal":
            continue
        try:
            metrics = scenario_metrics(simulate(run_scenario, setup.spec, parameters=parameters, label=setup.label))
        except SimulationError as error:
            rows.append({"vertex": label, "failed": True, "error": str(error)})
            settling.append(None)
            final.append(math.inf)
            continue
        rows.append({"vertex": label, "settling_time_s": metrics["settling_time_s"],
                     "final_abs_error": metrics["final_abs_error"]})
        settling.append(metrics["settling_time_s"])
        final.append(metrics["final_abs_error"])
    worst_settling = None if any(v is None for v in settling) else float(max(settling))
    worst_final = float(max(final))
    return {"worst_vertex_settling_time_s": worst_settling,
            "worst_vertex_final_abs_error": worst_final if math.isfinite(worst_final) else None,
            "vertex_runs": rows}


def run_setting(setting: RunSetting, frozen: Mapping, scenarios: Mapping[str, object] | None = None,
                controllers: Sequence[str] = SCENARIO_CONTROLLERS, *, vertices: bool = True,
                keep_runs: bool = False, extra_setups: Mapping[str, ControllerSetup] | None = None):
    """Every scenario (default: :func:`study_scenarios`) with every controller under ``setting``.

    ``extra_setups`` (``{label: ControllerSetup}``) fly after ``controllers`` (e.g. an external controller
    tuned by :mod:`study.compare`).  The subjects and every external controller also fly the step
    scenarios at the polytope vertices.

    Returns
    -------
    (metrics, runs, setups) : ``{scenario: {controller: metrics dict or {"failed": True, "error"}}}``,
    ``{scenario: {controller: SimulationResult or exception}}`` (empty unless ``keep_runs``), and the
    :class:`ControllerSetup` of each controller.
    """
    from aurv_drake.loops.mission_metrics import scenario_metrics
    from aurv_drake.simulation import SimulationError, simulate

    scenarios = scenarios or study_scenarios()
    setups = dict(controller_setups(setting, frozen, controllers), **(extra_setups or {}))
    metrics: dict = {}
    runs: dict = {}
    for name, scenario in scenarios.items():
        metrics[name], runs[name] = {}, {}
        for label, setup in setups.items():
            try:
                run = simulate(scenario_for(scenario, setup, setting.fins), setup.spec, label=label)
            except SimulationError as error:
                metrics[name][label] = {"failed": True, "error": str(error)}
                if keep_runs:
                    runs[name][label] = error
                continue
            entry = dict(scenario_metrics(run), failed=False)
            if vertices and name in VERTEX_SCENARIOS and (label in SUBJECTS or setup.external is not None):
                entry.update(vertex_metrics(scenario, setup, setting.fins))
            metrics[name][label] = entry
            if keep_runs:
                runs[name][label] = run
    return metrics, runs, setups
