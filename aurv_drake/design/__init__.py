"""Floor 2, design: linearization about the paper's operating point, the polytopic LMIs and their
synthesis (Drake ``MathematicalProgram``, cross-checked with cvxpy + Clarabel), certificate audits,
robustness margins and the gains the study uses.  Imports only :mod:`aurv_drake.model`."""
