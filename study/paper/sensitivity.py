"""How robust each verdict is to the choices the paper leaves open.

The paper states no actuator, no fin saturation, no outer gains (K_p, θ_G,
K_ψ) and, for its comparison controller, no gains.  Each claim's verdict is
recomputed over a grid of those choices, one choice varied at a time around
each of the two conditions of :mod:`study.paper.conditions` (base: the condition's
actuator, ±0.4 rad, the tuned outer gains, tuning seed
:data:`study.paper.tuning.SEEDS` [0]):

* actuator model: ideal, servo τ = 0.1 s (no rate limit), servo τ = 0.5 s with
  0.2 rad/s rate limit (:data:`study.paper.conditions.ACTUATOR_MODELS`);
* fin saturation: 0.3, 0.4, 0.5 rad (:data:`study.paper.conditions.SATURATIONS`);
* outer gains: every tuned K_p, θ_G, K_ψ scaled by :data:`GAIN_SCALES`;
* tuning seed: the three of :data:`study.paper.tuning.SEEDS` (re-tuned results).

Only the runs the claims read are made (the comparison controller, ANFSMC,
only on the scenarios it is compared on: Figs. 6, 8, 9).
The tuning (parameters of every controller) is that of the base condition,
except along the seed axis, so each point differs from its base in exactly one
choice.  For every claim and subject the section reports the fraction of the
grid in which the claim is reproduced, the choices that flip its verdict
against the base, and a headline class (:func:`headline_class`) from the
fraction f of grid points where the claim is reproduced:

==============================  ==========================================
``reproduced (robust)``         f = 1
``mostly reproduced``           2/3 ≤ f < 1
``mixed``                       1/3 ≤ f < 2/3
``rarely reproduced``           0 < f < 1/3
``not reproduced (robust)``     f = 0 and some check fails somewhere
``not distinguished (robust)``  every point "not distinguished" (ties)
``not distinguished``           f = 0, nothing fails, not every point ties
``not testable as set up``      the claim's set-up cannot test it
==============================  ==========================================

The headline text adds k of N and the verdict at each condition's base
point, e.g. ``"mostly reproduced (13 of 18; base: paper reproduced,
realistic mixed)"``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

from aurv_drake.loops import registry

__all__ = ["GAIN_SCALES", "HEADLINE_CLASSES", "GridPoint", "grid_points", "run_grid", "claim_sensitivity",
           "headline_class", "headline", "sensitivity_section"]

#: Factors on the tuned outer gains (1 is the base).
GAIN_SCALES = (0.7, 1.0, 1.4)
#: The headline classes over the grid, best first (module docstring).
HEADLINE_CLASSES = ("reproduced (robust)", "mostly reproduced", "mixed", "rarely reproduced",
                    "not reproduced (robust)", "not distinguished (robust)", "not distinguished",
                    "not testable as set up")


@dataclass(frozen=True)
class GridPoint:
    """One grid point: the choice varied (``axis``, ``value``) from the base of ``condition``."""

    condition: str
    axis: str            # "base", "actuator", "saturation", "outer gains", "tuning seed"
    value: str
    actuator: str
    saturation_rad: float
    gain_scale: float
    seed: int

    @property
    def label(self) -> str:
        return f"{self.condition}: base" if self.axis == "base" else f"{self.condition}: {self.axis} = {self.value}"

    def setting(self):
        from study.paper.conditions import ACTUATOR_MODELS
        from study.paper.paper_runs import RunSetting

        fins = dataclasses.replace(ACTUATOR_MODELS[self.actuator][0], max_angle_rad=self.saturation_rad)
        return RunSetting(condition=self.condition, fins=fins, seed=self.seed, gain_scale=self.gain_scale)

    def to_dict(self) -> dict:
        return {"label": self.label, "condition": self.condition, "axis": self.axis, "value": self.value,
                "actuator": self.actuator, "saturation_rad": self.saturation_rad,
                "gain_scale": self.gain_scale, "seed": self.seed}


_BASE_ACTUATOR = {"paper": "ideal", "realistic": "servo τ = 0.5 s, 0.2 rad/s"}


def grid_points(quick: bool = False) -> list[GridPoint]:
    """The one-at-a-time grid around both conditions (the two bases first).

    ``quick``: the two bases and one saturation point only (for tests).
    """
    from study.paper.conditions import ACTUATOR_MODELS, SATURATIONS
    from study.paper.tuning import SEEDS

    points = []
    for condition, actuator in _BASE_ACTUATOR.items():
        base = GridPoint(condition, "base", "", actuator, 0.4, 1.0, SEEDS[0])
        points.append(base)
        if quick:
            continue
        points += [dataclasses.replace(base, axis="actuator", value=a, actuator=a)
                   for a in ACTUATOR_MODELS if a != actuator]
        points += [dataclasses.replace(base, axis="saturation", value=f"{s:g} rad", saturation_rad=s)
                   for s in SATURATIONS if s != 0.4]
        points += [dataclasses.replace(base, axis="outer gains", value=f"× {g:g}", gain_scale=g)
                   for g in GAIN_SCALES if g != 1.0]
        points += [dataclasses.replace(base, axis="tuning seed", value=str(s), seed=s) for s in SEEDS[1:]]
    if quick:
        points.append(dataclasses.replace(points[0], axis="saturation", value="0.3 rad", saturation_rad=0.3))
    return points


def _compared_scenarios(controller: str) -> set[str] | None:
    """Scenarios whose runs of a non-subject ``controller`` some claim reads (None: all of them)."""
    from study.paper.claims import CLAIMS, Comparison
    from study.paper.paper_runs import SUBJECTS

    if controller in SUBJECTS:
        return None
    return {check.scenario for claim in CLAIMS for check in claim.checks
            if isinstance(check, Comparison) and check.other == controller}


def _run_job(args):
    point, controller, frozen = args
    from study.paper.paper_runs import run_setting, study_scenarios

    wanted = _compared_scenarios(controller)
    scenarios = {name: s for name, s in study_scenarios().items() if wanted is None or name in wanted}
    metrics, _, _ = run_setting(point.setting(), frozen, scenarios, controllers=(controller,))
    return metrics


def _job_key(point: GridPoint, controller: str, frozen: Mapping) -> str:
    """What a controller's runs at ``point`` depend on (equal keys give equal runs)."""
    import json

    from study.paper.tuning import tuned_parameters

    setting = point.setting()
    return json.dumps([controller, tuned_parameters(point.condition, controller, point.seed, frozen),
                       setting.gain_scale, dataclasses.asdict(setting.fins)], sort_keys=True)


