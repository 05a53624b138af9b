"""The tutorial notebook examples/own_controller.py, run on its short horizon (``--quick``).

It is run as a user would run it: a script in a subprocess, from a folder outside the repository,
with its temporary outputs sent to the test's folder (``TMPDIR``).  Its last line is a JSON record
of every number it printed; the test checks them and that the file converts to a notebook.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TUTORIAL = REPO / "examples" / "own_controller.py"
#: The paper's scenarios, Figs. 5-9 (aurv_drake.loops.scenarios.default_scenarios).
PAPER_SCENARIOS = ("fig5_depth_steps", "fig6_depth_sine", "fig7_yaw_steps", "fig8_spline", "fig9_circle_3d")

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("tutorial")]   # one notebook run per module


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("elsewhere")
    temp = tmp_path_factory.mktemp("tmp")
    env = {**os.environ, "TMPDIR": str(temp)}
    env.pop("AURV_DRAKE_TUTORIAL_QUICK", None)
    done = subprocess.run([sys.executable, str(TUTORIAL), "--quick"], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-3000:]
    record = json.loads(done.stdout.strip().splitlines()[-1])
    return record, done.stdout, cwd, temp


def test_the_default_scenarios_are_the_papers():
    from aurv_drake.loops.scenarios import default_scenarios

    assert tuple(default_scenarios()) == PAPER_SCENARIOS


def test_quick_run_writes_only_to_its_temporary_folder(quick_run):
    record, _, cwd, temp = quick_run
    assert record["quick"] is True
    work = Path(record["work"])
    assert work.parent == temp and (work / "my_controller.py").is_file()
    assert (work / "monte_carlo" / "summary.json").is_file()
    assert (work / "compare" / "comparison.json").is_file() and (work / "compare" / "index.html").is_file()
    assert not any(cwd.iterdir())
    assert record["spec"] == f"{work / 'my_controller.py'}:make"


def test_the_controller_fits_in_30_lines(quick_run):
    _, stdout, _, _ = quick_run
    (line,) = [line for line in stdout.splitlines() if " lines of code in " in line]
    assert int(line.split()[0]) <= 30


def test_fig9_templated_spec_and_float_only_runs_agree(quick_run):
    record, stdout, _, _ = quick_run
    assert record["metric"] == "cross_track_rms_after_transient_m"
    assert set(record["fig9"]) == {"paper", "realistic"}
    for condition, values in record["fig9"].items():
        assert set(values) == {"proposed", "own (factory)", "own (spec)", "own (float-only)"}
        assert all(math.isfinite(v) and 0.0 < v < 5.0 for v in values.values()), (condition, values)
        # The factory and its spec name the same function: the same compiled run.
        assert values["own (spec)"] == values["own (factory)"]
        # Float-only on Drake's Simulator against compiled: the same law, to the integration error.
        assert values["own (float-only)"] == pytest.approx(values["own (factory)"], rel=1e-4)
    # The float-only runs warned once per condition, naming the system and the fix.
    warned = [line for line in stdout.splitlines() if line.strip().startswith("warning:")]
    assert len(warned) == 2
    assert all("FloatFeedback" in line and "TemplateSystem" in line for line in warned)
    assert stdout.count("(Simulator,") == 2 and stdout.count("(compiled,") == 6


def test_monte_carlo_summary_has_both_controllers_and_the_draws(quick_run):
    record, _, _, _ = quick_run
    mc = record["monte_carlo"]
    assert mc["draws"] == 50
    assert list(mc["controllers"]) == ["proposed", "my_controller.make"]
    for name, stats in mc["controllers"].items():
        assert stats["n"] == 50, name
        assert 0.0 <= stats["success_fraction"] <= 1.0
        assert stats["success_fraction"] + stats["failure_probability"] == pytest.approx(1.0)
        low, high = stats["failure_probability_ci95"]
        assert low <= stats["failure_probability"] <= high
    summary = json.loads((Path(record["work"]) / "monte_carlo" / "summary.json").read_text())
    assert summary["cases"][0]["controllers"]["my_controller.make"]["n"] == 50


def test_comparison_holds_the_five_paper_scenarios_under_both_conditions(quick_run):
    record, _, _, _ = quick_run
    comparison = json.loads((Path(record["work"]) / "compare" / "comparison.json").read_text())
    assert set(comparison) == {"paper", "realistic"}
    for condition in ("paper", "realistic"):
        assert set(PAPER_SCENARIOS) <= set(comparison[condition])
        for scenario in PAPER_SCENARIOS:
            controllers = comparison[condition][scenario]
            assert {"proposed", "my_controller.make"} <= set(controllers), (condition, scenario)
            assert set(record["comparison"][condition][scenario]) == set(controllers)
    # study.compare --quick flies Fig. 9 with the notebook's quick set-up: the same compiled runs.
    for condition, values in record["fig9"].items():
        fig9 = record["comparison"][condition]["fig9_circle_3d"]
        assert fig9["my_controller.make"] == pytest.approx(values["own (factory)"], rel=1e-9)
        assert fig9["proposed"] == pytest.approx(values["proposed"], rel=1e-9)


def test_the_notebook_converts_to_ipynb(tmp_path):
    source = tmp_path / "own_controller.py"
    source.write_text(TUTORIAL.read_text())
    assert TUTORIAL.read_text().startswith("# ---\n# jupyter:\n#   jupytext:\n#     formats: py:percent")
    subprocess.run([sys.executable, "-m", "jupytext", "--to", "ipynb", str(source)], cwd=tmp_path, check=True,
                   capture_output=True, text=True, timeout=120)
    notebook = json.loads((tmp_path / "own_controller.ipynb").read_text())
    kinds = [cell["cell_type"] for cell in notebook["cells"]]
    assert kinds.count("markdown") >= 5 and kinds.count("code") >= 6
    code = "".join("".join(cell["source"]) for cell in notebook["cells"] if cell["cell_type"] == "code")
    assert "TemplateSystem.define" in code and "study.monte_carlo" in code and "study.compare" in code
