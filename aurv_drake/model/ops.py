"""Scalar-generic math, so each equation is written once.

The model, guidance and controller equations in this package are plain Python
functions of their arguments plus an :class:`Ops` namespace.  Evaluated with
:data:`DRAKE` they accept ``float``, ``AutoDiffXd`` and ``symbolic.Expression``
(so the same code backs a linearizable templated ``LeafSystem`` and an all-C++
``SymbolicVectorSystem``); evaluated with :data:`NUMPY` they accept arrays, so a
whole batch of Monte Carlo draws is integrated at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pydrake.math as drake_math
import pydrake.symbolic as drake_symbolic

__all__ = ["Ops", "DRAKE", "NUMPY"]


@dataclass(frozen=True)
class Ops:
    """The elementary functions an equation may use.

    ``select_less(a, b, if_true, if_false)`` is ``if_true`` where ``a < b``,
    else ``if_false`` (a piecewise function that stays symbolic).
    ``clip(x, lo, hi)`` saturates ``x`` to ``[lo, hi]``.
    """

    name: str
    sin: Callable
    cos: Callable
    tan: Callable
    atan: Callable
    atan2: Callable
    sqrt: Callable
    tanh: Callable
    abs: Callable
    minimum: Callable
    maximum: Callable
    select_less: Callable

    def clip(self, x, lo, hi):
        """Saturate ``x`` to the closed interval ``[lo, hi]``."""
        return self.minimum(self.maximum(x, lo), hi)

    def wrap_angle(self, angle):
        """Map an angle to (-pi, pi] with ``atan2(sin, cos)`` (smooth, no branches)."""
        return self.atan2(self.sin(angle), self.cos(angle))


def _is_symbolic(*values) -> bool:
    return any(
        isinstance(v, (drake_symbolic.Expression, drake_symbolic.Variable))
        for v in values
    )


def _drake_select_less(a, b, if_true, if_false):
    if _is_symbolic(a, b, if_true, if_false):
        lhs = a if isinstance(a, drake_symbolic.Expression) else drake_symbolic.Expression(a)
        return drake_symbolic.if_then_else(lhs < b, if_true, if_false)
    return if_true if a < b else if_false


def _numpy_select_less(a, b, if_true, if_false):
    return np.where(np.less(a, b), if_true, if_false)


#: float, AutoDiffXd and symbolic.Expression scalars (pydrake.math overloads).
DRAKE = Ops(
    name="drake",
    sin=drake_math.sin,
    cos=drake_math.cos,
    tan=drake_math.tan,
    atan=drake_math.atan,
    atan2=drake_math.atan2,
    sqrt=drake_math.sqrt,
    tanh=drake_math.tanh,
    abs=drake_math.abs,
    minimum=drake_math.min,
    maximum=drake_math.max,
    select_less=_drake_select_less,
)

#: numpy arrays (elementwise; broadcasting over a batch of draws).
NUMPY = Ops(
    name="numpy",
    sin=np.sin,
    cos=np.cos,
    tan=np.tan,
    atan=np.arctan,
    atan2=np.arctan2,
    sqrt=np.sqrt,
    tanh=np.tanh,
    abs=np.abs,
    minimum=np.minimum,
    maximum=np.maximum,
    select_less=_numpy_select_less,
)
