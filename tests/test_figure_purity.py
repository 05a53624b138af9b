"""Every report figure is a pure function of its data: the same panel gives the same SVG bytes whether it
is drawn in a fresh process (a re-render's kernel), in a process that drew the robustness figures before
(whose settings once leaked: the tick spacing, read when the figure is saved, followed them), or in a
worker forked from such a process (``python -m study.reproduce`` draws the panels ahead that way)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
#: Panels drawn both ways: time panels (one with the Fig. 6 inset), a difference panel, the plan view, 3D.
PANELS = (("fig5", "a"), ("fig6", "b"), ("fig6", "e"), ("fig7", "d"), ("fig8", "a"), ("fig9", "a"))


def _series() -> dict:
    """Synthetic runs of every figure's controllers (deterministic), with a y-range whose tick count
    depends on the tick labels' size."""
    from study.report.figures import FIGURES

    t = np.linspace(0.0, 600.0, 1201)
    series = {}
    for spec in FIGURES.values():
        runs = {}
        for k, controller in enumerate(spec.controllers):
            run = {"t": t}
            for j, name in enumerate(("depth", "desired_depth", "depth_error", "pitch_rate", "stern_angle",
                                      "heading", "desired_heading", "heading_error", "yaw_rate", "rudder_angle",
                                      "along_track_error", "cross_track_error")):
                run[name] = (1.7 * np.exp(-t / 30.0) + 0.23 * np.sin(0.02 * t + k + j) * (1 + 0.1 * k)
                             + (10.0 if "depth" in name and "error" not in name else 0.0))
            run["x"], run["y"] = 200.0 * np.cos(0.01 * t) + k, 200.0 * np.sin(0.01 * t)
            run["path_x"], run["path_y"] = 200.0 * np.cos(0.01 * t), 200.0 * np.sin(0.01 * t)
            runs[controller] = run
        series[spec.scenario] = runs
    return series


def _samples() -> dict:
    rng = np.random.default_rng(3)
    return {"proposed": rng.lognormal(0.0, 0.6, 200), "anfsmc": rng.lognormal(0.4, 0.8, 200)}


NAMES = tuple(f"{figure}{letter}" for figure, letter in PANELS) + ("ecdf", "box")


def draw(name: str) -> str:
    """The SVG of one of :data:`NAMES`: a panel of :data:`PANELS`, or the report's Monte Carlo ECDF or box figure."""
    from study.report.figures import box_figure, ecdf_figure, figure_to_svg, panel_figure

    if name == "ecdf":
        return figure_to_svg(ecdf_figure(_samples(), "IAE [m·s]", "ECDF", log_x=True))
    if name == "box":
        return figure_to_svg(box_figure(_samples(), "IAE [m·s]", "box"))
    return figure_to_svg(panel_figure(_series(), name[:4], name[4:]))


def draw_all() -> dict[str, str]:
    return {name: draw(name) for name in NAMES}


def _robustness_figures(tmp_path) -> None:
    """What a study process may do before the report's panels: draw the robustness figures (Fig. R6 here),
    and change the global settings (as Fig. 8's divergence figure once did with the robustness font sizes)."""
    import matplotlib

    from study.montecarlo.figures import FONT_SIZES, disturbance_figure

    def run(rms):
        return {"completed": True, "success": rms < 2, "failure_time_s": None,
                "cross_track_rms_after_transient_m": rms, "depth_iae": rms, "control_energy": rms}

    section = {"success_bounds": "cross-track RMS after the transient <= 2 m",
               "cases": {"none": {"controllers": {"proposed": run(0.5), "anfsmc": run(3.0)}}}}
    disturbance_figure(section, {}, tmp_path / "r6.png")
    matplotlib.rcParams.update(FONT_SIZES)


@pytest.fixture(scope="module")
def fresh() -> dict[str, str]:
    """The SVGs drawn in a fresh Python process."""
    done = subprocess.run([sys.executable, __file__], cwd=REPO, capture_output=True, text=True, timeout=300,
                          check=True)
    return json.loads(done.stdout)


def test_the_svg_has_no_random_ids_or_dates(fresh):
    for name, svg in fresh.items():
        assert "<dc:date>" not in svg, name
    assert fresh == json.loads(subprocess.run([sys.executable, __file__], cwd=REPO, capture_output=True,
                                              text=True, timeout=300, check=True).stdout)


def test_a_panel_drawn_after_the_robustness_figures_equals_the_fresh_one(fresh, tmp_path):
    import matplotlib as mpl

    before = dict(mpl.rcParams)
    try:
        mpl.rcdefaults()                  # as a fresh process starts (an earlier test may have drawn Fig. 8's figure)
        _robustness_figures(tmp_path)
        assert mpl.rcParams["ytick.labelsize"] == 8.0      # the global change the report's figures must not read
        here = draw_all()
        from study.background import map_forked

        forked = dict(zip(NAMES, map_forked(draw, NAMES, 2)))
    finally:
        mpl.rcParams.update(before)
    for name in fresh:
        assert here[name] == fresh[name], f"{name}: in-process after the robustness figures"
        assert forked[name] == fresh[name], f"{name}: in a forked worker"


def test_drawing_a_figure_leaves_the_global_settings_as_they_were(tmp_path):
    import matplotlib as mpl

    from study.montecarlo.figures import style

    before = dict(mpl.rcParams)
    draw_all()
    with style():
        pass
    from study.montecarlo.figures import disturbance_figure

    disturbance_figure({"success_bounds": "", "cases": {"none": {"controllers": {"proposed": {
        "completed": True, "success": True, "failure_time_s": None, "cross_track_rms_after_transient_m": 1.0,
        "depth_iae": 1.0, "control_energy": 1.0}}}}}, {}, tmp_path / "r6.png")
    from study.paper.fig8_diagnosis import divergence_figure

    divergence_figure(json.loads((REPO / "report" / "results.json").read_text())["fig8_diagnosis"],
                      tmp_path / "fig8_divergence.png")
    after = dict(mpl.rcParams)
    assert {k for k in before if before[k] != after[k]} == set()


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    print(json.dumps(draw_all()))
