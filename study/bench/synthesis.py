"""Wall time of the optimal robust-gain LMI (Section 4) on each stack.

``time_sdp(backend)`` is the median over ``repeats`` calls of
:func:`aurv_drake.design.synthesis.design_robust_gain` (program build + Clarabel solve,
the ``seconds`` the design reports) on the vertical plane's printed vertices.
``main()`` prints ``{"sdp_drake_seconds": .., "sdp_cvxpy_seconds": .., "sdp_cvxpy_over_drake": ..}``.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from aurv_drake.design.synthesis import default_weights, design_robust_gain  # noqa: E402
from study.progress import plain_text  # noqa: E402

__all__ = ["time_sdp", "benchmark", "main"]


def _vertical_problem():
    from aurv_drake.model import paper

    data = paper.VERTICAL
    vertices = [(v["H"], v["G"]) for v in data["vertices"]]
    return vertices, (data["H"], data["G"])


def time_sdp(backend: str, repeats: int = 15, *, plane_data=None, solver: str = "clarabel") -> float:
    """Median wall time [s] of ``repeats`` optimal designs with ``backend``.

    Parameters
    ----------
    backend : {"drake", "cvxpy"}
    repeats : int
        Number of timed solves (one untimed warm-up call precedes them).
    plane_data : (vertices, nominal), optional
        Default: the vertical plane's printed vertices and nominal model.
    solver : str
        Solver name passed to ``design_robust_gain``.

    Returns
    -------
    float
        Median of the designs' ``seconds`` (build + solve, no imports).
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    vertices, nominal = plane_data if plane_data is not None else _vertical_problem()
    weights = default_weights("vertical") if len(nominal[0]) == 3 else default_weights("horizontal")
    design_robust_gain(vertices, nominal, weights=weights, backend=backend, solver=solver)  # warm-up
    times = [design_robust_gain(vertices, nominal, weights=weights, backend=backend, solver=solver).seconds
             for _ in range(repeats)]
    return float(statistics.median(times))


def benchmark(repeats: int = 15) -> dict:
    """``{"sdp_drake_seconds", "sdp_cvxpy_seconds", "sdp_cvxpy_over_drake"}``: medians of ``repeats``
    solves each and their ratio (> 1: the Drake stack is faster)."""
    drake, cvx = time_sdp("drake", repeats), time_sdp("cvxpy", repeats)
    return {"sdp_drake_seconds": drake, "sdp_cvxpy_seconds": cvx, "sdp_cvxpy_over_drake": cvx / drake}


def main(argv=None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description=plain_text(__doc__.splitlines()[0]))
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args(argv)
    print(json.dumps(benchmark(args.repeats), indent=2))


if __name__ == "__main__":
    main()
