"""Draw a Drake ``Diagram`` as a block diagram, without Graphviz.

Drake's own picture of a diagram is ``Diagram.GetGraphvizString()``, which
needs the ``dot`` program (not installable from PyPI).  This module draws the
same information with pure-Python tools only:

1. the structure is read from the live diagram -- ``GetSystems()``, every
   system's named ports, ``connection_map()`` and the exported ports
   (``GetInputPortLocators``, ``get_output_port_locator``);
2. the blocks are placed by the Sugiyama (layered, "dot"-like) layout of
   grandalf, left to right, feedback edges found by a depth-first search from
   the diagram's inputs;
3. the result is drawn with matplotlib (rounded blocks with their input ports
   on the left and output ports on the right, exported inputs and outputs as
   pills, forward wires as smooth curves, feedback wires routed below the
   blocks) and saved as SVG, PNG or PDF (by the file extension).

Example
-------
>>> from study.report.diagram_figure import draw_diagram
>>> draw_diagram(diagram, "report/fig3.svg")            # doctest: +SKIP

The report's Fig. 3 (the controller configuration of the paper) is this
drawing of the 3D mission diagram.
"""

from __future__ import annotations

import re
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch, PathPatch  # noqa: E402
from matplotlib.font_manager import FontProperties  # noqa: E402
from matplotlib.path import Path as MplPath  # noqa: E402
from matplotlib.textpath import text_to_path  # noqa: E402

__all__ = ["DiagramNode", "DiagramEdge", "DiagramGraph", "diagram_graph", "layout_graph", "fold_layout",
           "draw_diagram", "system_type_name"]

#: Font size of port names [pt]; block titles are one point larger.
FONT_SIZE = 8.0
#: Block descriptions are wrapped to this many characters per line.
DESCRIPTION_WIDTH = 44
_ROW = 13.0          # height of one port row [pt]
_PAD = 6.0           # inner padding of a block [pt]
_GAP = 14.0          # minimum gap between input and output port names [pt]
_STUB = 10.0         # straight wire leaving / entering a port [pt]
_LANE = 9.0          # vertical distance between feedback lanes [pt]


# ----------------------------------------------------------------------
@dataclass
class DiagramNode:
    """One block (a subsystem) or one exported port of the diagram.

    ``kind`` is ``"system"``, ``"input"`` (an exported diagram input) or
    ``"output"`` (an exported diagram output).  ``x, y`` (centre) and
    ``width, height`` are in points once :func:`layout_graph` has run.
    """

    name: str
    kind: str
    type_name: str = ""
    description: str = ""
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    #: A plant-like block: it has state and no direct feedthrough, so its
    #: outputs are where feedback loops start (see :func:`layout_graph`).
    is_plant: bool = False
    width: float = 0.0
    height: float = 0.0
    x: float = 0.0
    y: float = 0.0

    def input_anchor(self, index: int) -> tuple[float, float]:
        """Point on the left edge where input port ``index`` is drawn."""
        if self.kind != "system":
            return (self.x - self.width / 2, self.y)
        return (self.x - self.width / 2, self._row_y(index))

    def output_anchor(self, index: int) -> tuple[float, float]:
        """Point on the right edge where output port ``index`` is drawn."""
        if self.kind != "system":
            return (self.x + self.width / 2, self.y)
        return (self.x + self.width / 2, self._row_y(index))

    def _row_y(self, index: int) -> float:
        top = self.y + self.height / 2 - self._header_height()
        return top - _PAD / 2 - (index + 0.5) * _ROW

    def header_lines(self) -> list[str]:
        """Type name and the description wrapped to :data:`DESCRIPTION_WIDTH` characters."""
        lines = [self.type_name] if self.type_name else []
        if self.description:
            lines += textwrap.wrap(self.description, DESCRIPTION_WIDTH, break_on_hyphens=False)
        return lines

    def _header_height(self) -> float:
        return _PAD + (1 + len(self.header_lines())) * (FONT_SIZE + 3.0)


