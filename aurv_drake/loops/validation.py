"""Typed, range-checked frozen dataclasses: the validation behind :mod:`aurv_drake.loops.scenarios`.

A field is declared with :func:`spec_field` (unit, range, provenance); a dataclass that derives from
:class:`Validated` checks every field from that metadata in ``__post_init__`` and raises
:class:`ScenarioError` naming the field, its value (shortened by :func:`short_repr`) and the allowed
range.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
import typing
from dataclasses import field
from typing import Mapping

import numpy as np

__all__ = ["ScenarioError", "NOT_STATED", "MAX_REPORTED_VALUE_CHARS", "short_repr", "spec_field", "range_text",
           "check_number", "check_tuple", "Validated"]


class ScenarioError(ValueError):
    """A scenario field is unknown, of the wrong type or out of range."""


NOT_STATED = "not stated"

#: Length of a value quoted in an error message at most [characters].
MAX_REPORTED_VALUE_CHARS = 60


class _Shortener(reprlib.Repr):
    """:mod:`reprlib` with an integer too large for ``repr`` (over 4300 digits) described by its size."""

    def repr_int(self, x, level):
        if x.bit_length() > 200:
            return f"<integer of about {int(x.bit_length() * math.log10(2)) + 1} digits>"
        return super().repr_int(x, level)


def short_repr(value, limit: int = MAX_REPORTED_VALUE_CHARS) -> str:
    """``repr(value)`` shortened to at most ``limit`` characters, in time independent of its size.

    Nested containers are cut after a few items and levels (:mod:`reprlib`), so a deeply nested or
    alias-expanded object is never expanded; a numpy array is given by its size and range, an integer
    too large for ``repr`` by its number of digits.
    """
    shortener = _Shortener()
    shortener.maxlevel, shortener.maxlist, shortener.maxtuple, shortener.maxdict = 3, 4, 4, 4
    shortener.maxstring = shortener.maxother = shortener.maxlong = max(limit - 10, 10)
    if isinstance(value, np.ndarray) and value.size > 4:
        text = f"array of {value.size} values in [{np.min(value):.6g}, {np.max(value):.6g}]"
    else:
        try:
            text = shortener.repr(value)
        except Exception:  # pragma: no cover - a broken __repr__
            text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[:limit - 3] + "..."


def spec_field(default, unit: str, *, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False, paper_value: str | None = None, reason: str = "",
               item: str = "", max_len: tuple[int, str] | None = None):
    """A scenario field with unit, range and provenance metadata.

    ``paper_value=None`` marks a value printed in the paper (no assumption);
    otherwise it is what the paper says (usually :data:`NOT_STATED`).
    ``max_len`` = (limit, name of the limit constant): the most entries of a list field.
    """
    metadata = {"unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open,
                "paper": paper_value, "reason": reason, "item": item, "max_len": max_len}
    if isinstance(default, (list, tuple, dict)) or dataclasses.is_dataclass(default):
        return field(default_factory=lambda: default, metadata=metadata)
    return field(default=default, metadata=metadata)


def range_text(meta: Mapping) -> str:
    lo, hi = meta.get("lo"), meta.get("hi")
    parts = []
    if lo is not None:
        parts.append(f"{'>' if meta.get('lo_open') else '>='} {lo}")
    if hi is not None:
        parts.append(f"<= {hi}")
    return " and ".join(parts) or "a finite float"


def check_number(owner: str, name: str, value, meta: Mapping) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{owner}.{name} must be a number, got {short_repr(value)}")
    lo, hi = meta.get("lo"), meta.get("hi")
    unit = meta.get("unit", "")
    try:
        value = float(value)
    except OverflowError:   # an integer beyond the float range (about 1.8e308)
        raise ScenarioError(f"{owner}.{name} = {short_repr(value)} {unit} out of range: must be "
                            f"{range_text(meta)}") from None
    if not math.isfinite(value):
        raise ScenarioError(f"{owner}.{name} must be finite, got {value!r}")
    if lo is not None and (value <= lo if meta.get("lo_open") else value < lo):
        raise ScenarioError(f"{owner}.{name} = {value!r} {unit} out of range: must be "
                            f"{'>' if meta.get('lo_open') else '>='} {lo}")
    if hi is not None and value > hi:
        raise ScenarioError(f"{owner}.{name} = {value!r} {unit} out of range: must be <= {hi}")
    return value


class Validated:
    """Mixin: range- and type-check every field from its metadata."""

    def _validate(self):
        owner = type(self).__name__
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            kind = hints[f.name]
            meta = f.metadata
            if kind is float:
                object.__setattr__(self, f.name, check_number(owner, f.name, value, meta))
            elif kind is bool:
                if not isinstance(value, bool):
                    raise ScenarioError(f"{owner}.{f.name} must be true or false, got {short_repr(value)}")
            elif kind is str:
                if not isinstance(value, str):
                    raise ScenarioError(f"{owner}.{f.name} must be a string, got {short_repr(value)}")
            elif typing.get_origin(kind) is tuple:
                object.__setattr__(self, f.name, check_tuple(owner, f.name, value, kind, meta))
            elif dataclasses.is_dataclass(kind):
                if not isinstance(value, kind):
                    raise ScenarioError(f"{owner}.{f.name} must be a {kind.__name__}, got {short_repr(value)}")

    def __post_init__(self):
        self._validate()


def check_tuple(owner, name, value, kind, meta):
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{owner}.{name} must be a list, got {short_repr(value)}")
    args = typing.get_args(kind)
    if len(args) == 2 and args[1] is Ellipsis:
        element_kinds = [args[0]] * len(value)
        if not value:
            raise ScenarioError(f"{owner}.{name} must not be empty")
        if meta.get("max_len") is not None and len(value) > meta["max_len"][0]:
            limit, constant = meta["max_len"]
            raise ScenarioError(f"{owner}.{name} has {len(value):,} entries ({short_repr(value)}): more than "
                                f"the limit of {limit} ({constant} in aurv_drake.loops.scenarios)")
    else:
        element_kinds = list(args)
        if len(value) != len(args):
            raise ScenarioError(f"{owner}.{name} must have {len(args)} entries, got {len(value)}: "
                                f"{short_repr(value)}")
    result = []
    for index, (element, element_kind) in enumerate(zip(value, element_kinds)):
        label = f"{name}[{index}]"
        if element_kind is float:
            result.append(check_number(owner, label, element, meta))
        elif typing.get_origin(element_kind) is tuple:
            result.append(check_tuple(owner, label, element, element_kind, {"unit": meta.get("unit")}))
        else:  # pragma: no cover - no other element types are declared
            raise TypeError(f"unsupported element type {element_kind}")
    return tuple(result)
