"""Inner-loop state feedback, fin servo, selectors and the controller interface."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aurv_drake.blocks import Block, BlockSystem, Port
from aurv_drake.controllers import (
    FIN_ASSUMPTIONS,
    FinLimits,
    fin_actuator_block,
    plane_state_selector_block,
    state_feedback_block,
    vehicle_selector_block,
)
from aurv_drake.diagrams import gain_controllers, resolve_controller
from aurv_drake.ops import DRAKE, NUMPY
from aurv_drake.plant import VEHICLE_STATE
from aurv_drake import paper


def _inputs(**values):
    return {k: np.asarray(v, dtype=float) for k, v in values.items()}


# ---------------------------------------------------------------- state feedback
@pytest.mark.parametrize("plane, data", [("vertical", paper.VERTICAL), ("horizontal", paper.HORIZONTAL)])
def test_state_feedback_is_minus_K_times_the_error(plane, data):
    K = data["K"]
    block = state_feedback_block(f"{plane}_controller", K, plane)
    n = K.size
    assert [(p.name, p.size) for p in block.inputs] == [("plane_state", n), ("reference", n)]
    assert [(p.name, p.size) for p in block.outputs] == [("fin_command", 1)]
    x = np.linspace(0.1, 0.3, n)
    ref = np.zeros(n)
    ref[-1] = 0.05
    out = block.outputs_fn(0.0, np.zeros(0), _inputs(plane_state=x, reference=ref), DRAKE)
    assert out["fin_command"][0] == pytest.approx(float(-K @ (x - ref)))
    system = BlockSystem(block)
    assert system.GetInputPort("plane_state").size() == n
    assert system.GetOutputPort("fin_command").size() == 1


def test_state_feedback_batch_and_validation():
    K = np.array([0.5, -1.0])
    block = state_feedback_block("c", K, "horizontal")
    x = np.random.default_rng(0).normal(size=(2, 7))
    out = block.outputs_fn(0.0, np.zeros(0), {"plane_state": x, "reference": np.zeros((2, 7))}, NUMPY)
    np.testing.assert_allclose(out["fin_command"][0], -K @ x)
    with pytest.raises(ValueError, match="needs 3 entries"):
        state_feedback_block("c", K, "vertical")
    with pytest.raises(ValueError, match="finite"):
        state_feedback_block("c", [np.nan, 1.0], "horizontal")
    with pytest.raises(ValueError, match="plane"):
        state_feedback_block("c", K, "sideways")


# ---------------------------------------------------------------- fin servo
def test_fin_limits_validation():
    assert FinLimits().max_angle_rad == 0.4
    for field in ("max_angle_rad", "max_rate_rad_s", "time_constant_s"):
        with pytest.raises(ValueError, match=f"FinLimits.{field}"):
            FinLimits(**{field: -1.0})
        with pytest.raises(ValueError, match=f"FinLimits.{field}"):
            FinLimits(**{field: math.inf})
    with pytest.raises(ValueError, match="π/2"):
        FinLimits(max_angle_rad=2.0)
    assert {r["item"] for r in FIN_ASSUMPTIONS} >= {"fin saturation |δs|, |δr|", "fin rate limit"}
    assert all(set(r) == {"item", "paper", "ours", "reason"} for r in FIN_ASSUMPTIONS)
    # Values: the records state the defaults the servo uses.
    by_item, limits = {r["item"]: r for r in FIN_ASSUMPTIONS}, FinLimits()
    assert by_item["fin saturation |δs|, |δr|"]["ours"].startswith(f"{limits.max_angle_rad} rad")
    assert by_item["fin rate limit"]["ours"].startswith(f"{limits.max_rate_rad_s} rad/s")
    assert f"τ = {limits.time_constant_s} s" in by_item["fin servo dynamics"]["ours"]
    assert by_item["fin saturation |δs|, |δr|"]["paper"] == "not stated"


def test_fin_servo_saturates_command_and_rate():
    limits = FinLimits(max_angle_rad=0.4, max_rate_rad_s=0.2, time_constant_s=0.5)
    block = fin_actuator_block("servo", limits)
    assert block.num_states == 1 and not block.feedthrough

    def rate(delta, command):
        return block.derivatives_fn(0.0, np.array([delta]), _inputs(fin_command=[command]), DRAKE)[0]

    assert rate(0.0, 0.05) == pytest.approx(0.1)     # linear: (0.05 - 0) / 0.5
    assert rate(0.0, 5.0) == pytest.approx(0.2)      # rate limit
    assert rate(0.39, 5.0) == pytest.approx(0.02)    # command clipped to 0.4: (0.4 - 0.39) / 0.5
    assert rate(0.4, 5.0) == pytest.approx(0.0)      # stays at the angle limit
    assert rate(0.0, -5.0) == pytest.approx(-0.2)
    assert block.outputs_fn(0.0, np.array([0.3]), {}, DRAKE)["fin_angle"] == [0.3]


@settings(max_examples=200, deadline=None)
@given(delta=st.floats(-0.4, 0.4), command=st.floats(-100.0, 100.0))
def test_fin_servo_keeps_the_fin_inside_its_limits(delta, command):
    block = fin_actuator_block("servo", FinLimits())
    rate = block.derivatives_fn(0.0, np.array([delta]), _inputs(fin_command=[command]), NUMPY)[0]
    assert abs(rate) <= 0.2 + 1e-12
    if delta >= 0.4 - 1e-12:
        assert rate <= 1e-12
    if delta <= -0.4 + 1e-12:
        assert rate >= -1e-12


# ---------------------------------------------------------------- selectors
def test_vehicle_selector_views():
    block = vehicle_selector_block()
    state = np.arange(9.0)
    out = block.outputs_fn(0.0, np.zeros(0), {"state": state}, DRAKE)
    names = dict(zip(VEHICLE_STATE, state))
    assert out["vertical_plane_state"] == [names["w"], names["q"], names["theta"]]
    assert out["horizontal_plane_state"] == [names["v"], names["r"]]
    assert out["vertical_state"] == [names[k] for k in ("w", "q", "theta", "x", "z")]
    assert out["horizontal_state"] == [names[k] for k in ("v", "r", "psi", "x", "y")]


def test_plane_state_selector():
    assert plane_state_selector_block("vertical").outputs_fn(
        0.0, np.zeros(0), {"state": np.arange(5.0)}, DRAKE)["plane_state"] == [0.0, 1.0, 2.0]
    assert plane_state_selector_block("horizontal").output("plane_state").size == 2


# ---------------------------------------------------------------- interface
def _stateful_controller(plane: str) -> Block:
    """A stand-in for ANFSMC: a block with its own state on the same ports."""
    n = 3 if plane == "vertical" else 2

    def outputs(t, x, inputs, ops):
        return {"fin_command": [-(inputs["plane_state"][n - 1] - inputs["reference"][n - 1]) - 0.1 * x[0]]}

    def derivatives(t, x, inputs, ops):
        return (inputs["plane_state"][n - 1] - inputs["reference"][n - 1],)

    return Block(name="anything", inputs=(Port("plane_state", n), Port("reference", n)),
                 outputs=(Port("fin_command", 1),), outputs_fn=outputs, derivatives_fn=derivatives,
                 state_names=("integral",), initial_state=(0.0,))


def test_resolve_controller_accepts_blocks_factories_and_mappings():
    gains = {"vertical": paper.VERTICAL["K"], "horizontal": paper.HORIZONTAL["K"]}
    assert resolve_controller(gain_controllers(gains), "vertical").name == "vertical_controller"
    block = resolve_controller({"horizontal": _stateful_controller("horizontal")}, "horizontal")
    assert block.name == "horizontal_controller" and block.num_states == 1
    assert resolve_controller(_stateful_controller, "vertical").input("plane_state").size == 3


def test_resolve_controller_rejects_a_wrong_interface():
    with pytest.raises(ValueError, match="plane_state"):
        resolve_controller(_stateful_controller("vertical"), "horizontal")
    wrong = Block(name="bad", inputs=(Port("state", 2),), outputs=(Port("fin_command", 1),),
                  outputs_fn=lambda t, x, u, ops: {"fin_command": [0.0]})
    with pytest.raises(ValueError, match="interface"):
        resolve_controller(wrong, "horizontal")
    with pytest.raises(KeyError, match="vertical"):
        resolve_controller({"horizontal": wrong}, "vertical")
