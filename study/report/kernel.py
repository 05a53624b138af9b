"""The Jupyter kernel that executes the report notebook (:func:`study.report.render.render_report`).

A :class:`ReportKernel` is a ``python3`` kernel on IPC sockets in a private
temporary directory (no TCP port, nothing left behind), started in the
repository root, its own log in a file there (quoted if the kernel dies,
never printed on the terminal).  It serves one notebook and is closed after
it.

``ReportKernel(warm=True)`` also has the kernel import the report's modules
right away (in a thread: once the kernel answers, one silent request, no
output and no execution count), so that a render started later finds a
kernel that is up and warm (:meth:`ReportKernel.ready` waits for the
warm-up).  ``python -m study.reproduce`` starts one while its last section
still runs, which takes the kernel's start (about 0.5 s) and the notebook's
imports (about 1 s) off the end of the run.  The notebook then runs as in a fresh kernel: its first
cells import the same modules again (already loaded), and execution counts
start at 1.

:meth:`ReportKernel.execute` runs the notebook with nbclient, leaving SIGINT
and SIGTERM to the caller's handlers and nothing for the process's exit.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import tempfile
import threading
from pathlib import Path

from study.report.base import REPO

__all__ = ["ReportKernel"]

#: What the notebook's first cells import (``study/report/notebook.py``), with the same ``sys.path``.
_WARM_UP = f"""\
import sys
if {str(REPO)!r} not in sys.path:
    sys.path.insert(0, {str(REPO)!r})
from IPython.display import HTML, display
from study.report import render
"""


class ReportKernel:
    """A started ``python3`` kernel for one report notebook (module docstring).

    Parameters
    ----------
    warm : bool
        Import the report's modules in the kernel now (silently, from a thread; :meth:`ready`).

    Use it as a context manager, or call :meth:`close` (idempotent).
    """

    def __init__(self, warm: bool = False):
        from jupyter_client.manager import KernelManager

        self._directory = tempfile.TemporaryDirectory(prefix="aurv-report-")
        self.log_path = Path(self._directory.name) / "kernel.log"
        self._log = open(self.log_path, "w")
        self._clients: list = []                 # kernel clients and nbclient NotebookClients
        self._closed = False
        self._warming = None
        self.manager = KernelManager(kernel_name="python3", transport="ipc",
                                     ip=str(Path(self._directory.name) / "kernel"))
        try:
            self.manager.start_kernel(cwd=str(REPO), stdout=self._log, stderr=self._log)
            if warm:
                self._warming = threading.Thread(target=self._warm_up, name="aurv-report-kernel", daemon=True)
                self._warming.start()
        except BaseException:
            self.close()
            raise

    def _warm_up(self) -> None:
        """In a thread: the kernel ready, then the report's imports run in it, then this client gone, one
        step after the other (a second client connecting while the first one's request was still on its
        way could wait for the kernel's reply forever)."""
        with contextlib.suppress(Exception):     # a kernel that does not warm up still runs the notebook
            client = self.manager.client()
            self._clients.append(client)
            client.start_channels()
            client.wait_for_ready(timeout=60)
            client.execute_interactive(_WARM_UP, silent=True, store_history=False, timeout=120,
                                       output_hook=lambda message: None)
            client.stop_channels()

    def ready(self) -> "ReportKernel":
        """This kernel once its warm-up (if any) has ended."""
        if self._warming is not None:
            self._warming.join()
        return self

    def log_tail(self, lines: int = 3) -> str:
        """The last ``lines`` lines of the kernel's log, joined by "; "."""
        with contextlib.suppress(OSError, ValueError):      # ValueError: the log is closed
            self._log.flush()
            return "; ".join(self.log_path.read_text(errors="replace").strip().splitlines()[-lines:])
        return ""

    def execute(self, notebook, **options) -> None:
        """Execute ``notebook`` (in place) in this kernel: ``nbclient.NotebookClient(notebook,
        km=self.manager, **options).execute()``, except that SIGINT and SIGTERM stay with the caller.

        nbclient's ``execute`` enters ``NotebookClient.async_setup_kernel``, which registers an exit hook
        that shuts the kernel down and event-loop handlers for SIGINT and SIGTERM that do the same and
        swallow the signal (and leaves SIGTERM at its default action afterwards); a signal before its
        clean-up left the hook behind, which at exit waited up to a minute for the interrupted client.
        The study's handlers (``study.reproduce``, ``study.report.render.main``) must see the signals, and the
        kernel is this object's to stop (:meth:`close`): the client used here overrides
        ``async_setup_kernel`` to only start its channels (nbclient's ``on_notebook_complete`` and
        ``on_notebook_error`` hooks, which the report does not use, are not called).  It runs on an event
        loop of its own: if the caller's handler raises (an interruption), the execution is cancelled
        and the loop run until nbclient's tasks have ended, then closed.
        """
        client = _notebook_client_class()(notebook, km=self.manager, **options)
        self._clients.append(client)
        loop = asyncio.new_event_loop()
        try:
            loop.run_until_complete(client.async_execute())
        finally:
            try:
                left = asyncio.all_tasks(loop)
                for task in left:
                    task.cancel()
                with contextlib.suppress(BaseException):        # the interruption is the error raised
                    loop.run_until_complete(asyncio.gather(*left, return_exceptions=True))
                    loop.run_until_complete(loop.shutdown_asyncgens())
            finally:
                loop.close()

    def close(self) -> None:
        """Stop the clients' channels (the notebook client's too: nbclient leaves the channels of a
        kernel it did not start open) and the kernel now; kill it if that fails; remove the sockets and
        the log."""
        if self._closed:
            return
        self._closed = True
        if self._warming is not None:
            self._warming.join(timeout=5)
        for client in self._clients:
            client = getattr(client, "kc", client)      # a NotebookClient's kernel client
            with contextlib.suppress(Exception):
                if client is not None:
                    client.stop_channels()
        manager = self.manager
        try:
            if manager.has_kernel:
                manager.shutdown_kernel(now=True)
        except Exception:
            process = getattr(getattr(manager, "provisioner", None), "process", None)
            if process is not None:
                with contextlib.suppress(Exception):
                    process.kill()
                    process.wait(timeout=5)
        with contextlib.suppress(Exception):
            manager.cleanup_resources()
        with contextlib.suppress(Exception):
            manager.context.destroy(linger=0)
        with contextlib.suppress(Exception):
            self._log.close()
        with contextlib.suppress(Exception):
            self._directory.cleanup()

    def __enter__(self) -> "ReportKernel":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@functools.cache
def _notebook_client_class():
    """``nbclient.NotebookClient`` whose ``async_setup_kernel`` only starts the client's channels
    (:meth:`ReportKernel.execute`); nbclient is imported when a notebook is executed."""
    from nbclient import NotebookClient

    class ReportNotebookClient(NotebookClient):
        @contextlib.asynccontextmanager
        async def async_setup_kernel(self, **kwargs):
            if self.kc is None:
                await self.async_start_new_kernel_client()
            yield

    return ReportNotebookClient
