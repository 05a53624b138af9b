"""Wall time of Monte Carlo batches of circle missions (benchmark keys ``monte_carlo_*_seconds``).

``time_monte_carlo(count, controller)`` times, end to end, what one Monte
Carlo case of the robustness study does for one controller: draw ``count``
sets of all hydrodynamic coefficients (±10 %), build the Fig. 9 Diagram once
and compile it with the plant's parameters as batch parameters, pick the
fixed step from the closed-loop spectrum, integrate 600 s of the 3D circle
mission for every draw and compute the mission metrics, in two chunks over
``min(2, cores)`` processes.  ``controller`` is ``"gains"`` (the study's
robust gain, designed once, untimed) or ``"anfsmc"`` (the tuned baseline).
``main()`` prints ``{"monte_carlo_1000_seconds": ..}``.

``time_engine(count, workers)`` times the Dask engine (:mod:`study.montecarlo.engine`)
on the same workload, end to end: the default local cluster started and
closed, the chunks' draws generated on the workers, the step pass and the
integration (keys ``monte_carlo_100000_seconds`` and, with
:func:`scaling_efficiency`, ``monte_carlo_scaling_efficiency``).
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from aurv_drake.fast.monte_carlo import BatchJob, factors_from_unit, unit_draws  # noqa: E402
from aurv_drake.loops.scenarios import CircleScenario  # noqa: E402
from study.montecarlo.batches import run_batch_jobs  # noqa: E402
from study.progress import plain_text  # noqa: E402

__all__ = ["time_monte_carlo_1000", "time_batch_paths", "time_engine", "scaling_efficiency", "main"]


def _job(gains, count: int, seed: int, scenario: CircleScenario, controller: str = "gains") -> BatchJob:
    from study.montecarlo.robustness import metric_spec

    factors = factors_from_unit(unit_draws(count, seed), 10.0)
    return BatchJob(scenario, controller, factors, metric_spec(scenario),
                    gains={plane: np.asarray(K, dtype=float) for plane, K in gains.items()})


def time_monte_carlo_1000(repeats: int = 3, *, count: int = 1000, processes: int | None = None,
                          gains=None, seed: int = 20230277, controller: str = "gains") -> float:
    """Median wall time [s] of ``count`` 600 s circle missions (Fig. 9) as one Monte Carlo batch.

    Parameters
    ----------
    repeats : int
        Timed runs (one small untimed warm-up precedes them).
    count : int
        Missions per run.
    controller : {"gains", "anfsmc"}
    processes : int, optional
        Worker processes (default ``min(2, cores)``).
    gains : mapping, optional
        ``{"vertical": K, "horizontal": K}``; default: the study's robust design at 10 %.
    seed : int
        The untimed warm-up compiles the loop's batch kernel (:mod:`aurv_drake.fast.kernels`) or loads
        it, so the timed runs find it cached, as on a machine that has run the study.

    Returns
    -------
    float
        Median seconds per run (drawing, wiring, step choice, integration, metrics).
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats!r}")
    if gains is None:
        from study.montecarlo.robustness import default_gains
        gains = default_gains()["proposed"]
    scenario = CircleScenario()
    run_batch_jobs([_job(gains, 4, seed, scenario, controller)], processes=1)    # warm-up (and compile)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = run_batch_jobs([_job(gains, count, seed, scenario, controller)], processes=processes)[0]
        times.append(time.perf_counter() - start)
        if result["cross_track_rms_after_transient_m"].shape != (count,):
            raise RuntimeError("the benchmark batch returned the wrong number of missions")
    return float(statistics.median(times))


def time_batch_paths(controller: str = "gains", draws: int = 250, duration_s: float = 60.0,
                     repeats: int = 3) -> dict[str, float]:
    """Median seconds of one fixed-step batch (RK3, h = 0.25 s) of ``draws`` Fig. 9 missions of
    ``duration_s`` on numpy and on the compiled batch kernel (warm cache), and their ratio: whether the
    compiled back end pays (:func:`aurv_drake.fast.integration.integrate_fixed_step`, ``compiled=``;
    the same numbers either way)."""
    from aurv_drake.fast.integration import integrate_fixed_step
    from aurv_drake.fast.monte_carlo import compiled_job_loop, parameter_table

    job = _job(_default_gains(), draws, 20230277, CircleScenario(duration_s=duration_s, transient_s=duration_s / 2),
               controller)
    loop, _ = compiled_job_loop(job)
    table = parameter_table(job, loop)
    integrate_fixed_step(loop, 1.0, draws, step=0.25, method="rk3", parameters=table, compiled=True)   # compile
    seconds = {}
    for compiled in (False, True):
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            integrate_fixed_step(loop, duration_s, draws, step=0.25, method="rk3", parameters=table, compiled=compiled)
            times.append(time.perf_counter() - start)
        seconds["compiled" if compiled else "numpy"] = float(statistics.median(times))
    return {**seconds, "numpy_over_compiled": seconds["numpy"] / seconds["compiled"]}


def _default_gains():
    from study.montecarlo.robustness import default_gains

    return default_gains()["proposed"]


def time_engine(count: int = 100_000, *, workers: int | None = None, chunk_size: int = 2500, pack: int = 5000,
                gains=None,
                seed: int = 20230277, percent: float = 10.0) -> float:
    """Wall time [s] of ``count`` 600 s circle missions (robust state feedback, ±``percent`` %) on the engine.

    ``workers=None``: the default local cluster (one worker process per core); an explicit number
    starts a local cluster of that many workers (even 1).  One run; includes starting and closing
    the cluster.  Tasks of ``pack`` draws (the CLI's defaults: chunks of 2,500, tasks of 5,000; the
    CPU cost per draw is lowest near 5,000: 2.0, 1.24, 1.02, 1.14 ms at 1,000, 2,500, 5,000, 10,000).
    """
    from study.montecarlo.engine import DrawnJob, run_jobs
    from study.montecarlo.robustness import default_gains, metric_spec

    if count < 1:
        raise ValueError(f"count must be >= 1, got {count!r}")
    gains = gains if gains is not None else default_gains()["proposed"]
    scenario = CircleScenario()
    job = DrawnJob("bench/circle/proposed", scenario, "gains", metric_spec(scenario), percent, count, seed,
                   gains=gains)
    start = time.perf_counter()
    result = run_jobs([job], chunk_size=chunk_size, pack=pack, workers=workers, cluster=True)[job.key]
    seconds = time.perf_counter() - start
    if result["failed"].shape != (count,):
        raise RuntimeError("the engine returned the wrong number of missions")
    return seconds


def scaling_efficiency(count: int = 20_000, **kwargs) -> float:
    """T(1 worker) / (2 T(2 workers)) on the same ``count`` missions (1: perfect scaling)."""
    one = time_engine(count, workers=1, **kwargs)
    two = time_engine(count, workers=2, **kwargs)
    return one / (2.0 * two)


def main(argv=None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description=plain_text(__doc__.splitlines()[0]))
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(json.dumps({"monte_carlo_1000_seconds": time_monte_carlo_1000(args.repeats)}))


if __name__ == "__main__":
    main()
