"""Wall time of the 600 s circle mission of Fig. 9 (benchmark key ``mission_3d_600s_seconds``).

``time_mission_3d()`` times complete :func:`aurv_drake.simulation.simulate`
calls on the fast path; ``main()`` prints ``{"mission_3d_600s_seconds": ..}``.
"""

from __future__ import annotations

import json
import sys
import time as _time
from pathlib import Path
from typing import Mapping

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from aurv_drake.loops.diagrams import gain_controllers  # noqa: E402
from aurv_drake.loops.scenarios import CircleScenario  # noqa: E402
from aurv_drake.simulation import proposed_gains, simulate  # noqa: E402
from study.progress import plain_text  # noqa: E402

__all__ = ["time_mission_3d", "main"]


def time_mission_3d(repeats: int = 5, gains: Mapping[str, object] | None = None,
                    scenario: CircleScenario | None = None, fast: bool = True) -> float:
    """Median wall time [s] of the 600 s circle mission (Fig. 9).

    Each repeat is a complete :func:`simulate` call: wiring, symbolic
    composition, integration, and evaluation of every named series.
    ``gains`` default to the vertical and horizontal gains of
    :func:`proposed_gains`.  ``fast``: the fast path (our integrator on the
    compiled loop; the two untimed warm-ups compile or load its kernel), or
    the readable Diagram on Drake's ``Simulator``.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats!r}")
    controller = gain_controllers(gains or proposed_gains())
    scenario = scenario or CircleScenario()
    for _ in range(2):      # warm-ups: imports, first-call caches, the kernel compiled or loaded
        simulate(scenario, controller, fast=fast)
    times = []
    for _ in range(repeats):
        start = _time.perf_counter()
        simulate(scenario, controller, fast=fast)
        times.append(_time.perf_counter() - start)
    return float(np.median(times))


def main(argv=None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description=plain_text(__doc__.splitlines()[0]))
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    print(json.dumps({"mission_3d_600s_seconds": time_mission_3d(args.repeats),
                      "mission_3d_600s_readable_seconds": time_mission_3d(args.repeats, fast=False)}))


if __name__ == "__main__":
    main()
