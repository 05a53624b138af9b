"""Timing helpers of ``python -m study.benchmark`` (installed with the ``study`` package).

* :mod:`study.bench.mission`: ``time_mission_3d`` (keys ``mission_3d_600s_*``);
* :mod:`study.bench.monte_carlo`: ``time_monte_carlo_1000``, ``time_batch_paths`` (keys ``monte_carlo_*``,
  ``batch_*``);
* :mod:`study.bench.synthesis`: ``time_sdp`` (keys ``sdp_drake_seconds``, ``sdp_cvxpy_seconds``).

Each module also runs on its own, e.g. ``python -m study.bench.synthesis``.
"""
