# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Bring your own controller
#
# This notebook puts a controller of your own on INFANTE. It flies the same scenarios, conditions,
# uncertainty and metrics as the paper's robust state feedback (`proposed`):
#
# 1. write the controller as a templated Drake `LeafSystem` (under 30 lines);
# 2. fly Fig. 9 (the 3D circle) under both study conditions, beside `proposed`;
# 3. run a 1,000-draw Monte Carlo of both;
# 4. compare it with the built-in controllers on Figs. 5-9 (`python -m study.compare`).
#
# Run it as a script (`python examples/own_controller.py`, from any folder) or open it in Jupyter
# (`jupytext --to ipynb examples/own_controller.py`). Everything is written to a fresh temporary
# folder, never into the repository. With `--quick` (or `AURV_DRAKE_TUTORIAL_QUICK=1`), Fig. 9 is
# shortened to its transient + 60 s (210 s, as `study.compare --quick` does) and the Monte Carlo to
# 50 draws; the test suite runs it so. With a warm kernel cache the notebook takes 20-30 s on two
# cores either way; the first run also compiles the closed loops into numba kernels (about a
# minute more, once: they are cached).

# %%
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

QUICK = "--quick" in sys.argv[1:] or os.environ.get("AURV_DRAKE_TUTORIAL_QUICK", "") not in ("", "0")
DRAWS = 50 if QUICK else 1000
WORK = Path(tempfile.mkdtemp(prefix="aurv_own_controller_"))
STARTED = time.perf_counter()
print(f"quick: {QUICK}; outputs in {WORK}")

# %% [markdown]
# ## 1. The controller
#
# An inner-loop controller is any Drake system with two vector inputs and one output:
#
# | port | vertical plane | horizontal plane |
# | --- | --- | --- |
# | input `plane_state` | [w, q, θ] (3) | [v, r] (2) |
# | input `reference` | [w, q, θ]_ref (3) | [v, r]_ref (2) |
# | output `fin_command` | stern fin δ_s [rad] (1) | rudder δ_r [rad] (1) |
#
# The outer loops (backstepping guidance) produce the reference; the fin actuator of the condition
# sits after `fin_command`.
#
# Ours is a state feedback δ = -s K (x - x_ref): K is a hand-rounded copy of the proposed gains and
# s a gain scale. The package needs a **factory**, `make(plane) -> System`. It is called once per
# plane and per run, and it must return a **new system on every call**: Drake adds a system to one
# Diagram only, so the same instance passed to a second run is an error. Keyword arguments with
# bounds in `make.tunables` are the parameters `python -m study.compare --tune` may search.
#
# **Make it fast.** Write it as a *templated* system (`TemplateSystem.define`, a `_construct` that
# takes `converter`, and a `_construct_copy`), with arithmetic that also works on symbolic
# expressions (no `float()`, `np.clip`, `if x > 0`). Then it converts to symbolic, and `simulate()`
# and the Monte Carlo compile the whole closed loop into one numba kernel: about 0.02 s for a 600 s
# mission, about 1,000 Monte Carlo draws per second. A plain float-only `LeafSystem` works too,
# but it runs on Drake's `Simulator` (50-100 times slower per mission) with one warning
# that names the system. Its Monte Carlo then runs draw by draw.
#
# The command line and the Monte Carlo workers import the controller from a file, so we save it to
# one (`my_controller.py` in the temporary folder). In your own work this is just a Python file.

# %%
CONTROLLER = '''
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

GAINS = {"vertical": (-0.5, -0.4, -0.6), "horizontal": (1.1, -1.0)}   # K: [w, q, θ] and [v, r]


@TemplateSystem.define("ScaledFeedback_")
def ScaledFeedback_(T):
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

        def _fin(self, context, output):           # δ = -s K (x - x_ref); works for float and symbolic
            x, x_ref = self.get_input_port(0).Eval(context), self.get_input_port(1).Eval(context)
            output.SetAtIndex(0, -self.scale * sum(k * (a - b) for k, a, b in zip(GAINS[self.plane], x, x_ref)))

    return Impl


def make(plane, scale=1.0):          # the factory: a new system on every call
    return ScaledFeedback_[float](plane, scale)


make.tunables = {"scale": (0.5, 2.0)}
'''
CONTROLLER_FILE = WORK / "my_controller.py"
CONTROLLER_FILE.write_text(CONTROLLER)
SPEC = f"{CONTROLLER_FILE}:make"     # a spec: path/to/file.py:factory (or package.module:factory)
print(f"{sum(1 for line in CONTROLLER.splitlines() if line.strip())} lines of code in {CONTROLLER_FILE}")

