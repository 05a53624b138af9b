"""Atomic writes: a file or a whole output directory appears complete or not at all.

* :func:`replacing` / :func:`write_text` / :func:`write_bytes` / :func:`save_figure`
  write to a temporary file in the target's directory and ``os.replace`` it over
  the target, so a reader (or a crash) never sees a partial file.
* :class:`StagedDirectory` builds a run's outputs in a fresh sibling directory
  and swaps it in at the end (one ``renameat2(RENAME_EXCHANGE)`` on Linux), so
  an interrupted or failed run leaves the previous directory complete and
  unchanged.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import re
import shutil
import signal
from pathlib import Path

__all__ = ["OutputError", "replacing", "write_text", "write_bytes", "save_figure", "StagedDirectory"]


class OutputError(ValueError):
    """An output path that cannot be used (one line, naming the path)."""


def _temp_name(path: Path) -> Path:
    # Same directory (so os.replace is a rename), hidden, unique per process, same suffix.
    return path.with_name(f".{path.name}.tmp-{os.getpid()}{path.suffix}")


@contextlib.contextmanager
def replacing(path, mode: str = "wb", **kwargs):
    """``with replacing(path) as handle:`` writes ``handle``, then atomically replaces ``path``."""
    path = Path(path)
    tmp = _temp_name(path)
    try:
        with open(tmp, mode, **kwargs) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as error:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(error, OSError) and error.filename in (None, str(tmp)):
            raise OSError(error.errno, error.strerror or str(error), str(path)) from error
        raise


def write_text(path, text: str, encoding: str = "utf-8") -> Path:
    with replacing(path, "w", encoding=encoding) as handle:
        handle.write(text)
    return Path(path)


def write_bytes(path, data: bytes) -> Path:
    with replacing(path, "wb") as handle:
        handle.write(data)
    return Path(path)


def save_figure(fig, path, **kwargs) -> Path:
    """``fig.savefig(path, **kwargs)``, atomically (format from ``path``'s suffix)."""
    path = Path(path)
    kwargs.setdefault("format", path.suffix.lstrip(".") or None)
    with replacing(path, "wb") as handle:
        fig.savefig(handle, **kwargs)
    return path


# ---------------------------------------------------------------- directories
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories in one system call (Linux renameat2); False if unsupported."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    error = ctypes.get_errno()
    if error in (38, 22, 95):   # ENOSYS, EINVAL, EOPNOTSUPP: the file system cannot exchange
        return False
    raise OSError(error, os.strerror(error), str(a))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


#: Suffixes of the files the study writes; a previous run's files with them are replaced by the new set,
#: anything else in the output directory (notes, dot files, directories) is carried over.
_OUTPUT_SUFFIXES = (".json", ".npz", ".png", ".svg", ".html", ".ipynb")


class StagedDirectory:
    """A fresh sibling ``.<name>.staging-<pid>`` of ``target``, swapped in by :meth:`commit`.

    Raises
    ------
    OutputError
        ``target`` is empty, an existing non-directory, a directory that does
        not look like a study output directory (so it is never replaced), or
        its parent cannot be created or written.
    """

    committed = False

    def __init__(self, target):
        text = str(target)
        if not text.strip():
            raise OutputError("--out: the output directory is an empty string")
        # A symlinked output directory is replaced where it points to, the link is kept.
        self.target = Path(os.path.realpath(Path(text).expanduser()))
        if self.target.exists() and not self.target.is_dir():
            raise OutputError(f"--out {text}: exists and is not a directory")
        if self.target.is_dir():
            # A directory of plain files (a log, notes) is fine: they are carried over into the new set.
            # One with sub-directories and no results.json (a source tree, a home directory) is never
            # swapped out.
            folders = sorted(p.name for p in self.target.iterdir() if p.is_dir())
            if folders and not (self.target / "results.json").exists():
                raise OutputError(f"--out {text}: not empty and not a study output directory "
                                  f"(holds the folder {folders[0]!r}, no results.json); choose a new or empty "
                                  "directory")
        parent = self.target.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self._clean_stale(parent)
            self.path = parent / f".{self.target.name}.staging-{os.getpid()}"
            if self.path.exists():
                shutil.rmtree(self.path)
            self.path.mkdir()
        except OSError as error:
            raise OutputError(f"--out {text}: cannot create {error.filename or parent}: "
                              f"{error.strerror or error}") from None

    def _clean_stale(self, parent: Path) -> None:
        """Remove staging directories of earlier runs that were killed."""
        pattern = re.compile(re.escape(f".{self.target.name}.staging-") + r"(\d+)(-old)?")
        for stale in parent.glob(f".{self.target.name}.staging-*"):
            match = pattern.fullmatch(stale.name)
            if match and stale.is_dir() and not _pid_alive(int(match.group(1))):
                shutil.rmtree(stale, ignore_errors=True)

    def commit(self) -> None:
        """Swap the staged directory in (signals held off); the previous one is removed."""
        blocked = {signal.SIGINT, signal.SIGTERM}
        old = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
        try:
            self._keep_foreign_files()
            if not self.target.exists():
                os.rename(self.path, self.target)
            elif not _exchange(self.path, self.target):
                aside = self.path.with_name(self.path.name + "-old")
                os.rename(self.target, aside)
                os.rename(self.path, self.target)
                os.rename(aside, self.path)
            self.committed = True
            shutil.rmtree(self.path, ignore_errors=True)     # the previous directory, now staged aside
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)

    def _keep_foreign_files(self) -> None:
        """Copy what the study never writes (other files, directories, dot files) into the new directory."""
        if not self.target.is_dir():
            return
        for entry in self.target.iterdir():
            if (self.path / entry.name).exists():
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.copytree(entry, self.path / entry.name, symlinks=True)
            elif entry.suffix not in _OUTPUT_SUFFIXES or entry.name.startswith("."):
                shutil.copy2(entry, self.path / entry.name, follow_symlinks=False)

    def discard(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)
