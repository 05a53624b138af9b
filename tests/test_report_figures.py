"""The report's figures are legible at the page's width (issue 14): panel SVGs, the folded Fig. 3,
the Fig. 8a inset and markers, the Fig. 9 desired path on top and its depth panel."""

from __future__ import annotations

import re

import numpy as np
import pytest

#: Width a half-width panel and Fig. 3 are shown at on the 1,400 px page [px].
PANEL_SHOWN_PX = 578.0
FIG3_SHOWN_PX = 900.0


def _min_text_px(svg: str, shown_px: float) -> float:
    width = float(re.search(r'viewBox="0 0 ([\d.]+) [\d.]+"', svg).group(1))
    sizes = [float(s) for s in re.findall(r"font[^;\"]*?([\d.]+)px", svg)]
    assert sizes, "the SVG keeps its text as text"
    return min(sizes) * shown_px / width


def _series():
    t = np.linspace(0.0, 600.0, 601)
    series = {}
    from study.report.figures import FIGURES
    for spec in FIGURES.values():
        runs = {}
        for k, controller in enumerate(spec.controllers):
            start = np.exp(-t / 5.0)
            run = {"t": t}
            for name in ("depth", "desired_depth", "depth_error", "pitch_rate", "stern_angle", "heading",
                         "desired_heading", "heading_error", "yaw_rate", "rudder_angle", "along_track_error",
                         "cross_track_error"):
                run[name] = 20.0 * start + 0.01 * np.sin(0.03 * t + k) + (10.0 if "depth" in name else 0.0)
            run["x"], run["y"] = 2.0 * t * np.cos(0.001 * t) + k, 2.0 * t * np.sin(0.001 * t)
            run["path_x"], run["path_y"] = run["x"] - k, run["y"]
            runs[controller] = run
        runs["path"] = {"x": np.linspace(0, 2000, 50), "y": np.linspace(0, 2000, 50), "z": np.full(50, 10.0)}
        series[spec.scenario] = runs
    return series


@pytest.fixture(scope="module")
def series():
    return _series()


def test_every_panel_is_legible_at_its_shown_width(series):
    from study.report.figures import FIGURES, figure_to_svg, panel_figure
    for figure, spec in FIGURES.items():
        for panel in spec.panels:
            svg = figure_to_svg(panel_figure(series, figure, panel.letter))
            assert _min_text_px(svg, PANEL_SHOWN_PX) >= 9.0, f"{figure}{panel.letter}"


def test_panel_details(series):
    from study.report.figures import FIGURES, FIG6_FOCUS_S, panel_figure
    import matplotlib.pyplot as plt
    # Fig. 6b/c: the y-axis is set by the tracking part, the inset shows the start at full scale.
    fig = panel_figure(series, "fig6", "b")
    axes, inset = fig.axes[0], fig.axes[0].child_axes[0]
    later = series["fig6_depth_sine"]["proposed"]["stern_angle"][series["fig6_depth_sine"]["proposed"]["t"] >= FIG6_FOCUS_S]
    assert axes.get_ylim()[1] < 0.5 * 20.0 * 180 / np.pi and inset.get_ylim()[1] > 20.0 * 180 / np.pi * 0.9
    assert axes.get_ylim()[1] >= later.max() * 180 / np.pi
    plt.close(fig)
    # Fig. 8a: the desired path stops where the vehicles stopped; start and end markers; an inset.
    fig = panel_figure(series, "fig8", "a")
    axes = fig.axes[0]
    labels = [t.get_text() for t in axes.get_legend().get_texts()]
    assert labels[0] == "desired" and "start" in labels and "end" in labels and axes.child_axes
    desired = next(line for line in axes.get_lines() if line.get_label() == "desired")
    assert desired.get_xdata().max() < 1400.0          # not the whole 2000 m of the path
    plt.close(fig)
    # Fig. 9: the desired path is drawn last (on top) in 9a; 9d is depth against time (ours).
    fig = panel_figure(series, "fig9", "a")
    assert fig.axes[0].get_lines()[-1].get_label() == "desired" and not fig.axes[0].computed_zorder
    plt.close(fig)
    panel = next(p for p in FIGURES["fig9"].panels if p.letter == "d")
    assert panel.ours and panel.signal == "depth" and panel.reference == "desired_depth"


