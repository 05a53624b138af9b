"""Scalar helpers the generated kernels call (:class:`aurv_drake.fast.compiled.Emitter`, ``scalar=True``).

Calls rather than branches inside a kernel: numba's compile time grows quickly with the branches of
one function.  :func:`minimum` and :func:`maximum` follow numpy's ``np.minimum``/``np.maximum``: the
first argument if it is NaN or strictly wins, else the second (so NaN and signed-zero ties come out as
numpy's, and a batch kernel gives the numpy path's bits).
"""

import numba

__all__ = ["where", "minimum", "maximum", "logical_and", "logical_or", "logical_not"]

_jit = numba.njit(cache=True, inline="never", error_model="numpy")


@_jit
def where(c, a, b):
    return a if c else b


@_jit
def minimum(a, b):
    return a if a < b or a != a else b


@_jit
def maximum(a, b):
    return a if a > b or a != a else b


@_jit
def logical_and(a, b):
    return a and b


@_jit
def logical_or(a, b):
    return a or b


@_jit
def logical_not(a):
    return not a
