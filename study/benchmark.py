"""Timing benchmarks: ``python -m study.benchmark`` prints one JSON line of medians.

Keys (seconds, median of the stated number of runs):

* ``plant_vertical_600s_seconds``: 600 s open-loop vertical plant, constant
  stern angle, on the all-C++ fast path (one ``SymbolicVectorSystem``), >= 5 runs;
* ``plant_vertical_600s_leaf_seconds``: the same on the readable templated
  ``LeafSystem`` (Python callbacks), >= 5 runs;
* ``mission_3d_600s_seconds``: the 600 s circle mission of Fig. 9 (both
  planes, guidance, backstepping, robust feedback, fin servos) on the fast
  path, complete :func:`aurv_drake.simulation.simulate` calls
  (:func:`study.bench.mission.time_mission_3d`), >= 5 runs (our RK3 on the
  compiled loop, :mod:`aurv_drake.fast.missions`; the two untimed warm-ups
  compile or load its kernel);
* ``mission_3d_600s_readable_seconds``: the same on the readable Diagram and
  Drake's ``Simulator`` (``fast=False``), >= 5 runs;
* ``monte_carlo_1000_seconds``: 1,000 circle missions of 600 s over seeded
  draws of every hydrodynamic coefficient (the Diagram compiled to a numpy
  batch, two chunks on ``min(2, cores)`` processes), robust state feedback,
  >= 3 runs.  A different workload from the study's Monte Carlo: one
  controller at one uncertainty level, where the study runs five controllers
  (ANFSMC among them, about ten times slower per draw) at two levels and two
  missions (``results.json`` ``robustness.timings_s.monte_carlo``);
* ``monte_carlo_10000_seconds``: the same with 10,000 missions, 1 run;
* ``monte_carlo_10000_anfsmc_seconds``: 10,000 missions with ANFSMC, 1 run
  (several minutes; ``--skip-anfsmc`` leaves it out);
* ``monte_carlo_fixed_seconds``: a 10-draw batch, i.e. the fixed cost of a
  batch (building and compiling the Diagram, the step choice, the pool), >= 5 runs;
* ``batch_numpy_over_compiled`` / ``batch_numpy_over_compiled_anfsmc``: one
  fixed-step batch of 250 Fig. 9 missions of 60 s on numpy over the same on
  the compiled batch kernel (:func:`study.bench.monte_carlo.time_batch_paths`,
  median of 3 each): whether the compiled back end pays.

The ``monte_carlo_*`` keys time a machine whose kernel cache
(:mod:`aurv_drake.fast.kernels`) holds the loop: the untimed warm-up compiles it
(as a first study run does).  Batches are always compiled, as in the study.
* ``monte_carlo_100000_seconds``: 100,000 circle missions of 600 s, robust
  state feedback, ±10 % on all coefficients, on the Dask engine's default
  local cluster (one worker per core; chunks of 2,500 draws, tasks of 5,000;
  cluster start and close included), 1 run (goal on a 2-core machine: <= 90 s);
* ``monte_carlo_scaling_efficiency``: T(1 worker) / (2 T(2 workers)) for
  20,000 of those missions on local clusters of 1 and 2 workers, 1 run each
  (goal >= 0.8; meaningful on an otherwise idle machine with >= 2 cores);
* ``sdp_drake_seconds``, ``sdp_cvxpy_seconds``: the optimal robust LMI of the
  vertical plane (build + Clarabel solve) on each stack, >= 15 runs;
* ``sdp_cvxpy_over_drake``: their ratio (> 1: the Drake stack is faster).

Speed is measured here and only here: the unit tests assert no wall time
(the mission's 40 ms target is ``mission_3d_600s_seconds``, the stacks'
ordering ``sdp_cvxpy_over_drake``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from aurv_drake.model.plant import MakeVerticalPlant
from study.bench.mission import time_mission_3d
from study.bench.monte_carlo import scaling_efficiency, time_batch_paths, time_engine, time_monte_carlo_1000
from study.bench.synthesis import time_sdp
from study.progress import plain_text

__all__ = ["median_seconds", "plant_vertical_600s", "main"]

_FIN = 0.05  # rad, constant stern angle


def median_seconds(function, repeats: int) -> float:
    """Median wall time of ``function()`` over ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        function()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _simulate(system_builder, duration: float):
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", system_builder())
    fin = builder.AddNamedSystem("fin", ConstantVectorSource([_FIN]))
    builder.Connect(fin.get_output_port(), plant.get_input_port(0))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-4)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    return simulator


