"""Monte Carlo of the path-following controllers on Dask: ``python -m study.monte_carlo --draws N --out DIR``.

Draws every hydrodynamic coefficient of the INFANTE model uniformly in ±p %
(independently, seeded), flies one mission per draw and controller (the
ledger's tuned controllers of ``--condition``, :mod:`study.paper.setups`), and
writes the per-draw results chunk by chunk (``OUT/chunks/.../*.parquet``)
and the statistics (``OUT/summary.json``: success and failure probabilities
with 95 % intervals, quantiles of every mission metric with exact bootstrap
intervals; keys in :mod:`study.montecarlo.summary`).  Runs on the engine of
:mod:`study.montecarlo.engine`: in this process for small runs, on a local Dask
cluster sized to the machine otherwise, or on ``--scheduler ADDRESS``.
Re-running the same command resumes: finished chunks are skipped (each
chunk records the run that wrote it; one that does not read or is another
run's is recomputed).  The numbers do not depend on ``--chunk-size``,
``--workers`` or the scheduler.

``--out`` must be new, empty, or a store of this command (it holds the
marker ``.aurv-drake-output``); anything else is refused, and a run that
fails leaves a new ``--out`` as it found it.  ``--draws`` is at most
10,000,000 per controller and level and at most 20,000,000 over all of them:
every draw's results (~250 bytes per draw and job) are held in memory until
the summary is computed.  Exit codes: 0 done; 2 a bad option, an unusable
``--out``, an unreachable scheduler or an OS error (one line on stderr);
130 / 143 interrupted (finished chunks are kept: re-run to resume).

Examples::

    python -m study.monte_carlo --draws 100000 --percent 20 --controllers proposed --out /tmp/mc
    python -m study.monte_carlo --draws 2000 --scheduler tcp://127.0.0.1:8786 --out /tmp/mc
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path
from study.progress import plain_text

__all__ = ["SCENARIOS", "job_key", "build_jobs", "summarize", "run", "main"]

#: ``--scenario`` choices: short name -> mission of the robustness study.
SCENARIOS = {"circle": "fig9_circle_3d", "depth_steps": "fig5_depth_steps"}
#: Most draws per controller and level (``--draws``, ``--pilot``), and over all controllers and levels of a
#: run: the engine holds every draw's per-draw results in memory (~250 bytes per draw and job) until the
#: summary, so these bound the run's memory (~5 GB at the total limit).
MAX_DRAWS = 10_000_000
MAX_TOTAL_DRAWS = 20_000_000
#: Seeds are integers in [0, 2**63) (numpy's SeedSequence takes no negative entropy).
MAX_SEED = 2**63 - 1


class UsageError(ValueError):
    """A combination of options that cannot run (one line, naming the options)."""


class _Terminated(BaseException):
    """SIGTERM or SIGINT reached the CLI (a BaseException, so the engine's cleanup runs)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


#: Signals the handler has seen: also those whose exception was swallowed (a signal that lands in an
#: import lock's weakref callback prints "Exception ignored in ..." and the run would go on); checked
#: between chunks and before the summary is written.
_SIGNALLED: list[int] = []


def _raise(signum, frame):
    _SIGNALLED.append(signum)
    raise _Terminated(signum)


def _check_signalled() -> None:
    if _SIGNALLED:
        raise _Terminated(_SIGNALLED[0])


def _scenario(name: str, duration_s: float | None):
    from study.montecarlo.missions import mission_scenarios

    from aurv_drake.loops.scenarios import CircleScenario

    scenario = mission_scenarios()[SCENARIOS[name]]
    if duration_s is None:
        return scenario
    if isinstance(scenario, CircleScenario):
        return replace(scenario, duration_s=duration_s, transient_s=min(scenario.transient_s, duration_s / 2))
    scale = duration_s / scenario.duration_s
    steps = tuple((start * scale, end * scale, depth) for start, end, depth in scenario.depth_steps)
    return replace(scenario, duration_s=duration_s, depth_steps=steps)


def _disturbance(name: str, scenario):
    """(scenario with the case's fin rate, current settings, noise settings) of a disturbance case."""
    from aurv_drake.loops.scenarios import CircleScenario
    from study.montecarlo.disturbances import DISTURBANCE_CASES

    case = {case.name: case for case in DISTURBANCE_CASES}[name]
    if name != "none" and not isinstance(scenario, CircleScenario):
        raise UsageError(f"--disturbance {name} applies to --scenario circle only (the disturbances are systems "
                         "of the Fig. 9 loop); use --disturbance none")
    return case.applied(scenario)


def job_key(scenario: str, disturbance: str, percent: float, controller: str) -> str:
    """Name of a job in the output directory, e.g. ``"fig9_circle_3d/none/p20/proposed"``; an external
    controller's is the registry's short name of its spec (``"own.make"`` for ``path/own.py:make``)."""
    return f"{SCENARIOS[scenario]}/{disturbance}/p{percent:g}/{_name(controller)}"


def _name(controller: str) -> str:
    from aurv_drake.loops import registry
    from study.montecarlo.names import CONTROLLERS

    return controller if controller in CONTROLLERS else registry.controller(controller).name


def build_jobs(*, draws: int, percents, controllers, scenario: str = "circle", disturbance: str = "none",
               seed: int, duration_s: float | None = None, tilt=None, condition: str | None = None,
               setup=None) -> list:
    """The :class:`study.montecarlo.engine.DrawnJob` of every (p, controller), all on the same draws (paired).

    Every controller flies the ledger's tuned set-up of ``condition`` (default
    :data:`study.paper.setups.ROBUSTNESS_CONDITION`; or the given ``setup``, a
    :class:`study.paper.setups.ConditionSetup`), as the study's Monte Carlo does: its
    gains, ANFSMC channel gains, corrected laws' r_max and, in the mission, its
    outer gains and the condition's fins (a disturbance case's fin rate then
    replaces the fins' rate).
    """
    from study.montecarlo.engine import DrawnJob
    from study.montecarlo.missions import metric_spec
    from study.paper.setups import ROBUSTNESS_CONDITION, batch_controller, condition_setup

    setup = setup if setup is not None else condition_setup(condition or ROBUSTNESS_CONDITION,
                                                            controllers=tuple(controllers))
    base = _scenario(scenario, duration_s)
    spec = metric_spec(base)
    jobs = []
    for p in percents:
        for controller in controllers:
            mission, current, noise = _disturbance(disturbance, setup.scenario(base, controller))
            fields = batch_controller(setup[controller])
            kind = fields.pop("controller")
            jobs.append(DrawnJob(job_key(scenario, disturbance, p, controller), mission, kind, spec,
                                 float(p), draws, seed, current=current, noise=noise, tilt=tilt, **fields))
    return jobs


def summarize(jobs, results, *, scenario: str, method: str = "wilson") -> list[dict]:
    """``[{"percent", "controllers": {name: case_statistics}}]`` in the order of the jobs."""
    from aurv_drake.fast.monte_carlo import METRIC_NAMES
    from study.montecarlo.summary import case_statistics
    from study.montecarlo.missions import SUCCESS_BOUNDS, mission_success

    cases: dict[float, dict] = {}
    for job in jobs:
        draws = results[job.key]
        controller = job.key.rsplit("/", 1)[1]
        entry = case_statistics(draws, mission_success(SCENARIOS[scenario], draws, SUCCESS_BOUNDS),
                                {name: name for name in METRIC_NAMES}, method=method, all_quantiles=True,
                                weights=draws.get("weight"))
        entry["integration_steps_s"] = sorted({float(v) for v in draws["step_s"]})
        cases.setdefault(job.percent, {})[controller] = entry
    return [{"percent": p, "controllers": controllers} for p, controllers in cases.items()]


def run(args) -> dict:
    """Run the Monte Carlo of parsed ``args`` and write ``OUT/summary.json``; returns the summary.

    ``--out`` is claimed first (:class:`study.montecarlo.store.ChunkStore`: new, empty or a store of this
    command); if the run then fails, a new ``--out`` is left as it was found (an interrupted run keeps
    its finished chunks, to resume).
    """
    from study.montecarlo.store import ChunkStore
    from study.paper.setups import condition_setup

    setup = condition_setup(args.condition, controllers=tuple(args.controllers))
    identity = {"draws": args.draws, "percent": list(args.percent), "controllers": list(args.controllers),
                # What the controllers fly: a re-run after the tuning changed must not reuse the chunks.
                "condition": args.condition, "setups": {_name(c): setup.record(c) for c in args.controllers},
                "scenario": args.scenario, "disturbance": args.disturbance, "seed": args.seed,
                "chunk_size": args.chunk_size, "duration_s": args.duration, "importance": args.importance,
                "importance_direction": args.importance_direction if args.importance else None,
                "pilot": args.pilot if args.importance and args.importance_direction == "drivers" else None,
                "jobs": [job_key(args.scenario, args.disturbance, p, c) for p in args.percent for c in args.controllers]}
    store = ChunkStore(args.out, identity, text=str(args.out))
    try:
        return _run(args, store, setup, identity)
    except _Terminated:
        raise                  # finished chunks are kept: a re-run resumes
    except BaseException:
        store.claim.release()  # a new --out is left as it was found
        raise


def _run(args, store, setup, identity) -> dict:
    from study.atomic import write_text
    from study.montecarlo.engine import run_jobs
    from study.progress import Progress
    from study.montecarlo.missions import SUCCESS_BOUNDS

    from study.paper.setups import condition_setup

    engine = dict(chunk_size=args.chunk_size, pack=args.pack, store=store, scheduler=args.scheduler,
                  workers=args.workers,
                  **({} if args.min_cluster_draws is None else {"min_cluster_draws": args.min_cluster_draws}))
    start = time.perf_counter()
    tilt, pilot = None, None
    if args.importance and args.importance_direction == "worst_vertex":
        from study.montecarlo.sampling import worst_vertex_tilt

        proposed = condition_setup(args.condition, controllers=("proposed",))["proposed"]
        tilt = worst_vertex_tilt(args.importance, max(args.percent), gains=proposed.gains)
    elif args.importance:
        tilt, pilot = _pilot_tilt(args, engine)
    jobs = build_jobs(draws=args.draws, percents=args.percent, controllers=args.controllers, scenario=args.scenario,
                      disturbance=args.disturbance, seed=args.seed, duration_s=args.duration, tilt=tilt, setup=setup)
    meter = Progress("Monte Carlo draws", sum(job.count for job in jobs), stream=sys.stderr, indent="")

    def progress(done: int, total: int) -> None:
        _check_signalled()
        meter.update(done)

    results = run_jobs(jobs, progress=progress, **engine)
    _check_signalled()
    summary = {"identity": identity, "confidence": 0.95, "interval_method": args.interval,
               "quantile_interval": "exact percentile bootstrap of the inverted-CDF quantile (study.montecarlo.stats)",
               "success_bounds": SUCCESS_BOUNDS.describe()[SCENARIOS[args.scenario]],
               "importance": None if tilt is None else {
                   "direction": args.importance_direction, "strength": args.importance, "pilot": pilot,
                   "tilt": dict(zip(_coefficients(), tilt))},
               "cases": summarize(jobs, results, scenario=args.scenario, method=args.interval),
               "elapsed_s": time.perf_counter() - start}
    write_text(Path(args.out) / "summary.json", json.dumps(summary, indent=1, allow_nan=False))
    return summary


def _coefficients() -> tuple[str, ...]:
    from aurv_drake.model.parameters import HYDRODYNAMIC_COEFFICIENTS

    return HYDRODYNAMIC_COEFFICIENTS


def _pilot_tilt(args, engine) -> tuple[tuple[float, ...], dict]:
    """Run the plain pilot (first controller, largest level, the draws of ``seed + 1``, independent of the
    main ones) and tilt toward its failures (:func:`study.montecarlo.sampling.drivers_tilt`)."""
    import numpy as np

    from study.montecarlo.engine import run_jobs
    from study.montecarlo.sampling import drivers_tilt
    from study.montecarlo.missions import SUCCESS_BOUNDS, mission_success

    (job,) = build_jobs(draws=args.pilot, percents=[max(args.percent)], controllers=args.controllers[:1],
                        scenario=args.scenario, disturbance=args.disturbance, seed=args.seed + 1,
                        duration_s=args.duration, condition=args.condition)
    job = replace(job, key="pilot/" + job.key)
    draws = run_jobs([job], **engine)[job.key]
    failed = ~mission_success(SCENARIOS[args.scenario], draws, SUCCESS_BOUNDS)
    unit = np.stack([draws[f"u_{name}"] for name in _coefficients()], axis=1)
    if int(failed.sum()) < 3:
        raise UsageError(f"--importance {args.importance:g}: the pilot run ({args.pilot} draws of seed {args.seed + 1}, "
                         f"{args.controllers[0]} at ±{max(args.percent):g} %) has {int(failed.sum())} failures, at "
                         "least 3 are needed to tilt toward them: raise --pilot or --percent, or use "
                         "--importance-direction worst_vertex")
    tilt = drivers_tilt(unit, failed, args.importance)
    return tilt, {"draws": args.pilot, "seed": args.seed + 1, "controller": args.controllers[0],
                  "percent": max(args.percent), "failures": int(failed.sum())}


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def _draws(text: str) -> int:
    value = _positive_int(text)
    if value > MAX_DRAWS:
        raise argparse.ArgumentTypeError(f"{text} is above the limit of {MAX_DRAWS:,} draws (every draw's results "
                                         "are held in memory until the summary)")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**63), got {text}") from None
    if not 0 <= value < MAX_SEED:      # the pilot uses seed + 1
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**63), got {text}")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as one line (a :class:`UsageError`), not the usage block and a message."""

    def error(self, message):
        raise UsageError(f"{message} (see --help)")


