"""The controller registry (aurv_drake.loops.registry) and controllers from outside the repository.

A controller file is written into a temporary directory at test time (no module of the project
imports it): a templated ``LeafSystem`` (it converts to symbolic, so it runs on the compiled fast
paths) and the same law as a float-only ``LeafSystem`` (Drake's Simulator, with a warning).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

from aurv_drake.design.gains import nominal_lqr_gain, paper_gains, proposed_gains
from aurv_drake.fast.monte_carlo import BatchJob, MetricSpec, factors_from_unit, job_is_symbolic, run_batch_job, \
    unit_draws
from aurv_drake.loops import registry
from aurv_drake.loops.diagrams import controller_systems, scenario_loop
from aurv_drake.loops.scenarios import CircleScenario, DepthStepsScenario, YawStepsScenario
from aurv_drake.simulation import SlowPathWarning, simulate

#: δ = -K (x - x_ref), K near the proposed gains; the factory takes a tunable scale.
CONTROLLER_FILE = '''
import numpy as np
from pydrake.systems.framework import LeafSystem, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

GAINS = {"vertical": [-0.5, -0.4, -0.6], "horizontal": [1.1, -1.0]}


@TemplateSystem.define("PD_")
def PD_(T):
    class Impl(LeafSystem_[T]):
        def _construct(self, plane="vertical", scale=1.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.plane, self.scale = plane, scale
            n = len(GAINS[plane])
            self.DeclareVectorInputPort("plane_state", n)
            self.DeclareVectorInputPort("reference", n)
            self.DeclareVectorOutputPort("fin_command", 1, self._fin)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.plane, other.scale, converter)

        def _fin(self, context, output):
            x, r = self.get_input_port(0).Eval(context), self.get_input_port(1).Eval(context)
            output.SetAtIndex(0, -self.scale * sum(k * (a - b) for k, a, b in zip(GAINS[self.plane], x, r)))

    return Impl


def make(plane, scale=1.0):
    return PD_[float](plane, scale)


make.tunables = {"scale": (0.5, 2.0)}


class FloatPD(LeafSystem):
    def __init__(self, plane):
        super().__init__()
        self.plane = plane
        n = len(GAINS[plane])
        self.DeclareVectorInputPort("plane_state", n)
        self.DeclareVectorInputPort("reference", n)
        self.DeclareVectorOutputPort("fin_command", 1, self._fin)

    def _fin(self, context, output):
        x, r = self.get_input_port(0).Eval(context), self.get_input_port(1).Eval(context)
        output.SetAtIndex(0, -float(np.dot(GAINS[self.plane], x - r)))


def make_float(plane):
    return FloatPD(plane)


def wrong_ports(plane):
    system = LeafSystem()
    system.DeclareVectorInputPort("plane_state", 2)
    system.DeclareVectorInputPort("reference", 2)
    system.DeclareVectorOutputPort("fin_command", 1, lambda context, output: output.SetAtIndex(0, 0.0))
    return system


NOT_CALLABLE = 3
'''


@pytest.fixture(scope="module")
def own_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("elsewhere") / "own.py"
    path.write_text(CONTROLLER_FILE)
    return path


def _short(scenario, duration_s):
    return dataclasses.replace(scenario, duration_s=duration_s)


# ---------------------------------------------------------------- built-ins
def test_builtins_build_the_study_controllers_with_their_default_settings():
    assert registry.BUILTIN_NAMES == ("proposed", "paper_gain", "lqr", "proposed_corrected", "anfsmc", "gains",
                                      "corrected")
    expected = {"proposed": proposed_gains(), "paper_gain": paper_gains(),
                "lqr": {p: nominal_lqr_gain(p) for p in ("vertical", "horizontal")}}
    for name, gains in expected.items():
        factory = registry.controller(name).factory()
        for plane, K in gains.items():
            system = factory(plane)
            np.testing.assert_allclose(system.CreateDefaultContext().get_numeric_parameter(0).CopyToVector(),
                                       K, rtol=1e-12)
    given = {"vertical": np.array([1.0, 2.0, 3.0]), "horizontal": np.array([4.0, 5.0])}
    system = registry.controller("gains").factory(gains=given)("horizontal")
    np.testing.assert_array_equal(system.CreateDefaultContext().get_numeric_parameter(0).CopyToVector(), [4.0, 5.0])
    with pytest.raises(registry.ControllerSpecError, match="'gains' needs gains"):
        registry.controller("gains").factory()
    with pytest.raises(registry.ControllerSpecError, match="does not read"):
        registry.controller("anfsmc").factory(gains=given)
    # Tuned values: the Q multipliers designed into K, r_max, an ANFSMC channel (the tuning's factories).
    from aurv_drake.design.gains import robust_gain
    from aurv_drake.model.anfsmc_search import SEARCH_BOX, channel_from_values

    ones = {"vertical": {"q_w": 1.0, "q_q": 2.0, "q_theta": 0.5}}
    system = registry.controller("proposed").factory(values=ones)("vertical")
    np.testing.assert_array_equal(system.CreateDefaultContext().get_numeric_parameter(0).CopyToVector(),
                                  robust_gain("vertical", [1.0, 2.0, 0.5]))
    with pytest.raises(KeyError, match="no state feedback gain for the horizontal plane"):
        registry.controller("proposed").factory(values=ones)("horizontal")
    corrected = registry.controller("proposed_corrected").factory(
        values={"horizontal": {"q_v": 1.0, "q_r": 1.0, "max_yaw_rate_rad_s": 0.05}})("horizontal")
    assert 0.05 in corrected.CreateDefaultContext().get_numeric_parameter(1).CopyToVector()
    channel = {name: float(np.sqrt(lo * hi)) for name, (lo, hi) in SEARCH_BOX["horizontal"].items()}
    yaw = registry.controller("anfsmc").factory(values={"horizontal": channel})("horizontal")
    expected = channel_from_values("horizontal", channel).yaw
    np.testing.assert_allclose(yaw.CreateDefaultContext().get_numeric_parameter(0).CopyToVector()[:1],
                               [expected.surface_slope], rtol=0)
    assert [t.name for t in registry.controller("proposed").tunables_of("horizontal")] == ["q_v", "q_r"]
    from study.montecarlo.batches import MAX_PIECE_DRAWS

    assert registry.controller("anfsmc").max_task_draws == MAX_PIECE_DRAWS      # a task holds one piece at most
    assert registry.controller("proposed_corrected").corrected_laws
    assert registry.controller("proposed_corrected").scenario(CircleScenario()).heading_rate_feedforward
    assert not registry.controller("anfsmc").external


def test_a_name_runs_the_same_loop_as_the_factory_it_stands_for():
    from aurv_drake.model.anfsmc import anfsmc_controller_factory

    scenario = _short(YawStepsScenario(), 60.0)
    by_name = simulate(scenario, "anfsmc")
    by_factory = simulate(scenario, anfsmc_controller_factory())
    assert by_name.controller == "anfsmc"
    np.testing.assert_array_equal(by_name["heading"], by_factory["heading"])


# ---------------------------------------------------------------- specs
def test_bad_specs_give_one_line_errors(own_file):
    cases = {
        "no_such_controller": "unknown controller 'no_such_controller': built-ins are proposed",
        f"{own_file.parent}/missing.py:make": "no file",
        f"{own_file}:nope": "has no callable 'nope' \\(callables there: .*make",
        f"{own_file}:NOT_CALLABLE": "is a int, not a factory",
        "no_such_package.module:make": "module not found \\(no_such_package\\)",
    }
    for spec, message in cases.items():
        with pytest.raises(registry.ControllerSpecError, match=message) as error:
            registry.controller(spec)
        assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match=r"input port .plane_state. has size 2, expected 3 \(\[w, q, theta\]\)"):
        simulate(_short(DepthStepsScenario(), 10.0), f"{own_file}:wrong_ports")


def test_an_external_spec_resolves_to_an_absolute_spec_a_short_name_and_its_tunables(own_file, monkeypatch):
    monkeypatch.chdir(own_file.parent)
    entry = registry.controller("own.py:make")
    assert entry.name == "own.make" and entry.external
    assert entry.spec == f"{own_file.resolve()}:make"
    assert entry.tunables == (registry.Tunable("scale", 0.5, 2.0),)
    assert registry.controller("aurv_drake.model.anfsmc:anfsmc_controller_factory").name == \
        "aurv_drake.model.anfsmc.anfsmc_controller_factory"
    factories = entry.factory(values={"scale": 2.0})          # a flat value applies to every plane declaring it
    assert [factories[plane](plane).scale for plane in ("vertical", "horizontal")] == [2.0, 2.0]
    factories = entry.factory(values={"horizontal": {"scale": 0.5}})      # per plane; the other keeps its default
    assert [factories[plane](plane).scale for plane in ("vertical", "horizontal")] == [1.0, 0.5]
    with pytest.raises(registry.ControllerSpecError, match="has no tunable 'gain'"):
        entry.factory(values={"gain": 1.0})
    with pytest.raises(registry.ControllerSpecError, match="no tunable 'gain' in the vertical plane"):
        entry.factory(values={"vertical": {"gain": 1.0}})
    with pytest.raises(registry.ControllerSpecError, match="low < high"):
        registry.Tunable("k", 2.0, 1.0)


# ---------------------------------------------------------------- any Drake system
def test_templated_and_float_only_controllers_fly_fig9_alike(own_file):
    """The templated one on the compiled fast path, the float-only one on Drake's Simulator with one
    warning naming it; the same law, so the same result to the integration error (1e-4)."""
    scenario = _short(CircleScenario(), 120.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fast = simulate(scenario, f"{own_file}:make")
    assert fast.fast and fast.controller == "own.make"
    with pytest.warns(SlowPathWarning) as caught:
        slow = simulate(scenario, f"{own_file}:make_float")
    assert len(caught) == 1
    message = str(caught[0].message)
    assert "vertical (FloatPD), horizontal (FloatPD)" in message and "TemplateSystem" in message
    assert "\n" not in message
    assert not slow.fast
    for name in ("depth", "y", "stern_angle", "rudder_angle"):
        np.testing.assert_allclose(slow[name], fast[name], rtol=1e-4, atol=1e-4 * np.abs(fast[name]).max())
    # The symbolic path agrees with the Simulator path for the same templated system to 1e-6.
    readable = simulate(scenario, f"{own_file}:make", fast=False)
    for name in ("depth", "y"):
        np.testing.assert_allclose(readable[name], fast[name], rtol=1e-6, atol=1e-6 * np.abs(fast[name]).max())


def test_a_reused_instance_is_a_clear_error(own_file):
    scenario = _short(DepthStepsScenario(), 10.0)
    system = registry.controller(f"{own_file}:make").factory()("vertical")
    simulate(scenario, system)
    with pytest.raises(ValueError, match="already part of another Diagram.*pass a factory"):
        simulate(scenario, system)


def test_controller_systems_cut_the_planes_the_scenario_flies(own_file):
    factory = registry.controller(f"{own_file}:make").factory()
    assert set(controller_systems(DepthStepsScenario(), factory)) == {"vertical"}
    assert set(controller_systems(YawStepsScenario(), factory)) == {"horizontal"}
    systems = controller_systems(CircleScenario(), factory)
    assert set(systems) == {"vertical", "horizontal"}
    assert systems["vertical"].get_name() == "vertical_controller"
    scenario_loop(CircleScenario(), systems)        # the resolved systems build the loop


# ---------------------------------------------------------------- Monte Carlo batches
def test_batch_jobs_of_external_controllers_compiled_and_per_draw(own_file):
    """The templated controller runs as a compiled batch, the float-only one per draw on the Simulator;
    the metrics agree to the fixed step's error (the module states ~1e-3)."""
    scenario = _short(CircleScenario(), 120.0)
    spec = MetricSpec(duration_s=120.0, transient_s=60.0)
    factors = factors_from_unit(unit_draws(3, 11), 10.0)
    compiled_job = BatchJob(scenario, f"{own_file}:make", factors, spec)
    per_draw_job = BatchJob(scenario, f"{own_file}:make_float", factors, spec)
    assert job_is_symbolic(compiled_job) and not job_is_symbolic(per_draw_job)
    compiled, per_draw = run_batch_job(compiled_job), run_batch_job(per_draw_job)
    assert set(compiled) == set(per_draw)
    assert not compiled["failed"].any() and not per_draw["failed"].any()
    np.testing.assert_array_equal(per_draw["failure_time"], np.inf)
    for name in ("depth_iae", "heading_iae", "cross_track_rms_after_transient_m", "control_energy"):
        np.testing.assert_allclose(per_draw[name], compiled[name], rtol=1e-3)