sys.path.insert(0, str(WORK))
import my_controller                 # noqa: E402  (an ordinary import of the file just written)
from my_controller import make       # noqa: E402

# %% [markdown]
# For comparison, the same law as a float-only `LeafSystem` (it will work, slowly):

# %%
from pydrake.systems.framework import LeafSystem


class FloatFeedback(LeafSystem):
    def __init__(self, plane, scale=1.0):
        super().__init__()
        self.K, self.scale = np.array(my_controller.GAINS[plane]), scale
        self.DeclareVectorInputPort("plane_state", len(self.K))
        self.DeclareVectorInputPort("reference", len(self.K))
        self.DeclareVectorOutputPort("fin_command", 1, self._fin)

    def _fin(self, context, output):
        error = self.get_input_port(0).Eval(context) - self.get_input_port(1).Eval(context)
        output.SetAtIndex(0, -self.scale * float(self.K @ error))


def make_float(plane):
    return FloatFeedback(plane)

# %% [markdown]
# ## 2. Fig. 9 under both conditions
#
# The study flies every scenario under two conditions (`study.paper.conditions.CONDITIONS`):
# `paper`, ideal fins, and `realistic`, a slow fin servo (τ = 0.5 s, 0.2 rad/s). Each built-in
# controller flies its own tuned outer-loop gains from the ledger. An external controller flies the
# proposed controller's, as in the Monte Carlo command. `condition_setup(...).scenario(...)` applies
# the condition's fins and these gains. (For the fins alone:
# `study.paper.conditions.with_fins(scenario, CONDITIONS[name].fins)`.)
#
# `simulate(scenario, controller)` takes the factory, a spec string or a built-in name. We fly our
# controller three ways: the factory (compiled), the spec (compiled, the same file) and the
# float-only version (Drake's `Simulator`, with a warning). The first two agree exactly; the third
# agrees to the integration error. The metric is the cross-track RMS after the 150 s transient
# (`aurv_drake.loops.mission_metrics.scenario_metrics`).

# %%
from aurv_drake.loops.mission_metrics import scenario_metrics
from aurv_drake.loops.scenarios import CircleScenario
from aurv_drake.simulation import SlowPathWarning, simulate
from study.paper.conditions import CONDITIONS
from study.paper.setups import condition_setup

fig9 = CircleScenario()                     # 600 s; the metrics skip the first 150 s (transient)
if QUICK:
    fig9 = dataclasses.replace(fig9, duration_s=fig9.transient_s + 60.0)
METRIC = "cross_track_rms_after_transient_m"

fig9_results = {}
for condition in CONDITIONS:
    setup = condition_setup(condition, controllers=("proposed", SPEC))
    ours_scenario = setup.scenario(fig9, SPEC)      # the condition's fins, proposed's outer gains
    runs = {"proposed": simulate(setup.scenario(fig9, "proposed"), setup["proposed"].spec),
            "own (factory)": simulate(ours_scenario, make),
            "own (spec)": simulate(ours_scenario, SPEC)}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SlowPathWarning)
        runs["own (float-only)"] = simulate(ours_scenario, make_float)
    slow = [str(w.message) for w in caught if issubclass(w.category, SlowPathWarning)]
    fig9_results[condition] = {name: scenario_metrics(run)[METRIC] for name, run in runs.items()}
    print(f"{condition} ({CONDITIONS[condition].fins.describe()}):")
    for name, run in runs.items():
        path = "compiled" if run.fast else "Simulator"
        print(f"  {name:18s} {METRIC} = {fig9_results[condition][name]:.4f} m  ({path}, {run.wall_time_s:.2f} s)")
    print(f"  warning: {slow[0] if slow else 'none'}")

