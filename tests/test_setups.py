"""One set-up everywhere (study.paper.setups): report runs, the robustness study and the batch jobs fly the ledger's
tuned controllers, and a report run can be reproduced from its name alone."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from aurv_drake.design.linearization import linearize_plane
from aurv_drake.design.gains import nominal_lqr_gain
from aurv_drake.fast.monte_carlo import BatchJob, MetricSpec, loop_key
from study.paper.conditions import CONDITIONS
from study.paper.paper_runs import RunSetting, controller_setups
from study.paper.setups import (
    CONTROLLERS,
    ROBUSTNESS_CONDITION,
    batch_controller,
    condition_setup,
    report_setup,
    setup_record,
)
from study.paper.tuning import SEEDS, load_frozen


@pytest.fixture(scope="module")
def frozen():
    return load_frozen()


@pytest.fixture(scope="module")
def realistic(frozen):
    return condition_setup("realistic", SEEDS[0], frozen)


@pytest.fixture(scope="module")
def ledger(frozen):
    return controller_setups(RunSetting("realistic", CONDITIONS["realistic"].fins, SEEDS[0]), frozen)


@pytest.mark.slow
def test_report_setup_reproduces_the_scenarios_section_run(frozen):
    """simulate(*report_setup(...)) is the run of study.paper.paper_runs.run_setting (the scenarios section):
    the same cross-track RMS on the Fig. 9 circle under the realistic condition, to 1e-9 relative."""
    from aurv_drake.loops.mission_metrics import scenario_metrics
    from aurv_drake.loops.scenarios import default_scenarios
    from aurv_drake.simulation import simulate
    from study.paper.paper_runs import run_setting

    name, condition, controller = "fig9_circle_3d", "realistic", "proposed"
    setting = RunSetting(condition, CONDITIONS[condition].fins, SEEDS[0])
    metrics, _, _ = run_setting(setting, frozen, {name: default_scenarios()[name]}, (controller,), vertices=False)
    expected = metrics[name][controller]["cross_track_rms_after_transient_m"]
    run = simulate(*report_setup(name, condition, controller, frozen=frozen), label=controller)
    measured = scenario_metrics(run)["cross_track_rms_after_transient_m"]
    assert np.isfinite(expected) and expected > 0
    assert measured == pytest.approx(expected, rel=1e-9)


def test_report_setup_is_the_ledger_set_up(frozen, ledger):
    scenario, spec = report_setup("fig9_circle_3d", "realistic", "anfsmc", frozen=frozen)
    for field, value in ledger["anfsmc"].overrides.items():
        assert getattr(scenario, field) == value
    assert scenario.fins == CONDITIONS["realistic"].fins
    assert set(spec) == {"vertical", "horizontal"}
    scenario, _ = report_setup("fig9_circle_3d", "paper", "proposed_corrected", frozen=frozen)
    assert scenario.fins == CONDITIONS["paper"].fins and scenario.heading_rate_feedforward
    quick, _ = report_setup("fig9_circle_3d", "realistic", "lqr", quick=True, frozen=frozen)
    assert quick.duration_s == 120.0 and quick.heading_gain_per_s == ledger["proposed"].overrides["heading_gain_per_s"]


@pytest.mark.parametrize("arguments, field", [
    (("fig10_nowhere", "realistic", "proposed"), "scenario_name"),
    (("fig9_circle_3d", "lab", "proposed"), "condition"),
    (("fig9_circle_3d", "realistic", "pid"), "controller"),
])
def test_report_setup_rejects_unknown_names_naming_the_allowed_ones(arguments, field):
    with pytest.raises(ValueError, match=field) as error:
        report_setup(*arguments)
    text = str(error.value)
    allowed = {"scenario_name": "fig5_depth_steps", "condition": "'realistic'", "controller": "'anfsmc'"}[field]
    assert allowed in text and repr(arguments[("scenario_name", "condition", "controller").index(field)]) in text


def test_condition_setup_records_are_the_ledgers(realistic, ledger):
    assert ROBUSTNESS_CONDITION == "realistic" and tuple(realistic) == CONTROLLERS
    for name, setup in ledger.items():
        record = setup_record(realistic[name])
        assert record["gains"] == setup.gains and record["outer_gains"] == dict(setup.overrides), name
        assert record["corrected_laws"] == setup.corrected and record["ledger"] is True
    assert setup_record(realistic["proposed_corrected"])["max_yaw_rate_rad_s"] == ledger["proposed_corrected"].max_yaw_rate
    lqr = setup_record(realistic["lqr"])
    assert lqr["ledger"] is False and "not tuned" in lqr["reason"]
    assert lqr["outer_gains"] == dict(ledger["proposed"].overrides)


def test_lqr_uses_the_proposed_controllers_tuned_weights(realistic, frozen):
    """The nominal LQR solves the Riccati equation with the tuned Q (default Q times the ledger's
    multipliers of "proposed") and R."""
    from aurv_drake.model.controllers import PLANE_STATE_NAMES
    from aurv_drake.design.synthesis import default_weights
    from study.paper.tuning import tuned_parameters

    tuned = tuned_parameters("realistic", "proposed", SEEDS[0], frozen)
    for plane in ("vertical", "horizontal"):
        base = default_weights(plane)
        Q = np.diag([q * tuned[plane][f"q_{s}"] for q, s in zip(base.state, PLANE_STATE_NAMES[plane])])
        np.testing.assert_allclose(realistic.weights[plane].Q, Q, rtol=1e-15)
        model = linearize_plane(plane)
        b = model.G.reshape(-1, 1)
        riccati = scipy.linalg.solve_continuous_are(model.H, b, Q, base.R)
        expected = np.linalg.solve(base.R, b.T @ riccati).ravel()
        np.testing.assert_allclose(realistic["lqr"].gains[plane], expected, rtol=1e-8, atol=1e-10)
        assert not np.allclose(realistic["lqr"].gains[plane], nominal_lqr_gain(plane))   # not the default Q


def test_anfsmc_gains_are_what_the_ledger_spec_flies(realistic):
    """ControllerSetup.anfsmc (carried by the batch jobs) builds channels with the gain parameters of
    the ledger's ANFSMC spec, channel by channel."""
    from aurv_drake.model.anfsmc import anfsmc_controller_factory

    setup = realistic["anfsmc"]
    factory = anfsmc_controller_factory(setup.anfsmc)
    for plane in ("vertical", "horizontal"):
        ours = factory(plane).CreateDefaultContext().get_numeric_parameter(0).CopyToVector()
        flown = setup.spec[plane](plane).CreateDefaultContext().get_numeric_parameter(0).CopyToVector()
        np.testing.assert_array_equal(ours, flown)
    fields = batch_controller(setup)
    assert fields["controller"] == "anfsmc" and fields["anfsmc"] == setup.anfsmc
    corrected = batch_controller(realistic["proposed_corrected"])
    assert corrected["controller"] == "corrected" and corrected["max_yaw_rate"] == realistic[
        "proposed_corrected"].max_yaw_rate


