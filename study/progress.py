"""What the study's commands print on a terminal: progress of long steps, and their ``--help`` texts.

Progress: count, rate and ETA, one line per quarter of the work.

On a terminal a line is printed when each quarter of the work is done (so the
self-overwriting "running ... N s" ticker of ``study.reproduce`` is not
garbled by a second redrawn line); when the stream is not a terminal (a CI
log, a pipe, a file) nothing is printed.
"""

from __future__ import annotations

import re
import sys
import threading
import time
from typing import TextIO

__all__ = ["Progress", "Ticker", "plain_text"]


def plain_text(text: str) -> str:
    """A docstring's text for ``--help``: reStructuredText roles and literals as plain words.

    ``:mod:`study.x``` and ``:func:`~a.b``` become ``study.x`` and ``b``; double back-quotes are
    dropped, and a ``::`` that opens a literal block becomes ``:``.

    >>> plain_text("Runs :func:`~study.engine.run_jobs` (``--out DIR``)::")
    'Runs run_jobs (--out DIR):'
    """
    text = re.sub(r":[a-z]+:`~[\w.]*?(\w+)`", r"\1", text)
    text = re.sub(r":[a-z]+:`([^`]+)`", r"\1", text)
    text = text.replace("``", "")
    return re.sub(r"::(\s*)$", r":\1", text, flags=re.MULTILINE)


class Progress:
    """Report ``done`` of ``total`` units of ``label`` (e.g. "Monte Carlo draws").

    Parameters
    ----------
    label : str
    total : int
    stream : text stream (default ``sys.stdout``)
    indent : str
        Prefix, aligned with the study's step lines.
    start : float, optional
        ``time.perf_counter()`` at which the work began (default: now).
    """

    def __init__(self, label: str, total: int, *, stream: TextIO | None = None, indent: str = "           ",
                 start: float | None = None):
        self.label, self.total = label, max(int(total), 1)
        self.stream = stream or sys.stdout
        self.indent = indent
        self.start = time.perf_counter() if start is None else float(start)
        self._quarter = 0

    def _tty(self) -> bool:
        return bool(getattr(self.stream, "isatty", lambda: False)())

    def text(self, done: int, now: float | None = None) -> str:
        """``"label 600/2000 (30 %), 41 /s, ETA 34 s"``."""
        elapsed = (time.perf_counter() if now is None else now) - self.start
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else float("nan")
        eta_text = f"{eta:.0f} s" if eta == eta else "?"
        return (f"{self.label} {done}/{self.total} ({100 * done / self.total:.0f} %), "
                f"{rate:.3g} /s, ETA {eta_text}")

    def update(self, done: int) -> None:
        """Report ``done`` units finished (prints, on a terminal, when a new quarter is complete)."""
        quarter = min(4, 4 * done // self.total)
        if quarter > self._quarter:
            self._quarter = quarter
            if self._tty():
                self.stream.write(f"\r\x1b[K{self.indent}{self.text(done)}\n")
                self.stream.flush()


class Ticker:
    """On a terminal, a self-overwriting "<section> running ... N s" line while a section runs.

    Off when stdout is not a terminal (logs, CI, pipes), where the one line per step stays.
    """

    def __init__(self, name: str, start: float):
        self.name, self.start = name, start
        self.stop = threading.Event()
        self.thread = None

    def __enter__(self):
        if sys.stdout.isatty():
            self.thread = threading.Thread(target=self._tick, daemon=True)
            self.thread.start()
        return self

    def _tick(self):
        t0 = time.perf_counter()
        while True:
            now = time.perf_counter()
            sys.stdout.write(f"\r[{now - self.start:7.2f} s] {self.name:14s} running ... {now - t0:.0f} s\x1b[K")
            sys.stdout.flush()
            if self.stop.wait(1.0):
                return

    def __exit__(self, *exc):
        if self.thread is not None:
            self.stop.set()
            self.thread.join()
            sys.stdout.write("\r\x1b[K")
            sys.stdout.flush()
        return False