@dataclass
class DiagramEdge:
    """A wire from output port ``source_port`` of ``source`` to input port
    ``destination_port`` of ``destination`` (port indices; exported-port
    nodes have the single port 0).  ``feedback`` is set by the layout."""

    source: str
    source_port: int
    destination: str
    destination_port: int
    feedback: bool = False
    #: Points a forward wire passes between its ports (one per layer it
    #: spans, from the layout's dummy vertices); set by the layout.
    waypoints: list = field(default_factory=list)
    #: Corner points of a wire from the first row to the second of a folded
    #: layout (:func:`fold_layout`): down into the channel between the rows,
    #: left, down into its port.  Empty for every other wire.
    fold: list = field(default_factory=list)


@dataclass
class DiagramGraph:
    """The block structure of a diagram: nodes by name and wires."""

    name: str
    nodes: dict[str, DiagramNode]
    edges: list[DiagramEdge] = field(default_factory=list)

    @property
    def systems(self) -> list[DiagramNode]:
        return [n for n in self.nodes.values() if n.kind == "system"]


# ----------------------------------------------------------------------
def system_type_name(system) -> str:
    """Short class name of a Drake system, e.g. ``"Adder"`` for
    ``drake::systems::Adder<double>`` or ``"StateFeedback"`` for a Python
    ``StateFeedback_[float]``."""
    text = system.GetSystemType()
    text = re.sub(r"<.*>$", "", text)          # C++ template arguments
    text = re.sub(r"\[.*\]$", "", text)        # pydrake template arguments, StateFeedback_[float]
    text = text.split("::")[-1].split(".")[-1]
    text = re.sub(r"_?𝓣.*$", "", text)          # pydrake template suffix
    return text.rstrip("_")


def _has_state(system) -> bool:
    context = system.CreateDefaultContext()
    return (context.num_continuous_states() + context.num_discrete_state_groups()
            + context.num_abstract_states()) > 0


def _input_node_name(name: str) -> str:
    return f"input:{name}"


def _output_node_name(name: str) -> str:
    return f"output:{name}"


def diagram_graph(diagram, descriptions: Mapping[str, str] | Callable | None = None) -> DiagramGraph:
    """Read the block structure of a built Drake ``Diagram``.

    Parameters
    ----------
    diagram : pydrake.systems.framework.Diagram
    descriptions : mapping or callable, optional
        One line of text per block, shown under its type: a mapping
        ``{system name: text}`` or a callable ``system -> text or None``.

    Returns
    -------
    DiagramGraph
        One node per subsystem (a nested diagram is one block), one node per
        exported input and output, one edge per connection.
    """
    from pydrake.systems.framework import InputPortIndex, OutputPortIndex

    def describe(system) -> str:
        if descriptions is None:
            return ""
        if callable(descriptions):
            return descriptions(system) or ""
        return descriptions.get(system.get_name(), "")

    nodes: dict[str, DiagramNode] = {}
    for system in diagram.GetSystems():
        nodes[system.get_name()] = DiagramNode(
            name=system.get_name(), kind="system", type_name=system_type_name(system),
            description=describe(system),
            is_plant=bool(_has_state(system) and not system.HasAnyDirectFeedthrough()),
            inputs=tuple(system.get_input_port(i).get_name() for i in range(system.num_input_ports())),
            outputs=tuple(system.get_output_port(i).get_name() for i in range(system.num_output_ports())))
    edges = []
    connections = sorted(
        ((dst.get_name(), int(dst_port)), (src.get_name(), int(src_port)))
        for (dst, dst_port), (src, src_port) in diagram.connection_map().items())
    for (dst, dst_port), (src, src_port) in connections:
        edges.append(DiagramEdge(src, src_port, dst, dst_port))
    for i in range(diagram.num_input_ports()):
        name = diagram.get_input_port(i).get_name()
        node = _input_node_name(name)
        nodes[node] = DiagramNode(name=name, kind="input", outputs=(name,))
        for system, port in diagram.GetInputPortLocators(InputPortIndex(i)):
            edges.append(DiagramEdge(node, 0, system.get_name(), int(port)))
    for i in range(diagram.num_output_ports()):
        name = diagram.get_output_port(i).get_name()
        node = _output_node_name(name)
        nodes[node] = DiagramNode(name=name, kind="output", inputs=(name,))
        system, port = diagram.get_output_port_locator(OutputPortIndex(i))
        edges.append(DiagramEdge(system.get_name(), int(port), node, 0))
    return DiagramGraph(name=diagram.get_name(), nodes=nodes, edges=edges)


