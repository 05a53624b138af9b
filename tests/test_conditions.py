"""Study conditions (ideal fins vs servo), equal tuning and the verdict sensitivity grid (issue 10)."""

from __future__ import annotations


import math

import numpy as np

import pytest

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Integrator

from aurv_drake.fast.compiled import compile_loop
from aurv_drake.model.controllers import IDEAL_FINS, FinLimits, fin_actuator
from aurv_drake.loops.scenarios import CircleScenario, DepthStepsScenario
from aurv_drake.simulation import proposed_gains, simulate
from aurv_drake.loops.diagrams import gain_controllers
from study.paper.conditions import ACTUATOR_MODELS, CONDITIONS, SATURATIONS, condition_assumptions, with_fins
from study.paper import sensitivity, tuning


# ---------------------------------------------------------------- ideal actuator
def _fin_angle(system, command):
    context = system.CreateDefaultContext()
    system.GetInputPort("fin_command").FixValue(context, np.array([command]))
    return system.GetOutputPort("fin_angle").Eval(context)


def _batch_fin_angle(system, commands):
    """fin_angle for a batch of commands: the actuator compiled to numpy (aurv_drake.fast.compiled), its
    fin_command the state of a Drake Integrator (one column per command)."""
    from aurv_drake.loops.diagrams import ScenarioLoop

    builder = DiagramBuilder()
    fin = builder.AddNamedSystem("fin", system)
    command = builder.AddNamedSystem("command", Integrator(1))
    still = builder.AddNamedSystem("still", ConstantVectorSource(np.zeros(1)))
    builder.Connect(still.get_output_port(), command.get_input_port())
    builder.Connect(command.get_output_port(), fin.GetInputPort("fin_command"))
    compiled = compile_loop(ScenarioLoop(None, builder.Build(), {"fin": fin}, {}), ports=("fin.fin_angle",))
    return compiled.outputs(0.0, np.asarray(commands, dtype=float))["fin.fin_angle"]


def test_ideal_fin_is_the_saturated_command_without_state():
    system = fin_actuator("stern_servo", IDEAL_FINS)
    assert system.num_continuous_states() == 0 and system.HasAnyDirectFeedthrough()
    assert system.get_name() == "stern_servo"
    assert _fin_angle(system, 0.1)[0] == pytest.approx(0.1)
    assert _fin_angle(system, 2.0)[0] == pytest.approx(0.4)
    assert _fin_angle(system, -2.0)[0] == pytest.approx(-0.4)
    batch = _batch_fin_angle(system, [[0.2, -0.9, 0.5]])
    np.testing.assert_allclose(batch[0], [0.2, -0.4, 0.4])


def test_ideal_fin_as_a_drake_system():
    system = fin_actuator("rudder_servo", IDEAL_FINS)
    context = system.CreateDefaultContext()
    assert context.num_continuous_states() == 0
    system.get_input_port(0).FixValue(context, [0.7])
    assert system.get_output_port(0).Eval(context)[0] == pytest.approx(0.4)
    system.get_input_port(0).FixValue(context, [-0.25])
    assert system.get_output_port(0).Eval(context)[0] == pytest.approx(-0.25)


def test_servo_without_rate_limit_is_first_order():
    limits = FinLimits(max_angle_rad=0.4, max_rate_rad_s=None, time_constant_s=0.1)
    system = fin_actuator("servo", limits)
    assert system.num_continuous_states() == 1 and not system.HasAnyDirectFeedthrough()

    def rate(command):
        context = system.CreateDefaultContext()
        context.SetContinuousState([0.0])
        system.GetInputPort("fin_command").FixValue(context, [command])
        return system.EvalTimeDerivatives(context).CopyToVector()[0]

    assert rate(0.3) == pytest.approx(3.0)            # (0.3 - 0) / 0.1, no rate clip
    assert rate(3.0) == pytest.approx(4.0)            # command clipped to 0.4 first


