"""The two named study conditions, and the actuator grid of the verdict sensitivity.

The paper states no actuator: its simulations command the fins directly.
Every verdict of the study is therefore computed under two conditions:

* ``paper`` -- the paper's stated conditions: ideal fins (the fin angle is the
  commanded angle), only a saturation kept (±0.4 rad, our choice, recorded in
  the assumptions table);
* ``realistic`` -- a slow electric fin servo: first order with τ = 0.5 s,
  rate limit 0.2 rad/s, saturation ±0.4 rad (the first round's default,
  :class:`aurv_drake.model.controllers.FinLimits`).  We found no published servo
  data for INFANTE; these are typical of a small AUV's fin servo.

:data:`ACTUATOR_MODELS` and :data:`SATURATIONS` span the grid of the
sensitivity study (:mod:`study.paper.sensitivity`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from aurv_drake.model.controllers import IDEAL_FINS, FinLimits

__all__ = ["Condition", "CONDITIONS", "ACTUATOR_MODELS", "SATURATIONS", "with_fins", "condition_assumptions"]


@dataclass(frozen=True)
class Condition:
    """A named set of actuator settings under which every scenario is run.

    Attributes
    ----------
    name : ``"paper"`` or ``"realistic"``.
    fins : the fin actuator of every scenario of the condition.
    description : one line for the report.
    """

    name: str
    fins: FinLimits
    description: str

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description,
                "fins": dataclasses.asdict(self.fins), "fins_text": self.fins.describe()}


CONDITIONS: dict[str, Condition] = {
    "paper": Condition("paper", IDEAL_FINS,
                       "the paper's stated conditions: ideal fins (fin angle = commanded angle), "
                       "saturation ±0.4 rad kept"),
    "realistic": Condition("realistic", FinLimits(),
                           "a slow fin servo: first order τ = 0.5 s, rate limit 0.2 rad/s, saturation ±0.4 rad"),
}

#: Actuator models of the sensitivity grid: ``{label: (FinLimits at 0.4 rad, condition whose tuning is used)}``.
ACTUATOR_MODELS: dict[str, tuple[FinLimits, str]] = {
    "ideal": (IDEAL_FINS, "paper"),
    "servo τ = 0.1 s": (FinLimits(max_angle_rad=0.4, max_rate_rad_s=None, time_constant_s=0.1), "paper"),
    "servo τ = 0.5 s, 0.2 rad/s": (FinLimits(), "realistic"),
}
#: Fin saturations of the sensitivity grid [rad] (0.4 rad is the conditions' value).
SATURATIONS: tuple[float, ...] = (0.3, 0.4, 0.5)


def with_fins(scenario, fins: FinLimits):
    """``scenario`` with its actuator replaced (the integrator step is capped by a fast servo's τ)."""
    integrator = scenario.integrator
    if fins.time_constant_s is not None and fins.time_constant_s < integrator.max_step_s:
        integrator = dataclasses.replace(integrator, max_step_s=fins.time_constant_s)
    return dataclasses.replace(scenario, fins=fins, integrator=integrator)


def condition_assumptions() -> list[dict]:
    """Assumption records of the two conditions (report's assumptions table)."""
    paper = CONDITIONS["paper"].fins
    return [
        {"item": "condition 'paper': fin actuator", "paper": "not stated (fins commanded directly)",
         "ours": f"ideal, δ = clip(δ_cmd, ±{paper.max_angle_rad:g} rad) "
                 f"(±{math.degrees(paper.max_angle_rad):.0f}°)",
         "reason": "the paper's simulations state no servo, rate limit or saturation; a saturation is kept "
                   "because a real fin has a travel limit and unbounded fins make the comparison meaningless"},
        {"item": "condition 'realistic': fin actuator", "paper": "not stated",
         "ours": CONDITIONS["realistic"].fins.describe(),
         "reason": "no servo data for INFANTE was found; a slow electric fin servo typical of small AUVs, "
                   "the first round's choice, kept to show what actuator dynamics do to each verdict"},
    ]
