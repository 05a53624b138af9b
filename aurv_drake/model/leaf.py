"""Small helpers shared by the package's Drake ``LeafSystem`` classes.

Every component of :mod:`aurv_drake` is its own templated ``LeafSystem_[T]``
class (``TemplateSystem``), with named ports and its parameters declared as
numeric parameters of the Context; each class writes its own Drake
callbacks.  What they share is small:

* :func:`positive`: validation with an error that names the field;
* :func:`named_values`: a Context's parameter vector (any scalar type) as
  attributes, so the equations read ``p.Zw`` whatever the scalar;
* :func:`template_system`: ``TemplateSystem.define`` with every scalar type
  instantiated at once.

Why :func:`template_system` instantiates on a thread of its own: pydrake's
``TemplateSystem`` finds the module of each instantiation's ``ToScalarType``
methods (two per scalar type) with ``inspect.stack()``, which builds a frame
record, source line included, for every frame of the calling thread's stack
and resolves each frame's module through ``inspect.getmodule``.  A frame
without a source file (``<frozen importlib._bootstrap>``, which an import
stack is full of) makes ``getmodule`` scan all of ``sys.modules`` again.
Instantiated inside the study's imports, the 9 templates its first modules
define cost 0.48 s of CPU (0.74 s wall; medians of 5 interleaved runs); on a
new thread, whose stack is a dozen frames with source files, 0.05 s (0.1 s).
Only public calls are used (``TemplateSystem.define`` with the module given,
``template[T]``), and the classes are those of ``TemplateSystem.define``
(``tests/test_leaf.py``).
Instantiating every scalar type at definition also means that a process
forked later (the study's sections and Monte Carlo workers) inherits them.
An instantiation function must not import a module that is still being
imported (the thread would wait for that import, and the import for the
thread); the package's only define classes.
"""

from __future__ import annotations

import math
import sys
from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace
from typing import Callable, Sequence

import numpy as np
from pydrake.systems.framework import SystemScalarConverter
from pydrake.systems.scalar_conversion import TemplateSystem

__all__ = ["positive", "named_values", "template_system"]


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


def _instantiate_all(template) -> None:
    """``template[T]`` for every scalar type pydrake supports."""
    for T in SystemScalarConverter.SupportedScalars:
        template[T]


def template_system(name: str) -> Callable:
    """Decorator: ``TemplateSystem.define(name)`` in the decorated function's module, with the
    instantiations for every scalar type (float, AutoDiffXd, Expression) made at once.

    Use it as ``TemplateSystem.define``::

        @template_system("MySystem_")
        def MySystem_(T):
            class Impl(LeafSystem_[T]):
                ...
            return Impl

    The template and its classes are ``TemplateSystem.define``'s; the instantiations are made on a
    short-lived thread, where they cost less (module docstring).  An error of the instantiation
    function is raised here.
    """
    def define(instantiate):
        template = TemplateSystem.define(name, scope=sys.modules[instantiate.__module__])(instantiate)
        with ThreadPoolExecutor(1, thread_name_prefix=f"aurv-{name}") as thread:
            thread.submit(_instantiate_all, template).result()
        return template

    return define