def test_fin_limits_ideal_validation_and_rates():
    assert IDEAL_FINS.ideal and not FinLimits().ideal
    with pytest.raises(ValueError, match="max_rate_rad_s must be null for the ideal actuator"):
        FinLimits(time_constant_s=None)
    with pytest.raises(ValueError, match="FinLimits.time_constant_s"):
        FinLimits(time_constant_s="fast")
    t = np.array([0.0, 1.0, 2.0])
    np.testing.assert_allclose(IDEAL_FINS.fin_rate([0, 0, 0], [0.0, 0.1, 0.3], t), [0.1, 0.15, 0.2])
    np.testing.assert_allclose(FinLimits().fin_rate([0.4, 0.05], [0.0, 0.0]), [0.2, 0.1])
    assert "ideal" in IDEAL_FINS.describe() and "0.2 rad/s" in FinLimits().describe()


def test_conditions_and_grid_values():
    assert CONDITIONS["paper"].fins == IDEAL_FINS
    assert CONDITIONS["realistic"].fins == FinLimits(0.4, 0.2, 0.5)
    assert CONDITIONS["paper"].to_dict()["fins"] == {"max_angle_rad": 0.4, "max_rate_rad_s": None,
                                                      "time_constant_s": None}
    assert [a.time_constant_s for a, _ in ACTUATOR_MODELS.values()] == [None, 0.1, 0.5]
    assert SATURATIONS == (0.3, 0.4, 0.5)
    records = {r["item"]: r for r in condition_assumptions()}
    assert records["condition 'paper': fin actuator"]["ours"].startswith("ideal, δ = clip(δ_cmd, ±0.4 rad)")
    # A fast servo caps the integrator step at its time constant.
    assert with_fins(CircleScenario(), ACTUATOR_MODELS["servo τ = 0.1 s"][0]).integrator.max_step_s == 0.1
    assert with_fins(CircleScenario(), IDEAL_FINS).integrator.max_step_s == 0.5


def test_ideal_fins_remove_the_servo_lag_only():
    """The depth-step response with ideal fins stays close to the servo's (slow loop) but is not identical."""
    gains = gain_controllers(proposed_gains())
    servo = simulate(DepthStepsScenario(), gains)
    ideal = simulate(with_fins(DepthStepsScenario(), IDEAL_FINS), gains)
    assert servo.state.shape[0] == ideal.state.shape[0] + 1          # the stern servo state is gone
    difference = np.max(np.abs(servo["depth"] - ideal["depth"]))
    assert 1e-4 < difference < 0.2
    # Under ideal fins the stern angle is exactly the saturated command.
    np.testing.assert_allclose(ideal["stern_angle"], np.clip(ideal["stern_command"], -0.4, 0.4), atol=1e-12)


# ---------------------------------------------------------------- equal tuning
@pytest.mark.slow
def test_every_controller_gets_the_same_budget():
    fins = CONDITIONS["paper"].fins
    for controller, plane in (("paper_gain", "horizontal"), ("proposed", "vertical")):
        result = tuning.search(controller, plane, fins, seed=1, evaluations=6, sobol_points=2)
        assert result["evaluations"] == 6
        assert result["objective"] <= result["start_objective"]
        names = [p.name for p in tuning.parameter_space(controller, plane)]
        assert sorted(result["parameters"]) == sorted(names)
        again = tuning.search(controller, plane, fins, seed=1, evaluations=6, sobol_points=2)
        assert again == result                                   # deterministic


