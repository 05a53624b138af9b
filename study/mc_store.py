"""The output directory of a Monte Carlo run: one Parquet file per finished chunk, written atomically.

Layout of ``OUT/``::

    manifest.json                  what the run is (its identity); a re-run must match it
    steps.json                     the integration step chosen once per job (resumed runs reuse it)
    chunks/<job>/<start>-<stop>.parquet   draws start ... stop - 1 of one job, one row per draw
    summary.json                   statistics (written by the caller, e.g. ``python -m study.monte_carlo``)

Why Parquet (pyarrow): columnar, typed (float64 bits, bool and int64 kept
exactly, NaN included), self-describing and readable by pandas, polars,
DuckDB or Spark without this package; a chunk of 2,000 draws is ~100 kB.
Every file is written to a temporary name in its directory, fsynced and
renamed over the target (:func:`study.atomic.replacing`), so a killed run
leaves only complete chunks, and a chunk written twice (a task rerun after
a worker died) replaces itself: nothing is counted twice.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Mapping

import numpy as np

from study.atomic import replacing, write_text

__all__ = ["ChunkStore", "RunMismatch"]

FORMAT = 1


class RunMismatch(ValueError):
    """The output directory holds another run (one line, naming the field that differs)."""


def _safe(key: str) -> str:
    if not re.fullmatch(r"[A-Za-z0-9_.=+-]+(/[A-Za-z0-9_.=+-]+)*", key) or any(
            part.strip(".") == "" for part in key.split("/")):
        raise ValueError(f"job key {key!r} must be letters, digits and _.=+- separated by '/'")
    return key.replace("/", "__")


class ChunkStore:
    """Finished chunks of one run in ``root`` (see the module docstring).

    Parameters
    ----------
    root : path
        The output directory (created if needed).
    identity : mapping
        JSON-ready description of the run (draws, seed, jobs, chunk size ...).
        Stored in ``manifest.json`` on first use; a later run in the same
        directory must have the same identity, else :class:`RunMismatch`.
    """

    def __init__(self, root, identity: Mapping):
        self.root = Path(root)
        self.identity = json.loads(json.dumps(identity))
        manifest = self.root / "manifest.json"
        if manifest.exists():
            stored = json.loads(manifest.read_text()).get("identity", {})
            for field in sorted(set(stored) | set(self.identity)):
                if stored.get(field) != self.identity.get(field):
                    raise RunMismatch(
                        f"{self.root} holds a run with {field} = {json.dumps(stored.get(field))}, this run has "
                        f"{field} = {json.dumps(self.identity.get(field))}: use another --out, or delete it")
        else:
            self.root.mkdir(parents=True, exist_ok=True)
            write_text(manifest, json.dumps({"format": FORMAT, "identity": self.identity}, indent=1))

    # ------------------------------------------------------------ chunks
    def path(self, key: str, start: int, stop: int) -> Path:
        return self.root / "chunks" / _safe(key) / f"{start:010d}-{stop:010d}.parquet"

    def has(self, key: str, start: int, stop: int) -> bool:
        return self.path(key, start, stop).exists()

    def write(self, key: str, start: int, stop: int, result: Mapping[str, np.ndarray]) -> Path:
        """Write one chunk's per-draw columns (each of length ``stop - start``) atomically."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        columns = {"draw": np.arange(start, stop, dtype=np.int64)}
        for name, values in result.items():
            values = np.asarray(values)
            if values.shape != (stop - start,):
                raise ValueError(f"chunk column {name!r} has shape {values.shape}, expected ({stop - start},)")
            columns[name] = values
        path = self.path(key, start, stop)
        path.parent.mkdir(parents=True, exist_ok=True)
        with replacing(path, "wb") as handle:
            pq.write_table(pa.table(columns), handle)
        return path

    def read(self, key: str, start: int, stop: int) -> dict[str, np.ndarray] | None:
        """The chunk's columns (without ``draw``), or None if it is not finished."""
        import pyarrow.parquet as pq

        path = self.path(key, start, stop)
        if not path.exists():
            return None
        table = pq.read_table(path)
        draws = table.column("draw").to_numpy()
        if not np.array_equal(draws, np.arange(start, stop)):
            raise ValueError(f"{path}: its draw column is not {start} ... {stop - 1}")
        return {name: table.column(name).to_numpy() for name in table.column_names if name != "draw"}

    def chunks(self, key: str) -> list[tuple[int, int]]:
        """``(start, stop)`` of the finished chunks of job ``key``."""
        folder = self.root / "chunks" / _safe(key)
        found = []
        for path in sorted(folder.glob("*.parquet")) if folder.exists() else ():
            match = re.fullmatch(r"(\d+)-(\d+)\.parquet", path.name)
            if match:
                found.append((int(match.group(1)), int(match.group(2))))
        return found

    # ------------------------------------------------------------ steps
    def steps(self) -> dict[str, tuple[str, float]]:
        path = self.root / "steps.json"
        if not path.exists():
            return {}
        return {key: (value[0], float(value[1])) for key, value in json.loads(path.read_text()).items()}

    def set_steps(self, steps: Mapping[str, tuple[str, float]]) -> None:
        merged = dict(self.steps())
        merged.update({key: (method, float(step)) for key, (method, step) in steps.items()})
        write_text(self.root / "steps.json", json.dumps(merged, indent=1, sort_keys=True))