def run_grid(points: Sequence[GridPoint], frozen: Mapping, reuse: Mapping[str, Mapping] | None = None,
             processes: int = 2, progress: Callable[[int, int], None] | None = None) -> list[dict]:
    """Scenario metrics ``{scenario: {controller: metrics}}`` of every point.

    ``reuse``: ``{condition: metrics}`` of the two bases (the study's main runs).
    A controller whose runs at a point depend on nothing that differs from an
    earlier point (e.g. a tuning that does not change with the seed) is not
    run again.  ``progress(done, total)`` is called as each run finishes.
    """
    from study.paper.paper_runs import SCENARIO_CONTROLLERS

    reuse = reuse or {}
    known: dict[str, dict] = {}
    for point in points:
        if point.axis == "base" and point.condition in reuse:
            for controller in SCENARIO_CONTROLLERS:
                known[_job_key(point, controller, frozen)] = {
                    scenario: {controller: runs[controller]} for scenario, runs in reuse[point.condition].items()}
    jobs, keys = [], []
    for point in points:
        for controller in SCENARIO_CONTROLLERS:
            key = _job_key(point, controller, frozen)
            if key not in known and key not in keys:
                keys.append(key)
                jobs.append((point, controller, frozen))
    # The slowest controller first keeps both workers busy to the end.
    order = sorted(range(len(jobs)), key=lambda i: -registry.controller(jobs[i][1]).cost_per_draw)
    from study.background import map_forked

    done = 0

    def finished(k: int, metrics) -> None:
        nonlocal done
        known[keys[order[k]]] = metrics
        done += 1
        if progress:
            progress(done, len(jobs))

    # Forked workers (dearest jobs dealt first); on any exception, a signal's included, they are killed.
    map_forked(_run_job, [jobs[i] for i in order], processes, on_result=finished)
    results = []
    for point in points:
        merged: dict = {}
        for controller in SCENARIO_CONTROLLERS:
            for scenario, runs in known[_job_key(point, controller, frozen)].items():
                merged.setdefault(scenario, {}).update(runs)
        results.append(merged)
    return results


