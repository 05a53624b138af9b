"""Scenario data (typed, validated, YAML) and the scenario diagrams (ports, names, states)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from aurv_drake.fast.compiled import compile_loop
from aurv_drake.model.controllers import FinLimits
from aurv_drake.loops.diagrams import (
    MakeCircle3DDiagram,
    MakeDepthSineDiagram,
    MakeDepthStepsDiagram,
    MakeSplineDiagram,
    MakeYawStepsDiagram,
    gain_controllers,
    scenario_loop,
)
from aurv_drake.design.gains import proposed_gains
from aurv_drake.loops.scenarios import (
    SCENARIO_TYPES,
    CircleScenario,
    DepthStepsScenario,
    IntegratorSettings,
    ScenarioError,
    SplineScenario,
    assumptions,
    default_scenarios,
)
from aurv_drake.loops.scenario_files import dump_scenario, load_scenario, scenario_from_dict
from aurv_drake.model import paper

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"
GAINS = gain_controllers({"vertical": paper.VERTICAL["K"], "horizontal": paper.HORIZONTAL["K"]})


def _connections(diagram) -> set[tuple[str, str]]:
    """The Diagram's connections as ("system.output_port", "system.input_port")."""
    return {(f"{src.get_name()}.{src.get_output_port(out).get_name()}",
             f"{dst.get_name()}.{dst.get_input_port(inp).get_name()}")
            for (dst, inp), (src, out) in diagram.connection_map().items()}


# ---------------------------------------------------------------- data
def test_defaults_use_the_printed_values():
    steps, circle, spline = DepthStepsScenario(), CircleScenario(), SplineScenario()
    assert steps.depth_steps == paper.DEPTH_STEPS
    assert steps.duration_s == paper.DEPTH_STEPS[-1][1]
    assert circle.radius_m == paper.CIRCLE["radius"] and circle.circle_rate == paper.CIRCLE["rate"]
    assert circle.depth_m == paper.CIRCLE["depth"] and circle.start_xyz_m == paper.CIRCLE["start"]
    assert circle.look_ahead_m == spline.look_ahead_m == paper.LOOK_AHEAD
    assert circle.speed_m_s == paper.SURGE_SPEED
    assert spline.start_xy_m == paper.SPLINE_START
    assert spline.x_coefficients == paper.TABLE4["p"] and spline.y_coefficients == paper.TABLE4["q"]
    assert set(SCENARIO_TYPES) == {"fig5_depth_steps", "fig6_depth_sine", "fig7_yaw_steps", "fig8_spline",
                                   "fig9_circle_3d"}


@pytest.mark.parametrize("name", sorted(SCENARIO_TYPES))
def test_yaml_round_trip(name):
    scenario = default_scenarios()[name]
    assert load_scenario(dump_scenario(scenario)) == scenario


@pytest.mark.parametrize("path", sorted(SCENARIO_DIR.glob("*.yaml")), ids=lambda p: p.name)
def test_example_files_load(path):
    scenario = load_scenario(path)
    if path.stem in SCENARIO_TYPES:
        assert scenario == SCENARIO_TYPES[path.stem]()  # the examples are the defaults
    else:
        assert scenario.name in SCENARIO_TYPES


def test_partial_yaml_keeps_defaults():
    scenario = load_scenario("scenario: fig9_circle_3d\nheading_gain_per_s: 2.5\nfins: {time_constant_s: 0.05}\n")
    assert scenario.heading_gain_per_s == 2.5
    assert scenario.fins == FinLimits(time_constant_s=0.05)
    assert scenario.radius_m == paper.CIRCLE["radius"]


