"""Timing helpers of ``python -m study.benchmark`` (installed with the ``study`` package).

* :mod:`study.bench.mission`: ``time_mission_3d`` (key ``mission_3d_600s_seconds``);
* :mod:`study.bench.monte_carlo`: ``time_monte_carlo_1000`` (key ``monte_carlo_1000_seconds``);
* :mod:`study.bench.synthesis`: ``time_sdp`` (keys ``sdp_drake_seconds``, ``sdp_cvxpy_seconds``).

Each module also runs on its own, e.g. ``python -m study.bench.synthesis``.
"""
