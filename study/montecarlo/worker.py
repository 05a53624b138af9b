"""Preload of the local cluster's worker processes (``LocalCluster(preload=["study.montecarlo.worker"])``).

Ctrl-C reaches the whole process group: the client process stops the run and
closes the cluster (:func:`study.montecarlo.engine.executor`), so a worker ignores
SIGINT instead of dying with a KeyboardInterrupt traceback on the terminal.
(A worker whose parent dies exits on its own: ``distributed`` watches the
parent's pipe.)
"""

from __future__ import annotations

import signal
import threading

__all__ = ["dask_setup"]


def dask_setup(worker) -> None:
    """Called by ``distributed`` in every worker process as it starts."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