def test_loop_key_holds_everything_the_compiled_loop_is_built_from(realistic):
    """Jobs of different outer gains, ANFSMC gains or r_max never share a compiled loop (nor results)."""
    from aurv_drake.loops.scenarios import CircleScenario

    circle = CircleScenario(duration_s=20.0, transient_s=10.0)
    spec = MetricSpec(20.0, 10.0, ((10.0, 20.0),))
    factors = {"Zw": np.ones(1)}

    def key(name, scenario=None, **changes):
        fields = dict(batch_controller(realistic[name]), **changes)
        kind = fields.pop("controller")
        return loop_key(BatchJob(scenario or realistic.scenario(circle, name), kind, factors, spec,
                                 vary_gains=True if kind == "gains" else None, **fields))

    # proposed and lqr differ only in K, a batch parameter: one loop; paper_gain flies other outer gains.
    assert key("proposed") == key("lqr")
    assert key("proposed") != key("paper_gain")
    assert key("proposed") != key("proposed", dataclasses.replace(realistic.scenario(circle, "proposed"),
                                                                  heading_gain_per_s=0.5))
    anfsmc = realistic["anfsmc"].anfsmc
    other = dataclasses.replace(anfsmc, yaw=dataclasses.replace(anfsmc.yaw, surface_slope=anfsmc.yaw.surface_slope * 2))
    assert key("anfsmc") != key("anfsmc", anfsmc=other)
    assert key("proposed_corrected") != key("proposed_corrected", max_yaw_rate=0.05)
    # A field the controller does not read does not split loops.
    assert key("proposed") == key("proposed", max_yaw_rate=0.05)
    with pytest.raises(ValueError, match="max_yaw_rate"):
        BatchJob(circle, "corrected", factors, spec, max_yaw_rate=-1.0)
    with pytest.raises(ValueError, match="unknown controller .pid.: built-ins are"):
        BatchJob(circle, "pid", factors, spec)
