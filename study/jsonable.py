"""Plain JSON values from the study's results (numpy scalars and arrays, tuples, dataclasses)."""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import numpy as np

__all__ = ["jsonable"]


def jsonable(value, *, non_finite: str = "raise", where: str = "results"):
    """``value`` as JSON types: mappings (keys as str), lists (from tuples and arrays), bool, int, float.

    Parameters
    ----------
    value : the data (numpy scalars and arrays and dataclasses are converted; other leaves are kept).
    non_finite : ``"raise"`` (a NaN or ±inf raises) or ``"none"`` (they become None).
    where : what ``value`` is, for the error message.

    Raises
    ------
    ValueError
        A non-finite float with ``non_finite="raise"``.
    """
    if isinstance(value, Mapping):
        return {str(k): jsonable(v, non_finite=non_finite, where=where) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        items = value.tolist() if isinstance(value, np.ndarray) else value
        return [jsonable(v, non_finite=non_finite, where=where) for v in items]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if math.isfinite(value):
            return value
        if non_finite == "none":
            return None
        raise ValueError(f"non-finite number {value!r} in {where}")
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return jsonable(dataclasses.asdict(value), non_finite=non_finite, where=where)
    return value
