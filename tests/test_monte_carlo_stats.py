"""Intervals of the Monte Carlo statistics: known values, coverage on known binomials, importance sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aurv_drake.model.parameters import HYDRODYNAMIC_COEFFICIENTS
from study.montecarlo.stats import proportion_interval, quantile_interval, quantile_summary, weighted_proportion
from study.montecarlo.sampling import drivers_tilt, tilted_from_unit, worst_vertex, worst_vertex_tilt
from study.montecarlo.summary import case_statistics


def _wilson(k, n, z=1.959963984540054):
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


def test_proportion_intervals_have_their_closed_forms():
    for k, n in ((0, 1000), (5, 100), (97, 100), (1, 1)):
        assert proportion_interval(k, n) == pytest.approx(_wilson(k, n), abs=1e-12)
    low, high = proportion_interval(0, 1000, method="exact")
    assert low == 0.0 and high == pytest.approx(1 - 0.025 ** (1 / 1000), rel=1e-9)   # ≈ 3.7 / n
    assert proportion_interval(0, 0) is None
    with pytest.raises(ValueError, match=r"successes must be an integer in \[0, n = 10\]"):
        proportion_interval(11, 10)
    with pytest.raises(ValueError, match="method must be one of"):
        proportion_interval(1, 10, method="wald")
    with pytest.raises(ValueError, match=r"confidence must be in \(0, 1\)"):
        proportion_interval(1, 10, confidence=1.5)


@pytest.mark.parametrize("p, n", [(0.03, 200), (0.5, 40), (0.001, 2000)])
def test_interval_coverage_on_known_binomials(p, n):
    """4,000 seeded binomial samples: Wilson covers p about 95 % of the time, Clopper-Pearson at least 95 %."""
    counts = np.random.default_rng(11).binomial(n, p, size=4000)
    cover = {}
    for method in ("wilson", "exact"):
        intervals = {k: proportion_interval(int(k), n, method=method) for k in np.unique(counts)}
        cover[method] = np.mean([intervals[k][0] <= p <= intervals[k][1] for k in counts])
    assert 0.92 <= cover["wilson"] <= 0.98
    assert cover["exact"] >= 0.945
    assert cover["exact"] >= cover["wilson"] - 1e-12


def test_exact_bootstrap_equals_a_resampling_bootstrap():
    """The interval ends are the order statistics a 40,000-resample percentile bootstrap finds
    (to within one rank, where the bootstrap CDF sits at α/2 within resampling noise)."""
    rng = np.random.default_rng(5)
    values = np.sort(rng.lognormal(size=60))
    for q in (0.5, 0.95):
        low, high = quantile_interval(values, q)
        m = math.ceil(q * values.size)
        resampled = np.sort(rng.choice(values, size=(40000, values.size)), axis=1)[:, m - 1]
        reference = np.quantile(resampled, [0.025, 0.975], method="inverted_cdf")
        for end, ref in zip((low, high), reference):
            assert abs(np.searchsorted(values, end) - np.searchsorted(values, ref)) <= 1, (q, end, ref)


@pytest.mark.parametrize("q", [0.5, 0.95])
def test_quantile_interval_coverage_on_a_known_distribution(q):
    rng = np.random.default_rng(8)
    covered = [lo <= q <= hi for lo, hi in (quantile_interval(rng.uniform(size=300), q) for _ in range(600))]
    assert 0.92 <= np.mean(covered) <= 0.99
    summary = quantile_summary(np.r_[np.arange(100.0), np.nan])
    assert summary["median"] == 49.5 and summary["median_ci95"][0] < 49.5 < summary["median_ci95"][1]
    assert summary["p95_ci95_width"] == summary["p95_ci95"][1] - summary["p95_ci95"][0]
    assert quantile_summary([np.nan])["median"] is None


def test_case_statistics_keys_and_failure_complement():
    draws = {"failed": np.array([False] * 95 + [True] * 5), "m": np.r_[np.linspace(1, 2, 95), [np.nan] * 5]}
    success = ~draws["failed"] & (draws["m"] < 1.9)
    entry = case_statistics(draws, success, {"metric": "m"}, method="exact")
    assert entry["n"] == 100 and entry["n_completed"] == 95 and entry["n_success"] == int(success.sum())
    low, high = entry["success_fraction_ci95"]
    assert entry["failure_probability_ci95"] == pytest.approx([1 - high, 1 - low])
    assert entry["failure_probability_upper95"] < entry["failure_probability_ci95"][1]
    assert set(entry["metrics"]["metric"]) == {"median", "median_ci95", "median_ci95_width", "p95", "p95_ci95",
                                              "p95_ci95_width"}


def test_tilted_draws_are_unbiased_and_sharper_for_a_corner_event():
    """P(u_Yvdot > 0.9 and u_Nrdot > 0.9) = 0.0025 on the uniform box: the tilted estimate covers it with a
    narrower interval than plain sampling of the same size; the mean weight is 1."""
    names = list(HYDRODYNAMIC_COEFFICIENTS)
    tilt = np.zeros(len(names))
    tilt[names.index("Yvdot")] = tilt[names.index("Nrdot")] = 3.0
    rng = np.random.default_rng(2)
    unit = rng.uniform(-1, 1, size=(20000, len(names)))
    drawn, weight = tilted_from_unit(unit, tilt)
    # E_q[w] = 1 with Var = ((sinh λ / λ)^2)^2 - 1 for two tilted coordinates (heavy-tailed: the bound is 4 σ).
    sigma = math.sqrt(((math.sinh(3.0) / 3.0) ** 4 - 1) / unit.shape[0])
    assert np.abs(drawn).max() <= 1.0 and abs(weight.mean() - 1.0) < 4 * sigma
    event = lambda u: (u[:, names.index("Yvdot")] > 0.9) & (u[:, names.index("Nrdot")] > 0.9)  # noqa: E731
    tilted = weighted_proportion(event(drawn), weight)
    plain = proportion_interval(int(event(unit).sum()), unit.shape[0])
    assert tilted["ci"][0] <= 0.0025 <= tilted["ci"][1]
    assert tilted["ci"][1] - tilted["ci"][0] < 0.5 * (plain[1] - plain[0])
    # Elementwise: a draw's tilted value and weight do not depend on its batch.
    part, part_weight = tilted_from_unit(unit[7:19], tilt)
    assert part.tobytes() == drawn[7:19].tobytes() and part_weight.tobytes() == weight[7:19].tobytes()
    # Coverage of the tilted interval over repeated runs.
    hits = []
    for seed in range(200):
        u = np.random.default_rng(100 + seed).uniform(-1, 1, size=(2000, len(names)))
        d, w = tilted_from_unit(u, tilt)
        ci = weighted_proportion(event(d), w)["ci"]
        hits.append(ci[0] <= 0.0025 <= ci[1])
    assert 0.90 <= np.mean(hits) <= 0.99
    with pytest.raises(ValueError, match="tilt must be 20 finite numbers"):
        tilted_from_unit(unit[:2], [1.0])


def test_drivers_tilt_points_at_the_pilot_failures():
    names = list(HYDRODYNAMIC_COEFFICIENTS)
    unit = np.random.default_rng(4).uniform(-1, 1, size=(3000, len(names)))
    failed = (unit[:, names.index("Nv")] > 0.6) & (unit[:, names.index("Yv")] < 0.0)
    tilt = dict(zip(names, drivers_tilt(unit, failed, 1.5)))
    assert tilt["Nv"] == 1.5 and tilt["Yv"] == -1.5
    assert sum(1 for value in tilt.values() if value) == 2
    with pytest.raises(ValueError, match="at least 3 are needed"):
        drivers_tilt(unit, np.zeros(3000, bool), 1.0)
    with pytest.raises(ValueError, match=r"importance strength must be in \(0, 50\]"):
        drivers_tilt(unit, failed, -1.0)


def test_worst_vertex_tilt_points_at_a_polytope_vertex():
    signs = worst_vertex(20.0)
    assert set(signs) == {"Zwdot", "Mqdot", "Yvdot", "Nrdot"} and set(signs.values()) <= {-1.0, 1.0}
    tilt = worst_vertex_tilt(2.0, 20.0)
    assert sum(1 for t in tilt if t) == 4 and {abs(t) for t in tilt if t} == {2.0}
    with pytest.raises(ValueError, match=r"importance strength must be in \(0, 50\]"):
        worst_vertex_tilt(0.0)


@pytest.mark.slow
def test_importance_sampling_agrees_with_plain_sampling_on_the_model():
    """The abort probability of the robust gain on a 120 s circle at ±20 % (about 3 %): importance-sampled
    estimates (tilt 1 toward the polytope's worst vertex; toward a pilot's failures) and plain sampling agree
    within their combined 3 σ and the weights average to 1; the pilot's direction has a standard error below
    0.7 times plain sampling's (measured 0.0020 against 0.0044)."""
    from aurv_drake.fast.monte_carlo import MetricSpec
    from aurv_drake.loops.scenarios import CircleScenario
    from study.montecarlo.engine import DrawnJob, run_jobs
    from study.montecarlo.robustness import default_gains

    scenario = CircleScenario(duration_s=120.0, transient_s=60.0)
    spec = MetricSpec(120.0, 60.0, ((60.0, 120.0),))
    gains = default_gains()["proposed"]
    plain = DrawnJob("plain", scenario, "gains", spec, 20.0, 1500, 3, gains=gains)
    tilted = DrawnJob("tilted", scenario, "gains", spec, 20.0, 1500, 3, gains=gains,
                      tilt=worst_vertex_tilt(1.0, 20.0, gains))
    results = run_jobs([plain, tilted], chunk_size=750, pack=1500)
    check_against_plain(results, "tilted")
    # The direction of the failures of a plain pilot (the draws of another seed): also unbiased, and sharper.
    pilot = run_jobs([DrawnJob("pilot", scenario, "gains", spec, 20.0, 1500, 4, gains=gains)], chunk_size=1500)["pilot"]
    unit = np.stack([pilot[f"u_{name}"] for name in HYDRODYNAMIC_COEFFICIENTS], axis=1)
    drivers = DrawnJob("drivers", scenario, "gains", spec, 20.0, 1500, 3, gains=gains,
                       tilt=drivers_tilt(unit, pilot["failed"].astype(bool), 1.0))
    results.update(run_jobs([drivers], chunk_size=1500))
    sharper = check_against_plain(results, "drivers")
    assert sharper["standard_error"] < 0.7 * math.sqrt(sharper["plain"] * (1 - sharper["plain"]) / 1500)


def check_against_plain(results, name):
    aborted = results["plain"]["failed"].astype(bool)
    k, n = int(aborted.sum()), aborted.size
    assert k >= 10                                            # a probability plain sampling can see
    weighted = weighted_proportion(results[name]["failed"].astype(bool), results[name]["weight"])
    plain_error = math.sqrt(k / n * (1 - k / n) / n)
    assert abs(weighted["estimate"] - k / n) <= 3 * math.hypot(plain_error, weighted["standard_error"])
    assert weighted["effective_sample_size"] > 0.1 * n
    assert results[name]["weight"].mean() == pytest.approx(1.0, abs=0.2)
    return dict(weighted, plain=k / n)
