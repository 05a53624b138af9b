"""Statistics of a Monte Carlo a reader can trust: proportions and quantiles with 95 % intervals.

* :func:`proportion_interval`: a binomial proportion's confidence interval
  from scipy (``scipy.stats.binomtest(...).proportion_ci``): Wilson score
  (default; close to nominal coverage for every n and p) or Clopper-Pearson
  (``"exact"``: never below nominal, wider).  For 0 failures in n draws the
  Clopper-Pearson upper bound is 1 - (α/2)^(1/n) ≈ 3.7 / n at 95 %.
* :func:`quantile_interval`: the percentile-bootstrap interval of a
  quantile, computed exactly rather than by resampling.  For the
  inverted-CDF quantile (the ⌈q n⌉-th order statistic) of a bootstrap
  resample, P(resampled quantile <= x₍ⱼ₎) = P(Binomial(n, j / n) >= ⌈q n⌉),
  since the number of resampled values <= x₍ⱼ₎ is Binomial(n, j / n).  The
  interval's ends are the order statistics where that CDF crosses α/2 and
  1 - α/2: the limit of infinitely many resamples (Hutson & Ernst 2000), with
  no resampling noise and O(n log n) cost, so it is affordable at 10⁵ draws
  and identical on every run.  Tested against a resampling bootstrap and for
  coverage against known distributions.
* :func:`weighted_proportion`: the importance-sampling estimate of a
  probability with its normal-theory interval and effective sample size.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["proportion_interval", "quantile_interval", "quantile_summary", "weighted_proportion",
           "INTERVAL_METHODS", "CONFIDENCE"]

#: Confidence level of every interval of the study.
CONFIDENCE = 0.95
#: Methods of :func:`proportion_interval` (scipy's names).
INTERVAL_METHODS = ("wilson", "exact")


def _check_confidence(confidence: float) -> float:
    if not (isinstance(confidence, (int, float)) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return float(confidence)


def proportion_interval(successes: int, n: int, *, confidence: float = CONFIDENCE,
                        method: str = "wilson") -> tuple[float, float] | None:
    """Confidence interval of a binomial proportion ``successes / n``.

    Parameters
    ----------
    successes : int
        In [0, n].
    n : int
        Trials (0: no interval, None).
    confidence : float
        In (0, 1).
    method : {"wilson", "exact"}
        Wilson score, or Clopper-Pearson.

    Returns
    -------
    (low, high) or None
    """
    from scipy.stats import binomtest

    confidence = _check_confidence(confidence)
    if method not in INTERVAL_METHODS:
        raise ValueError(f"method must be one of {INTERVAL_METHODS}, got {method!r}")
    if not (isinstance(n, (int, np.integer)) and n >= 0):
        raise ValueError(f"n must be an integer >= 0, got {n!r}")
    if not (isinstance(successes, (int, np.integer)) and 0 <= successes <= n):
        raise ValueError(f"successes must be an integer in [0, n = {n}], got {successes!r}")
    if n == 0:
        return None
    interval = binomtest(int(successes), int(n)).proportion_ci(confidence_level=confidence, method=method)
    return float(interval.low), float(interval.high)


def _bootstrap_ranks(n: int, q: float, confidence: float) -> tuple[int, int]:
    """1-based ranks (j_low, j_high) of the exact percentile-bootstrap interval of the q-quantile."""
    from scipy.stats import binom

    m = max(1, math.ceil(q * n - 1e-12))              # the quantile is the m-th order statistic
    j = np.arange(1, n + 1)
    cdf = binom.sf(m - 1, n, j / n)                    # P(resampled quantile <= x_(j)), increasing in j
    alpha = 1.0 - confidence
    low = int(np.searchsorted(cdf, alpha / 2, side="left")) + 1
    high = int(np.searchsorted(cdf, 1 - alpha / 2, side="left")) + 1
    return min(low, n), min(high, n)


def quantile_interval(values, q: float, *, confidence: float = CONFIDENCE) -> tuple[float, float] | None:
    """Exact percentile-bootstrap interval (module docstring) of the ``q``-quantile of ``values``.

    Non-finite values are left out; None if none is left.
    """
    confidence = _check_confidence(confidence)
    if not (0.0 < q < 1.0):
        raise ValueError(f"q must be in (0, 1), got {q!r}")
    values = np.asarray(values, dtype=float)
    values = np.sort(values[np.isfinite(values)])
    if values.size == 0:
        return None
    low, high = _bootstrap_ranks(values.size, q, confidence)
    return float(values[low - 1]), float(values[high - 1])


def quantile_summary(values, quantiles=(("median", 0.5), ("p95", 0.95)), *,
                     confidence: float = CONFIDENCE) -> dict:
    """``{name: estimate, f"{name}_ci95": [low, high], f"{name}_ci95_width": high - low}`` per quantile.

    The estimates are ``numpy.percentile`` (linear interpolation, as the
    study always reported them); the intervals are :func:`quantile_interval`.
    """
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    tag = f"ci{round(100 * confidence)}"
    result: dict = {}
    for name, q in quantiles:
        if values.size == 0:
            result.update({name: None, f"{name}_{tag}": None, f"{name}_{tag}_width": None})
            continue
        interval = quantile_interval(values, q, confidence=confidence)
        result[name] = float(np.median(values)) if q == 0.5 else float(np.percentile(values, 100 * q))
        result[f"{name}_{tag}"] = list(interval)
        result[f"{name}_{tag}_width"] = interval[1] - interval[0]
    return result


def weighted_proportion(events, weights, *, confidence: float = CONFIDENCE) -> dict:
    """Importance-sampling estimate of P(event): mean of ``weight · 1[event]``.

    Returns
    -------
    dict
        ``{"estimate", "ci": [low, high], "standard_error", "effective_sample_size", "n"}``; the
        interval is estimate ± z · standard error (clipped to [0, 1]); the
        effective sample size is (Σ w)² / Σ w².
    """
    from scipy.stats import norm

    confidence = _check_confidence(confidence)
    events = np.asarray(events, dtype=bool)
    weights = np.asarray(weights, dtype=float)
    if events.shape != weights.shape or events.ndim != 1 or events.size == 0:
        raise ValueError(f"events and weights must be equal non-empty 1-D arrays, got {events.shape}, {weights.shape}")
    if not np.all(np.isfinite(weights) & (weights >= 0)):
        raise ValueError("weights must be finite and >= 0")
    terms = weights * events
    n = events.size
    estimate = float(terms.mean())
    error = float(terms.std(ddof=1) / math.sqrt(n)) if n > 1 else float("inf")
    z = float(norm.ppf(0.5 + confidence / 2))
    return {"estimate": estimate, "ci": [max(0.0, estimate - z * error), min(1.0, estimate + z * error)],
            "standard_error": error, "effective_sample_size": float(weights.sum() ** 2 / (weights ** 2).sum()),
            "n": int(n)}