# ----------------------------------------------------------------------
def _text_width(text: str, size: float = FONT_SIZE, bold: bool = False, italic: bool = False) -> float:
    """Width of ``text`` in points, measured on matplotlib's own glyph outlines."""
    if not text:
        return 0.0
    properties = FontProperties(size=size, weight="bold" if bold else "normal",
                                style="italic" if italic else "normal")
    width, _, _ = text_to_path.get_text_width_height_descent(text, properties, ismath=False)
    return width + 1.0


def _size_node(node: DiagramNode) -> None:
    if node.kind != "system":
        node.width = _text_width(node.name) + 2 * _PAD + 6
        node.height = _ROW + 4
        return
    ports_in = max((_text_width(p) for p in node.inputs), default=0.0)
    ports_out = max((_text_width(p) for p in node.outputs), default=0.0)
    header = max([_text_width(node.name, FONT_SIZE + 1, bold=True)]
                 + [_text_width(line, FONT_SIZE - 0.5, italic=True) for line in node.header_lines()])
    node.width = max(header, ports_in + ports_out + _GAP) + 2 * _PAD
    rows = max(len(node.inputs), len(node.outputs), 1)
    node.height = node._header_height() + rows * _ROW + _PAD


def _feedback_edges(graph: DiagramGraph, roots: Sequence[str],
                    plants: Sequence[str]) -> set[tuple[str, str]]:
    """Node pairs drawn as feedback wires (right to left).

    Wires from a plant to another (non-plant) block are feedback; the other
    cycles are broken where a depth-first search from ``roots`` closes them.
    Reversing these edges leaves an acyclic graph.
    """
    plants = set(plants)
    back: set[tuple[str, str]] = set()
    successors: dict[str, list[str]] = {name: [] for name in graph.nodes}
    for e in graph.edges:
        pair = (e.source, e.destination)
        if (e.source in plants and e.destination not in plants
                and graph.nodes[e.destination].kind == "system"):
            back.add(pair)
            if e.source not in successors[e.destination]:
                successors[e.destination].append(e.source)   # reversed
        elif e.destination not in successors[e.source]:
            successors[e.source].append(e.destination)
    state: dict[str, str] = {}

    def visit(name: str) -> None:
        state[name] = "active"
        for nxt in successors[name]:
            if state.get(nxt) == "active":
                # Never a reversed plant wire: nothing leads from a plant
                # back to a non-plant block once those wires are reversed.
                back.add((name, nxt))
            elif nxt not in state:
                visit(nxt)
        state[name] = "done"

    for name in list(roots) + list(graph.nodes):
        if name not in state:
            visit(name)
    return back


def _default_roots(graph: DiagramGraph) -> list[str]:
    incoming = {e.destination for e in graph.edges if e.source != e.destination}
    roots = [name for name, n in graph.nodes.items() if n.kind == "input"]
    roots += [name for name, n in graph.nodes.items() if n.kind == "system" and name not in incoming]
    if not roots and graph.systems:
        roots = [graph.systems[0].name]  # a closed loop: start from the first system added
    return roots