def _check_scheduler(address: str) -> None:
    """A ``--scheduler`` address Dask can use (its scheme known), else a :class:`UsageError`."""
    from distributed.comm.addressing import parse_address
    from distributed.comm.registry import get_backend

    try:
        scheme, location = parse_address(address)
        get_backend(scheme)
        if not location:
            raise ValueError("no host")
    except (ValueError, TypeError) as error:
        raise UsageError(f"--scheduler {address}: {error}") from None
    if scheme == "tcp":     # a refused or unreachable address fails here, in seconds, before --out is touched
        import socket

        from distributed.comm.addressing import parse_host_port
        from study.montecarlo.engine import SCHEDULER_TIMEOUT_S

        try:
            host, port = parse_host_port(location)
            with socket.create_connection((host, port), timeout=SCHEDULER_TIMEOUT_S):
                pass
        except (OSError, ValueError) as error:
            reason = getattr(error, "strerror", None) or str(error) or type(error).__name__
            raise UsageError(f"--scheduler {address}: cannot connect ({reason})") from None


def _percent(text: str) -> float:
    value = float(text)
    if not 0 <= value < 100:
        raise argparse.ArgumentTypeError(f"must be in [0, 100), got {text}")
    return value


def _controllers(text: str) -> tuple[str, ...]:
    """Built-in names, or external specs (``file.py:callable``, ``module:callable``) resolved and
    written as the registry's canonical spec (a file's absolute path, so workers find it)."""
    from aurv_drake.loops import registry
    from study.montecarlo.names import CONTROLLERS

    names = tuple(name.strip() for name in text.split(",") if name.strip())
    unknown = [name for name in names if name not in CONTROLLERS and not registry.is_spec(name)]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"{','.join(unknown) or 'nothing'}: allowed {','.join(CONTROLLERS)} "
                                         "or an external controller 'path/to/file.py:factory' / 'module:factory'")
    resolved = []
    for name in names:
        if name in CONTROLLERS:
            resolved.append(name)
            continue
        try:
            resolved.append(registry.controller(name).spec)
        except registry.ControllerSpecError as error:
            raise argparse.ArgumentTypeError(str(error)) from None
    if len({_name(name) for name in resolved}) != len(resolved):
        raise argparse.ArgumentTypeError(f"{text}: two controllers have one name")
    return tuple(resolved)


