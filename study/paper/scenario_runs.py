"""Every scenario with every controller, and its metrics (moved out of :mod:`aurv_drake.simulation`).

:func:`scenario_runs` runs each scenario of
:func:`~aurv_drake.loops.scenarios.default_scenarios` with the proposed gains, the
printed gains and any extra controllers; :func:`scenarios_section` turns the
runs into a JSON-ready table of :func:`aurv_drake.loops.mission_metrics.scenario_metrics`.
(The study's own ``scenarios`` section, per condition, is
:func:`study.reproduce.scenarios_section`.)
"""

from __future__ import annotations

from typing import Mapping

from aurv_drake.loops.diagrams import ControllerSpec, gain_controllers
from aurv_drake.loops.scenarios import default_scenarios
from aurv_drake.simulation import SimulationError, SimulationResult, paper_gains, simulate

__all__ = ["scenario_runs", "scenarios_section"]


def scenario_runs(gains: Mapping[str, object], extra_controllers: Mapping[str, ControllerSpec] | None = None,
                  scenarios: Mapping[str, object] | None = None, include_paper_gain: bool = True,
                  fast: bool = True) -> dict[str, dict[str, SimulationResult | SimulationError]]:
    """Run every scenario with every controller.

    Parameters
    ----------
    gains : ``{"vertical": K_v, "horizontal": K_h}`` of the proposed design (label ``"proposed"``).
    extra_controllers : ``{label: controller spec}`` (e.g. ``{"anfsmc": factory}``).
    scenarios : ``{name: scenario}`` (default: :func:`~aurv_drake.loops.scenarios.default_scenarios`).
    include_paper_gain : add the printed gains as ``"paper_gain"``.

    Returns
    -------
    ``{scenario name: {label: SimulationResult or the SimulationError it raised}}``
    (a failed run is recorded as its exception, never as data).
    """
    controllers: dict[str, ControllerSpec] = {"proposed": gain_controllers(gains)}
    if include_paper_gain:
        controllers["paper_gain"] = gain_controllers(paper_gains())
    controllers.update(extra_controllers or {})
    scenarios = scenarios or default_scenarios()
    runs: dict[str, dict] = {}
    for name, scenario in scenarios.items():
        runs[name] = {}
        for label, controller in controllers.items():
            try:
                runs[name][label] = simulate(scenario, controller, label=label, fast=fast)
            except SimulationError as error:
                runs[name][label] = error
    return runs


def scenarios_section(gains: Mapping[str, object], extra_controllers: Mapping[str, ControllerSpec] | None = None,
                      scenarios: Mapping[str, object] | None = None, runs=None) -> dict:
    """Metrics of every scenario and controller (the study's ``scenarios`` section).

    Returns
    -------
    ``{"fig5_depth_steps": {"proposed": {metric: value}, "paper_gain": {...}, ...}, ...,
    "fig9_circle_3d": {...}}``; a failed run gives ``{"failed": True, "error": message}``.
    Pass ``runs`` (from :func:`scenario_runs`) to reuse simulations, e.g. for the figures.
    """
    from aurv_drake.loops.mission_metrics import scenario_metrics

    runs = runs if runs is not None else scenario_runs(gains, extra_controllers, scenarios)
    section = {}
    for name, by_controller in runs.items():
        section[name] = {}
        for label, run in by_controller.items():
            if isinstance(run, Exception):
                section[name][label] = {"failed": True, "error": str(run)}
            else:
                section[name][label] = dict(scenario_metrics(run), failed=False)
    return section