def layout_graph(graph: DiagramGraph, roots: Sequence[str] | None = None,
                 plants: Sequence[str] | None = None,
                 layer_gap: float = 46.0, node_gap: float = 18.0) -> DiagramGraph:
    """Place the nodes of ``graph`` left to right (in place) and mark feedback wires.

    Parameters
    ----------
    graph : DiagramGraph
    roots : sequence of str, optional
        Node names to put in the first layer (default: exported inputs, blocks
        without inputs, else the first block).  Exported-input nodes are named
        ``"input:<port>"``.
    plants : sequence of str, optional
        Blocks whose outgoing wires are feedback (drawn right to left, below
        the blocks); default: the blocks with state and no direct feedthrough.
    layer_gap, node_gap : float
        Horizontal gap between layers and vertical gap between blocks [pt].

    Returns
    -------
    DiagramGraph
        The same object, with coordinates set.
    """
    from grandalf.graphs import Edge, Graph, Vertex
    from grandalf.layouts import SugiyamaLayout

    class _View:
        def __init__(self, w, h):
            self.w, self.h, self.xy = w, h, (0.0, 0.0)

    # grandalf keeps vertices and edges in Python sets in places (connected components, poset
    # algebra); with the default id()-based hash their iteration order depends on memory
    # addresses, i.e. on the machine.  A hash from the creation index makes the layout a
    # function of the graph alone.
    class _Vertex(Vertex):
        def __init__(self, data, index):
            super().__init__(data)
            self._index = index

        def __hash__(self):
            return self._index

    class _Edge(Edge):
        def __init__(self, x, y, index):
            super().__init__(x, y)
            self._index = index

        def __hash__(self):
            return self._index

    for node in graph.nodes.values():
        _size_node(node)
    roots = list(roots) if roots is not None else _default_roots(graph)
    unknown = [r for r in roots if r not in graph.nodes]
    if unknown:
        raise ValueError(f"unknown root node(s) {unknown}; nodes are {sorted(graph.nodes)}")
    if plants is None:
        plants = [n.name for n in graph.systems if n.is_plant]
    unknown = [p for p in plants if p not in graph.nodes]
    if unknown:
        raise ValueError(f"unknown plant block(s) {unknown}; nodes are {sorted(graph.nodes)}")
    back = _feedback_edges(graph, roots, plants)

    vertices = {}
    for index, (name, node) in enumerate(graph.nodes.items()):
        vertex = _Vertex(name, index)
        # grandalf stacks layers vertically: swap width and height for a
        # left-to-right drawing and transpose the result below.
        vertex.view = _View(node.height, node.width)
        vertices[name] = vertex
    pairs = []
    for e in graph.edges:
        pair = (e.source, e.destination)
        if e.source != e.destination and pair not in pairs and pair[::-1] not in pairs:
            pairs.append(pair)
    edge_objects = {pair: _Edge(vertices[pair[0]], vertices[pair[1]], index) for index, pair in enumerate(pairs)}
    layout = Graph(list(vertices.values()), list(edge_objects.values()))

    offset = 0.0
    waypoints: dict[tuple[str, str], list] = {}
    for component in layout.C:
        names = {v.data for v in component.sV}
        sugiyama = SugiyamaLayout(component)
        sugiyama.xspace = node_gap
        sugiyama.yspace = layer_gap
        component_roots = [vertices[r] for r in roots if r in names]
        if not component_roots:
            component_roots = [component.sV[0]]
        inverted = [edge_objects[p] for p in pairs if p in back and p[0] in names]
        sugiyama.init_all(roots=component_roots, inverted_edges=inverted)
        sugiyama.draw(3)
        ys = [v.view.xy[0] for v in component.sV]
        top = min(y - v.view.w / 2 for y, v in zip(ys, component.sV))
        bottom = max(y + v.view.w / 2 for y, v in zip(ys, component.sV))

        def transpose(xy, top=top, offset=offset):
            return (xy[1], -(xy[0] - top) - offset)   # first layer order at the top

        for v in component.sV:
            node = graph.nodes[v.data]
            node.x, node.y = transpose(v.view.xy)
        for pair, edge_object in edge_objects.items():
            if pair[0] in names and edge_object in sugiyama.ctrls:
                ctrl = sugiyama.ctrls[edge_object]
                ranks = sorted(r for r, v in ctrl.items() if v not in (edge_object.v[0], edge_object.v[1]))
                points = []
                for r in ranks:
                    x, y = transpose(ctrl[r].view.xy)
                    half = max((v.view.h for v in sugiyama.layers[r]
                                if v not in sugiyama.ctrls.get(edge_object, {}).values()), default=0.0) / 2
                    points += [(x - half, y), (x + half, y)]
                waypoints[pair] = points
        offset += bottom - top + 3 * node_gap
    for e in graph.edges:
        src, dst = graph.nodes[e.source], graph.nodes[e.destination]
        e.feedback = e.source == e.destination or dst.x <= src.x
        points = waypoints.get((e.source, e.destination), waypoints.get((e.destination, e.source), []))
        e.waypoints = [] if e.feedback else sorted(points)
    return graph


