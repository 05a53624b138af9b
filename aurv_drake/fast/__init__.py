"""Floor 4, the fast path: the closed loop compiled from ``ToSymbolic()`` of its Diagram, generated
machine code, our own integrators for single missions and batches, and Monte Carlo batch jobs (run in
parallel by study/: study.background, study.montecarlo.engine).  Imports only the floors below."""
