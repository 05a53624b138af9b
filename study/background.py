"""A study section run in its own process beside the sections that follow it.

``python -m study.reproduce`` runs the robustness section (the Monte Carlo on
its Dask workers, the sweep, the disturbance runs and their figures) as soon as
the synthesis it needs has run, in a forked child process, while the parent
runs the paper's sections.  Each side leaves idle cores to the other (the
report's figures and the disturbance runs use one core, the pools two), so
the study takes less wall time; the numbers are the same, since every
section's numbers depend only on its inputs.

The child inherits the parent's results so far (fork), ignores SIGINT (a
Ctrl-C reaches the whole process group; the parent stops the child), stops
on SIGTERM as the parent does (``Interrupted``: its pools and cluster shut
down), and is killed if the parent dies (Linux ``PR_SET_PDEATHSIG``; its pool
workers follow it the same way, its Dask workers when their nanny's pipe
closes: all gone within 0.5 s of a SIGKILL to the parent, measured).  Its
result, or its exception, comes back through a pipe.
"""

from __future__ import annotations

import os
import pickle
import signal
import time
import traceback
from typing import Callable

__all__ = ["BackgroundSection", "BackgroundSectionError", "map_forked"]


class BackgroundSectionError(RuntimeError):
    """A background section failed with an exception that could not be sent back as it was."""


def _child(send, function: Callable, config, results, parent_pid: int) -> None:
    from aurv_drake.fast.batch_pool import follow_parent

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


def _map_part(function: Callable, items: list, send, parent_pid: int) -> None:
    from aurv_drake.fast.batch_pool import init_worker

    init_worker(parent_pid)
    try:
        message = ("result", [function(item) for item in items])
    except BaseException:  # noqa: BLE001 (sent to the parent, which raises it)
        message = ("error", traceback.format_exc())
    send.send_bytes(pickle.dumps(message))
    send.close()


def map_forked(function: Callable, items, processes: int = 2) -> list:
    """``[function(item) for item in items]`` on ``processes`` forked processes (items ``i::processes``
    each), e.g. figures drawn on both cores.  ``function`` and the items are inherited (fork), not
    pickled; the results come back pickled, in the items' order.

    Raises
    ------
    BackgroundSectionError
        A call failed (with its traceback) or a process died.
    """
    from multiprocessing import get_context

    items = list(items)
    if processes <= 1 or len(items) <= 1:
        return [function(item) for item in items]
    context = get_context("fork")
    parts = [list(range(len(items)))[i::processes] for i in range(processes)]
    pipes, children = [], []
    results: list = [None] * len(items)
    try:
        for part in parts:
            receive, send = context.Pipe(duplex=False)
            child = context.Process(target=_map_part, args=(function, [items[i] for i in part], send, os.getpid()))
            child.start()
            send.close()
            pipes.append(receive)
            children.append(child)
        for part, receive in zip(parts, pipes):
            try:
                kind, value = pickle.loads(receive.recv_bytes())
            except EOFError:
                raise BackgroundSectionError("a forked process died without its results") from None
            if kind == "error":
                raise BackgroundSectionError(f"a forked call failed:\n{value}")
            for index, result in zip(part, value):
                results[index] = result
    finally:
        for child in children:
            child.join(5.0)
            if child.is_alive():
                child.kill()
                child.join()
    return results