def fold_layout(graph: DiagramGraph, gap: float = 18.0) -> DiagramGraph:
    """Fold a laid-out graph (:func:`layout_graph`) into two rows, in place.

    The layers are cut where the drawing's width is halved; the layers after the cut move below the
    first row, indented so that feedback wires can rise at its left.  Wires from the first row to the
    second run through a channel between the rows, each in its own lane (``edge.fold``); feedback
    wires are re-planned by the drawing as usual.  A drawing half as wide is shown at twice the scale,
    so its text stays legible at a page's width.
    """
    nodes = list(graph.nodes.values())
    layers = sorted({round(n.x, 6) for n in nodes})
    if len(layers) < 2:
        return graph
    left = min(n.x - n.width / 2 for n in nodes)
    right = max(n.x + n.width / 2 for n in nodes)
    middle = 0.5 * (left + right)
    # Cut between the two layers whose gap is nearest to the middle.
    edges_of = [(max(n.x + n.width / 2 for n in nodes if round(n.x, 6) == a),
                 min(n.x - n.width / 2 for n in nodes if round(n.x, 6) == b)) for a, b in zip(layers, layers[1:])]
    cut = min(edges_of, key=lambda e: abs(0.5 * (e[0] + e[1]) - middle))
    cut_x = 0.5 * (cut[0] + cut[1])
    first = {key for key, n in graph.nodes.items() if n.x < cut_x}
    second = [n for key, n in graph.nodes.items() if key not in first]
    if not second or not first:
        return graph
    for names in (first, set(graph.nodes) - first):
        _compress(graph, names, gap)
    crossing = [e for e in graph.edges if e.source in first and e.destination not in first]
    lanes = len({(e.source, e.source_port) for e in crossing})
    feedback_lanes = len({(e.source, e.source_port) for e in graph.edges
                          if e.source not in first and e.destination in first})
    row1_bottom = min(graph.nodes[n].y - graph.nodes[n].height / 2 for n in first)
    row2_top = max(n.y + n.height / 2 for n in second)
    row2_left = min(n.x - n.width / 2 for n in second)
    channel = (lanes + 1) * _LANE + 2 * gap
    dx = (left + (feedback_lanes + 2) * _LANE + _STUB + gap) - row2_left
    dy = (row1_bottom - channel) - row2_top
    for n in second:
        n.x += dx
        n.y += dy
    for e in graph.edges:
        if e.source not in first and e.destination not in first:
            e.waypoints = [(x + dx, y + dy) for x, y in e.waypoints]
        elif e.source in first and e.destination not in first:
            e.waypoints = []
    order = {}
    for e in crossing:
        order.setdefault((e.source, e.source_port), len(order))
    for e in graph.edges:
        src, dst = graph.nodes[e.source], graph.nodes[e.destination]
        e.feedback = e.source == e.destination or (dst.x <= src.x and e not in crossing)
        e.fold = []
        if e in crossing:
            e.feedback = False
            lane = order[(e.source, e.source_port)]
            a, b = src.output_anchor(e.source_port), dst.input_anchor(e.destination_port)
            level = row1_bottom - gap - (lane + 1) * _LANE
            x_out = _clear(graph, first, a[0] + _STUB + _LANE * lane, a[1], level, 4.0)
            x_in = _clear(graph, set(graph.nodes) - first, b[0] - _STUB - _LANE * lane, level, b[1], -4.0)
            e.fold = [a, (x_out, a[1]), (x_out, level), (x_in, level), (x_in, b[1]), b]
    return graph


def _compress(graph: DiagramGraph, names, gap: float) -> None:
    """Close the empty horizontal bands of a row (taller than ``2 * gap``) down to ``2 * gap``: the
    row's blocks and the waypoints of its own wires move with the map, nothing else changes."""
    nodes = [graph.nodes[n] for n in names]
    spans = sorted((n.y - n.height / 2, n.y + n.height / 2) for n in nodes)
    bands = []
    for low, high in spans:
        if bands and low <= bands[-1][1] + 2 * gap:
            bands[-1][1] = max(bands[-1][1], high)
        else:
            bands.append([low, high])
    if len(bands) < 2:
        return
    # y -> y + shift(y): bands keep their size, each gap above the lowest band shrinks to 2 * gap.
    shifts, removed = [], 0.0
    for (low, high), (next_low, _) in zip(bands, bands[1:]):
        removed += (next_low - high) - 2 * gap
        shifts.append((high, next_low, removed))

    def move(y: float) -> float:
        total = 0.0
        for high, next_low, cumulative in shifts:
            if y >= next_low:
                total = cumulative
            elif y > high:       # inside a closed gap: proportionally
                before = cumulative - ((next_low - high) - 2 * gap)
                total = before + ((next_low - high) - 2 * gap) * (y - high) / (next_low - high)
        return y - total

    names = set(names)
    for n in nodes:
        n.y = move(n.y)
    for e in graph.edges:
        if e.source in names and e.destination in names:
            e.waypoints = [(x, move(y)) for x, y in e.waypoints]


