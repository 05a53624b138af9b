"""Atomic writes: a file or a whole output directory appears complete or not at all.

* :func:`replacing` / :func:`write_text` / :func:`write_bytes` / :func:`save_figure`
  write to a temporary file in the target's directory and ``os.replace`` it over
  the target, so a reader (or a crash) never sees a partial file.
* :class:`StagedDirectory` builds a run's outputs in a fresh sibling directory
  and swaps it in at the end (one ``renameat2(RENAME_EXCHANGE)`` on Linux), so
  an interrupted or failed run leaves the previous directory complete and
  unchanged.

Ownership (:data:`MARKER`): every output directory the study writes holds a
small JSON file ``.aurv-drake-output`` naming the tool that wrote it, the
run's identity and the files it wrote.  A non-empty directory without it is
never written into nor replaced (:class:`OutputError`); when one of ours is
replaced, only the files its marker lists are dropped, everything else in it
(a user's notes, ``*.json`` or ``*.png`` included) is carried over.
:func:`claim_directory` applies the same rule to a directory that is written
in place (the Monte Carlo store).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import os
import re
import shutil
import signal
from pathlib import Path
from typing import Callable, Mapping

__all__ = ["OutputError", "replacing", "write_text", "write_bytes", "save_figure", "StagedDirectory", "MARKER",
           "read_marker", "claim_directory", "ClaimedDirectory"]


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


#: The file that makes an output directory ours (JSON: ``tool``, ``format``, ``identity``, ``files``).
MARKER = ".aurv-drake-output"
MARKER_FORMAT = 1


def read_marker(directory, text: str | None = None) -> dict | None:
    """The marker of ``directory`` (a dict), or None if it has none.

    Raises
    ------
    OutputError
        The marker exists but does not read as one (one line, naming ``--out text``).
    """
    path = Path(directory) / MARKER
    text = str(directory) if text is None else text
    if not path.exists() and not path.is_symlink():
        return None
    try:
        marker = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise OutputError(f"--out {text}: its marker {MARKER} does not read ({_reason(error)}); "
                          f"choose a new or empty directory") from None
    if not (isinstance(marker, dict) and isinstance(marker.get("tool"), str)
            and isinstance(marker.get("files", []), list)):
        raise OutputError(f"--out {text}: its marker {MARKER} is not one this study writes; "
                          "choose a new or empty directory")
    return marker


def _reason(error: BaseException) -> str:
    if isinstance(error, OSError):
        return error.strerror or str(error)
    return f"{type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}".rstrip(": ")


def _marker_text(tool: str, identity: Mapping | None, files) -> str:
    return json.dumps({"tool": tool, "format": MARKER_FORMAT, "identity": identity, "files": sorted(files)},
                      indent=1) + "\n"


def _ownership(target: Path, text: str, tool: str, legacy: Callable | None) -> tuple[dict | None, set[str]]:
    """``(marker, names a previous run of ``tool`` wrote)`` of a non-empty ``target``; OutputError if not ours."""
    marker = read_marker(target, text)
    if marker is None:
        owned = legacy(target) if legacy is not None else None
        if owned is None:
            raise OutputError(f"--out {text}: not empty and not an output of this study (no {MARKER} marker); "
                              "choose a new or empty directory")
        return None, set(owned)
    if marker["tool"] != tool:
        raise OutputError(f"--out {text}: holds the output of {marker['tool']}, not of {tool}; "
                          "choose another directory")
    return marker, {str(name) for name in marker.get("files", [])} | {MARKER}


class StagedDirectory:
    """A fresh sibling ``.<name>.staging-<pid>`` of ``target``, swapped in by :meth:`commit`.

    Parameters
    ----------
    target : path
        The output directory: new, empty, or one of ours (it holds :data:`MARKER` of ``tool``).
    tool : str
        Who writes it (``"study.reproduce"``); recorded in the marker.
    legacy : callable, optional
        ``legacy(directory) -> names | None``: for a directory without a marker, the names an earlier
        version of the tool wrote there (it is then ours, and those names are replaced), or None (not
        ours: refused).

    Attributes
    ----------
    marker : dict or None
        The previous output's marker (None: new, empty or legacy directory).
    owned : set of str
        Names in ``target`` a previous run wrote: the new set replaces them; every other entry
        is carried over by :meth:`commit`.

    Raises
    ------
    OutputError
        ``target`` is empty, an existing non-directory, a non-empty directory that is not ours
        (so it is never replaced), or its parent cannot be created or written.
    """

    committed = False

    def __init__(self, target, tool: str = "study.reproduce", legacy: Callable | None = None):
        text = str(target)
        if not text.strip():
            raise OutputError("--out: the output directory is an empty string")
        self.text, self.tool = text, tool
        self.marker, self.owned = None, set()
        # A symlinked output directory is replaced where it points to, the link is kept.
        self.target = Path(os.path.realpath(Path(text).expanduser()))
        if self.target.exists() and not self.target.is_dir():
            raise OutputError(f"--out {text}: exists and is not a directory")
        parent = self.target.parent
        try:
            if self.target.is_dir() and any(True for _ in self.target.iterdir()):
                self.marker, self.owned = _ownership(self.target, text, tool, legacy)
            parent.mkdir(parents=True, exist_ok=True)
            self._clean_stale(parent)
            self.path = parent / f".{self.target.name}.staging-{os.getpid()}"
            if self.path.exists():
                shutil.rmtree(self.path)
            self.path.mkdir()
        except OSError as error:
            where = error.filename or parent
            if str(where).startswith(str(parent / f".{self.target.name}.staging-")):
                where = parent      # the user's path, not the hidden staging name
            raise OutputError(f"--out {text}: cannot create {where}: {error.strerror or error}") from None

    def _clean_stale(self, parent: Path) -> None:
        """Remove staging directories of earlier runs that were killed."""
        pattern = re.compile(re.escape(f".{self.target.name}.staging-") + r"(\d+)(-old)?")
        for stale in parent.glob(f".{self.target.name}.staging-*"):
            match = pattern.fullmatch(stale.name)
            if match and stale.is_dir() and not _pid_alive(int(match.group(1))):
                shutil.rmtree(stale, ignore_errors=True)

    def commit(self, identity: Mapping | None = None, check: Callable[[], None] | None = None) -> None:
        """Write the marker, carry over what is not ours and swap the staged directory in (signals held
        off); the previous one is removed.

        ``check()`` is called first, with SIGINT and SIGTERM blocked: it raises to abandon the swap
        (e.g. a signal whose exception was swallowed was seen), and the previous directory is kept.
        """
        blocked = {signal.SIGINT, signal.SIGTERM}
        old = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
        try:
            if check is not None:
                check()
            written = [entry.name for entry in self.path.iterdir() if entry.name != MARKER]
            write_text(self.path / MARKER, _marker_text(self.tool, identity, written))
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
        """Copy every entry of the previous directory that no run of ours wrote into the new directory."""
        if not self.target.is_dir():
            return
        for entry in sorted(self.target.iterdir()):
            if entry.name in self.owned or entry.name == MARKER:
                continue
            if (self.path / entry.name).exists() or (self.path / entry.name).is_symlink():
                raise OutputError(f"--out {self.text}: {entry.name} there was not written by this study and this "
                                  f"run writes {entry.name}: move it away ({self.text} kept as it was)")
            if entry.is_dir() and not entry.is_symlink():
                shutil.copytree(entry, self.path / entry.name, symlinks=True)
            else:
                shutil.copy2(entry, self.path / entry.name, follow_symlinks=False)

    def discard(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


class ClaimedDirectory:
    """An output directory written in place (:func:`claim_directory`): ``path``, ``fresh`` (it was new or
    empty: this run wrote everything in it), ``marker`` (the previous marker, if any).

    :meth:`release` removes what a fresh run wrote (after an error), leaving the directory as it was.
    """

    def __init__(self, path: Path, fresh: bool, created: Path | None, marker: dict | None):
        self.path, self.fresh, self.created, self.marker = path, fresh, created, marker

    def release(self) -> None:
        """Undo a fresh claim: remove everything in the directory (and the directories it created)."""
        if not self.fresh:
            return
        if self.created is not None:
            shutil.rmtree(self.created, ignore_errors=True)
            return
        for entry in self.path.iterdir() if self.path.is_dir() else ():
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    entry.unlink()


def claim_directory(path, tool: str, identity: Mapping | None = None, text: str | None = None) -> ClaimedDirectory:
    """Make ``path`` an output directory of ``tool``, written in place: created if missing, the marker
    written into a new or empty one; a non-empty one must hold ``tool``'s marker.

    Raises
    ------
    OutputError
        One line naming ``--out text``: a file, under a file, not writable, or not ours.
    """
    path = Path(path)
    text = str(path) if text is None else text
    if not text.strip():
        raise OutputError("--out: the output directory is an empty string")
    if path.exists() and not path.is_dir():
        raise OutputError(f"--out {text}: exists and is not a directory")
    created = None
    try:
        if path.is_dir() and any(True for _ in path.iterdir()):
            marker, _ = _ownership(path, text, tool, None)
            if not os.access(path, os.W_OK | os.X_OK):
                raise PermissionError(13, "Permission denied", str(path))
            return ClaimedDirectory(path, False, None, marker)
        if not path.exists():
            created = path
            while not created.parent.exists():
                created = created.parent
            path.mkdir(parents=True)
        write_text(path / MARKER, _marker_text(tool, identity, []))
    except OSError as error:
        if created is not None:
            shutil.rmtree(created, ignore_errors=True)
        raise OutputError(f"--out {text}: cannot write {error.filename or path}: {error.strerror or error}") from None
    return ClaimedDirectory(path, True, created, None)