def test_fig3_folds_into_two_legible_rows():
    from aurv_drake.loops.diagrams import MakeCircle3DDiagram, gain_controllers
    from study.report.diagram_figure import diagram_graph, fold_layout, layout_graph

    diagram, _ = MakeCircle3DDiagram(gain_controllers({"vertical": [-0.5, -0.37, -0.55],
                                                       "horizontal": [1.1, -1.1]}))
    flat = layout_graph(diagram_graph(diagram))
    width = lambda g: (max(n.x + n.width / 2 for n in g.nodes.values())      # noqa: E731
                       - min(n.x - n.width / 2 for n in g.nodes.values()))
    flat_width = width(flat)
    folded = fold_layout(layout_graph(diagram_graph(diagram)))
    assert width(folded) < 0.6 * flat_width
    boxes = list(folded.nodes.values())
    for i, a in enumerate(boxes):                          # no two blocks overlap
        for b in boxes[i + 1:]:
            assert (abs(a.x - b.x) >= (a.width + b.width) / 2 or abs(a.y - b.y) >= (a.height + b.height) / 2), \
                (a.name, b.name)
    crossing = [e for e in folded.edges if e.fold]
    assert crossing and all(len(e.fold) == 6 for e in crossing)
    # No wire of the channel runs through a block.
    for e in crossing:
        for (x0, y0), (x1, y1) in zip(e.fold[1:-1], e.fold[2:-1]):
            for n in boxes:
                if x0 == x1:
                    assert not (n.x - n.width / 2 < x0 < n.x + n.width / 2
                                and n.y - n.height / 2 < max(y0, y1) - 1 and n.y + n.height / 2 > min(y0, y1) + 1), \
                        (e.source, e.destination, n.name)


def test_fig3_svg_is_legible_at_its_shown_width(tmp_path):
    from aurv_drake.loops.diagrams import MakeCircle3DDiagram, gain_controllers
    from study.report.diagram_figure import draw_diagram

    diagram, _ = MakeCircle3DDiagram(gain_controllers({"vertical": [-0.5, -0.37, -0.55],
                                                       "horizontal": [1.1, -1.1]}))
    svg = draw_diagram(diagram, tmp_path / "fig3.svg", show_types=False, rows=2).read_text()
    assert _min_text_px(svg, FIG3_SHOWN_PX) >= 9.0
    with pytest.raises(ValueError, match="rows"):
        draw_diagram(diagram, tmp_path / "x.svg", rows=3)


def test_axis_labels_are_mathtext():
    from study.report.figures import FIGURES
    labels = {p.ylabel for spec in FIGURES.values() for p in spec.panels if p.kind != "xy" and p.ylabel}
    assert "depth error $z - z_D$ [m]" in labels and "stern-plane angle $\\delta_s$ [deg]" in labels
    assert "$y_{f/t}$ (cross-track) [m]" in labels and "yaw error $\\psi - \\psi_D$ [deg]" in labels
    assert not any("_D [" in label and "$" not in label for label in labels)
    assert all("δ" not in label and "ψ" not in label for label in labels)


def test_every_figure_has_a_difference_panel_of_ours():
    # Figs. 6, 8, 9 (the paper compares them with ANFSMC) and Figs. 5, 7 (the curves of a and d overlap).
    from study.report.figures import FIGURES
    from study.report.panels import paper_caption
    assert {f for f, spec in FIGURES.items() if spec.compares_anfsmc} == {"fig6", "fig8", "fig9"}
    for figure, spec in FIGURES.items():
        difference = [p for p in spec.panels if p.kind == "difference"]
        assert len(difference) == 1, figure
        if difference:
            panel = difference[0]
            letters = [p.letter for p in spec.panels]
            assert panel.ours and panel.letter == letters[-1] == chr(ord(letters[-2]) + 1)
            assert panel.signal.endswith("_error") and "ANFSMC" in panel.title and "$" in panel.ylabel
            assert panel.title not in paper_caption(spec)


def _difference_runs():
    t = np.linspace(0.0, 600.0, 1201)
    t_anfsmc = np.linspace(0.0, 600.0, 301)          # another time grid: interpolated onto ours
    return {"proposed": {"t": t, "cross_track_error": -0.5 * np.ones_like(t)},
            "proposed_corrected": {"t": t, "cross_track_error": 0.2 + 0.0 * t},
            "anfsmc": {"t": t_anfsmc, "cross_track_error": 1e-3 * t_anfsmc}}


