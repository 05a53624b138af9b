"""``python -m study.compare``: an external controller beside the study's on the paper's scenarios.

Oracle: the built-ins' metrics and verdicts of a full comparison are those of the committed
``report/results.json`` (the same set-ups, scenarios and metrics), and the external controller's own
runs agree with a direct :func:`aurv_drake.simulation.simulate` of the same set-up.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from aurv_drake.loops.scenarios import default_scenarios
from study.compare import BUILTINS, compare

from tests.test_registry import CONTROLLER_FILE

ROOT = Path(__file__).resolve().parents[1]
PAPER_SCENARIOS = tuple(default_scenarios())


@pytest.fixture(scope="module")
def own_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("outside") / "own.py"
    path.write_text(CONTROLLER_FILE)
    return path


@pytest.fixture(scope="module")
def full(own_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "out"
    return out, compare([f"{own_file}:make"], out, log=lambda text: None)


def test_comparison_json_holds_every_paper_scenario_condition_and_controller(full):
    out, _ = full
    comparison = json.loads((out / "comparison.json").read_text())
    assert list(comparison) == ["paper", "realistic"]
    completed = 0
    for condition in comparison:
        assert set(PAPER_SCENARIOS) <= set(comparison[condition])
        for scenario in PAPER_SCENARIOS:
            assert list(comparison[condition][scenario]) == list(BUILTINS) + ["own.make"]
            own = comparison[condition][scenario]["own.make"]
            if own["failed"]:       # a failed run is recorded with its reason, never as numbers
                assert own["error"].startswith(scenario) and "control_energy" not in own
            else:
                assert math.isfinite(own["control_energy"])
                completed += 1
    # This controller leaves the yaw-rate bound on Fig. 8 with the ideal fins only.
    assert completed == 2 * len(PAPER_SCENARIOS) - 1
    assert comparison["paper"]["fig8_spline"]["own.make"]["failed"]


def test_the_builtins_fly_exactly_the_reports_runs(full):
    """Every metric of every built-in equals results.json's; the proposed controller's verdicts too."""
    out, claims = full
    comparison = json.loads((out / "comparison.json").read_text())
    results = json.loads((ROOT / "report" / "results.json").read_text())
    compared = 0
    for condition, scenarios in comparison.items():
        for scenario, by_controller in scenarios.items():
            for controller in BUILTINS:
                ours, report = by_controller[controller], results["scenarios"][condition][scenario][controller]
                for metric, value in ours.items():
                    if isinstance(value, float):
                        assert value == pytest.approx(report[metric], rel=1e-9, abs=1e-12), (condition, scenario,
                                                                                              controller, metric)
                        compared += 1
    assert compared > 800
    reported = {row["id"]: row["conditions"] for row in results["claims"]}
    for condition, rows in claims["claims"].items():
        for row in rows:
            for subject in ("proposed", "paper_gain", "proposed_corrected"):
                assert row["verdicts"][subject] == reported[row["id"]][condition]["verdicts"][subject]
            assert row["verdicts"]["own.make"] in ("reproduced", "not distinguished", "mixed", "not reproduced",
                                                   "not testable as set up", "not evaluated")


def test_the_external_runs_are_a_direct_simulate_of_the_same_set_up(full, own_file):
    from aurv_drake.loops.mission_metrics import scenario_metrics
    from aurv_drake.simulation import simulate
    from study.paper.conditions import CONDITIONS
    from study.paper.paper_runs import scenario_for
    from study.paper.setups import condition_setup

    out, claims = full
    comparison = json.loads((out / "comparison.json").read_text())
    setup = condition_setup("realistic", controllers=(f"{own_file}:make",))["own.make"]
    assert claims["setups"]["realistic"]["own.make"]["outer_gains"] == \
        claims["setups"]["realistic"]["proposed"]["outer_gains"]
    scenario = scenario_for(default_scenarios()["fig9_circle_3d"], setup, CONDITIONS["realistic"].fins)
    direct = scenario_metrics(simulate(scenario, setup.spec))
    flown = comparison["realistic"]["fig9_circle_3d"]["own.make"]
    for metric in ("cross_track_rms_after_transient_m", "control_energy", "depth_iae"):
        assert flown[metric] == pytest.approx(direct[metric], rel=1e-12), metric


def test_the_page_is_self_contained_with_a_verdict_table_and_a_figure_per_scenario(full):
    out, claims = full
    page = (out / "index.html").read_text()
    assert not re.search(r'(src|href)="(https?:)?//', page)
    assert page.count("<svg") >= len(PAPER_SCENARIOS)
    assert "1. Verdicts of the paper's claims" in page
    for row in claims["claims"]["paper"]:
        assert f'<tr id="{row["id"]}">' in page
    assert (out / ".aurv-drake-output").is_file()


def test_cli_errors_are_one_line_and_leave_nothing(own_file, tmp_path):
    (own_file.parent / "bad.py").write_text(
        "from pydrake.systems.framework import LeafSystem\n"
        "def wrong_ports(plane):\n"
        "    s = LeafSystem()\n"
        "    s.DeclareVectorInputPort('plane_state', 2)\n"
        "    s.DeclareVectorInputPort('reference', 2)\n"
        "    s.DeclareVectorOutputPort('fin_command', 1, lambda c, o: o.SetAtIndex(0, 0.0))\n"
        "    return s\n")
    cases = {f"{own_file}:nope": "has no callable 'nope'",
             f"{own_file.parent}/missing.py:make": "no file",
             "no_such_package_xyz:make": "module not found",
             "anfsmc": "is a built-in, flown anyway",
             f"{own_file.parent}/bad.py:wrong_ports": "input port 'plane_state' has size 2, expected 3"}
    for spec, message in cases.items():
        out = tmp_path / "out"
        run = subprocess.run([sys.executable, "-m", "study.compare", "--controller", spec, "--out", str(out)],
                             cwd=tmp_path, capture_output=True, text=True)
        assert run.returncode == 2, (spec, run.stderr)
        assert message in run.stderr and len(run.stderr.strip().splitlines()) <= 3, run.stderr
        assert not out.exists()
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("keep")
    run = subprocess.run([sys.executable, "-m", "study.compare", "--controller", f"{own_file}:make", "--quick",
                          "--out", str(foreign)], cwd=tmp_path, capture_output=True, text=True)
    assert run.returncode == 2 and "error:" in run.stderr
    assert [p.name for p in foreign.iterdir()] == ["mine.txt"]


def test_tune_spends_the_builtins_budget_on_the_declared_tunables(own_file, tmp_path):
    from study.paper.tuning import budget

    claims = compare([f"{own_file}:make"], tmp_path / "tuned", tune=True, quick=True,
                     conditions=("realistic",), log=lambda text: None)
    records = claims["tuning"]["realistic"]["own.make"]
    # vertical: scale, K_p, θ_G; horizontal: scale, K_ψ.
    assert records["vertical"]["evaluations"] == budget(3) and records["horizontal"]["evaluations"] == budget(2)
    assert set(records["vertical"]["parameters"]) == {"scale", "depth_gain_per_m", "approach_angle_rad"}
    setup = claims["setups"]["realistic"]["own.make"]
    assert setup["values"]["vertical"]["scale"] == pytest.approx(records["vertical"]["parameters"]["scale"])
    assert setup["outer_gains"]["heading_gain_per_s"] == pytest.approx(
        records["horizontal"]["parameters"]["heading_gain_per_s"])
    for plane in ("vertical", "horizontal"):
        assert 0.5 <= records[plane]["parameters"]["scale"] <= 2.0
        assert records[plane]["objective"] <= records[plane]["start_objective"]
