"""Timing helpers of ``python -m study.benchmark`` (installed with the ``study`` package).

* :mod:`study.bench.mission`: ``time_mission_3d`` (key ``mission_3d_600s_seconds``);
* :mod:`study.bench.monte_carlo`: ``time_monte_carlo_1000`` (key ``monte_carlo_1000_seconds``);
* :mod:`study.bench.synthesis`: ``time_sdp`` (keys ``sdp_drake_seconds``, ``sdp_cvxpy_seconds``).

Each module also runs on its own, e.g. ``python -m study.bench.synthesis``.
"""

import contextlib
import os


@contextlib.contextmanager
def jit_environment(value: str | None):
    """``AURV_DRAKE_JIT`` set to ``value`` ("0", "1"; "" unsets it; None leaves it) inside the block,
    restored after it."""
    previous = os.environ.get("AURV_DRAKE_JIT")
    try:
        if value == "":
            os.environ.pop("AURV_DRAKE_JIT", None)
        elif value is not None:
            os.environ["AURV_DRAKE_JIT"] = value
        yield
    finally:
        if previous is None:
            os.environ.pop("AURV_DRAKE_JIT", None)
        else:
            os.environ["AURV_DRAKE_JIT"] = previous
