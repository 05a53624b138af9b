"""Closed loops of the paper's Figs. 5-9 as Drake Diagrams: the one source of truth.

:func:`scenario_loop` builds a scenario's closed loop with a
``DiagramBuilder`` from the package's ``LeafSystem`` classes
(:mod:`aurv_drake.model.plant`, :mod:`aurv_drake.model.guidance`,
:mod:`aurv_drake.model.controllers`, :mod:`aurv_drake.model.disturbances`) and Drake
primitives (``Saturation``, ``FirstOrderLowPassFilter``), every system added
with ``AddNamedSystem``, and returns a :class:`ScenarioLoop`: the Diagram,
the handles and the named time series to log.  The ``Make…Diagram``
builders return ``(diagram, systems)``; the 3D loop is the paper's Figure 3.
Everything fast is compiled from this Diagram (:mod:`aurv_drake.fast.compiled`).

Inner controllers are arguments (the interface of
:mod:`aurv_drake.model.controllers`): a Drake system, a factory ``plane -> system``,
or a mapping ``{"vertical": ..., "horizontal": ...}`` of either; any system
with inputs ``plane_state``, ``reference`` and output ``fin_command`` fits
(:func:`wrap_controller` renames the ports of one that has others, e.g.
Drake's ``PidController``).  The builder names the system
``vertical_controller`` / ``horizontal_controller`` so handles and series
names do not depend on the controller.

System names (the same in every scenario that has them)::

    depth_reference -> depth_backstepping -> vertical_controller -> stern_servo -> plant
    guidance / heading_reference -> yaw_backstepping -> horizontal_controller -> rudder_servo -> plant
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Union

from pydrake.systems.framework import DiagramBuilder, System_
from pydrake.systems.primitives import ConstantVectorSource

from aurv_drake.model.controllers import (
    PLANE_STATE_NAMES,
    StateFeedback,
    fin_actuator,
    plane_state_selector,
    plane_state_size,
    vehicle_selector,
)
from aurv_drake.model.disturbances import CurrentSettings, NoiseSettings, measurement_noise, ocean_current
from aurv_drake.model.guidance import DepthBackstepping, ReferenceSource, SerretFrenetGuidance, YawBackstepping
from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.model.paths import (
    CirclePath,
    ConstantReference,
    PiecewiseConstantReference,
    PolynomialPath,
    SineReference,
)
from aurv_drake.model.plant import HorizontalPlant, Vehicle3D, VerticalPlant
from aurv_drake.loops.scenarios import (
    CircleScenario,
    DepthSineScenario,
    DepthStepsScenario,
    SplineScenario,
    YawStepsScenario,
)

__all__ = [
    "ControllerSpec",
    "ScenarioLoop",
    "gain_controllers",
    "wrap_controller",
    "resolve_controller",
    "controller_systems",
    "scenario_loop",
    "MakeDepthStepsDiagram",
    "MakeDepthSineDiagram",
    "MakeYawStepsDiagram",
    "MakeSplineDiagram",
    "MakeCircle3DDiagram",
    "MakeScenarioDiagram",
]

#: A Drake system, a factory ``plane -> system``, or ``{plane: system or factory}``.
ControllerSpec = Union[object, Callable[[str], object], Mapping[str, object]]


@dataclass(frozen=True, eq=False)
class ScenarioLoop:
    """A scenario's closed loop and the time series it logs.

    Attributes
    ----------
    scenario : the scenario dataclass.
    diagram : Diagram of the closed loop (named ``scenario.name``).
    systems : ``{system name: system}`` handles (children of ``diagram``).
    series : ``{series name: ("system.port", index)}``.
    """

    scenario: object
    diagram: object
    systems: Mapping[str, object]
    series: Mapping[str, tuple[str, int]]

    @property
    def logged_ports(self) -> tuple[str, ...]:
        """The distinct ``"system.port"`` s the series are taken from (in first-use order)."""
        return tuple(dict.fromkeys(port for port, _ in self.series.values()))

    def output_port(self, path: str):
        """The output port ``"system.port"`` of a child system."""
        system, _, port = path.partition(".")
        return self.systems[system].GetOutputPort(port)


# ---------------------------------------------------------------- controllers
def gain_controllers(gains: Mapping[str, object]) -> Callable[[str], object]:
    """A controller factory of :class:`~aurv_drake.model.controllers.StateFeedback_` systems from ``{plane: K}``."""
    gains = dict(gains)

    def factory(plane: str):
        if plane not in gains:
            raise KeyError(f"no state feedback gain for the {plane} plane; have {sorted(gains)}")
        return StateFeedback(gains[plane], plane)

    return factory


def wrap_controller(system, *, plane_state: str, reference: str, fin_command: str, name: str = "controller"):
    """A Diagram around ``system`` with the controller interface's port names.

    E.g. Drake's ``PidController(kp=[K_v], ki=[0], kd=[K_r])`` on the
    horizontal plane, ``estimated_state`` = [v, r] and ``desired_state`` =
    [0, r_D]: ``wrap_controller(pid, plane_state="estimated_state",
    reference="desired_state", fin_command="control")``.
    """
    builder = DiagramBuilder()
    inner = builder.AddNamedSystem("inner", system)
    builder.ExportInput(inner.GetInputPort(plane_state), "plane_state")
    builder.ExportInput(inner.GetInputPort(reference), "reference")
    builder.ExportOutput(inner.GetOutputPort(fin_command), "fin_command")
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def resolve_controller(spec: ControllerSpec, plane: str, name: str | None = None):
    """The inner controller system for ``plane``, checked against the interface and named."""
    if isinstance(spec, Mapping):
        if plane not in spec:
            raise KeyError(f"controller mapping has no entry for the {plane} plane: {sorted(spec)}")
        spec = spec[plane]
    system = spec if isinstance(spec, System_[float]) else spec(plane)
    if not isinstance(system, System_[float]):
        raise TypeError(f"controller factory returned {type(system).__name__}, expected a Drake system")
    n = plane_state_size(plane)
    who = f"controller {system.get_name() or type(system).__name__!r} for the {plane} plane"
    expected = {"plane_state": n, "reference": n, "fin_command": 1}
    for port, size in expected.items():
        kind = "output" if port == "fin_command" else "input"
        has = system.HasOutputPort(port) if kind == "output" else system.HasInputPort(port)
        if not has:
            raise ValueError(f"{who} has no {kind} port {port!r} (size {size}); the interface is inputs "
                             f"plane_state ({n}), reference ({n}) and output fin_command (1)")
        actual = (system.GetOutputPort(port) if kind == "output" else system.GetInputPort(port)).size()
        if actual != size:
            raise ValueError(f"{who}: {kind} port {port!r} has size {actual}, expected {size} "
                             f"({'[' + ', '.join(PLANE_STATE_NAMES[plane]) + ']' if size == n else 'the fin angle'})")
    if system.num_input_ports() != 2:
        names = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
        raise ValueError(f"{who} must have exactly the inputs plane_state and reference, got {names}")
    system.set_name(name or f"{plane}_controller")
    return system


def controller_systems(scenario, spec: ControllerSpec) -> dict[str, object]:
    """``{plane: system}``: the inner controllers ``spec`` gives for the planes ``scenario`` flies
    (``scenario.plane``: ``"vertical"``, ``"horizontal"`` or ``"both"``), each checked and named
    (:func:`resolve_controller`).  Pass the result as the ``controller`` of :func:`scenario_loop`."""
    if spec is None:
        from aurv_drake.design.gains import proposed_gains

        spec = gain_controllers(proposed_gains())
    planes = ("vertical", "horizontal") if scenario.plane == "both" else (scenario.plane,)
    return {plane: resolve_controller(spec, plane) for plane in planes}


# ---------------------------------------------------------------- builder
class _Builder:
    """A DiagramBuilder with named systems and ``"system.port"`` connections."""

    def __init__(self):
        self.builder = DiagramBuilder()
        self.systems: dict[str, object] = {}
        self.connections: list[tuple[str, str]] = []

    def add(self, name: str, system):
        self.systems[name] = self.builder.AddNamedSystem(name, system)
        return self.systems[name]

    def _port(self, path: str, output: bool):
        system, _, port = path.partition(".")
        return self.systems[system].GetOutputPort(port) if output else self.systems[system].GetInputPort(port)

    def connect(self, *pairs: tuple[str, str]):
        """Record connections (made in :meth:`build`, once every system is added)."""
        self.connections.extend(pairs)

    def build(self, name: str, outputs: Mapping[str, str], inputs: Mapping[str, str] = ()):
        for src, dst in self.connections:
            self.builder.Connect(self._port(src, True), self._port(dst, False))
        for exported, dst in dict(inputs).items():
            self.builder.ExportInput(self._port(dst, False), exported)
        for exported, src in outputs.items():
            self.builder.ExportOutput(self._port(src, True), exported)
        try:
            diagram = self.builder.Build()
        except RuntimeError as error:
            if "already been built into a different Diagram" not in str(error):
                raise
            raise ValueError(f"{name}: a system instance is already part of another Diagram ({error}); a Drake system "
                             "can be built into one Diagram only: pass a factory that makes a new system per call, "
                             "e.g. lambda plane: MyController(plane)") from None
        diagram.set_name(name)
        return diagram


def _vertical_chain(b: _Builder, scenario, controller: ControllerSpec, state_source: str,
                    plane_state_source: str, depth_reference) -> None:
    """depth_reference -> depth_backstepping -> vertical_controller -> stern_servo.

    A constant depth is Drake's ``ConstantVectorSource`` (output ``y0``); steps and sines are a
    :class:`~aurv_drake.model.guidance.ReferenceSource` (output ``desired_depth``).
    """
    if isinstance(depth_reference, ConstantReference):
        b.add("depth_reference", ConstantVectorSource([float(depth_reference.level)]))
        reference_port = "depth_reference.y0"
    else:
        b.add("depth_reference", ReferenceSource(depth_reference, "desired_depth"))
        reference_port = "depth_reference.desired_depth"
    b.add("depth_backstepping", DepthBackstepping(scenario.approach_angle_rad, scenario.depth_gain_per_m,
                                                  scenario.speed_m_s))
    b.add("vertical_controller", resolve_controller(controller, "vertical"))
    b.add("stern_servo", fin_actuator("stern_servo", scenario.fins))
    b.connect((reference_port, "depth_backstepping.desired_depth"),
              (state_source, "depth_backstepping.vertical_state"),
              (plane_state_source, "vertical_controller.plane_state"),
              ("depth_backstepping.reference", "vertical_controller.reference"),
              ("vertical_controller.fin_command", "stern_servo.fin_command"))


def _horizontal_chain(b: _Builder, scenario, controller: ControllerSpec, state_source: str,
                      plane_state_source: str, heading_source: str, feedforward_source: str | None) -> None:
    """(guidance or heading reference) -> yaw_backstepping -> horizontal_controller -> rudder_servo."""
    b.add("yaw_backstepping", YawBackstepping(scenario.heading_gain_per_s,
                                              heading_rate_feedforward=feedforward_source is not None))
    b.add("horizontal_controller", resolve_controller(controller, "horizontal"))
    b.add("rudder_servo", fin_actuator("rudder_servo", scenario.fins))
    b.connect((heading_source, "yaw_backstepping.desired_heading"),
              (state_source, "yaw_backstepping.horizontal_state"),
              (plane_state_source, "horizontal_controller.plane_state"),
              ("yaw_backstepping.reference", "horizontal_controller.reference"),
              ("horizontal_controller.fin_command", "rudder_servo.fin_command"))
    if feedforward_source is not None:
        b.connect((feedforward_source, "yaw_backstepping.heading_rate_feedforward"))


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


def _vertical_plane(scenario, controller, depth_reference, parameters) -> tuple[_Builder, dict]:
    b = _Builder()
    _vertical_chain(b, scenario, controller, "vertical_plant.state", "vertical_selector.plane_state",
                    depth_reference)
    b.add("vertical_selector", plane_state_selector("vertical", "vertical_selector"))
    b.add("vertical_plant", VerticalPlant(parameters, scenario.speed_m_s,
                                          (0.0, 0.0, 0.0, 0.0, scenario.initial_depth_m)))
    b.connect(("vertical_plant.state", "vertical_selector.state"),
              ("stern_servo.fin_angle", "vertical_plant.stern_angle"))
    return b, {"state": "vertical_plant.state"}, dict(_VERTICAL_SERIES)


def _depth_steps(scenario, controller, parameters, **_):
    return _vertical_plane(scenario, controller, PiecewiseConstantReference(scenario.depth_steps), parameters)


def _depth_sine(scenario, controller, parameters, **_):
    reference = SineReference(scenario.sine_mean_m, scenario.sine_amplitude_m, scenario.sine_period_s)
    return _vertical_plane(scenario, controller, reference, parameters)


def _yaw_steps(scenario, controller, parameters, **_):
    b = _Builder()
    b.add("heading_reference", ReferenceSource(PiecewiseConstantReference(scenario.heading_steps),
                                               "desired_heading"))
    _horizontal_chain(b, scenario, controller, "horizontal_plant.state", "horizontal_selector.plane_state",
                      "heading_reference.desired_heading", None)
    b.add("horizontal_selector", plane_state_selector("horizontal", "horizontal_selector"))
    b.add("horizontal_plant", HorizontalPlant(parameters, scenario.speed_m_s,
                                              (0.0, 0.0, scenario.initial_heading_rad, 0.0, 0.0)))
    b.connect(("horizontal_plant.state", "horizontal_selector.state"),
              ("rudder_servo.fin_angle", "horizontal_plant.rudder_angle"))
    series = dict(_HORIZONTAL_SERIES, desired_heading=("heading_reference.desired_heading", 0))
    return b, {"state": "horizontal_plant.state"}, series


def _spline(scenario, controller, parameters, **_):
    b = _Builder()
    path = PolynomialPath(scenario.x_coefficients, scenario.y_coefficients)
    x0, y0 = scenario.start_xy_m
    b.add("guidance", SerretFrenetGuidance(path, scenario.look_ahead_m, scenario.speed_m_s,
                                           scenario.initial_path_parameter))
    feedforward = "guidance.desired_heading_rate" if scenario.heading_rate_feedforward else None
    _horizontal_chain(b, scenario, controller, "horizontal_plant.state", "horizontal_selector.plane_state",
                      "guidance.desired_heading", feedforward)
    b.add("horizontal_selector", plane_state_selector("horizontal", "horizontal_selector"))
    b.add("horizontal_plant", HorizontalPlant(parameters, scenario.speed_m_s,
                                              (0.0, 0.0, scenario.initial_heading_rad, x0, y0)))
    b.connect(("horizontal_plant.state", "guidance.horizontal_state"),
              ("horizontal_plant.state", "horizontal_selector.state"),
              ("rudder_servo.fin_angle", "horizontal_plant.rudder_angle"))
    return b, {"state": "horizontal_plant.state"}, dict(_HORIZONTAL_SERIES, **_GUIDANCE_SERIES)


def _circle_3d(scenario, controller, parameters, *, with_current: bool = False,
               current: CurrentSettings | None = None, noise: NoiseSettings | None = None):
    b = _Builder()
    x0, y0, z0 = scenario.start_xyz_m
    path = CirclePath(scenario.radius_m, scenario.circle_rate)
    b.add("guidance", SerretFrenetGuidance(path, scenario.look_ahead_m, scenario.speed_m_s,
                                           scenario.initial_path_parameter))
    _vertical_chain(b, scenario, controller, "plane_selector.vertical_state",
                    "plane_selector.vertical_plane_state", ConstantReference(scenario.depth_m))
    feedforward = "guidance.desired_heading_rate" if scenario.heading_rate_feedforward else None
    _horizontal_chain(b, scenario, controller, "plane_selector.horizontal_state",
                      "plane_selector.horizontal_plane_state", "guidance.desired_heading", feedforward)
    b.add("plane_selector", vehicle_selector("plane_selector"))
    b.add("vehicle", Vehicle3D(parameters, scenario.speed_m_s,
                               (0.0, 0.0, 0.0, 0.0, 0.0, scenario.initial_heading_rad, x0, y0, z0),
                               with_current=with_current or current is not None))
    measured = "vehicle.state"
    if noise is not None:
        b.add("sensor_noise", measurement_noise(noise, 9, "sensor_noise"))
        b.connect(("vehicle.state", "sensor_noise.clean"))
        measured = "sensor_noise.measured"
    b.connect((measured, "plane_selector.state"),
              ("plane_selector.horizontal_state", "guidance.horizontal_state"),
              ("stern_servo.fin_angle", "vehicle.stern_angle"),
              ("rudder_servo.fin_angle", "vehicle.rudder_angle"))
    inputs = {}
    if current is not None:
        b.add("current", ocean_current(current, "current"))
        b.connect(("current.current", "vehicle.current"))
    elif with_current:
        inputs = {"current": "vehicle.current"}
    vehicle_series = {name: ("vehicle.state", index) for index, name in enumerate(
        ("heave", "pitch_rate", "pitch", "sway", "yaw_rate", "heading", "x", "y", "depth"))}
    vertical_series = dict(_VERTICAL_SERIES, desired_depth=("depth_reference.y0", 0))
    series = dict(vehicle_series, **{k: v for k, v in vertical_series.items() if k not in vehicle_series},
                  **{k: v for k, v in _HORIZONTAL_SERIES.items() if k not in vehicle_series},
                  **_GUIDANCE_SERIES)
    outputs = {"state": "vehicle.state", "position": "vehicle.position", "attitude": "vehicle.attitude"}
    return b, outputs, series, inputs


_BUILDERS = {
    DepthStepsScenario: _depth_steps,
    DepthSineScenario: _depth_sine,
    YawStepsScenario: _yaw_steps,
    SplineScenario: _spline,
    CircleScenario: _circle_3d,
}


def scenario_loop(scenario, controller: ControllerSpec = None, parameters: InfanteParameters | None = None, *,
                  export_series: bool = False, **kwargs) -> ScenarioLoop:
    """Build the closed loop of ``scenario`` (dispatch on its type).

    Parameters
    ----------
    scenario : a scenario of :mod:`aurv_drake.loops.scenarios`.
    controller : ControllerSpec
        Default: the proposed robust state feedback
        (:func:`aurv_drake.simulation.proposed_gains`).
    parameters : plant coefficients (default: nominal INFANTE).
    export_series : also export every logged port as a diagram output named ``"system.port"``.
    **kwargs : Fig. 9 only: ``with_current`` (export the vehicle's ``current``
        input), ``current`` (a :class:`~aurv_drake.model.disturbances.CurrentSettings`
        driving it), ``noise`` (a :class:`~aurv_drake.model.disturbances.NoiseSettings`
        on the measured vehicle state).
    """
    try:
        build = _BUILDERS[type(scenario)]
    except KeyError:
        raise TypeError(f"no closed loop for scenario type {type(scenario).__name__}") from None
    if kwargs and not isinstance(scenario, CircleScenario):
        raise ValueError(f"{sorted(kwargs)} apply to the Fig. 9 mission only, not {scenario.name}")
    if controller is None:
        from aurv_drake.design.gains import proposed_gains

        controller = gain_controllers(proposed_gains())
    built = build(scenario, controller, parameters, **kwargs)
    b, outputs, series = built[:3]
    inputs = built[3] if len(built) > 3 else {}
    if export_series:
        outputs = dict(outputs, **{port: port for port, _ in series.values() if port not in outputs})
    diagram = b.build(scenario.name, outputs, inputs)
    return ScenarioLoop(scenario, diagram, dict(b.systems), series)


# ---------------------------------------------------------------- diagrams
def MakeScenarioDiagram(scenario, controller: ControllerSpec = None,  # noqa: N802 (Drake builder style)
                        parameters: InfanteParameters | None = None, **kwargs):
    """Readable Diagram of a scenario's loop.

    Returns
    -------
    diagram : Diagram (named ``scenario.name``; exported outputs ``state`` etc.)
    systems : dict ``{system name: system}``, plus ``"loop"`` (the :class:`ScenarioLoop`).
    """
    loop = scenario_loop(scenario, controller, parameters, **kwargs)
    return loop.diagram, dict(loop.systems, loop=loop)


def MakeDepthStepsDiagram(controller: ControllerSpec = None, scenario: DepthStepsScenario | None = None,  # noqa: N802
                          parameters: InfanteParameters | None = None):
    """Fig. 5 diagram (see :func:`MakeScenarioDiagram`)."""
    return MakeScenarioDiagram(scenario or DepthStepsScenario(), controller, parameters)


def MakeDepthSineDiagram(controller: ControllerSpec = None, scenario: DepthSineScenario | None = None,  # noqa: N802
                         parameters: InfanteParameters | None = None):
    """Fig. 6 diagram."""
    return MakeScenarioDiagram(scenario or DepthSineScenario(), controller, parameters)


def MakeYawStepsDiagram(controller: ControllerSpec = None, scenario: YawStepsScenario | None = None,  # noqa: N802
                        parameters: InfanteParameters | None = None):
    """Fig. 7 diagram."""
    return MakeScenarioDiagram(scenario or YawStepsScenario(), controller, parameters)


def MakeSplineDiagram(controller: ControllerSpec = None, scenario: SplineScenario | None = None,  # noqa: N802
                      parameters: InfanteParameters | None = None):
    """Fig. 8 diagram."""
    return MakeScenarioDiagram(scenario or SplineScenario(), controller, parameters)


def MakeCircle3DDiagram(controller: ControllerSpec = None, scenario: CircleScenario | None = None,  # noqa: N802
                        parameters: InfanteParameters | None = None, **kwargs):
    """Fig. 9 diagram: the paper's Figure 3 (both planes, guidance, vehicle); proposed controller by default."""
    return MakeScenarioDiagram(scenario or CircleScenario(), controller, parameters, **kwargs)
