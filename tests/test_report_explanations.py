"""The two results of the robustness study that looked like bugs (issue 14), checked on the model.

1. ANFSMC's cross-track error on the circle is the same in every Monte Carlo draw: it is the
   steady state of its outer loop, y = χ tan(U/(R K_ψ)), in which no plant coefficient enters.
2. The worst-vertex IAE of the sweep falls as the uncertainty p rises: the gain is re-designed at
   every p and grows (a stiffer loop); with the gain held fixed the IAE is flat.

The report states both with the numbers of results.json (study.report.robustness); these tests check
the mechanism on the library and the explanation's arithmetic on the committed results.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

RESULTS = Path(__file__).resolve().parent.parent / "report" / "results.json"


def _anfsmc_final_cross_track(heading_gain: float, factors=None, duration: float = 400.0) -> float:
    from aurv_drake.model.anfsmc import anfsmc_controller_factory
    from aurv_drake.model.parameters import InfanteParameters
    from aurv_drake.loops.scenarios import CircleScenario
    from aurv_drake.simulation import simulate

    scenario = dataclasses.replace(CircleScenario(), heading_gain_per_s=heading_gain, duration_s=duration)
    parameters = InfanteParameters().scaled(factors) if factors else None
    run = simulate(scenario, anfsmc_controller_factory(), parameters=parameters)
    return float(abs(run.series["cross_track_error"][-1]))


@pytest.mark.slow
def test_anfsmc_circle_offset_is_the_outer_loop_steady_state():
    from aurv_drake.loops.scenarios import CircleScenario

    circle = CircleScenario()
    speed = 2.0                              # the surge speed of every scenario [m/s]
    predicted = {k: circle.look_ahead_m * math.tan(speed / circle.radius_m / k) for k in (0.5, 0.25)}
    nominal = _anfsmc_final_cross_track(0.5)
    perturbed = _anfsmc_final_cross_track(0.5, {"Nr": 1.1, "Yv": 0.9, "Nds": 1.1, "Yds": 0.9, "Nrdot": 1.1})
    halved = _anfsmc_final_cross_track(0.25)
    # The offset is the prediction (within the sway the prediction neglects) ...
    assert nominal == pytest.approx(predicted[0.5], rel=0.02)
    assert halved == pytest.approx(predicted[0.25], rel=0.02)
    # ... doubles when K_psi halves, and does not depend on the plant coefficients.
    assert halved / nominal == pytest.approx(2.0, rel=0.01)
    assert perturbed == pytest.approx(nominal, abs=2e-3)


def test_sweep_gain_grows_with_the_design_uncertainty():
    from aurv_drake.design.linearization import linearize_plane, polytope_vertices
    from aurv_drake.design.synthesis import default_weights, design_robust_gain

    for plane in ("vertical", "horizontal"):
        nominal = linearize_plane(plane)
        gains = [np.ravel(design_robust_gain(polytope_vertices(plane, p), (nominal.H, nominal.G),
                                             weights=default_weights(plane)).K) for p in (0.0, 99.0)]
        assert np.all(np.abs(gains[1]) >= np.abs(gains[0]) - 1e-9), (plane, gains)
        assert np.linalg.norm(gains[1]) > 1.3 * np.linalg.norm(gains[0]), (plane, gains)


def test_explanations_hold_on_the_committed_results():
    """On the committed report (part of the repository: a missing file is a failure, not a skip): every
    explanation the report and the findings give is one the data bear out, and none is given otherwise."""
    from study.report.findings import findings
    from study.report.robustness import (PREDICTION_TOLERANCE, SAME_IN_EVERY_DRAW, anfsmc_offset_facts,
                                         sweep_facts)

    results = json.loads(RESULTS.read_text())
    facts = anfsmc_offset_facts(results)
    assert facts is not None and facts["monte_carlo"]
    first = facts["monte_carlo"][0]
    explained = (abs(first["p95"] - first["median"]) <= SAME_IN_EVERY_DRAW * abs(first["median"])
                 and abs(first["median"] - facts["predicted_default"]) <= PREDICTION_TOLERANCE
                 * abs(facts["predicted_default"]))
    text = " ".join(p["text"] for p in findings(results))
    assert ("the same in every draw, whatever the coefficients" in text) == explained
    for plane, f in sweep_facts(results["robustness"]["sweep"]).items():
        first_iae, last_iae = f["iae_at_p"]
        if plane == next(iter(sweep_facts(results["robustness"]["sweep"]))):
            trend = "falls" if last_iae < first_iae else "rises"
            assert f"re-designed at each p {trend}" in text, plane
