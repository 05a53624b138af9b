"""The study's processes on this machine: forked children with a pipe back (the one in-machine mechanism;
the Monte Carlo engine runs on Dask, :mod:`study.montecarlo.engine`).

* :class:`BackgroundSection`: ``python -m study.reproduce`` runs the robustness section (the Monte Carlo
  on its Dask workers, the sweep, the disturbance runs and their figures) as soon as the synthesis it
  needs has run, in a forked child process, while the parent runs the paper's sections.  Each side
  leaves idle cores to the other, so the study takes less wall time; the numbers are the same, since
  every section's numbers depend only on its inputs.
* :func:`map_forked`: a map over forked workers (the two conditions' scenario runs, the sensitivity
  grid, the tuning searches, the report's figure panels, in-machine Monte Carlo batches).

A child inherits the parent's state (fork), ignores SIGINT (a Ctrl-C reaches the whole process group;
the parent stops its children) and is killed if the parent dies (Linux ``PR_SET_PDEATHSIG``,
:func:`follow_parent`).  A background section stops on SIGTERM as the parent does (``Interrupted``: its
pools and cluster shut down; its Dask workers follow when their nanny's pipe closes: all gone within
0.5 s of a SIGKILL to the parent, measured); a map's workers take SIGTERM's default action
(:func:`init_worker`).  Results, or exceptions, come back through a pipe.
"""

from __future__ import annotations

import os
import pickle
import signal
import time
import traceback
from typing import Callable

__all__ = ["BackgroundSection", "BackgroundSectionError", "map_forked", "init_worker", "follow_parent"]


class BackgroundSectionError(RuntimeError):
    """A background section failed with an exception that could not be sent back as it was."""


def _child(send, function: Callable, config, results, parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    follow_parent(parent_pid, signal.SIGKILL)     # its pools and Dask workers follow it (PDEATHSIG, pipes)
    start = time.perf_counter()
    try:
        message = ("result", function(config, results), time.perf_counter() - start)
    except BaseException as error:  # noqa: BLE001 (sent to the parent, which raises it)
        message = ("error", error, traceback.format_exc())
    try:
        send.send_bytes(pickle.dumps(message))
    except Exception:  # noqa: BLE001 (the exception itself does not pickle)
        send.send_bytes(pickle.dumps(("error", None, message[2] if message[0] == "error" else traceback.format_exc())))
    send.close()


class BackgroundSection:
    """Run ``function(config, results)`` (a section) in a forked child; :meth:`result` waits for it.

    Parameters
    ----------
    name : the section's name (for messages).
    function, config, results : what :func:`study.reproduce.run` would call in this process.
    """

    def __init__(self, name: str, function: Callable, config, results):
        from multiprocessing import get_context

        context = get_context("fork")
        self.name = name
        self._receive, send = context.Pipe(duplex=False)
        self.process = context.Process(target=_child, args=(send, function, config, results, os.getpid()),
                                       name=f"aurv-drake {name}")
        self.process.start()
        send.close()

    def result(self):
        """``(section result, seconds)`` once the child is done; re-raises the child's exception here.

        Raises
        ------
        BackgroundSectionError
            The child died without a result, or its exception could not be sent back.
        """
        try:
            kind, value, extra = pickle.loads(self._receive.recv_bytes())
        except EOFError:
            self.process.join()
            raise BackgroundSectionError(f"section {self.name!r} ended without a result "
                                         f"(its process exited with code {self.process.exitcode})") from None
        finally:
            self._receive.close()
        self.process.join()
        if kind == "result":
            return value, extra
        if value is not None:
            raise value
        raise BackgroundSectionError(f"section {self.name!r} failed:\n{extra}")

    def stop(self, timeout: float = 30.0) -> None:
        """Stop the child if it still runs: SIGTERM (its pools and cluster shut down), then SIGKILL."""
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout)
            if self.process.is_alive():
                self.process.kill()
                self.process.join(5.0)


def init_worker(parent_pid: int) -> None:
    """In every forked worker (:func:`map_forked`): the parent alone handles SIGINT/SIGTERM.

    A worker ignores SIGINT (Ctrl-C reaches the whole process group; the parent stops its
    workers), takes the default action on SIGTERM (the parent's handler is not inherited), and
    is killed when its parent dies (:func:`follow_parent`), so no worker outlives the command
    even if the parent is killed with SIGKILL.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    follow_parent(parent_pid, signal.SIGKILL)


def follow_parent(parent_pid: int, death_signal: int) -> None:
    """In a forked child of ``parent_pid``: get ``death_signal`` when the parent dies (Linux
    ``PR_SET_PDEATHSIG``), and exit now if it already has."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, death_signal, 0, 0, 0)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:      # the parent died before prctl took effect
        os._exit(1)


def _map_part(function: Callable, items: list, part: list[int], send, parent_pid: int) -> None:
    """A worker of :func:`map_forked`: one message per item, ``("item", index, result)``, then
    ``("done", None, None)``; or ``("error", index, traceback)`` and stop."""
    init_worker(parent_pid)
    try:
        for index in part:
            try:
                message = ("item", index, function(items[index]))
            except BaseException:  # noqa: BLE001 (sent to the parent, which raises it)
                send.send_bytes(pickle.dumps(("error", index, traceback.format_exc())))
                return
            send.send_bytes(pickle.dumps(message))
        send.send_bytes(pickle.dumps(("done", None, None)))
    finally:
        send.close()


def map_forked(function: Callable, items, processes: int = 2, *,
               on_result: Callable[[int, object], None] | None = None) -> list:
    """``[function(item) for item in items]`` on ``processes`` forked processes (items ``i::processes``
    each, so pass them dearest first), e.g. figures drawn on both cores, the two conditions' scenario
    runs, the sensitivity grid's jobs.  ``function`` and the items are inherited (fork), not pickled;
    each result comes back pickled as soon as it is done, and ``on_result(index, result)`` is called
    here in that order.  The results are returned in the items' order.

    Every worker ignores SIGINT and dies with this process (:func:`init_worker`).  On any exception
    here (a failed call, a signal's exception, one raised by ``on_result``) the workers are killed at
    once, without waiting for the calls they run.

    Raises
    ------
    BackgroundSectionError
        A call failed (with its traceback) or a process died.
    """
    from multiprocessing import get_context
    from multiprocessing.connection import wait

    items = list(items)
    if processes <= 1 or len(items) <= 1:
        results = []
        for index, item in enumerate(items):
            results.append(function(item))
            if on_result is not None:
                on_result(index, results[-1])
        return results
    context = get_context("fork")
    parts = [list(range(len(items)))[i::processes] for i in range(min(processes, len(items)))]
    children, pipes = [], []
    results: list = [None] * len(items)
    finished = False
    try:
        for part in parts:
            receive, send = context.Pipe(duplex=False)
            child = context.Process(target=_map_part, args=(function, items, part, send, os.getpid()))
            child.start()
            send.close()
            pipes.append(receive)
            children.append(child)
        running = list(pipes)
        while running:
            for receive in wait(running):
                try:
                    kind, index, value = pickle.loads(receive.recv_bytes())
                except EOFError:
                    raise BackgroundSectionError("a forked process died without its results") from None
                if kind == "error":
                    raise BackgroundSectionError(f"a forked call failed:\n{value}")
                if kind == "done":
                    running.remove(receive)
                    continue
                results[index] = value
                if on_result is not None:
                    on_result(index, value)
        finished = True
    finally:
        for child in children:
            if not finished and child.is_alive():
                child.kill()
            child.join(5.0)
            if child.is_alive():
                child.kill()
                child.join()
        for receive in pipes:
            receive.close()
    return results