def headline_class(verdicts: Sequence[str]) -> str:
    """The headline class of a claim from its verdicts at every grid point (module docstring)."""
    from study.paper.claims import NOT_TESTABLE

    verdicts = list(verdicts)
    if not verdicts:
        raise ValueError("headline_class needs the verdict of at least one grid point")
    if all(v == NOT_TESTABLE for v in verdicts):
        return "not testable as set up"
    fraction = sum(v == "reproduced" for v in verdicts) / len(verdicts)
    if fraction == 1.0:
        return "reproduced (robust)"
    if fraction >= 2.0 / 3.0:
        return "mostly reproduced"
    if fraction >= 1.0 / 3.0:
        return "mixed"
    if fraction > 0.0:
        return "rarely reproduced"
    if any(v in ("not reproduced", "mixed") for v in verdicts):
        return "not reproduced (robust)"
    if all(v == "not distinguished" for v in verdicts):
        return "not distinguished (robust)"
    return "not distinguished"


def headline(verdicts: Sequence[str], base_verdicts: Mapping[str, str]) -> str:
    """The ledger's headline: the class, k of N grid points reproduced and the base verdict per condition.

    Examples
    --------
    >>> headline(["reproduced", "mixed", "reproduced"], {"paper": "reproduced", "realistic": "mixed"})
    'mostly reproduced (2 of 3; base: paper reproduced, realistic mixed)'
    """
    kind = headline_class(verdicts)
    if kind == "not testable as set up":
        return kind
    k = sum(v == "reproduced" for v in verdicts)
    bases = ", ".join(f"{condition} {verdict}" for condition, verdict in base_verdicts.items())
    return f"{kind} ({k} of {len(verdicts)}; base: {bases})"


def claim_sensitivity(points: Sequence[GridPoint], verdicts: Sequence[str]) -> dict:
    """Fraction reproduced, flipping choices and headline for one claim and subject.

    ``verdicts[i]`` is the verdict at ``points[i]``.
    """
    base_verdict = {p.condition: v for p, v in zip(points, verdicts) if p.axis == "base"}
    flips, flip_axes = [], []
    for point, verdict in zip(points, verdicts):
        if point.axis != "base" and verdict != base_verdict.get(point.condition):
            flips.append({"point": point.label, "axis": point.axis, "value": point.value,
                          "verdict": verdict, "base_verdict": base_verdict.get(point.condition)})
            flip_axes.append(point.axis)
    if len(set(base_verdict.values())) > 1:
        flip_axes.append("the condition (paper vs realistic)")
    reproduced = sum(v == "reproduced" for v in verdicts)
    counts = {v: sum(x == v for x in verdicts) for v in dict.fromkeys(verdicts)}
    return {"fraction_reproduced": reproduced / len(verdicts), "reproduced_points": reproduced,
            "points": len(verdicts), "verdict_counts": counts, "base_verdicts": base_verdict, "flips": flips,
            "flipping_choices": sorted(set(flip_axes)),
            "headline_class": headline_class(verdicts),
            "headline": headline(verdicts, base_verdict),
            "verdicts": list(verdicts)}


def sensitivity_section(points: Sequence[GridPoint], grid_metrics: Sequence[Mapping], settings: Mapping,
                        subjects: Sequence[str]) -> dict:
    """``{"grid": [point dicts], "claims": {claim id: {subject: claim_sensitivity}}}``."""
    from study.paper.claims import CLAIMS, evaluate_claims

    per_point = []
    for point, metrics in zip(points, grid_metrics):
        results = {"scenarios": {point.label: metrics}, "scenario_settings": settings}
        per_point.append({c["id"]: c for c in evaluate_claims(results, condition=point.label, subjects=subjects)})
    claims = {}
    for claim in CLAIMS:
        claims[claim.id] = {subject: claim_sensitivity(points, [entry[claim.id]["verdicts"][subject]
                                                                 for entry in per_point])
                            for subject in subjects}
    return {"grid": [p.to_dict() for p in points], "subjects": list(subjects), "claims": claims}
