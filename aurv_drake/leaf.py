"""Small helpers shared by the package's Drake ``LeafSystem`` classes.

Every component of :mod:`aurv_drake` is its own templated ``LeafSystem_[T]``
class (``TemplateSystem``), with named ports and its parameters declared as
numeric parameters of the Context.  This module holds what they share:

* :class:`ParameterSet`: the names, units and default values of one numeric
  parameter vector, and a view of a Context's values by name;
* :func:`positive`: validation with an error that names the field.

Nothing here evaluates a system: each class writes its own Drake callbacks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector_

__all__ = ["ParameterSet", "positive", "named_values"]


def positive(owner: str, name: str, value) -> float:
    """``float(value)`` if finite and > 0, else ``ValueError`` naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{owner}: {name} must be a finite number > 0, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{owner}: {name} must be finite and > 0, got {value!r}")
    return value


def named_values(names: Sequence[str], values) -> SimpleNamespace:
    """``values`` (any scalar type) as attributes ``names``."""
    return SimpleNamespace(**{name: values[i] for i, name in enumerate(names)})


@dataclass(frozen=True)
class ParameterSet:
    """One numeric parameter vector of a system: names and default values.

    Parameters
    ----------
    names : tuple of str
        Entry names (e.g. the fields of :class:`~aurv_drake.parameters.InfanteParameters`).
    defaults : tuple of float
    """

    names: tuple[str, ...]
    defaults: tuple[float, ...]

    def __post_init__(self):
        if len(self.names) != len(self.defaults):
            raise ValueError(f"ParameterSet: {len(self.names)} names for {len(self.defaults)} values")
        values = np.asarray(self.defaults, dtype=float)
        if not np.all(np.isfinite(values)):
            bad = [n for n, v in zip(self.names, values) if not math.isfinite(v)]
            raise ValueError(f"ParameterSet: non-finite default for {bad}")

    def declare(self, system, T) -> int:
        """Declare the vector on ``system`` (a ``LeafSystem_[T]``); returns its index."""
        return system.DeclareNumericParameter(BasicVector_[T](np.asarray(self.defaults, dtype=float)))

    def view(self, context, index: int) -> SimpleNamespace:
        """The Context's values (scalar type T) as attributes."""
        return named_values(self.names, context.get_numeric_parameter(index).CopyToVector())