def parser() -> argparse.ArgumentParser:
    from study.paper.conditions import CONDITIONS
    from study.montecarlo.robustness import DEFAULT_SEED, DISTURBANCE_CASES
    from study.paper.setups import ROBUSTNESS_CONDITION

    p = _Parser(prog="python -m study.monte_carlo", description=plain_text(__doc__.splitlines()[0]),
                                epilog=plain_text(__doc__.split("\n", 2)[2]), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--draws", type=_draws, required=True,
                   help=f"draws per controller and level (at most {MAX_DRAWS:,}; at most {MAX_TOTAL_DRAWS:,} over all "
                        "controllers and levels)")
    p.add_argument("--percent", type=_percent, nargs="+", default=[20.0], help="uncertainty levels [%%] (default 20)")
    p.add_argument("--controllers", type=_controllers, default=("proposed",),
                   help="comma-separated, of proposed, proposed_corrected, paper_gain, lqr, anfsmc, or your own "
                        "controller as path/to/file.py:factory or module:factory (it flies the proposed "
                        "controller's tuned outer gains; default proposed)")
    p.add_argument("--scenario", choices=sorted(SCENARIOS), default="circle", help="mission (default circle, Fig. 9)")
    p.add_argument("--disturbance", choices=[case.name for case in DISTURBANCE_CASES], default="none",
                   help="disturbance systems of the circle loop (default none)")
    p.add_argument("--condition", choices=list(CONDITIONS), default=ROBUSTNESS_CONDITION,
                   help="whose tuned controllers (study/paper/tuning_results.json) and fins are flown "
                        "(default %(default)s, as the study's Monte Carlo)")
    p.add_argument("--out", type=Path, required=True,
                   help="output directory: new, empty, or a store of this command (resumed if it holds this run)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="existing Dask scheduler, e.g. tcp://10.0.0.1:8786 (default: local)")
    p.add_argument("--workers", type=_positive_int, default=None, help="local cluster workers (default: cores)")
    p.add_argument("--chunk-size", type=_positive_int, default=2500,
                   help="draws per chunk: per output file and per unit of resuming (default 2500)")
    p.add_argument("--pack", type=_positive_int, default=5000,
                   help="draws per task: chunks of one compiled loop share a numpy batch up to this; ~5,000 is "
                        "the cheapest per draw (default 5000)")
    p.add_argument("--min-cluster-draws", type=int, default=None, metavar="N",
                   help="without --scheduler, start a local cluster only for runs of at least N draws left "
                        "(default 4000; 0: always)")
    p.add_argument("--seed", type=_seed, default=DEFAULT_SEED, help="in [0, 2**63) (default %(default)s)")
    p.add_argument("--duration", type=float, default=None, help="mission length [s] (default: the mission's)")
    p.add_argument("--interval", choices=("wilson", "exact"), default="wilson",
                   help="interval of the proportions: Wilson or Clopper-Pearson (default wilson)")
    p.add_argument("--importance", type=float, default=0.0, metavar="LAMBDA",
                   help="importance sampling with exponential tilt LAMBDA (0: plain sampling; study.montecarlo.sampling)")
    p.add_argument("--importance-direction", choices=("drivers", "worst_vertex"), default="drivers",
                   help="tilt toward the failures of a plain pilot run (default) or the polytope's worst vertex")
    p.add_argument("--pilot", type=_draws, default=2000, help="draws of the pilot run (default 2000)")
    return p


def _validate(args) -> None:
    """Every check of the options that needs no computing, before ``--out`` is touched."""
    if args.duration is not None and not (0 < args.duration <= 1e5):
        raise UsageError(f"--duration must be in (0, 1e5] s, got {args.duration}")
    if not (0 <= args.importance <= 50):
        raise UsageError(f"--importance must be in [0, 50], got {args.importance}")
    total = args.draws * len(args.percent) * len(args.controllers)
    if total > MAX_TOTAL_DRAWS:
        raise UsageError(f"--draws {args.draws} x {len(args.percent)} level(s) x {len(args.controllers)} "
                         f"controller(s) = {total:,} draws is above the limit of {MAX_TOTAL_DRAWS:,} per run (every "
                         "draw's results are held in memory until the summary)")
    if args.scheduler is not None:
        _check_scheduler(args.scheduler)


def main(argv=None) -> int:
    from study.atomic import OutputError
    from study.montecarlo.engine import SchedulerUnreachable
    from study.montecarlo.store import RunMismatch

    handlers = {}
    _SIGNALLED.clear()
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            handlers[signum] = signal.signal(signum, _raise)
    try:
        args = parser().parse_args(argv)
        _validate(args)
        summary = run(args)
    except _Terminated as stop:
        name = signal.Signals(stop.signum).name
        print(f"interrupted ({name}): finished chunks are kept in the output directory; re-run to resume",
              file=sys.stderr, flush=True)
        return 128 + stop.signum
    except (UsageError, RunMismatch, OutputError, SchedulerUnreachable) as error:
        print(f"python -m study.monte_carlo: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:        # disk full, a file that cannot be written: its path as the user named it
        where = error.filename or args.out
        print(f"python -m study.monte_carlo: error: {where}: {error.strerror or error}", file=sys.stderr)
        return 2
    finally:
        for signum, handler in handlers.items():
            signal.signal(signum, handler)
    for case in summary["cases"]:
        for controller, entry in case["controllers"].items():
            low, high = entry["failure_probability_ci95"]
            print(f"±{case['percent']:g} % {controller}: failure probability {entry['failure_probability']:.4g} "
                  f"(95 % CI {low:.3g} - {high:.3g}) over {entry['n']} draws")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
