"""The output directory of a Monte Carlo run: one Parquet file per finished chunk, written atomically.

Layout of ``OUT/``::

    .aurv-drake-output             the marker: OUT is a Monte Carlo store (study.atomic.claim_directory)
    manifest.json                  what the run is (its identity); a re-run must match it
    steps.json                     the integration step chosen once per job (resumed runs reuse it),
                                   with a hash of the run it belongs to
    chunks/<job>/<start>-<stop>.parquet   draws start ... stop - 1 of one job, one row per draw
    summary.json                   statistics (written by the caller, e.g. ``python -m study.monte_carlo``)

Every chunk knows its run: its Parquet schema metadata (key :data:`CHUNK_KEY`)
holds a JSON record of the run's identity (the manifest's), the job's (seed,
level, controller, a hash of what determines the compiled loop and of the
chunk's inputs: :func:`study.montecarlo.engine.chunk_identity`), its draw range and
its integration step.  A resumed run reads a chunk only if its record is this
run's (:meth:`ChunkStore.load`); one that does not read or belongs to another
run is recomputed (the engine says so in one line), so chunks of two runs are
never combined, with or without ``manifest.json``.  A non-empty directory
without the marker is refused (:class:`study.atomic.OutputError`).

Why Parquet (pyarrow): columnar, typed (float64 bits, bool and int64 kept
exactly, NaN included), self-describing and readable by pandas, polars,
DuckDB or Spark without this package; a chunk of 2,000 draws is ~100 kB.
Every file is written to a temporary name in its directory, fsynced and
renamed over the target (:func:`study.atomic.replacing`), so a killed run
leaves only complete chunks, and a chunk written twice (a task rerun after
a worker died) replaces itself: nothing is counted twice.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from study.atomic import claim_directory, replacing, write_text

__all__ = ["ChunkStore", "RunMismatch", "ChunkError", "TOOL", "CHUNK_KEY"]

FORMAT = 2
#: The marker's tool name of a Monte Carlo store.
TOOL = "study.monte_carlo"
#: Key of a chunk's record in its Parquet schema metadata.
CHUNK_KEY = b"aurv_drake.chunk"


class RunMismatch(ValueError):
    """The output directory holds another run (one line, naming the field that differs)."""


class ChunkError(ValueError):
    """A chunk file that does not read, or that another run wrote (one line, naming the file)."""


def _safe(key: str) -> str:
    if not re.fullmatch(r"[A-Za-z0-9_.=+-]+(/[A-Za-z0-9_.=+-]+)*", key) or any(
            part.strip(".") == "" for part in key.split("/")):
        raise ValueError(f"job key {key!r} must be letters, digits and _.=+- separated by '/'")
    return key.replace("/", "__")


def _json(value):
    """``value`` as JSON reads it back (tuples become lists, keys strings)."""
    return json.loads(json.dumps(value, allow_nan=False))


#: Fields compared first (the ones a reader recognizes), hashes last.
_ORDER = {"format": 0, "run": 1, "seed": 2, "draws": 3, "percent": 4, "key": 5, "job": 6, "loop": 8, "inputs": 9}


def _difference(stored, expected, where: str = "") -> str | None:
    """The first field where two JSON values differ, as ``"field = stored, this run has expected"``."""
    if isinstance(stored, dict) and isinstance(expected, dict):
        for key in sorted(set(stored) | set(expected), key=lambda key: (_ORDER.get(key, 7), str(key))):
            found = _difference(stored.get(key), expected.get(key), f"{where}.{key}" if where else str(key))
            if found:
                return found
        return None
    if stored != expected:
        return (f"{where or 'record'} = {json.dumps(stored)[:80]}, this run has "
                f"{where or 'record'} = {json.dumps(expected)[:80]}")
    return None


def _print_notice(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


class ChunkStore:
    """Finished chunks of one run in ``root`` (see the module docstring).

    Parameters
    ----------
    root : path
        The output directory: created if needed; a non-empty one must hold the marker of a
        Monte Carlo store (:class:`study.atomic.OutputError` otherwise).
    identity : mapping
        JSON-ready description of the run (draws, seed, jobs, chunk size ...).
        Stored in ``manifest.json`` on first use (and again if that file is gone); a later run
        in the same directory must have the same identity, else :class:`RunMismatch`.  It is
        also part of every chunk's record.
    notify : callable, optional
        Called with one line when something in ``root`` is not used as found (a rewritten
        manifest, an ignored ``steps.json``, recomputed chunks); default: printed to stderr.
    text : str, optional
        How the user named ``root`` (in messages); default ``str(root)``.
    """

    def __init__(self, root, identity: Mapping, notify: Callable[[str], None] | None = None,
                 text: str | None = None):
        self.root = Path(root)
        self.text = str(root) if text is None else text
        self.identity = _json(dict(identity))
        self.notify = notify or _print_notice
        self.run_hash = hashlib.sha256(json.dumps(self.identity, sort_keys=True).encode()).hexdigest()
        self.rewritten = False      # manifest.json was missing and written again (steps.json then is suspect)
        manifest = self.root / "manifest.json"
        # The marker rule first: a directory that is not ours is never read or written into.
        self.claim = claim_directory(self.root, TOOL, text=self.text)
        try:
            self._check_manifest(manifest)
        except BaseException:
            self.claim.release()        # a new directory is left as it was found
            raise

    def _check_manifest(self, manifest: Path) -> None:
        if manifest.exists():
            try:
                stored = json.loads(manifest.read_text())["identity"]
                if not isinstance(stored, dict):
                    raise TypeError("its identity is not an object")
            except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as error:
                reason = error.strerror if isinstance(error, OSError) else f"{type(error).__name__}: {error}"
                raise RunMismatch(f"{self.text}/manifest.json does not read ({reason}): delete it to resume from "
                                  "the chunks (each records its run), or use another --out") from None
            difference = _difference(stored, self.identity)
            if difference:
                raise RunMismatch(f"{self.text} holds a run with {difference}: use another --out, or delete it")
        else:
            if not self.claim.fresh:
                self.rewritten = True
                self.notify(f"{self.text}/manifest.json is missing: written for this run; every chunk found is "
                            "checked against its own record of the run that wrote it")
            write_text(manifest, json.dumps({"format": FORMAT, "identity": self.identity}, indent=1))

    # ------------------------------------------------------------ chunks
    def path(self, key: str, start: int, stop: int) -> Path:
        return self.root / "chunks" / _safe(key) / f"{start:010d}-{stop:010d}.parquet"

    def record(self, key: str, start: int, stop: int, meta: Mapping | None = None) -> dict:
        """The record a chunk of this run carries: format, run identity, job key, draw range and ``meta``
        (the job's identity, the step: :func:`study.montecarlo.engine.chunk_identity`)."""
        return _json({"format": FORMAT, "run": self.identity, "key": key, "draws": [int(start), int(stop)],
                      **dict(meta or {})})

    def write(self, key: str, start: int, stop: int, result: Mapping[str, np.ndarray],
              meta: Mapping | None = None) -> Path:
        """Write one chunk's per-draw columns (each of length ``stop - start``) atomically, with its record
        (:meth:`record`) in the Parquet schema metadata."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        columns = {"draw": np.arange(start, stop, dtype=np.int64)}
        for name, values in result.items():
            values = np.asarray(values)
            if values.shape != (stop - start,):
                raise ValueError(f"chunk column {name!r} has shape {values.shape}, expected ({stop - start},)")
            columns[name] = values
        table = pa.table(columns)
        record = json.dumps(self.record(key, start, stop, meta), sort_keys=True)
        table = table.cast(table.schema.with_metadata({CHUNK_KEY: record.encode()}))
        path = self.path(key, start, stop)
        path.parent.mkdir(parents=True, exist_ok=True)
        with replacing(path, "wb") as handle:
            pq.write_table(table, handle)
        return path

    def load(self, key: str, start: int, stop: int, meta: Mapping | None = None
             ) -> tuple[dict[str, np.ndarray] | None, dict | None, str | None]:
        """``(columns, record, problem)`` of a chunk, never raising for a bad file.

        ``(None, None, None)``: not finished (no file).  ``(None, record or None, problem)``: the file
        does not read, or its record is not this run's (the run's identity, key, draw range and the
        ``meta`` fields given, other than ``step``, must match; the step is checked by the caller, who
        knows it).  Else the columns (without ``draw``) and the stored record.
        """
        import pyarrow.parquet as pq

        path = self.path(key, start, stop)
        name = path.relative_to(self.root)
        if not path.exists() and not path.is_symlink():
            return None, None, None
        try:
            table = pq.read_table(path)
            raw = (table.schema.metadata or {}).get(CHUNK_KEY)
            record = json.loads(raw) if raw is not None else None
            draws = table.column("draw").to_numpy()
            columns = {column: table.column(column).to_numpy() for column in table.column_names if column != "draw"}
        except Exception as error:      # any unreadable file (pyarrow's errors, OSError, bad JSON ...)
            text = str(error).splitlines()[0].replace(str(path), "the file") if str(error) else ""
            return None, None, f"{name} does not read ({type(error).__name__}{': ' + text[:100] if text else ''})"
        if not isinstance(record, dict):
            return None, None, f"{name} has no record of the run that wrote it"
        # The fields of this run's record (without ``meta``: the run's identity, key and draws only).
        expected = self.record(key, start, stop, {k: v for k, v in dict(meta or {}).items() if k != "step"})
        difference = _difference({k: record.get(k) for k in expected}, expected)
        if difference:
            return None, record, f"{name} was written by another run ({difference})"
        if not np.array_equal(draws, np.arange(start, stop)):
            return None, record, f"{name}: its draw column is not {start} ... {stop - 1}"
        if any(values.shape != (stop - start,) for values in columns.values()):
            return None, record, f"{name}: a column does not have {stop - start} rows"
        return columns, record, None

    def read(self, key: str, start: int, stop: int, meta: Mapping | None = None) -> dict[str, np.ndarray] | None:
        """The chunk's columns (without ``draw``), or None if it is not finished.

        Raises
        ------
        ChunkError
            The file does not read or another run wrote it (:meth:`load`).
        """
        columns, _, problem = self.load(key, start, stop, meta)
        if problem:
            raise ChunkError(f"{self.text}/{problem}")
        return columns

    def chunks(self, key: str) -> list[tuple[int, int]]:
        """``(start, stop)`` of the chunk files of job ``key`` (finished, of this run or not: see :meth:`load`)."""
        folder = self.root / "chunks" / _safe(key)
        found = []
        for path in sorted(folder.glob("*.parquet")) if folder.exists() else ():
            match = re.fullmatch(r"(\d+)-(\d+)\.parquet", path.name)
            if match:
                found.append((int(match.group(1)), int(match.group(2))))
        return found

    # ------------------------------------------------------------ steps
    def steps(self) -> dict[str, tuple[str, float]]:
        """The steps recorded for this run (``{}`` if none, or if ``steps.json`` is another run's or does not
        read: the steps are then chosen again, and every chunk's record checks its step)."""
        path = self.root / "steps.json"
        if not path.exists():
            return {}
        try:
            data = json.loads(path.read_text())
            if data.get("run") != self.run_hash:
                if not self.rewritten:      # else the manifest's line has said so
                    self.notify(f"{self.text}/steps.json belongs to another run: ignored (the steps are chosen "
                                "again)")
                return {}
            return {key: (str(value[0]), float(value[1])) for key, value in data["steps"].items()}
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, IndexError, AttributeError) as error:
            self.notify(f"{self.text}/steps.json does not read ({type(error).__name__}): ignored "
                        "(the steps are chosen again)")
            return {}

    def set_steps(self, steps: Mapping[str, tuple[str, float]]) -> None:
        merged = dict(self._stored_steps())
        merged.update({key: (method, float(step)) for key, (method, step) in steps.items()})
        write_text(self.root / "steps.json", json.dumps({"run": self.run_hash, "steps": merged}, indent=1,
                                                        sort_keys=True))

    def _stored_steps(self) -> dict:
        try:
            data = json.loads((self.root / "steps.json").read_text())
            if data.get("run") == self.run_hash:
                return {key: (str(value[0]), float(value[1])) for key, value in data["steps"].items()}
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, IndexError, AttributeError):
            pass
        return {}
