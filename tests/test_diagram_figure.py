"""Tests of study.report.diagram_figure: structure read from a live Drake diagram,
layout invariants, and the saved drawing."""

from __future__ import annotations

import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, ConstantVectorSource, Gain

from aurv_drake.model.plant import VerticalPlant
from study.report.diagram_figure import diagram_graph, draw_diagram, layout_graph, system_type_name


class _StandInController(LeafSystem):
    """A stateless depth controller stand-in: stern = -k (theta - 0.1 * depth command)."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("state", 5)
        self.DeclareVectorInputPort("depth_command", 1)
        self.DeclareVectorOutputPort("stern_angle", 1, lambda c, o: o.SetFromVector(
            [-0.5 * (self.get_input_port(0).Eval(c)[2] - 0.1 * self.get_input_port(1).Eval(c)[0])]))
        self.description = "stand-in"


@pytest.fixture(scope="module")
def loop():
    builder = DiagramBuilder()
    controller = builder.AddNamedSystem("depth_controller", _StandInController())
    plant = builder.AddNamedSystem("vertical_plant", VerticalPlant())
    builder.Connect(plant.GetOutputPort("state"), controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("stern_angle"), plant.GetInputPort("stern_angle"))
    builder.ExportInput(controller.GetInputPort("depth_command"), "depth_command")
    builder.ExportOutput(plant.GetOutputPort("state"), "state")
    diagram = builder.Build()
    diagram.set_name("depth_loop")
    return diagram


def test_graph_matches_the_wiring(loop):
    graph = diagram_graph(loop)
    assert set(graph.nodes) == {"depth_controller", "vertical_plant", "input:depth_command", "output:state"}
    plant = graph.nodes["vertical_plant"]
    assert plant.inputs == ("stern_angle",) and plant.outputs == ("state",)
    assert plant.is_plant and not graph.nodes["depth_controller"].is_plant
    assert graph.nodes["depth_controller"].inputs == ("state", "depth_command")
    wires = {(e.source, e.source_port, e.destination, e.destination_port) for e in graph.edges}
    assert wires == {
        ("vertical_plant", 0, "depth_controller", 0),
        ("depth_controller", 0, "vertical_plant", 0),
        ("input:depth_command", 0, "depth_controller", 1),
        ("vertical_plant", 0, "output:state", 0),
    }


def test_layout_runs_left_to_right_with_plant_feedback(loop):
    graph = layout_graph(diagram_graph(loop))
    nodes = graph.nodes
    assert nodes["input:depth_command"].x < nodes["depth_controller"].x < nodes["vertical_plant"].x
    assert nodes["vertical_plant"].x < nodes["output:state"].x
    feedback = {(e.source, e.destination) for e in graph.edges if e.feedback}
    assert feedback == {("vertical_plant", "depth_controller")}
    # No two boxes overlap.
    boxes = list(nodes.values())
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            apart_x = abs(a.x - b.x) >= (a.width + b.width) / 2
            apart_y = abs(a.y - b.y) >= (a.height + b.height) / 2
            assert apart_x or apart_y, (a.name, b.name)


def test_port_anchors_lie_on_the_block_sides(loop):
    graph = layout_graph(diagram_graph(loop))
    node = graph.nodes["depth_controller"]
    (xl0, y0), (xl1, y1) = node.input_anchor(0), node.input_anchor(1)
    assert xl0 == xl1 == pytest.approx(node.x - node.width / 2)
    assert y0 > y1                                   # first port on top
    assert node.y - node.height / 2 < y1 < y0 < node.y + node.height / 2


def test_draw_svg_and_png(loop, tmp_path):
    svg = draw_diagram(loop, tmp_path / "loop.svg", descriptions={"depth_controller": "u = -K x (stand-in)"})
    text = svg.read_text()
    assert text.lstrip().startswith("<?xml") and "<svg" in text
    for name in ("depth_controller", "vertical_plant", "stern_angle", "depth_command", "u = -K x (stand-in)"):
        assert name in text                          # svg.fonttype none keeps text as text
    assert 'href="http' not in text                  # no external resources (namespaces only)
    png = draw_diagram(loop, tmp_path / "loop.png", title="depth loop")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_svg_is_deterministic(loop, tmp_path):
    first = draw_diagram(loop, tmp_path / "a.svg").read_text()
    second = draw_diagram(loop, tmp_path / "b.svg").read_text()
    assert first == second


def test_drake_primitives_and_type_names(tmp_path):
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("source", ConstantVectorSource([1.0]))
    gain = builder.AddNamedSystem("gain", Gain(2.0, 1))
    adder = builder.AddNamedSystem("adder", Adder(2, 1))
    builder.Connect(source.get_output_port(), gain.get_input_port())
    builder.Connect(gain.get_output_port(), adder.get_input_port(0))
    builder.Connect(source.get_output_port(), adder.get_input_port(1))
    builder.ExportOutput(adder.get_output_port(), "sum")
    diagram = builder.Build()
    assert system_type_name(adder) == "Adder"
    graph = layout_graph(diagram_graph(diagram))
    assert not any(e.feedback for e in graph.edges)
    assert graph.nodes["source"].x < graph.nodes["gain"].x < graph.nodes["adder"].x
    # The long wire source -> adder passes the gain's layer through waypoints.
    long_wire = next(e for e in graph.edges if (e.source, e.destination) == ("source", "adder"))
    assert long_wire.waypoints
    assert draw_diagram(diagram, tmp_path / "primitives.svg").stat().st_size > 1000


def test_errors(loop, tmp_path):
    with pytest.raises(ValueError, match="unknown root"):
        draw_diagram(loop, tmp_path / "x.svg", roots=["no_such_block"])
    empty = DiagramBuilder()
    empty.ExportOutput(empty.AddSystem(ConstantVectorSource([0.0])).get_output_port(), "y")
    # A diagram always has at least one subsystem; check the graph reader on it.
    assert len(diagram_graph(empty.Build()).systems) == 1


def test_mission_diagram(tmp_path):
    """Fig. 3 of the report: the 3D mission diagram of aurv_drake.loops.diagrams (an import failure is an error)."""
    from aurv_drake.loops import diagrams
    from aurv_drake.model import paper

    diagram, _ = diagrams.MakeCircle3DDiagram(diagrams.gain_controllers({"vertical": paper.VERTICAL["K"],
                                                                         "horizontal": paper.HORIZONTAL["K"]}))
    graph = layout_graph(diagram_graph(diagram))
    assert len(graph.systems) >= 3
    assert any(e.feedback for e in graph.edges)
    assert {"vehicle", "guidance", "vertical_controller", "horizontal_controller"} <= set(graph.nodes)
    feedback_sources = {e.source for e in graph.edges if e.feedback}
    assert feedback_sources == {"vehicle"}          # the plant closes every loop
    svg = draw_diagram(diagram, tmp_path / "fig3.svg", show_types=False).read_text()
    assert "vertical_controller" in svg and "BlockSystem" not in svg


def test_fig3_layout_does_not_depend_on_the_process(tmp_path):
    """The same SVG in this process and in one with another hash seed and memory layout (issue 13)."""
    import os
    import subprocess
    import sys

    script = (
        "import sys, hashlib; from pathlib import Path\n"
        "from aurv_drake.loops.diagrams import MakeCircle3DDiagram, gain_controllers\n"
        "from aurv_drake.simulation import proposed_gains\n"
        "from study.report.diagram_figure import draw_diagram\n"
        "d = MakeCircle3DDiagram(controller=gain_controllers(proposed_gains()))[0]\n"
        "print(hashlib.sha256(draw_diagram(d, Path(sys.argv[1]), show_types=False).read_bytes()).hexdigest())\n")
    digests = []
    for seed in ("0", "12345"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        out = subprocess.run([sys.executable, "-c", script, str(tmp_path / f"fig3_{seed}.svg")], env=env,
                             capture_output=True, text=True, check=True)
        digests.append(out.stdout.strip().splitlines()[-1])
    assert digests[0] == digests[1]
    assert len(digests[0]) == 64