def plant_vertical_600s(fast: bool = True):
    """Simulate the open-loop vertical plane for 600 s."""
    if fast:
        return _simulate(_symbolic_vertical_plant, 600.0)
    return _simulate(MakeVerticalPlant, 600.0)


def _symbolic_vertical_plant():
    """The plant's ``ToSymbolic()`` derivatives as one ``SymbolicVectorSystem`` (evaluated in C++)."""
    from pydrake.symbolic import Expression, MakeVectorContinuousVariable, Variable
    from pydrake.systems.primitives import SymbolicVectorSystem

    plant = MakeVerticalPlant().ToSymbolic()
    context = plant.CreateDefaultContext()
    x, u = MakeVectorContinuousVariable(5, "x"), Variable("stern")
    context.SetContinuousState(np.array([Expression(v) for v in x]))
    plant.get_input_port(0).FixValue(context, np.array([Expression(u)]))
    dynamics = plant.EvalTimeDerivatives(context).CopyToVector()
    return SymbolicVectorSystem(state=x, input=[u], dynamics=dynamics, output=x)


def _measure(keys: dict, stream=None) -> dict:
    """Run each ``{key: measure}`` in order; on a terminal, one line per key on ``stream`` (stderr)."""
    import sys
    import time

    stream = stream or sys.stderr
    chatty = hasattr(stream, "isatty") and stream.isatty()
    started = time.perf_counter()
    result = {}
    for index, (key, measure) in enumerate(keys.items(), start=1):
        if chatty:
            print(f"[{time.perf_counter() - started:7.1f} s] {index}/{len(keys)} {key} ...", file=stream, flush=True)
        result[key] = measure()
    if chatty:
        print(f"[{time.perf_counter() - started:7.1f} s] done", file=stream, flush=True)
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m study.benchmark", description=plain_text(__doc__.splitlines()[0]))
    parser.add_argument("--repeats", type=int, default=5, help="runs per key (>= 5)")
    parser.add_argument("--skip-anfsmc", action="store_true", help="leave out monte_carlo_10000_anfsmc_seconds")
    parser.add_argument("--only-engine", action="store_true",
                        help="only the Dask engine's keys (monte_carlo_100000_seconds, monte_carlo_scaling_efficiency)")
    args = parser.parse_args(argv)
    repeats = max(5, args.repeats)
    engine = {"monte_carlo_100000_seconds": lambda: time_engine(100_000),
              "monte_carlo_scaling_efficiency": lambda: scaling_efficiency(20_000)}
    if args.only_engine:
        print(json.dumps(_measure(engine)))
        return 0
    keys = {
        "plant_vertical_600s_seconds": lambda: median_seconds(lambda: plant_vertical_600s(True), repeats),
        "plant_vertical_600s_leaf_seconds": lambda: median_seconds(lambda: plant_vertical_600s(False), repeats),
        "mission_3d_600s_seconds": lambda: time_mission_3d(repeats),
        "mission_3d_600s_readable_seconds": lambda: time_mission_3d(repeats, fast=False),
        "monte_carlo_1000_seconds": time_monte_carlo_1000,
        "monte_carlo_fixed_seconds": lambda: time_monte_carlo_1000(repeats, count=10),
        "batch_numpy_over_compiled": lambda: time_batch_paths("gains")["numpy_over_compiled"],
        "batch_numpy_over_compiled_anfsmc": lambda: time_batch_paths("anfsmc")["numpy_over_compiled"],
        "monte_carlo_10000_seconds": lambda: time_monte_carlo_1000(1, count=10000),
        "sdp_drake_seconds": lambda: time_sdp("drake", max(15, repeats)),
        "sdp_cvxpy_seconds": lambda: time_sdp("cvxpy", max(15, repeats)),
        **engine,
    }
    if not args.skip_anfsmc:
        keys["monte_carlo_10000_anfsmc_seconds"] = lambda: time_monte_carlo_1000(1, count=10000, controller="anfsmc")
    result = _measure(keys)
    result["sdp_cvxpy_over_drake"] = result["sdp_cvxpy_seconds"] / result["sdp_drake_seconds"]
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