# %% [markdown]
# ## 3. Monte Carlo: 1,000 draws
#
# `python -m study.monte_carlo` draws every hydrodynamic coefficient uniformly in ±20 % and flies
# Fig. 9 once per draw and controller (condition `realistic`, as in the study). `--controllers`
# takes built-in names and specs, and the summary lists ours under the file's stem and factory,
# `my_controller.make`. We run the command a user would type; the Python API behind it is
# `study.montecarlo.engine`.

# %%
def run(command):
    """Run a command of the package as a user would; on failure show its error output."""
    print("$", " ".join(str(part) for part in command))
    done = subprocess.run([str(part) for part in command], capture_output=True, text=True, cwd=WORK)
    if done.returncode != 0:
        raise RuntimeError(f"exit {done.returncode}: {done.stderr.strip()[-2000:]}")
    return done


mc_dir = WORK / "monte_carlo"
command = [sys.executable, "-m", "study.monte_carlo", "--controllers", f"proposed,{SPEC}",
           "--draws", DRAWS, "--out", mc_dir]
if QUICK:
    command += ["--duration", fig9.duration_s]
run(command)
summary = json.loads((mc_dir / "summary.json").read_text())
(case,) = summary["cases"]
monte_carlo = {name: {key: stats[key] for key in ("n", "success_fraction", "failure_probability",
                                                  "failure_probability_ci95")}
               for name, stats in case["controllers"].items()}
print(f"±{case['percent']:g} % on every coefficient, {DRAWS} draws:")
for name, stats in monte_carlo.items():
    low, high = stats["failure_probability_ci95"]
    print(f"  {name:20s} success {stats['success_fraction']:.3f}, failure probability "
          f"{stats['failure_probability']:.3f} (95 % CI {low:.3f}-{high:.3f}), n = {stats['n']}")

# %% [markdown]
# ## 4. Beside the built-ins, on Figs. 5-9
#
# `python -m study.compare --controller SPEC --out DIR` flies the controller beside the built-ins
# on the five paper scenarios (and the Fig. 9 variant the claims read) under both conditions. It
# uses the report's metrics and checks the paper's claims with your controller in the proposed
# controller's place. It writes `DIR/comparison.json` (`[condition][scenario][controller]` →
# metrics), `DIR/claims.json` (the verdicts) and a self-contained `DIR/index.html`. `--tune` first
# tunes the factory's `tunables` and the outer gains with the built-ins' budget; `--quick` shortens
# the missions for a first look. Its Fig. 9 is the same run as in section 2 (same set-up, same
# numbers). We print each scenario's tracking error
# (`rms_after_transient`: depth error in Figs. 5-6 [m], heading error in Fig. 7 [rad], cross-track
# error in Figs. 8-9 [m]).

# %%
compare_dir = WORK / "compare"
run([sys.executable, "-m", "study.compare", "--controller", SPEC, "--out", compare_dir]
    + (["--quick"] if QUICK else []))
comparison = json.loads((compare_dir / "comparison.json").read_text())
print(f"open {compare_dir / 'index.html'}")
compared = {}
for condition, scenarios in comparison.items():
    print(f"{condition}: rms_after_transient")
    compared[condition] = {}
    for scenario, controllers in scenarios.items():
        values = {name: metrics.get("rms_after_transient") for name, metrics in controllers.items()}
        compared[condition][scenario] = values
        print(f"  {scenario:24s} " + "  ".join(
            f"{name} {'failed' if value is None else f'{value:.4g}'}" for name, value in values.items()))

# %% [markdown]
# ## What to try next
#
# * Change `GAINS` or the law in `my_controller.py` and rerun; `make(plane, scale=1.5)` through
#   `functools.partial(make, scale=1.5)`.
# * `python -m study.compare --controller my_controller.py:make --tune --out DIR` for an
#   equal-budget tuning of `scale`.
# * A Diagram of several systems works as a controller too, as long as it exports the three ports.
#
# The last line is every number above as JSON, for scripts and the test suite.

# %%
print(json.dumps({"quick": QUICK, "work": str(WORK), "spec": SPEC, "metric": METRIC, "fig9": fig9_results,
                  "monte_carlo": {"draws": DRAWS, "controllers": monte_carlo},
                  "comparison": compared, "elapsed_s": round(time.perf_counter() - STARTED, 1)}))