def _clear(graph: DiagramGraph, names, x: float, y0: float, y1: float, step: float) -> float:
    """``x`` moved right (``step`` > 0) or left (< 0) until a vertical from ``y0`` to ``y1`` crosses no
    block of ``names``; each move clears the blocks hit by ``|step|``."""
    lo, hi = min(y0, y1), max(y0, y1)
    for _ in range(len(graph.nodes)):
        hit = [n for n in (graph.nodes[k] for k in names)
               if n.x - n.width / 2 - 2 < x < n.x + n.width / 2 + 2 and n.y - n.height / 2 < hi - 0.5
               and n.y + n.height / 2 > lo + 0.5]
        if not hit:
            return x
        x = (max(n.x + n.width / 2 for n in hit) if step > 0 else min(n.x - n.width / 2 for n in hit)) + step
    return x


# ----------------------------------------------------------------------
def _forward_path(points: list[tuple[float, float]]) -> MplPath:
    """Cubic Bézier segments with horizontal tangents at every point."""
    vertices, codes = [points[0]], [MplPath.MOVETO]
    for (x0, y0), (x1, y1) in zip(points[:-1], points[1:]):
        dx = max(abs(x1 - x0) * 0.5, 4.0)
        vertices += [(x0 + dx, y0), (x1 - dx, y1), (x1, y1)]
        codes += [MplPath.CURVE4] * 3
    return MplPath(vertices, codes)


def _orthogonal_path(points: list[tuple[float, float]], radius: float = 5.0) -> MplPath:
    """Polyline with rounded corners."""
    vertices, codes = [points[0]], [MplPath.MOVETO]
    for i in range(1, len(points) - 1):
        (xa, ya), (xb, yb), (xc, yc) = points[i - 1], points[i], points[i + 1]
        len_in = max(abs(xb - xa) + abs(yb - ya), 1e-9)
        len_out = max(abs(xc - xb) + abs(yc - yb), 1e-9)
        r = min(radius, len_in / 2, len_out / 2)
        p_in = (xb - (xb - xa) / len_in * r, yb - (yb - ya) / len_in * r)
        p_out = (xb + (xc - xb) / len_out * r, yb + (yc - yb) / len_out * r)
        vertices += [p_in, (xb, yb), p_out]
        codes += [MplPath.LINETO, MplPath.CURVE3, MplPath.CURVE3]
    vertices.append(points[-1])
    codes.append(MplPath.LINETO)
    return MplPath(vertices, codes)


@dataclass(frozen=True)
class _FeedbackRoute:
    side: str      # "below" or "above" the blocks
    level: float   # y of the bus
    x_out: float   # x of the vertical leaving the source
    x_in: float    # x of the vertical entering the destination


def _crossings(graph: DiagramGraph, x: float, y0: float, y1: float) -> int:
    """Number of blocks a vertical segment at ``x`` from ``y0`` to ``y1`` would cross."""
    lo, hi = min(y0, y1), max(y0, y1)
    return sum(1 for n in graph.nodes.values()
               if n.x - n.width / 2 - 1 < x < n.x + n.width / 2 + 1
               and n.y - n.height / 2 < hi and n.y + n.height / 2 > lo)