def test_monte_carlo_cli_flies_an_external_controller(own_file, tmp_path):
    out = tmp_path / "mc"
    subprocess.run([sys.executable, "-m", "study.monte_carlo", "--controllers", f"proposed,{own_file}:make",
                    "--draws", "20", "--duration", "120", "--workers", "1", "--out", str(out)],
                   check=True, cwd=tmp_path, capture_output=True, text=True)
    summary = json.loads((out / "summary.json").read_text())
    (case,) = summary["cases"]
    assert list(case["controllers"]) == ["proposed", "own.make"]
    assert case["controllers"]["own.make"]["n"] == 20
    record = summary["identity"]["setups"]["own.make"]
    assert record["spec"] == f"{own_file.resolve()}:make" and record["ledger"] is False
    assert record["outer_gains"] == summary["identity"]["setups"]["proposed"]["outer_gains"]
    bad = subprocess.run([sys.executable, "-m", "study.monte_carlo", "--controllers", f"{own_file}:nope",
                          "--draws", "20", "--out", str(tmp_path / "bad")], cwd=tmp_path, capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "has no callable 'nope'" in bad.stderr
    assert not (tmp_path / "bad").exists()


def test_a_float_only_job_is_cut_into_small_chunks_and_runs_alike_on_the_cluster(own_file, tmp_path):
    """Per-draw jobs resume in chunks of PER_DRAW_CHUNK draws; compiled ones in the chunk size asked."""
    from study.montecarlo.engine import PER_DRAW_CHUNK, DrawnJob, plan_chunks

    scenario = _short(CircleScenario(), 120.0)
    spec = MetricSpec(duration_s=120.0, transient_s=60.0)
    slow = DrawnJob("c/slow", scenario, f"{own_file}:make_float", spec, 20.0, 25, 3)
    fast = DrawnJob("c/fast", scenario, f"{own_file}:make", spec, 20.0, 25, 3)
    chunks = plan_chunks([slow, fast], 1000)
    n = PER_DRAW_CHUNK
    assert [(i, a, b) for i, a, b in chunks if i == 0] == [(0, 0, n), (0, n, 2 * n), (0, 2 * n, 25)]
    assert [(i, a, b) for i, a, b in chunks if i == 1] == [(1, 0, 25)]
    runs = {}
    for workers in ("1", "2"):
        out = tmp_path / f"mc{workers}"
        subprocess.run([sys.executable, "-m", "study.monte_carlo", "--controllers", f"{own_file}:make_float",
                        "--draws", "12", "--duration", "120", "--workers", workers, "--min-cluster-draws", "1",
                        "--out", str(out)], check=True, cwd=tmp_path, capture_output=True, text=True)
        runs[workers] = json.loads((out / "summary.json").read_text())["cases"][0]["controllers"]["own.make_float"]
    assert runs["1"] == runs["2"] and runs["1"]["n"] == 12
