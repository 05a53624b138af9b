"""The paper's study: the two conditions, the equal-effort tuning ledger, the scenario runs, the claims
and their verdicts over the sensitivity grid, the assumptions table, diagnoses."""