def _plan_feedback(graph: DiagramGraph) -> dict[int, _FeedbackRoute]:
    """Route every feedback wire along a bus below or above the blocks.

    Each output port that feeds back gets one bus (lane) per side it uses;
    a wire takes the side whose two verticals cross fewer blocks (below on a
    tie), as in a hand-drawn block diagram.
    """
    nodes = list(graph.nodes.values())
    floor = min(n.y - n.height / 2 for n in nodes)
    ceiling = max(n.y + n.height / 2 for n in nodes)
    feedback = [e for e in graph.edges if e.feedback]
    ports = sorted({(e.source, e.source_port) for e in feedback},
                   key=lambda p: (graph.nodes[p[0]].x, -graph.nodes[p[0]].output_anchor(p[1])[1]))
    order = {port: i for i, port in enumerate(ports)}
    sides = {}
    for e in feedback:
        src, dst = graph.nodes[e.source], graph.nodes[e.destination]
        a, b = src.output_anchor(e.source_port), dst.input_anchor(e.destination_port)
        shift = order[(e.source, e.source_port)] * 3.0
        xa, xb = a[0] + _STUB + shift, b[0] - _STUB - shift
        cost = {side: _crossings(graph, xa, a[1], level) + _crossings(graph, xb, b[1], level)
                for side, level in (("below", floor - _LANE), ("above", ceiling + _LANE))}
        sides[id(e)] = "above" if cost["above"] < cost["below"] else "below"
    lanes: dict[str, dict] = {"below": {}, "above": {}}
    for e in feedback:
        side_lanes = lanes[sides[id(e)]]
        side_lanes.setdefault((e.source, e.source_port), len(side_lanes))
    routes = {}
    for e in feedback:
        side = sides[id(e)]
        lane = lanes[side][(e.source, e.source_port)]
        level = floor - (lane + 1) * _LANE if side == "below" else ceiling + (lane + 1) * _LANE
        shift = order[(e.source, e.source_port)] * 3.0
        a = graph.nodes[e.source].output_anchor(e.source_port)
        b = graph.nodes[e.destination].input_anchor(e.destination_port)
        routes[id(e)] = _FeedbackRoute(side, level, a[0] + _STUB + shift, b[0] - _STUB - shift)
    return routes


def _route(graph: DiagramGraph, edge: DiagramEdge, feedback: _FeedbackRoute | None) -> MplPath:
    """Forward wires: a smooth curve between the ports through the layout's
    waypoints.  Feedback wires: orthogonal, along their bus."""
    src, dst = graph.nodes[edge.source], graph.nodes[edge.destination]
    a = src.output_anchor(edge.source_port)
    b = dst.input_anchor(edge.destination_port)
    if edge.fold:
        return _orthogonal_path(list(edge.fold))
    if feedback is None:
        return _forward_path([a, (a[0] + _STUB, a[1]), *edge.waypoints, (b[0] - _STUB, b[1]), b])
    return _orthogonal_path([a, (feedback.x_out, a[1]), (feedback.x_out, feedback.level),
                             (feedback.x_in, feedback.level), (feedback.x_in, b[1]), b])


