"""Small helpers shared by the package's Drake ``LeafSystem`` classes.

Every component of :mod:`aurv_drake` is its own templated ``LeafSystem_[T]``
class (``TemplateSystem``), with named ports and its parameters declared as
numeric parameters of the Context; each class writes its own Drake
callbacks.  What they share is small:

* :func:`positive`: validation with an error that names the field;
* :func:`named_values`: a Context's parameter vector (any scalar type) as
  attributes, so the equations read ``p.Zw`` whatever the scalar.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Sequence

import numpy as np

__all__ = ["positive", "named_values"]


def positive(owner: str, name: str, value) -> float:
    """``float(value)`` if finite and > 0, else ``ValueError`` naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{owner}: {name} must be a finite number > 0, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{owner}: {name} must be finite and > 0, got {value!r}")
    return value


def named_values(names: Sequence[str], values) -> SimpleNamespace:
    """``values`` (float, AutoDiffXd or Expression entries) as attributes ``names``."""
    return SimpleNamespace(**{name: values[i] for i, name in enumerate(names)})