def test_parameter_spaces():
    names = lambda c, p: [x.name for x in tuning.parameter_space(c, p)]
    assert names("paper_gain", "vertical") == ["depth_gain_per_m", "approach_angle_rad"]
    assert names("paper_gain", "horizontal") == ["heading_gain_per_s"]
    assert names("proposed", "vertical") == ["q_w", "q_q", "q_theta", "depth_gain_per_m", "approach_angle_rad"]
    assert names("proposed_corrected", "horizontal") == ["q_v", "q_r", "heading_gain_per_s", "max_yaw_rate_rad_s"]
    # r_max's box comes from physics: the yaw rates whose steady rudder is 10 % and 100 % of the travel.
    from aurv_drake.model.corrected import trim_maps

    r_max = tuning.parameter_space("proposed_corrected", "horizontal")[-1]
    slope = abs(trim_maps().rudder_per_rate)
    assert (r_max.lo * slope, r_max.hi * slope) == pytest.approx((0.04, 0.4), rel=1e-12)
    assert len(names("anfsmc", "vertical")) == 10 and names("anfsmc", "horizontal")[-1] == "heading_gain_per_s"
    with pytest.raises(ValueError, match="unknown controller 'pid': built-ins are"):
        tuning.parameter_space("pid", "vertical")


def test_failure_cost_is_graded_and_above_any_run():
    from study.paper.tune_anfsmc import FAILURE_COST

    early = tuning._failure_cost(RuntimeError("x: |r| exceeds 2 rad/s at t = 10.00 s"), 100.0)
    late = tuning._failure_cost(RuntimeError("x: |r| exceeds 2 rad/s at t = 90.00 s"), 100.0)
    assert early == pytest.approx(1.9 * FAILURE_COST) and late == pytest.approx(1.1 * FAILURE_COST)
    assert tuning._failure_cost(RuntimeError("no time"), 100.0) == 2 * FAILURE_COST


def test_frozen_tuning_records_equal_budgets():
    frozen = tuning.load_frozen()
    section = tuning.tuning_section(frozen)
    for condition in ("paper", "realistic"):
        for controller in tuning.CONTROLLERS:
            entry = section[condition][controller]
            assert entry["seed"] == tuning.SEEDS[0]
            for plane in ("vertical", "horizontal"):
                n = len(tuning.parameter_space(controller, plane))
                assert entry["tuned_parameter_count"][plane] == n
                # The same effort per tuned parameter: B (n + 1) evaluations, the same B for everyone.
                assert entry["evaluations_per_plane"][plane] / (n + 1) == tuning.EVALUATIONS_PER_DIMENSION
                assert entry["objective_per_plane"][plane] <= entry["start_objective_per_plane"][plane]
                # Every search starts at the centre of its box, which is recorded with the box.
                for p in tuning.parameter_space(controller, plane):
                    assert entry["bounds"][plane][p.name] == [p.lo, p.hi]
                    assert entry["start_parameters"][plane][p.name] == pytest.approx(math.sqrt(p.lo * p.hi))
                trace = entry["best_objective_trace"][plane]
                assert len(trace) == entry["evaluations_per_plane"][plane]
                assert trace[0] == entry["start_objective_per_plane"][plane]
                assert trace[-1] == entry["objective_per_plane"][plane]
                assert all(b <= a for a, b in zip(trace, trace[1:]))
                tuned = entry["parameters"][plane]
                on_bound = {name for name, (lo, hi) in entry["bounds"][plane].items()
                            if math.isclose(tuned[name], lo, rel_tol=1e-6) or math.isclose(tuned[name], hi, rel_tol=1e-6)}
                assert set(entry["on_bound"][plane]) == on_bound
                from study.paper.tune_anfsmc import FAILURE_COST

                assert entry["all_evaluations_failed"][plane] == (trace[-1] >= FAILURE_COST)


def test_budget_is_proportional_to_the_parameters():
    assert [tuning.budget(n) for n in (1, 3, 10)] == [2 * tuning.EVALUATIONS_PER_DIMENSION,
                                                      4 * tuning.EVALUATIONS_PER_DIMENSION,
                                                      11 * tuning.EVALUATIONS_PER_DIMENSION]
    with pytest.raises(ValueError, match="at least one parameter"):
        tuning.budget(0)


