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
