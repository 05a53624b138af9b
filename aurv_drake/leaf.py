"""Small helpers shared by the package's Drake ``LeafSystem`` classes.

Every component of :mod:`aurv_drake` is its own templated ``LeafSystem_[T]``
class (``TemplateSystem``), with named ports and its parameters declared as
numeric parameters of the Context; each class writes its own Drake
callbacks.  What they share is small:

* :func:`positive`: validation with an error that names the field;
* :func:`named_values`: a Context's parameter vector (any scalar type) as
  attributes, so the equations read ``p.Zw`` whatever the scalar;
* :func:`template_system`: ``TemplateSystem.define`` with every scalar type
  instantiated at once, at a fraction of its cost.

Why :func:`template_system` exists: pydrake's ``TemplateSystem`` finds the
module of a template (and of each instantiation's ``ToScalarType`` methods,
two per scalar type) with ``inspect.stack()``, which builds a frame record,
source line included, for every frame of the caller's stack, and resolves
each frame's module through ``inspect.getmodule``.  A frame without a source
file (``<frozen importlib._bootstrap>``, which an import stack is full of)
makes ``getmodule`` scan all of ``sys.modules`` again.  Defining the
package's 14 templates and instantiating them on demand cost a full study run
3.4 CPU-s and 1.6 s (an interleaved comparison of three runs each; py-spy
put 1.4 s of it in the study's start-up).  :func:`template_system` passes the
module itself, and while it defines and instantiates a template it replaces
pydrake's private ``cpp_template._get_module_from_stack`` (under a lock, put
back in any case) by :func:`_module_of_frame`, which gives the same answer,
``inspect.getmodule`` of the same frame, without the rest of the stack; the
classes are those of ``TemplateSystem.define`` (``tests/test_leaf.py``).
Instantiating every scalar type at definition also means that a process
forked later (the study's sections and Monte Carlo workers) inherits them.
"""

from __future__ import annotations

import inspect
import math
import sys
import threading
from types import SimpleNamespace
from typing import Callable, Sequence

import numpy as np
from pydrake.common import cpp_template
from pydrake.systems.framework import SystemScalarConverter
from pydrake.systems.scalar_conversion import TemplateSystem

__all__ = ["positive", "named_values", "template_system"]

#: Held while :func:`template_system` lends pydrake its frame lookup (one thread at a time).
_LOOKUP_LOCK = threading.Lock()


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


def _module_of_frame(frame: int = 2):
    """``cpp_template._get_module_from_stack``'s answer, the module of the caller's ``frame``-th
    frame (``inspect.getmodule`` of that frame), without building the whole stack."""
    return inspect.getmodule(sys._getframe(frame))


def template_system(name: str) -> Callable:
    """Decorator: ``TemplateSystem.define(name)`` in the decorated function's module, with the
    instantiations for every scalar type (float, AutoDiffXd, Expression) made at once.

    Use it as ``TemplateSystem.define``::

        @template_system("MySystem_")
        def MySystem_(T):
            class Impl(LeafSystem_[T]):
                ...
            return Impl

    The templates and classes are ``TemplateSystem.define``'s; only the cost differs (module
    docstring).
    """
    def define(instantiate):
        scope = sys.modules[instantiate.__module__]
        with _LOOKUP_LOCK:
            stack_lookup = cpp_template._get_module_from_stack
            cpp_template._get_module_from_stack = _module_of_frame
            try:
                template = TemplateSystem.define(name, scope=scope)(instantiate)
                for T in SystemScalarConverter.SupportedScalars:
                    template[T]
            finally:
                cpp_template._get_module_from_stack = stack_lookup
        return template

    return define