@pytest.mark.parametrize("text, message", [
    ("scenario: fig9_circle_3d\nradius: 50\n", r"CircleScenario: unknown field\(s\) \['radius'\]"),
    ("scenario: fig9_circle_3d\nfins: {max_angle: 0.3}\n", r"CircleScenario.fins: unknown field\(s\) \['max_angle'\]"),
    ("scenario: fig9_circle_3d\nlook_ahead_m: -1\n", r"CircleScenario.look_ahead_m = -1.0 m out of range"),
    ("scenario: fig9_circle_3d\nfins: {max_angle_rad: -0.1}\n", r"CircleScenario.fins.max_angle_rad"),
    ("scenario: fig5_depth_steps\napproach_angle_rad: 2.0\n", r"DepthStepsScenario.approach_angle_rad = 2.0 rad"),
    ("scenario: fig5_depth_steps\nduration_s: ten\n", r"DepthStepsScenario.duration_s must be a number"),
    ("scenario: fig8_spline\nstart_xy_m: [1, 2, 3]\n", r"SplineScenario.start_xy_m must have 2 entries"),
    ("scenario: fig8_spline\nheading_rate_feedforward: 1\n", r"SplineScenario.heading_rate_feedforward"),
    ("scenario: fig7_yaw_steps\nintegrator: {scheme: magic}\n", r"YawStepsScenario.integrator.scheme 'magic' is not a Drake"),
    ("scenario: fig7_yaw_steps\nheading_steps: [[0, 10, 1], [20, 30, 2]]\n", r"heading_steps.*contiguous"),
    ("scenario: fig10\n", r"'scenario' must be one of"),
    ("- a list\n- not a mapping\n", r"must hold a mapping"),
])
def test_bad_scenarios_are_rejected_with_the_field_name(text, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(text)


@pytest.mark.parametrize("text, message", [
    ("scenario: [fig9_circle_3d]\n", r"'scenario' must be one of .*got \['fig9_circle_3d'\]"),
    ("scenario: fig9_circle_3d\nradius_m: 100\nradius_m: 200\n", r"line 3: duplicate key 'radius_m'"),
    ("scenario: fig9_circle_3d\nfins: {max_angle_rad: 0.3, max_angle_rad: 0.2}\n", r"duplicate key 'max_angle_rad'"),
    ("scenario: fig9_circle_3d\n[a, b]: 1\n", r"a key must be a plain name"),
    ("scenario: fig9_circle_3d\n1: 2\n", r"unknown field\(s\) \[1\]"),
    ("scenario: fig9_circle_3d\nradius_m: 1e9\n", r"CircleScenario.radius_m = 1000000000.0 m out of range"),
    ("scenario: fig5_depth_steps\ndepth_steps: [[0, 200, 5000], [200, 600, 4]]\n",
     r"depth_steps\[0\] level 5000.0 m is outside the safety depth bounds"),
    ("scenario: fig5_depth_steps\ndepth_steps: [[0, 300, 4], [300, 600, -20]]\n", r"depth_steps\[1\] level -20.0 m"),
    ("scenario: fig7_yaw_steps\nheading_steps: [[0, 300, 1e6], [300, 600, 0.1]]\n",
     r"heading_steps\[0\] level 1000000.0 rad is outside \[-π, π\]"),
    ("scenario: fig8_spline\nx_coefficients: [1, 0, 0]\ny_coefficients: [2]\n", r"tangent is zero everywhere"),
    ("scenario: fig8_spline\nx_coefficients: [0, 0, 1]\ny_coefficients: [0, 0, 2]\n",
     r"tangent is zero at the initial path parameter"),
])
def test_loader_edge_cases_are_scenario_errors(text, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(text)


def test_loader_reads_exponents_as_numbers():
    scenario = load_scenario("scenario: fig9_circle_3d\nradius_m: 1e2\nlook_ahead_m: 2.5E+1\nintegrator: "
                             "{target_accuracy: 1e-4}\n")
    assert scenario.radius_m == 100.0 and scenario.look_ahead_m == 25.0
    assert scenario.integrator.target_accuracy == 1e-4
    assert load_scenario("scenario: fig9_circle_3d\nradius_m: 100\n").radius_m == 100.0   # ints stay numbers


def test_loader_rejects_a_file_that_is_not_utf8(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes("scenario: fig9_circle_3d\n# r\u00e9glage\n".encode("latin-1"))
    with pytest.raises(ScenarioError, match=r"latin1.yaml: not UTF-8 text \(byte 0xe9"):
        load_scenario(path)


def test_parameters_refuse_text_with_the_field_name():
    from aurv_drake.model.parameters import InfanteParameters

    for value in ("2000", True, None):
        with pytest.raises(ValueError, match=r"InfanteParameters.mass must be a real number"):
            InfanteParameters(mass=value)
    assert InfanteParameters(mass=np.array([2200.0, 2300.0])).mass.shape == (2,)


def test_validation_also_applies_in_python():
    with pytest.raises(ScenarioError, match="CircleScenario.depth_gain_per_m"):
        CircleScenario(depth_gain_per_m=0.0)
    with pytest.raises(ScenarioError, match="IntegratorSettings.target_accuracy"):
        IntegratorSettings(target_accuracy=math.nan)
    with pytest.raises(ScenarioError, match="does not match"):
        scenario_from_dict({"scenario": "fig8_spline"}, CircleScenario)


def test_assumption_records():
    records = assumptions()
    assert all(set(r) == {"item", "paper", "ours", "reason"} for r in records)
    assert all(r["item"] and r["paper"] and r["ours"] and r["reason"] for r in records)
    items = {r["item"]: r for r in records}
    for item in ("θ_G (eq. 25)", "K_p (eq. 25)", "K_ψ (eq. 29)", "fin saturation |δs|, |δr|", "fin rate limit",
                 "integrator", "integrator target accuracy", "Fig. 5 initial depth", "Fig. 6 sine amplitude",
                 "Fig. 6 sine period", "Fig. 7 yaw schedule", "Fig. 8 initial heading", "Fig. 9 duration",
                 "eq. (36) for a non-arc-length path"):
        assert item in items, item
    assert items["K_ψ (eq. 29)"]["ours"] == f"{CircleScenario().heading_gain_per_s:g} 1/s"
    # Printed values (radius, look-ahead, start) are not assumptions.
    assert not any("radius" in r["item"] or "look_ahead" in r["item"] for r in records)
    changed = assumptions({"fig9_circle_3d": CircleScenario(heading_gain_per_s=2.5)})
    assert {r["item"]: r["ours"] for r in changed}["K_ψ (eq. 29)"] == "2.5 1/s"


# ---------------------------------------------------------------- transient windows and bands
@pytest.mark.parametrize("name, transient", [
    ("fig5_depth_steps", 60.0), ("fig6_depth_sine", 200.0), ("fig7_yaw_steps", 60.0),
    ("fig8_spline", 60.0), ("fig9_circle_3d", 150.0),
])
def test_every_scenario_declares_its_transient(name, transient):
    cls = SCENARIO_TYPES[name]
    assert cls().transient_s == transient
    meta = {f.name: f.metadata for f in dataclasses.fields(cls)}["transient_s"]
    assert meta["unit"] == "s" and meta["paper"] == "not stated" and meta["item"] and meta["reason"]
    assert (meta["lo"], meta["hi"]) == (0.0, 1e5)
    items = {r["item"]: r for r in assumptions({name: cls()})}
    assert items[meta["item"]]["ours"] == f"{transient} s"
    with pytest.raises(ScenarioError, match=rf"{cls.__name__}.transient_s = -1.0 s out of range"):
        cls(transient_s=-1.0)


def test_settling_bands():
    assert SCENARIO_TYPES["fig6_depth_sine"]().settling_band_m == DepthStepsScenario().settling_band_m == 0.1
    assert CircleScenario().depth_settling_band_m == 0.1
    for cls, name in ((SCENARIO_TYPES["fig6_depth_sine"], "settling_band_m"), (CircleScenario, "depth_settling_band_m")):
        meta = {f.name: f.metadata for f in dataclasses.fields(cls)}[name]
        assert meta["unit"] == "m" and meta["paper"] == "not stated" and meta["reason"]
        with pytest.raises(ScenarioError, match=rf"{cls.__name__}.{name} = 0.0 m out of range"):
            cls(**{name: 0.0})


@pytest.mark.parametrize("name", ["fig5_depth_steps", "fig6_depth_sine", "fig7_yaw_steps"])
def test_example_files_list_the_transient_fields(name):
    text = (SCENARIO_DIR / f"{name}.yaml").read_text()
    assert text.startswith("# Fig. ")                          # the header comments are kept
    body = "\n".join(line for line in text.splitlines() if not line.startswith("#")) + "\n"
    assert body == dump_scenario(SCENARIO_TYPES[name]())       # every field, in order, as dumped
    assert "transient_s:" in body


def test_heading_gain_reason_names_the_servo_not_the_rudder_size():
    reason = {f.name: f.metadata for f in dataclasses.fields(CircleScenario)}["heading_gain_per_s"]["reason"]
    assert "huge" not in reason
    assert "servo" in reason and "τ = 0.5 s" in reason and "0.2 rad/s" in reason and "0.01 s" in reason


# ---------------------------------------------------------------- diagrams
@pytest.mark.parametrize("make, plant, states", [
    (MakeDepthStepsDiagram, "vertical_plant", 5 + 1),
    (MakeDepthSineDiagram, "vertical_plant", 5 + 1),
    (MakeYawStepsDiagram, "horizontal_plant", 5 + 1),
    (MakeSplineDiagram, "horizontal_plant", 5 + 1 + 1),
    (MakeCircle3DDiagram, "vehicle", 9 + 2 + 1),
])
def test_scenario_diagrams(make, plant, states):
    diagram, handles = make(GAINS)
    assert diagram.num_continuous_states() == states
    assert plant in handles and handles[plant].get_name() == plant
    assert diagram.GetOutputPort("state").size() == handles[plant].num_continuous_states()
    assert diagram.num_input_ports() == 0
    for name, system in handles.items():
        if name != "loop":
            assert system.get_name() == name


def test_circle_diagram_is_the_papers_figure_3():
    diagram, handles = MakeCircle3DDiagram(GAINS)
    expected = {"guidance", "depth_reference", "depth_backstepping", "vertical_controller", "stern_servo",
                "yaw_backstepping", "horizontal_controller", "rudder_servo", "plane_selector", "vehicle"}
    assert expected == set(handles) - {"loop"}
    assert diagram.GetOutputPort("position").size() == 3
    connections = _connections(diagram)
    assert ("guidance.desired_heading", "yaw_backstepping.desired_heading") in connections
    assert ("depth_backstepping.reference", "vertical_controller.reference") in connections
    assert ("yaw_backstepping.reference", "horizontal_controller.reference") in connections
    assert ("stern_servo.fin_angle", "vehicle.stern_angle") in connections
    assert ("rudder_servo.fin_angle", "vehicle.rudder_angle") in connections
    compiled = compile_loop(handles["loop"])
    state = dict(zip(compiled.state_names, compiled.initial_state))
    assert (state["vehicle.x"], state["vehicle.y"], state["vehicle.z"]) == paper.CIRCLE["start"]


def test_circle_with_current_exports_the_input():
    diagram, _ = MakeCircle3DDiagram(GAINS, with_current=True)
    assert diagram.GetInputPort("current").size() == 3


def test_initial_states_come_from_the_scenario():
    spline = compile_loop(scenario_loop(SplineScenario(), GAINS))
    state = dict(zip(spline.state_names, spline.initial_state))
    assert (state["horizontal_plant.x"], state["horizontal_plant.y"]) == paper.SPLINE_START
    assert state["horizontal_plant.psi"] == pytest.approx(math.atan2(paper.TABLE4["q"][1], paper.TABLE4["p"][1]))
    scenario = dataclasses.replace(DepthStepsScenario(), initial_depth_m=3.0)
    steps = compile_loop(scenario_loop(scenario, GAINS))
    assert dict(zip(steps.state_names, steps.initial_state))["vertical_plant.z"] == 3.0


def test_series_refer_to_real_ports():
    for scenario in default_scenarios().values():
        loop = scenario_loop(scenario, GAINS)
        for name, (port, index) in loop.series.items():
            assert index < loop.output_port(port).size(), name


def test_default_controller_is_the_proposed_gain():
    # The controller is no longer required: None means the proposed robust state feedback.
    loop = scenario_loop(CircleScenario())
    gains = proposed_gains()
    context = loop.diagram.CreateDefaultContext()
    for plane in ("vertical", "horizontal"):
        controller = loop.systems[f"{plane}_controller"]
        K = controller.GetMyContextFromRoot(context).get_numeric_parameter(0).CopyToVector()
        np.testing.assert_array_equal(K, np.asarray(gains[plane], dtype=float).ravel())
    np.testing.assert_array_equal(compile_loop(scenario_loop(CircleScenario(), GAINS)).initial_state[:3], 0.0)
