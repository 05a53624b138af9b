"""The default integrator accuracy is converged for every metric the study reports.

Every scenario of the study (Figs. 5-9 and our Fig. 9 variant), every controller of the ledger,
both conditions: the metrics at the default target accuracy (1e-5) against a run ten times
tighter (1e-6).  Why 1e-5 and not the coarser 1e-3 of earlier revisions: ANFSMC switches on a
sliding surface, and at 1e-3 the step size, not the controller, decides how its fin chatters.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from aurv_drake.loops.scenarios import IntegratorSettings
from study.paper.conditions import CONDITIONS
from study.paper.paper_runs import RunSetting, run_setting, study_scenarios
from study.paper.tuning import SEEDS, load_frozen

#: A metric is converged when it moves by at most 1 % of its value plus this (in the metric's own
#: unit: m, rad, m·s, rad/s, counts).  Measured worst at 1e-5 against 1e-6: ANFSMC 0.4 % (Fig. 5
#: final error); the state feedback's circle IAE (2.7e-4 against 2.4e-4 m·s) is the only metric
#: that needs the absolute part.
REL, ABS = 0.01, 1e-4


def _metrics(condition: str, accuracy: float) -> dict:
    scenarios = {name: dataclasses.replace(scenario, integrator=dataclasses.replace(
        scenario.integrator, target_accuracy=accuracy)) for name, scenario in study_scenarios().items()}
    setting = RunSetting(condition, CONDITIONS[condition].fins, SEEDS[0])
    metrics, _, _ = run_setting(setting, load_frozen(), scenarios, vertices=False)
    return metrics


def _numbers(tree, path=()):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _numbers(value, path + (key,))
    elif isinstance(tree, (int, float)) and not isinstance(tree, bool) and math.isfinite(tree):
        yield path, float(tree)


def test_default_accuracy_is_the_documented_one():
    assert IntegratorSettings().target_accuracy == 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("condition", ["paper", "realistic"])
def test_every_metric_is_converged_at_the_default_accuracy(condition):
    default = dict(_numbers(_metrics(condition, IntegratorSettings().target_accuracy)))
    tight = dict(_numbers(_metrics(condition, IntegratorSettings().target_accuracy / 10)))
    assert set(default) == set(tight) and len(default) > 300
    moved = {"/".join(path): (value, tight[path]) for path, value in default.items()
             if abs(value - tight[path]) > REL * abs(tight[path]) + ABS}
    assert not moved, moved


@pytest.mark.slow
def test_a_coarse_accuracy_makes_the_anfsmc_fin_rate_an_artefact():
    """At 1e-3 the Fig. 9 ANFSMC fin rate (paper condition) is many times the converged one: the reason
    for the default (recorded in the scenario field's reason)."""
    coarse = _metrics("paper", 1e-3)["fig9_circle_3d"]["anfsmc"]["fin_rate_rms_after_transient_rad_s"]
    converged = _metrics("paper", 1e-6)["fig9_circle_3d"]["anfsmc"]["fin_rate_rms_after_transient_rad_s"]
    assert coarse > 100 * converged
