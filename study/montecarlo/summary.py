"""JSON-ready statistics of one controller on one Monte Carlo case, with 95 % intervals.

Used by the robustness section (:mod:`study.montecarlo.robustness`) and by
``python -m study.monte_carlo`` (``OUT/summary.json``).  Keys (``ci95`` =
95 % confidence interval ``[low, high]``, ``*_width`` = high - low):

* ``n``, ``n_success``, ``n_completed``;
* ``success_fraction`` and ``success_fraction_ci95`` (+ ``_width``);
* ``failure_probability`` = 1 - success fraction, ``failure_probability_ci95``
  (the complement of the success interval) and, with Clopper-Pearson,
  ``failure_probability_upper95`` (one-sided 95 % upper bound: at 0 failures
  in n it is 1 - 0.05^(1/n) ≈ 3.0 / n);
* ``completed_fraction`` and ``completed_fraction_ci95`` (no safety abort);
* per metric, over the completed draws: ``median``, ``p95`` (and ``p05``
  with ``all_quantiles``) with ``*_ci95`` exact percentile-bootstrap
  intervals (:func:`study.montecarlo.stats.quantile_interval`) and their widths;
* with importance weights (``sampling`` says so): ``failure_probability`` and
  its ``_ci95`` are the weighted estimate (``importance``: estimate, interval,
  standard error, effective sample size); every unweighted entry above is
  kept with the prefix ``proposal_`` (statistics of the tilted draws).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from study.montecarlo.stats import CONFIDENCE, proportion_interval, quantile_summary, weighted_proportion

__all__ = ["proportion_entry", "metric_entry", "case_statistics"]


def _width(interval):
    return None if interval is None else interval[1] - interval[0]


def proportion_entry(name: str, count: int, n: int, *, method: str = "wilson",
                     confidence: float = CONFIDENCE) -> dict:
    """``{name, name_ci95, name_ci95_width}`` of the proportion ``count / n``."""
    interval = proportion_interval(int(count), int(n), confidence=confidence, method=method)
    tag = f"ci{round(100 * confidence)}"
    return {name: (count / n if n else None), f"{name}_{tag}": None if interval is None else list(interval),
            f"{name}_{tag}_width": _width(interval)}


def metric_entry(values, completed, *, all_quantiles: bool = False) -> dict | None:
    """Quantiles of one metric over the completed draws (None if the metric does not apply)."""
    values = np.asarray(values, dtype=float)
    if np.all(np.isnan(values)):
        return None
    quantiles = (("p05", 0.05), ("median", 0.5), ("p95", 0.95)) if all_quantiles else (("median", 0.5), ("p95", 0.95))
    return quantile_summary(values[np.asarray(completed, dtype=bool)], quantiles)


def case_statistics(draws: Mapping[str, np.ndarray], success, metrics: Mapping[str, str], *,
                    method: str = "wilson", all_quantiles: bool = False, weights=None) -> dict:
    """Statistics of one controller on one case (module docstring).

    Parameters
    ----------
    draws : mapping
        Per-draw columns (``failed`` and the metrics).
    success : array of bool
        The success criterion per draw.
    metrics : mapping
        ``{JSON key: column of draws}``.
    method : {"wilson", "exact"}
        Interval of the proportions.
    all_quantiles : bool
        Add the 5 % quantile.
    weights : array, optional
        Importance-sampling likelihood ratios of the draws.
    """
    failed = np.asarray(draws["failed"], dtype=bool)
    success = np.asarray(success, dtype=bool)
    n = int(failed.size)
    completed = ~failed
    entry: dict = {"n": n, "n_success": int(success.sum()), "n_completed": int(completed.sum())}
    entry.update(proportion_entry("success_fraction", int(success.sum()), n, method=method))
    low, high = entry["success_fraction_ci95"]
    entry["failure_probability"] = 1.0 - entry["success_fraction"]
    entry["failure_probability_ci95"] = [1.0 - high, 1.0 - low]
    entry["failure_probability_ci95_width"] = high - low
    if method == "exact":
        one_sided = proportion_interval(int(n - success.sum()), n, confidence=1 - 2 * (1 - CONFIDENCE), method="exact")
        entry["failure_probability_upper95"] = one_sided[1]
    entry.update(proportion_entry("completed_fraction", int(completed.sum()), n, method=method))
    entry["metrics"] = {key: metric_entry(draws[column], completed, all_quantiles=all_quantiles)
                        for key, column in metrics.items()}
    if weights is not None:
        # The draws come from the tilted proposal: the unweighted fractions and quantiles describe it, not the
        # model's uniform box; the failure probability is the weighted estimate.
        importance = weighted_proportion(~success, weights)
        entry = {"sampling": "importance: failure_probability and its interval are the weighted estimate; the "
                             "proposal_* entries are unweighted statistics of the tilted draws",
                 "n": n, "failure_probability": importance["estimate"],
                 "failure_probability_ci95": importance["ci"],
                 "failure_probability_ci95_width": importance["ci"][1] - importance["ci"][0],
                 "importance": importance,
                 **{f"proposal_{key}": value for key, value in entry.items() if key != "n"}}
    return entry
