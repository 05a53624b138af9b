"""What the corrected laws' exact zeros depend on: the controller's own model of the plant.

The corrected laws (:mod:`aurv_drake.model.corrected`) add a trim feed-forward
computed from the *nominal* INFANTE model: the depth trim from W - B and
z_B B (eq. 8 at q = 0), the steady-turn rudder and sway from Y_v, Y_r, N_v,
N_r, Y_δr, N_δr (eqs. 17-18 at v̇ = ṙ = 0).  On a plant equal to that model
they hold the Fig. 9 circle and its depth to round-off; the added masses of
the paper's polytope do not enter an equilibrium, so its vertices change
nothing.  Here the plant departs from the controller's model in the
coefficients the trim does use, while the controller keeps the nominal ones:

* W - B × 1.04 and × 0.96: the ±4 % identification uncertainty stated for
  W - B (:class:`aurv_drake.model.parameters.InfanteParameters`);
* Y_v, N_v, N_δr × 1.1 and × 0.9: the paper's ±10 % level, on the
  coefficients of the steady turn instead of its added masses.

Each case flies the Fig. 9 circle with the study's tuned ``proposed`` and
``proposed_corrected`` controllers of each condition
(:func:`study.paper.paper_runs.controller_setups`), so the two laws are compared on
the same plants.
"""

from __future__ import annotations

from typing import Mapping

__all__ = ["CASES", "model_error_section"]

#: ``{label: {coefficient: factor on the plant}}`` (the controllers keep the nominal model).
CASES: dict[str, dict[str, float]] = {
    "W - B × 1.04": {"weight_minus_buoyancy": 1.04},
    "W - B × 0.96": {"weight_minus_buoyancy": 0.96},
    "Y_v, N_v, N_δr × 1.1": {"Yv": 1.1, "Nv": 1.1, "Nds": 1.1},
    "Y_v, N_v, N_δr × 0.9": {"Yv": 0.9, "Nv": 0.9, "Nds": 0.9},
}
_CONTROLLERS = ("proposed", "proposed_corrected")
_METRICS = ("final_depth_error_m", "max_depth_error_after_transient_m", "cross_track_rms_after_transient_m",
            "final_cross_track_error_m")


def model_error_section(frozen: Mapping, conditions=("paper", "realistic"), quick: bool = False) -> dict:
    """The Fig. 9 circle under each case of :data:`CASES`, per condition, for both laws.

    Parameters
    ----------
    frozen : mapping
        The frozen tuning (:func:`study.paper.tuning.load_frozen`).
    conditions : sequence of str
        Conditions of :data:`study.paper.conditions.CONDITIONS`.
    quick : bool
        A 300 s circle instead of 600 s (tests).

    Returns
    -------
    dict
        ``{"mission", "duration_s", "cases": [{"case", "factors", "condition",
        "controllers": {controller: {metric: value} or {"failed": True, "error"}}}], "note"}``.
    """
    import dataclasses

    from aurv_drake.loops.mission_metrics import scenario_metrics
    from aurv_drake.model.parameters import InfanteParameters
    from aurv_drake.loops.scenarios import CircleScenario
    from aurv_drake.simulation import SimulationError, simulate
    from study.paper.conditions import CONDITIONS
    from study.paper.paper_runs import RunSetting, controller_setups, scenario_for
    from study.paper.tuning import SEEDS

    circle = CircleScenario()
    if quick:
        circle = dataclasses.replace(circle, duration_s=300.0)
    cases = []
    for condition in conditions:
        setting = RunSetting(condition=condition, fins=CONDITIONS[condition].fins, seed=SEEDS[0])
        setups = controller_setups(setting, frozen, _CONTROLLERS)
        for label, factors in CASES.items():
            plant = InfanteParameters().scaled(factors)
            runs = {}
            for controller, setup in setups.items():
                try:
                    run = simulate(scenario_for(circle, setup, setting.fins), setup.spec, parameters=plant,
                                   label=controller)
                except SimulationError as error:
                    runs[controller] = {"failed": True, "error": str(error)}
                    continue
                metrics = scenario_metrics(run)
                runs[controller] = {key: metrics[key] for key in _METRICS}
            cases.append({"case": label, "factors": dict(factors), "condition": condition, "controllers": runs})
    return {"mission": circle.name, "duration_s": circle.duration_s, "cases": cases,
            "note": "plant coefficients scaled as given; every controller keeps the nominal model "
                    "(the corrected laws' trim feed-forward included)"}
