"""The report: figures, tables, findings and the self-contained HTML page rendered from
``report/results.json`` (never from numbers of its own)."""