# ---------------------------------------------------------------- sensitivity
def test_grid_is_one_choice_at_a_time():
    points = sensitivity.grid_points()
    assert len(points) == 18
    for condition in ("paper", "realistic"):
        base = next(p for p in points if p.condition == condition and p.axis == "base")
        for point in (p for p in points if p.condition == condition and p.axis != "base"):
            differing = [f for f in ("actuator", "saturation_rad", "gain_scale", "seed")
                         if getattr(point, f) != getattr(base, f)]
            assert len(differing) == 1, point
    labels = [p.label for p in points]
    assert len(set(labels)) == len(labels)
    assert sensitivity.grid_points(quick=True)[0].label == "paper: base"


def test_claim_sensitivity_names_the_flipping_choice():
    points = sensitivity.grid_points()
    verdicts = ["reproduced"] * len(points)
    index = next(i for i, p in enumerate(points) if p.condition == "paper" and p.axis == "actuator")
    verdicts[index] = "not reproduced"
    result = sensitivity.claim_sensitivity(points, verdicts)
    assert result["fraction_reproduced"] == pytest.approx(17 / 18)
    assert result["flipping_choices"] == ["actuator"]
    assert result["headline"] == ("mostly reproduced (17 of 18; base: paper reproduced, realistic reproduced)")
    assert result["headline_class"] == "mostly reproduced" and result["reproduced_points"] == 17
    robust = sensitivity.claim_sensitivity(points, ["reproduced"] * 18)
    assert robust["headline_class"] == "reproduced (robust)"
    assert robust["headline"].startswith("reproduced (robust) (18 of 18;")
    ties = sensitivity.claim_sensitivity(points, ["not distinguished"] * 18)
    assert ties["headline_class"] == "not distinguished (robust)" and ties["fraction_reproduced"] == 0.0
    assert ties["verdict_counts"] == {"not distinguished": 18}
    # The two bases disagree: the condition itself flips the verdict.
    split = ["reproduced" if p.condition == "paper" else "not reproduced" for p in points]
    assert "the condition (paper vs realistic)" in sensitivity.claim_sensitivity(points, split)["flipping_choices"]


def test_frozen_parameters_reproduce_their_recorded_objective():
    """The frozen parameters are the evaluated point itself (not a rounded copy): same objective, exactly."""
    frozen = tuning.load_frozen()
    for condition, controller, plane in (("paper", "paper_gain", "vertical"), ("realistic", "proposed", "horizontal")):
        record = frozen[str(tuning.SEEDS[0])][condition][controller][plane]
        now = tuning.evaluate(controller, plane, record["parameters"], CONDITIONS[condition].fins)
        assert now == pytest.approx(record["objective"], rel=1e-12, abs=0.0)


@pytest.mark.parametrize("reproduced, rest, expected", [
    (18, "mixed", "reproduced (robust)"),
    (12, "mixed", "mostly reproduced"),        # f = 2/3 exactly
    (11, "mixed", "mixed"),
    (6, "not reproduced", "mixed"),             # f = 1/3 exactly
    (5, "not reproduced", "rarely reproduced"),
    (1, "not distinguished", "rarely reproduced"),
    (0, "not reproduced", "not reproduced (robust)"),
    (0, "mixed", "not reproduced (robust)"),
    (0, "not distinguished", "not distinguished (robust)"),
])
def test_headline_classes_follow_the_fraction(reproduced, rest, expected):
    verdicts = ["reproduced"] * reproduced + [rest] * (18 - reproduced)
    assert sensitivity.headline_class(verdicts) == expected


def test_headline_class_edge_cases():
    assert sensitivity.headline_class(["not testable as set up"] * 18) == "not testable as set up"
    assert sensitivity.headline_class(["not distinguished"] * 17 + ["not evaluated"]) == "not distinguished"
    with pytest.raises(ValueError):
        sensitivity.headline_class([])
    # No claim reproduced at fewer than half of the points is headlined "reproduced…" or "mostly…".
    for k in range(0, 9):
        kind = sensitivity.headline_class(["reproduced"] * k + ["not reproduced"] * (18 - k))
        assert not kind.startswith(("reproduced", "mostly")), (k, kind)