def test_difference_panel_draws_abs_error_differences_with_the_window():
    import matplotlib.pyplot as plt
    from aurv_drake.loops.scenarios import default_scenarios
    from study.report.figures import CONTROLLER_STYLES, DIFFERENCE_FROM, difference_iae, panel_figure

    runs = _difference_runs()
    fig = panel_figure({"fig9_circle_3d": runs}, "fig9", "e")
    axes = fig.axes[0]
    lines = {line.get_label(): line for line in axes.get_lines()}
    ours = next(line for label, line in lines.items()
                if label.startswith(CONTROLLER_STYLES["proposed"]["label"] + " − ANFSMC"))
    t = runs["proposed"]["t"]
    transient = default_scenarios()["fig9_circle_3d"].transient_s
    shown = t >= DIFFERENCE_FROM * transient        # drawn from there on (the axis starts there)
    assert np.allclose(ours.get_xdata(), t[shown])
    assert np.allclose(ours.get_ydata(), 0.5 - 1e-3 * t[shown])
    assert axes.get_xlim()[0] == DIFFERENCE_FROM * transient
    assert any(label.startswith(CONTROLLER_STYLES["proposed_corrected"]["label"]) for label in lines)
    assert np.isclose(axes.patches[0].get_x(), transient)
    assert any(line.get_ydata()[0] == 0.0 and line.get_ydata()[-1] == 0.0 for line in axes.get_lines())
    # The y-scale is set by the window; the legend gives its ∫Δ dt.
    window = 0.5 - 1e-3 * t[t >= transient]
    assert axes.get_ylim()[0] <= window.min() and axes.get_ylim()[1] >= 0.0
    assert f"{difference_iae(t, 0.5 - 1e-3 * t, transient):+.3g}" in ours.get_label()
    assert np.isclose(difference_iae(t, 0.5 - 1e-3 * t, transient), np.trapezoid(window, t[t >= transient]))
    plt.close(fig)


def test_difference_panel_needs_both_runs(series):
    import matplotlib.pyplot as plt
    from study.report.figures import figure_to_svg, panel_figure

    runs = _difference_runs()
    del runs["anfsmc"]
    fig = panel_figure({"fig9_circle_3d": runs}, "fig9", "e")
    assert not fig.axes[0].get_lines() and "not drawn" in fig.axes[0].texts[0].get_text()
    plt.close(fig)
    # Drawn from the full series of every figure that compares with ANFSMC, legible.
    for figure in ("fig6", "fig8", "fig9"):
        fig = panel_figure(series, figure, "e")
        assert len(fig.axes[0].get_lines()) >= 3, figure
        svg = figure_to_svg(fig)
        assert "ANFSMC" in svg


def test_focus_inset_covers_no_curve():
    import matplotlib.pyplot as plt
    from study.report.figures import FIG6_FOCUS_S, INSET_CORNERS, _points_under, panel_figure

    t = np.linspace(0.0, 600.0, 1201)
    for wave in (np.where(t > 300, 1.0, 0.0),                    # fills the upper right: moves
                 np.sin(0.02 * t)):                              # fills every corner: room made at the top
        runs = {c: {"t": t, "stern_angle": np.radians(wave + 20.0 * np.exp(-t / 5.0))}
                for c in ("proposed", "anfsmc")}
        fig = panel_figure({"fig6_depth_sine": runs}, "fig6", "b")
        axes = fig.axes[0]
        inset = axes.child_axes[0]
        fig.canvas.draw()
        bounds = axes.transAxes.inverted().transform(inset.get_window_extent())
        box = (bounds[0, 0], bounds[0, 1], bounds[1, 0] - bounds[0, 0], bounds[1, 1] - bounds[0, 1])
        assert _points_under(axes, box) == 0, box
        if wave[0] == 0.0 and wave[-1] == 1.0:
            assert not np.allclose(box, INSET_CORNERS[0], atol=0.01)     # moved away from the step
        later = wave[t >= FIG6_FOCUS_S]
        assert axes.get_ylim()[1] >= later.max()
        plt.close(fig)


def test_svg_keeps_the_digits_of_its_text():
    import matplotlib.pyplot as plt
    from study.report.figures import figure_to_svg

    fig, axes = plt.subplots()
    axes.plot([0.0, 1.0], [0.0, 0.004])
    axes.set_yticks([0.0, 0.002, 0.004])
    axes.set_yticklabels(["0.000", "0.002", "0.004"])
    svg = figure_to_svg(fig)
    assert re.search(r">\s*0\.002\s*<", svg) and not re.search(r'd="[^"]*\d\.\d\d', svg)