def draw_diagram(diagram, path, *, title: str | None = None, roots: Sequence[str] | None = None,
                 descriptions: Mapping[str, str] | Callable | None = None, show_types: bool = True,
                 dpi: int = 150, rows: int = 1) -> Path:
    """Draw ``diagram`` as a left-to-right block diagram and save it to ``path``.

    Parameters
    ----------
    diagram : pydrake.systems.framework.Diagram
        A built diagram (its subsystems, ports and connections are drawn;
        nested diagrams appear as one block).
    path : str or Path
        Output file; the format follows the extension (``.svg``, ``.png``, ``.pdf``).
    title : str, optional
        Drawn above the blocks (default: none).
    roots : sequence of str, optional
        Blocks of the first layer, see :func:`layout_graph`.
    descriptions : mapping or callable, optional
        One line of text per block, see :func:`diagram_graph`.
    show_types : bool
        Show each block's system class under its name.
    dpi : int
        Resolution of raster output.
    rows : int
        1, or 2 to fold the layers into two rows (:func:`fold_layout`): half the width, so the
        drawing can be shown at twice the scale.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If the diagram has no subsystems or ``roots`` names an unknown block.
    """
    graph = diagram_graph(diagram, descriptions)
    if not show_types:
        for node in graph.systems:
            node.type_name = ""
    if not graph.systems:
        raise ValueError("the diagram has no subsystems to draw")
    layout_graph(graph, roots=roots)
    if rows == 2:
        fold_layout(graph)
    elif rows != 1:
        raise ValueError(f"rows must be 1 or 2, got {rows!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    import matplotlib.style

    # Drawn and saved in matplotlib's defaults (whatever the process set before, e.g. another figure's
    # font sizes) with the report's SVG settings: the file depends on the diagram alone.
    with matplotlib.style.context({"svg.fonttype": "none", "svg.hashsalt": "aurv-drake"}, after_reset=True):
        figure = _draw_graph(graph, title)
        figure.savefig(path, dpi=dpi, metadata={"Date": None} if path.suffix == ".svg" else None)
    plt.close(figure)
    return path


def _draw_graph(graph: DiagramGraph, title: str | None):
    nodes = list(graph.nodes.values())
    routes = _plan_feedback(graph)
    levels = ([r.level for r in routes.values()] + [y for e in graph.edges for _, y in e.waypoints]
              + [y for e in graph.edges for _, y in e.fold])
    left = min([n.x - n.width / 2 for n in nodes] + [r.x_in for r in routes.values()]
               + [x for e in graph.edges for x, _ in e.fold]) - 8
    right = max([n.x + n.width / 2 for n in nodes] + [r.x_out for r in routes.values()]) + 8
    top = max([n.y + n.height / 2 for n in nodes] + levels) + 6 + (FONT_SIZE + 10 if title else 0)
    bottom = min([n.y - n.height / 2 for n in nodes] + levels) - 6
    width_pt, height_pt = right - left, top - bottom
    figure = plt.figure(figsize=(width_pt / 72.0, height_pt / 72.0))
    axes = figure.add_axes((0, 0, 1, 1))
    axes.set_xlim(left, right)
    axes.set_ylim(bottom, top)
    axes.set_axis_off()
    axes.set_aspect("equal")

    wire = dict(edgecolor="#333333", linewidth=0.9)
    for e in graph.edges:
        route = _route(graph, e, routes.get(id(e)))
        axes.add_patch(PathPatch(route, facecolor="none", zorder=1, **wire))
        end = graph.nodes[e.destination].input_anchor(e.destination_port)
        axes.add_patch(FancyArrowPatch((end[0] - 6, end[1]), end, arrowstyle="-|>", mutation_scale=7,
                                       facecolor="#333333", shrinkA=0, shrinkB=0, zorder=2, **wire))
    # Junction dots where a bus branches (every branch but the farthest one).
    buses: dict[tuple, list[float]] = {}
    for e in graph.edges:
        if id(e) in routes:
            r = routes[id(e)]
            buses.setdefault((e.source, e.source_port, r.level), []).append(r.x_in)
    for (_, _, level), xs in buses.items():
        xs = sorted(set(xs))
        if len(xs) > 1:
            axes.plot(xs[1:], [level] * (len(xs) - 1), "o", color="#333333", markersize=2.2, zorder=2)

    for node in nodes:
        x0, y0 = node.x - node.width / 2, node.y - node.height / 2
        if node.kind == "system":
            axes.add_patch(FancyBboxPatch((x0, y0), node.width, node.height,
                                          boxstyle="round,pad=0,rounding_size=4", facecolor="#eef3fa",
                                          edgecolor="#2c4f7c", linewidth=1.0, zorder=3))
            y_text = node.y + node.height / 2 - _PAD - FONT_SIZE / 2
            axes.text(node.x, y_text, node.name, ha="center", va="center", fontsize=FONT_SIZE + 1,
                      fontweight="bold", zorder=4)
            for line in node.header_lines():
                y_text -= FONT_SIZE + 3
                axes.text(node.x, y_text, line, ha="center", va="center", fontsize=FONT_SIZE - 0.5,
                          fontstyle="italic", color="#555555", zorder=4)
            separator = node.y + node.height / 2 - node._header_height() + 1
            axes.plot([x0 + 2, x0 + node.width - 2], [separator, separator], color="#9fb3cc",
                      linewidth=0.6, zorder=4)
            for i, name in enumerate(node.inputs):
                px, py = node.input_anchor(i)
                axes.text(px + 4, py, name, ha="left", va="center", fontsize=FONT_SIZE, zorder=4)
            for i, name in enumerate(node.outputs):
                px, py = node.output_anchor(i)
                axes.text(px - 4, py, name, ha="right", va="center", fontsize=FONT_SIZE, zorder=4)
        else:
            colour = "#e8f4e8" if node.kind == "input" else "#fbeee0"
            axes.add_patch(FancyBboxPatch((x0, y0), node.width, node.height,
                                          boxstyle=f"round,pad=0,rounding_size={node.height / 2}",
                                          facecolor=colour, edgecolor="#555555", linewidth=0.9, zorder=3))
            axes.text(node.x, node.y, node.name, ha="center", va="center", fontsize=FONT_SIZE, zorder=4)
    if title:
        axes.text((left + right) / 2, top - 4, title, ha="center", va="top", fontsize=FONT_SIZE + 2,
                  fontweight="bold")
    return figure
