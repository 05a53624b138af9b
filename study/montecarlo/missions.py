"""The robustness study's missions, what counts as their success, and the seed of its draws.

Shared by the Monte Carlo and the sweep (:mod:`study.montecarlo.robustness`), the disturbance runs
(:mod:`study.montecarlo.disturbances`), the Monte Carlo CLI (:mod:`study.monte_carlo`) and the report
set-ups (:func:`study.paper.setups.report_scenarios`); it imports none of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from aurv_drake.fast.monte_carlo import MetricSpec
from aurv_drake.loops.scenarios import CircleScenario, DepthStepsScenario, YawStepsScenario

__all__ = ["DEFAULT_SEED", "SETTLE_WINDOW_S", "SuccessBounds", "SUCCESS_BOUNDS", "mission_scenarios",
           "sweep_scenarios", "metric_spec", "mission_success", "finite_or_none"]

#: Seed of the study's draws (the paper's article number).
DEFAULT_SEED = 20230277
#: Settling windows of the depth-step mission: the last 20 s of each step (ending 1 s before
#: the next command, so the switching sample is not counted).
SETTLE_WINDOW_S = 20.0


@dataclass(frozen=True)
class SuccessBounds:
    """What counts as a successful mission (our choice; the paper states no requirement).

    Every run must complete: no |θ|, depth or |q|, |r| abort of
    :class:`~aurv_drake.loops.scenarios.SafetyBounds`.  In addition:

    * 3D circle: cross-track RMS after the transient <= ``cross_track_rms_after_transient_m``
      and |z - z_D| <= ``circle_depth_error_m`` at every sample after it;
    * depth steps: |z - z_D| <= ``settled_depth_error_m`` over the last
      :data:`SETTLE_WINDOW_S` of every step (the step has settled).
    """

    cross_track_rms_after_transient_m: float = 2.0
    circle_depth_error_m: float = 0.5
    settled_depth_error_m: float = 0.2

    def describe(self) -> dict:
        """JSON-ready statement of the bounds."""
        return {
            "all_missions": "completed: no abort on |pitch| <= 80 deg, -5 m <= depth <= 200 m, |q|, |r| <= 2 rad/s",
            "fig9_circle_3d": f"cross-track RMS after the transient <= {self.cross_track_rms_after_transient_m:g} m "
                              f"and max |depth error| after the transient <= {self.circle_depth_error_m:g} m",
            "fig5_depth_steps": f"max |depth error| over the last {SETTLE_WINDOW_S:g} s of every step "
                                f"<= {self.settled_depth_error_m:g} m",
        }


SUCCESS_BOUNDS = SuccessBounds()


def mission_scenarios(quick: bool = False) -> dict[str, object]:
    """The Monte Carlo missions ``{name: scenario}``; ``quick`` shortens them to 120 s."""
    circle, depth = CircleScenario(), DepthStepsScenario()
    if quick:
        circle = replace(circle, duration_s=120.0, transient_s=60.0)
        depth = replace(depth, duration_s=120.0, depth_steps=((0.0, 60.0, 4.0), (60.0, 120.0, 8.0)))
    return {circle.name: circle, depth.name: depth}


def metric_spec(scenario) -> MetricSpec:
    """The :class:`~aurv_drake.fast.monte_carlo.MetricSpec` of a mission scenario."""
    if isinstance(scenario, CircleScenario):
        return MetricSpec(scenario.duration_s, scenario.transient_s,
                          ((scenario.transient_s, scenario.duration_s),))
    if isinstance(scenario, DepthStepsScenario):
        windows = tuple((max(start, end - SETTLE_WINDOW_S), end - 1.0) for start, end, _ in scenario.depth_steps)
        return MetricSpec(scenario.duration_s, 0.0, windows)
    return MetricSpec(scenario.duration_s)


def sweep_scenarios(quick: bool = False) -> dict[str, object]:
    """The sweep's nonlinear missions ``{plane: scenario}`` (depth steps, yaw steps; ``quick``: 120 s), before
    the set-up's outer gains and fins are applied."""
    depth, yaw = DepthStepsScenario(), YawStepsScenario()
    if quick:
        depth = replace(depth, duration_s=120.0, depth_steps=((0.0, 60.0, 4.0), (60.0, 120.0, 8.0)))
        yaw = replace(yaw, duration_s=120.0, heading_steps=((0.0, 60.0, 0.5), (60.0, 120.0, 1.0)))
    return {"vertical": depth, "horizontal": yaw}


def finite_or_none(value) -> float | None:
    """``value`` as a float, None if it is not finite (JSON has no NaN)."""
    value = float(value)
    return value if math.isfinite(value) else None


def mission_success(mission: str, draws: Mapping[str, np.ndarray], bounds: SuccessBounds) -> np.ndarray:
    """Per draw: did the run complete and meet ``bounds`` on ``mission`` (:class:`SuccessBounds`)."""
    ok = ~np.asarray(draws["failed"], dtype=bool)
    with np.errstate(invalid="ignore"):
        if mission == "fig9_circle_3d":
            ok &= draws["cross_track_rms_after_transient_m"] <= bounds.cross_track_rms_after_transient_m
            ok &= draws["window_depth_error_max_m"] <= bounds.circle_depth_error_m
        elif mission == "fig5_depth_steps":
            ok &= draws["window_depth_error_max_m"] <= bounds.settled_depth_error_m
    return ok
