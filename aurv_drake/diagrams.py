"""Closed loops of the paper's Figs. 5-9 as wirings and Drake diagrams.

For each scenario a ``*_wiring(scenario, controller)`` function returns a
:class:`ScenarioWiring`: the :class:`~aurv_drake.blocks.Wiring` of the loop
(blocks of :mod:`aurv_drake.plant`, :mod:`aurv_drake.guidance`,
:mod:`aurv_drake.controllers`) plus the named time series to log.  The
``Make…Diagram`` builders realize it with
:func:`~aurv_drake.blocks.build_diagram` (one named templated system per
block; the 3D loop is the paper's Figure 3), and
:mod:`aurv_drake.simulation` turns the same wiring into the fast
``SymbolicVectorSystem``.

Inner controllers are arguments (the interface of
:mod:`aurv_drake.controllers`): a ``Block``, a factory ``plane -> Block``, or a
mapping ``{"vertical": ..., "horizontal": ...}`` of either.  The builder
renames the block to ``vertical_controller`` / ``horizontal_controller`` so
handles and series names do not depend on the controller.

Block names (the same in every scenario that has them)::

    depth_reference -> depth_backstepping -> vertical_controller -> stern_servo -> plant
    guidance / heading_reference -> yaw_backstepping -> horizontal_controller -> rudder_servo -> plant
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Mapping, Union

from aurv_drake.blocks import Block, Wiring, build_diagram
from aurv_drake.controllers import (
    fin_actuator_block,
    plane_state_selector_block,
    plane_state_size,
    state_feedback_block,
    vehicle_selector_block,
)
from aurv_drake.guidance import (
    depth_backstepping_block,
    reference_source_block,
    serret_frenet_guidance_block,
    yaw_backstepping_block,
)
from aurv_drake.parameters import InfanteParameters
from aurv_drake.paths import (
    CirclePath,
    ConstantReference,
    PiecewiseConstantReference,
    PolynomialPath,
    SineReference,
)
from aurv_drake.plant import horizontal_plant_block, vehicle_block, vertical_plant_block
from aurv_drake.scenarios import (
    CircleScenario,
    DepthSineScenario,
    DepthStepsScenario,
    SplineScenario,
    YawStepsScenario,
)

__all__ = [
    "ControllerSpec",
    "ScenarioWiring",
    "gain_controllers",
    "resolve_controller",
    "depth_steps_wiring",
    "depth_sine_wiring",
    "yaw_steps_wiring",
    "spline_wiring",
    "circle_3d_wiring",
    "scenario_wiring",
    "MakeDepthStepsDiagram",
    "MakeDepthSineDiagram",
    "MakeYawStepsDiagram",
    "MakeSplineDiagram",
    "MakeCircle3DDiagram",
    "MakeScenarioDiagram",
]

#: A Block, a factory ``plane -> Block``, or ``{plane: Block or factory}``.
ControllerSpec = Union[Block, Callable[[str], Block], Mapping[str, Union[Block, Callable[[str], Block]]]]


@dataclass(frozen=True, eq=False)
class ScenarioWiring:
    """A scenario's closed loop and the time series it logs.

    Attributes
    ----------
    scenario : the scenario dataclass.
    wiring : Wiring of the closed loop.
    series : ``{series name: ("block.port", index)}``.
    """

    scenario: object
    wiring: Wiring
    series: Mapping[str, tuple[str, int]]

    @property
    def logged_ports(self) -> tuple[str, ...]:
        """The distinct ``"block.port"`` s the series are taken from (in first-use order)."""
        return tuple(dict.fromkeys(port for port, _ in self.series.values()))


# ---------------------------------------------------------------- controllers
def gain_controllers(gains: Mapping[str, object]) -> Callable[[str], Block]:
    """A controller factory of state feedback blocks from ``{plane: K}``."""
    gains = dict(gains)

    def factory(plane: str) -> Block:
        if plane not in gains:
            raise KeyError(f"no state feedback gain for the {plane} plane; have {sorted(gains)}")
        return state_feedback_block(f"{plane}_controller", gains[plane], plane)

    return factory


def resolve_controller(spec: ControllerSpec, plane: str, name: str | None = None) -> Block:
    """The inner controller Block for ``plane``, checked against the interface and renamed."""
    if isinstance(spec, Mapping):
        if plane not in spec:
            raise KeyError(f"controller mapping has no entry for the {plane} plane: {sorted(spec)}")
        spec = spec[plane]
    block = spec if isinstance(spec, Block) else spec(plane)
    if not isinstance(block, Block):
        raise TypeError(f"controller factory returned {type(block).__name__}, expected a Block")
    n = plane_state_size(plane)
    try:
        sizes = {port: block.input(port).size for port in ("plane_state", "reference")}
        sizes["fin_command"] = block.output("fin_command").size
    except KeyError as error:
        raise ValueError(f"controller {block.name!r} violates the inner-loop interface: {error}") from None
    expected = {"plane_state": n, "reference": n, "fin_command": 1}
    if sizes != expected or len(block.inputs) != 2:
        raise ValueError(f"controller {block.name!r} for the {plane} plane must have exactly inputs "
                         f"plane_state ({n}), reference ({n}) and output fin_command (1); got inputs "
                         f"{[(p.name, p.size) for p in block.inputs]}, fin_command {sizes['fin_command']}")
    return dataclasses.replace(block, name=name or f"{plane}_controller")


# ---------------------------------------------------------------- pieces
def _vertical_chain(scenario, controller: ControllerSpec, state_source: str, plane_state_source: str,
                    depth_reference) -> tuple[list[Block], list[tuple[str, str]]]:
    """depth_reference -> depth_backstepping -> vertical_controller -> stern_servo."""
    blocks = [
        reference_source_block(depth_reference, "desired_depth", "depth_reference"),
        depth_backstepping_block(scenario.approach_angle_rad, scenario.depth_gain_per_m,
                                 scenario.speed_m_s),
        resolve_controller(controller, "vertical"),
        fin_actuator_block("stern_servo", scenario.fins),
    ]
    connections = [
        ("depth_reference.desired_depth", "depth_backstepping.desired_depth"),
        (state_source, "depth_backstepping.vertical_state"),
        (plane_state_source, "vertical_controller.plane_state"),
        ("depth_backstepping.reference", "vertical_controller.reference"),
        ("vertical_controller.fin_command", "stern_servo.fin_command"),
    ]
    return blocks, connections


def _horizontal_chain(scenario, controller: ControllerSpec, state_source: str, plane_state_source: str,
                      heading_source: str, feedforward_source: str | None):
    """(guidance or heading reference) -> yaw_backstepping -> horizontal_controller -> rudder_servo."""
    blocks = [
        yaw_backstepping_block(scenario.heading_gain_per_s,
                               heading_rate_feedforward=feedforward_source is not None),
        resolve_controller(controller, "horizontal"),
        fin_actuator_block("rudder_servo", scenario.fins),
    ]
    connections = [
        (heading_source, "yaw_backstepping.desired_heading"),
        (state_source, "yaw_backstepping.horizontal_state"),
        (plane_state_source, "horizontal_controller.plane_state"),
        ("yaw_backstepping.reference", "horizontal_controller.reference"),
        ("horizontal_controller.fin_command", "rudder_servo.fin_command"),
    ]
    if feedforward_source is not None:
        connections.append((feedforward_source, "yaw_backstepping.heading_rate_feedforward"))
    return blocks, connections


_VERTICAL_SERIES = {
    "depth": ("vertical_plant.state", 4),
    "desired_depth": ("depth_reference.desired_depth", 0),
    "depth_error": ("depth_backstepping.depth_error", 0),
    "heave": ("vertical_plant.state", 0),
    "pitch_rate": ("vertical_plant.state", 1),
    "pitch": ("vertical_plant.state", 2),
    "desired_pitch": ("depth_backstepping.desired_pitch", 0),
    "stern_command": ("vertical_controller.fin_command", 0),
    "stern_angle": ("stern_servo.fin_angle", 0),
}
_HORIZONTAL_SERIES = {
    "sway": ("horizontal_plant.state", 0),
    "yaw_rate": ("horizontal_plant.state", 1),
    "heading": ("horizontal_plant.state", 2),
    "x": ("horizontal_plant.state", 3),
    "y": ("horizontal_plant.state", 4),
    "desired_yaw_rate": ("yaw_backstepping.reference", 1),
    "heading_error": ("yaw_backstepping.heading_error", 0),
    "rudder_command": ("horizontal_controller.fin_command", 0),
    "rudder_angle": ("rudder_servo.fin_angle", 0),
}
_GUIDANCE_SERIES = {
    "desired_heading": ("guidance.desired_heading", 0),
    "along_track_error": ("guidance.path_errors", 0),
    "cross_track_error": ("guidance.path_errors", 1),
    "path_parameter": ("guidance.path_parameter", 0),
    "path_x": ("guidance.path_point", 0),
    "path_y": ("guidance.path_point", 1),
    "path_tangent": ("guidance.path_tangent", 0),
}


def _vertical_plane_wiring(scenario, controller, depth_reference, parameters) -> ScenarioWiring:
    plant = vertical_plant_block(parameters, scenario.speed_m_s,
                                 initial_state=(0.0, 0.0, 0.0, 0.0, scenario.initial_depth_m))
    blocks, connections = _vertical_chain(scenario, controller, "vertical_plant.state",
                                          "vertical_selector.plane_state", depth_reference)
    blocks = blocks + [plane_state_selector_block("vertical", "vertical_selector"), plant]
    connections = connections + [("vertical_plant.state", "vertical_selector.state"),
                                 ("stern_servo.fin_angle", "vertical_plant.stern_angle")]
    wiring = Wiring(tuple(blocks), tuple(connections),
                    exported_outputs={"state": "vertical_plant.state"})
    return ScenarioWiring(scenario, wiring, dict(_VERTICAL_SERIES))


def depth_steps_wiring(scenario: DepthStepsScenario | None = None, controller: ControllerSpec = None,
                       parameters: InfanteParameters | None = None) -> ScenarioWiring:
    """Fig. 5: depth steps ``scenario.depth_steps`` (vertical plant, Theorem 1 + inner controller)."""
    scenario = scenario or DepthStepsScenario()
    return _vertical_plane_wiring(scenario, _require(controller),
                                  PiecewiseConstantReference(scenario.depth_steps), parameters)


def depth_sine_wiring(scenario: DepthSineScenario | None = None, controller: ControllerSpec = None,
                      parameters: InfanteParameters | None = None) -> ScenarioWiring:
    """Fig. 6: sinusoidal depth command (vertical plant)."""
    scenario = scenario or DepthSineScenario()
    reference = SineReference(scenario.sine_mean_m, scenario.sine_amplitude_m, scenario.sine_period_s)
    return _vertical_plane_wiring(scenario, _require(controller), reference, parameters)


def yaw_steps_wiring(scenario: YawStepsScenario | None = None, controller: ControllerSpec = None,
                     parameters: InfanteParameters | None = None) -> ScenarioWiring:
    """Fig. 7: heading steps (horizontal plant, Theorem 2 + inner controller)."""
    scenario = scenario or YawStepsScenario()
    plant = horizontal_plant_block(parameters, scenario.speed_m_s,
                                   initial_state=(0.0, 0.0, scenario.initial_heading_rad, 0.0, 0.0))
    blocks, connections = _horizontal_chain(
        scenario, _require(controller), "horizontal_plant.state", "horizontal_selector.plane_state",
        "heading_reference.desired_heading", None)
    blocks = [reference_source_block(PiecewiseConstantReference(scenario.heading_steps), "desired_heading",
                                     "heading_reference")] + blocks + [
        plane_state_selector_block("horizontal", "horizontal_selector"), plant]
    connections = connections + [("horizontal_plant.state", "horizontal_selector.state"),
                                 ("rudder_servo.fin_angle", "horizontal_plant.rudder_angle")]
    wiring = Wiring(tuple(blocks), tuple(connections), exported_outputs={"state": "horizontal_plant.state"})
    series = dict(_HORIZONTAL_SERIES, desired_heading=("heading_reference.desired_heading", 0))
    return ScenarioWiring(scenario, wiring, series)


def spline_wiring(scenario: SplineScenario | None = None, controller: ControllerSpec = None,
                  parameters: InfanteParameters | None = None) -> ScenarioWiring:
    """Fig. 8: the Table 4 quartic (horizontal plant, guidance (35)-(36), Theorem 2, inner controller)."""
    scenario = scenario or SplineScenario()
    path = PolynomialPath(scenario.x_coefficients, scenario.y_coefficients)
    x0, y0 = scenario.start_xy_m
    plant = horizontal_plant_block(parameters, scenario.speed_m_s,
                                   initial_state=(0.0, 0.0, scenario.initial_heading_rad, x0, y0))
    guidance = serret_frenet_guidance_block(path, scenario.look_ahead_m, scenario.speed_m_s,
                                            scenario.initial_path_parameter)
    feedforward = "guidance.desired_heading_rate" if scenario.heading_rate_feedforward else None
    blocks, connections = _horizontal_chain(
        scenario, _require(controller), "horizontal_plant.state", "horizontal_selector.plane_state",
        "guidance.desired_heading", feedforward)
    blocks = [guidance] + blocks + [plane_state_selector_block("horizontal", "horizontal_selector"), plant]
    connections = connections + [("horizontal_plant.state", "guidance.horizontal_state"),
                                 ("horizontal_plant.state", "horizontal_selector.state"),
                                 ("rudder_servo.fin_angle", "horizontal_plant.rudder_angle")]
    wiring = Wiring(tuple(blocks), tuple(connections), exported_outputs={"state": "horizontal_plant.state"})
    return ScenarioWiring(scenario, wiring, dict(_HORIZONTAL_SERIES, **_GUIDANCE_SERIES))


def circle_3d_wiring(scenario: CircleScenario | None = None, controller: ControllerSpec = None,
                     parameters: InfanteParameters | None = None, with_current: bool = False) -> ScenarioWiring:
    """Fig. 9 / Figure 3: both planes on the 3D vehicle, circle guidance and depth hold.

    ``controller`` is a factory or ``{"vertical": ..., "horizontal": ...}``.
    With ``with_current`` the vehicle's ``current`` input is exported
    (diagram input ``current``, 3 earth-fixed m/s).
    """
    scenario = scenario or CircleScenario()
    controller = _require(controller)
    x0, y0, z0 = scenario.start_xyz_m
    vehicle = vehicle_block(parameters, scenario.speed_m_s, with_current=with_current,
                            initial_state=(0.0, 0.0, 0.0, 0.0, 0.0, scenario.initial_heading_rad, x0, y0, z0))
    path = CirclePath(scenario.radius_m, scenario.circle_rate)
    guidance = serret_frenet_guidance_block(path, scenario.look_ahead_m, scenario.speed_m_s,
                                            scenario.initial_path_parameter)
    vertical_blocks, vertical_connections = _vertical_chain(
        scenario, controller, "plane_selector.vertical_state", "plane_selector.vertical_plane_state",
        ConstantReference(scenario.depth_m))
    feedforward = "guidance.desired_heading_rate" if scenario.heading_rate_feedforward else None
    horizontal_blocks, horizontal_connections = _horizontal_chain(
        scenario, controller, "plane_selector.horizontal_state", "plane_selector.horizontal_plane_state",
        "guidance.desired_heading", feedforward)
    blocks = ([guidance] + vertical_blocks + horizontal_blocks
              + [vehicle_selector_block("plane_selector"), vehicle])
    connections = (vertical_connections + horizontal_connections + [
        ("vehicle.state", "plane_selector.state"),
        ("plane_selector.horizontal_state", "guidance.horizontal_state"),
        ("stern_servo.fin_angle", "vehicle.stern_angle"),
        ("rudder_servo.fin_angle", "vehicle.rudder_angle"),
    ])
    exported_inputs = {"current": "vehicle.current"} if with_current else {}
    wiring = Wiring(tuple(blocks), tuple(connections), exported_inputs=exported_inputs,
                    exported_outputs={"state": "vehicle.state", "position": "vehicle.position",
                                      "attitude": "vehicle.attitude"})
    vehicle_series = {name: ("vehicle.state", index) for index, name in enumerate(
        ("heave", "pitch_rate", "pitch", "sway", "yaw_rate", "heading", "x", "y", "depth"))}
    series = dict(vehicle_series, **{k: v for k, v in _VERTICAL_SERIES.items() if k not in vehicle_series},
                  **{k: v for k, v in _HORIZONTAL_SERIES.items() if k not in vehicle_series},
                  **_GUIDANCE_SERIES)
    return ScenarioWiring(scenario, wiring, series)


_WIRINGS = {
    DepthStepsScenario: depth_steps_wiring,
    DepthSineScenario: depth_sine_wiring,
    YawStepsScenario: yaw_steps_wiring,
    SplineScenario: spline_wiring,
    CircleScenario: circle_3d_wiring,
}


def scenario_wiring(scenario, controller: ControllerSpec, parameters: InfanteParameters | None = None,
                    **kwargs) -> ScenarioWiring:
    """Dispatch on the scenario type to the ``*_wiring`` function above."""
    try:
        function = _WIRINGS[type(scenario)]
    except KeyError:
        raise TypeError(f"no wiring for scenario type {type(scenario).__name__}") from None
    return function(scenario, controller, parameters, **kwargs)


def _require(controller):
    if controller is None:
        raise ValueError("an inner-loop controller is required (a Block, a factory plane -> Block, "
                         "or {plane: ...}); e.g. gain_controllers({'vertical': K_v, 'horizontal': K_h})")
    return controller


# ---------------------------------------------------------------- diagrams
def MakeScenarioDiagram(scenario, controller: ControllerSpec,  # noqa: N802 (Drake builder style)
                        parameters: InfanteParameters | None = None, **kwargs):
    """Readable Diagram of a scenario's loop.

    Returns
    -------
    diagram : Diagram (named ``scenario.name``; exported outputs ``state`` etc.)
    handles : dict ``{block name: system}``, plus ``"wiring"`` (the ScenarioWiring).
    """
    scenario_loop = scenario_wiring(scenario, controller, parameters, **kwargs)
    diagram, systems = build_diagram(scenario_loop.wiring, name=scenario.name)
    return diagram, dict(systems, wiring=scenario_loop)


def MakeDepthStepsDiagram(controller: ControllerSpec, scenario: DepthStepsScenario | None = None,  # noqa: N802
                          parameters: InfanteParameters | None = None):
    """Fig. 5 diagram (see :func:`MakeScenarioDiagram`)."""
    return MakeScenarioDiagram(scenario or DepthStepsScenario(), controller, parameters)


def MakeDepthSineDiagram(controller: ControllerSpec, scenario: DepthSineScenario | None = None,  # noqa: N802
                         parameters: InfanteParameters | None = None):
    """Fig. 6 diagram."""
    return MakeScenarioDiagram(scenario or DepthSineScenario(), controller, parameters)


def MakeYawStepsDiagram(controller: ControllerSpec, scenario: YawStepsScenario | None = None,  # noqa: N802
                        parameters: InfanteParameters | None = None):
    """Fig. 7 diagram."""
    return MakeScenarioDiagram(scenario or YawStepsScenario(), controller, parameters)


def MakeSplineDiagram(controller: ControllerSpec, scenario: SplineScenario | None = None,  # noqa: N802
                      parameters: InfanteParameters | None = None):
    """Fig. 8 diagram."""
    return MakeScenarioDiagram(scenario or SplineScenario(), controller, parameters)


def MakeCircle3DDiagram(controller: ControllerSpec, scenario: CircleScenario | None = None,  # noqa: N802
                        parameters: InfanteParameters | None = None, with_current: bool = False):
    """Fig. 9 diagram: the paper's Figure 3 (both planes, guidance, vehicle)."""
    return MakeScenarioDiagram(scenario or CircleScenario(), controller, parameters,
                               with_current=with_current)
