"""The robustness study: Monte Carlo over uncertain coefficients (sampling, Dask engine, chunk store,
statistics, summaries), ocean current and noise runs, and their figures."""
