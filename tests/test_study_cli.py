"""The study's command lines: reproduce writes the documented schema; benchmark prints JSON."""

import json
from pathlib import Path

import numpy as np
import pytest

from aurv_drake.model import paper
from study import reproduce


def test_reproduce_linearization_schema(tmp_path):
    assert reproduce.main(["--quick", "--only", "linearization", "--no-render", "--out", str(tmp_path)]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    lin = results["linearization"]
    for plane, printed, names in (("vertical", paper.VERTICAL, {"Zwdot", "Mqdot"}),
                                  ("horizontal", paper.HORIZONTAL, {"Yvdot", "Nrdot"})):
        section = lin[plane]
        assert section["equilibrium"] == list(printed["equilibrium"])
        assert np.max(np.abs(np.array(section["H"]) - printed["H"])) < 1e-4
        assert np.max(np.abs(np.array(section["G"]) - printed["G"])) < 1e-4
        assert section["C"] == list(printed["C"])
        assert len(section["vertices"]) == 4
        for vertex, expected in zip(section["vertices"], printed["vertices"]):
            assert set(vertex["parameters"]) == names
            assert np.max(np.abs(np.array(vertex["H"]) - expected["H"])) < 1e-4
    assert results["environment"]["packages"]["drake"].startswith("1.")
    run_seconds = results["environment"]["run_seconds"]  # recorded, not compared (speed: study.benchmark)
    assert isinstance(run_seconds, float) and np.isfinite(run_seconds)


def test_reproduce_rejects_unknown_section(tmp_path, capsys):
    assert reproduce.main(["--only", "nonsense", "--out", str(tmp_path)]) == 2
    assert "nonsense" in capsys.readouterr().err


def test_benchmark_plant_run_reaches_600_s():
    """The benchmarked open-loop run itself (timing is the benchmark's job, not a test's)."""
    from study import benchmark
    sim = benchmark.plant_vertical_600s(fast=True)
    assert sim.get_context().get_time() == pytest.approx(600.0)
    state = sim.get_context().get_continuous_state_vector().CopyToVector()
    assert np.all(np.isfinite(state))


@pytest.mark.slow
def test_reproduce_synthesis_section(tmp_path):
    assert reproduce.main(["--only", "synthesis", "--no-render", "--out", str(tmp_path)]) == 0
    synthesis = json.loads((tmp_path / "results.json").read_text())["synthesis"]
    for plane in ("vertical", "horizontal"):
        data = synthesis[plane]
        drake, cvx = np.array(data["drake"]["K"]), np.array(data["cvxpy"]["K"])
        assert np.linalg.norm(drake - cvx) / np.linalg.norm(drake) <= 1e-3
        certificate = data["drake"]["certificate"]
        assert certificate["P_min_eig"] > 0
        assert max(certificate["lyapunov_max_eig"]) < 0 and max(certificate["closed_loop_max_real"]) < 0
        np.testing.assert_allclose(data["paper"]["K_recomputed"], data["paper"]["K"], rtol=1e-3)  # printed P: 4 digits
    # The paper's printed horizontal design: indefinite P, unstable (v, r) loop.
    assert synthesis["horizontal"]["paper"]["common_lyapunov"] is False
    assert synthesis["horizontal"]["paper"]["closed_loop_max_real"]["nominal"] > 0
    assert synthesis["vertical"]["paper"]["common_lyapunov"] is True


def test_only_scenarios_needs_no_other_section():
    assert [name for name, _ in reproduce._selected(("scenarios",))] == ["scenarios"]


def _check_scenarios(results: dict, out) -> None:
    """Figs. 5-9 under both conditions, every controller (the scenarios section ignores --quick)."""
    assert set(results["scenarios"]) == {"paper", "realistic"}
    for condition, scenarios in results["scenarios"].items():
        assert set(scenarios) == {"fig5_depth_steps", "fig6_depth_sine", "fig7_yaw_steps", "fig8_spline",
                                  "fig9_circle_3d", "ours_fig9_depth_approach"}
        for runs in scenarios.values():
            assert set(runs) == {"proposed", "proposed_corrected", "paper_gain", "anfsmc"}
        circle = scenarios["fig9_circle_3d"]
        # The corrected laws meet the Fig. 9 goal of issue 10 under both conditions.
        assert circle["proposed_corrected"]["final_cross_track_error_m"] <= 0.1, condition
        assert circle["proposed_corrected"]["final_depth_error_m"] <= 0.01, condition
        assert circle["proposed"]["final_cross_track_error_m"] > 0.1       # the paper's laws keep an offset
        steps = scenarios["fig5_depth_steps"]["proposed"]
        assert steps["settling_time_s"] < 60.0 and steps["worst_vertex_settling_time_s"] < 200.0
        assert len(steps["vertex_runs"]) == 4
    controllers = results["controllers"]["paper"]
    assert controllers["paper_gain"]["gains"]["horizontal"] == list(paper.HORIZONTAL["K"])
    assert controllers["proposed_corrected"]["corrected_laws"] is True
    assert (out / "timeseries.npz").stat().st_size > 10_000
    assert (out / "timeseries_realistic.npz").stat().st_size > 10_000


def _without_timings(node):
    if isinstance(node, dict):
        return {k: _without_timings(v) for k, v in node.items()
                if not (k == "seconds" or k.endswith("_seconds") or k.startswith("timings"))}
    if isinstance(node, list):
        return [_without_timings(v) for v in node]
    return node


@pytest.mark.slow
def test_only_claims_runs_what_it_needs_and_agrees_with_the_committed_report(tmp_path):
    """``--only claims`` runs the sections it needs (not the others); the scenarios it ran hold Figs. 5-9
    under both conditions and equal, number for number, those of the committed ``report/results.json``
    (the scenarios section ignores ``--quick``): a run in another process, on another day, gives the same
    numbers, and the committed report is what this code produces."""
    out = tmp_path / "run"
    assert reproduce.main(["--quick", "--only", "claims", "--no-render", "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    _check_scenarios(results, out)
    assert {"scenario_settings", "scenarios", "sensitivity", "claims"} <= set(results)
    assert "robustness" not in results and "synthesis" not in results
    committed = json.loads((Path(__file__).resolve().parents[1] / "report" / "results.json").read_text())
    for section in ("scenario_settings", "scenarios", "controllers"):
        _assert_same_numbers(_without_timings(results[section]), _without_timings(committed[section]), section)
    from study.paper.sensitivity import HEADLINE_CLASSES

    assert {c["headline_class"] for c in results["claims"]} <= set(HEADLINE_CLASSES)
    for claim in results["claims"]:
        assert claim["headline"].startswith(claim["headline_class"])
    for claim in results["claims"]:
        assert set(claim["conditions"]) == {"paper", "realistic"}
        sensitivity = claim["sensitivity"]["proposed"]
        assert sensitivity["points"] == len(results["sensitivity"]["grid"]) == 3
        assert 0.0 <= sensitivity["fraction_reproduced"] <= 1.0
    by_id = {c["id"]: c for c in results["claims"]}
    # The corrected laws hold the Fig. 9 goal, so the circle claim is reproduced for them under both conditions.
    for condition in ("paper", "realistic"):
        assert by_id["fig9a_follows_circle"]["conditions"][condition]["verdicts"]["proposed_corrected"] == "reproduced"


def _assert_same_numbers(ours, committed, where: str) -> None:
    """Equal structure and strings; numbers within 1e-9 (relative, 1e-12 absolute) (NaN equals NaN)."""
    if isinstance(ours, dict):
        assert isinstance(committed, dict) and ours.keys() == committed.keys(), \
            f"{where}: keys differ from report/results.json (regenerate it: python -m study.reproduce)"
        for key in ours:
            _assert_same_numbers(ours[key], committed[key], f"{where}.{key}")
    elif isinstance(ours, list):
        assert isinstance(committed, list) and len(ours) == len(committed), f"{where}: lengths differ"
        for i, (a, b) in enumerate(zip(ours, committed)):
            _assert_same_numbers(a, b, f"{where}[{i}]")
    elif isinstance(ours, float) or isinstance(committed, float):
        assert committed == pytest.approx(ours, rel=1e-9, abs=1e-12, nan_ok=True), \
            f"{where}: {ours!r} here, {committed!r} in report/results.json (regenerate it: python -m study.reproduce)"
    else:
        assert ours == committed, f"{where}: {ours!r} here, {committed!r} in report/results.json"


def test_every_data_file_of_the_packages_is_installed():
    """``pip install .`` (not editable) must carry every data file the study reads, e.g. the frozen tuning
    (without it a fresh install's ``python -m study.reproduce`` stops at the tuning section)."""
    import fnmatch
    import tomllib

    root = Path(__file__).resolve().parents[1]
    declared = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    data = [path for package in ("aurv_drake", "study") for path in (root / package).rglob("*")
            if path.is_file() and path.suffix not in (".py", ".pyc") and "__pycache__" not in path.parts]
    assert any(path.name == "tuning_results.json" for path in data)
    for path in data:
        parts = path.relative_to(root).parts
        # the innermost declared package holding the file ("study.paper" for study/paper/tuning_results.json)
        holders = [i for i in range(1, len(parts)) if ".".join(parts[:i]) in declared]
        assert holders, f"{path.relative_to(root)}: no package-data entry of pyproject.toml holds it"
        package = ".".join(parts[:holders[-1]])
        relative = "/".join(parts[holders[-1]:])
        assert any(fnmatch.fnmatch(relative, pattern) for pattern in declared[package]), relative


@pytest.mark.parametrize("module", ["study.reproduce", "study.monte_carlo", "study.benchmark", "study.lock",
                                    "study.paper.tuning", "study.report.render", "study.montecarlo.robustness"])
def test_help_texts_have_no_raw_markup(module, capsys):
    """``--help`` is read on a terminal: no reStructuredText roles or double back-quotes (issue 26, item 7)."""
    import importlib
    import re

    with pytest.raises(SystemExit) as stopped:
        importlib.import_module(module).main(["--help"])
    assert stopped.value.code == 0
    text = capsys.readouterr().out
    assert "usage: python -m" in text or "usage:" in text
    assert not re.search(r"``|:(mod|func|class|data|meth|attr):`", text), text
