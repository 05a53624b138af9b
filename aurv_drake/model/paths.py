"""Desired paths and reference signals, written with the scalar-generic ops.

Two small interfaces, so that a new path or reference is one class:

* :class:`PlanarPath` -- a horizontal curve ``(x_D(c), y_D(c))`` of a path
  parameter ``c`` (the paper's curvilinear abscissa c_a).  From the two
  derivatives a subclass supplies, the base class gives the quantities of
  Section 5.2 of the paper:

  - tangent angle  ψ_t(c) = atan2(y_D', x_D')          (Section 5.2; a
    subclass may return a continuous, unwrapped equivalent, as the circle),
  - unit tangent (cos ψ_t, sin ψ_t) = p'(c) / |p'(c)|,
  - p_e(c) = dψ_t/dc = (x_D' y_D'' - y_D' x_D'') / (x_D'² + y_D'²)
    (Section 5.2; the geometric curvature is p_e / |p'(c)|),
  - the parametric speed |p'(c)| = sqrt(x_D'² + y_D'²) [m per unit c], which
    turns the along-path speed of the update law (36) into ċ_a when c is not
    arc length (the quartic of Table 4).

  The paper writes ψ_t = arctan(y'/x'); we use the four-quadrant atan2 so
  that the tangent is right for a path heading in -x (the circle of Fig. 9).

* :class:`ScalarReference` -- a commanded signal of time, ``value(t, ops)``:
  the depth steps of Fig. 5 (:class:`PiecewiseConstantReference`), the sine
  depth of Fig. 6 (:class:`SineReference`), the yaw steps of Fig. 7, the
  constant depth of Fig. 9 (:class:`ConstantReference`).

Every method takes an :class:`~aurv_drake.model.ops.Ops`, so the same expression is
evaluated on floats, AutoDiff, symbolic expressions (the fast path) and numpy
arrays.  Piecewise signals use ``ops.select_less`` (no Python branching on
values).  Angles in rad, lengths in m, time in s.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import Sequence

from aurv_drake.model.ops import Ops

__all__ = [
    "PlanarPath",
    "CirclePath",
    "PolynomialPath",
    "StraightLinePath",
    "ScalarReference",
    "ConstantReference",
    "PiecewiseConstantReference",
    "SineReference",
]


def _require_finite(owner: str, name: str, value: float) -> None:
    if not math.isfinite(float(value)):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")


# ----------------------------------------------------------------------
class PlanarPath(abc.ABC):
    """A horizontal path ``p(c) = (x_D(c), y_D(c))`` in NED (x north, y east).

    Subclasses implement :meth:`position`, :meth:`derivative` and
    :meth:`second_derivative`; the Section 5.2 quantities follow.
    """

    @abc.abstractmethod
    def position(self, c, ops: Ops):
        """(x_D(c), y_D(c)) [m]."""

    @abc.abstractmethod
    def derivative(self, c, ops: Ops):
        """(x_D'(c), y_D'(c)) [m per unit c]."""

    @abc.abstractmethod
    def second_derivative(self, c, ops: Ops):
        """(x_D''(c), y_D''(c))."""

    def tangent_angle(self, c, ops: Ops):
        """ψ_t(c) = atan2(y_D', x_D') [rad] in (-π, π] (Section 5.2)."""
        dx, dy = self.derivative(c, ops)
        return ops.atan2(dy, dx)

    def unit_tangent(self, c, ops: Ops):
        """(cos ψ_t, sin ψ_t) = p'(c) / |p'(c)| (no trigonometric round trip)."""
        dx, dy = self.derivative(c, ops)
        norm = ops.sqrt(dx * dx + dy * dy)
        return dx / norm, dy / norm

    def heading_rate_per_parameter(self, c, ops: Ops):
        """p_e(c) = dψ_t/dc [rad per unit c] (Section 5.2)."""
        dx, dy = self.derivative(c, ops)
        ddx, ddy = self.second_derivative(c, ops)
        return (dx * ddy - dy * ddx) / (dx * dx + dy * dy)

    def curvature(self, c, ops: Ops):
        """The paper's name for p_e ("path curvature", Section 2.3): :meth:`heading_rate_per_parameter`."""
        return self.heading_rate_per_parameter(c, ops)

    def parametric_speed(self, c, ops: Ops):
        """|p'(c)| = sqrt(x_D'² + y_D'²) [m per unit c] (1 for arc length)."""
        dx, dy = self.derivative(c, ops)
        return ops.sqrt(dx * dx + dy * dy)


@dataclass(frozen=True)
class CirclePath(PlanarPath):
    """x_D = x_0 + R cos(k c), y_D = y_0 + R sin(k c) (Section 5.2, Fig. 9).

    With ``R k = 1`` (the paper's R = 100 m, k = 0.01) c is arc length.
    Increasing c runs from north to east: clockwise seen from above, a
    starboard turn with tangent ψ_t = k c + π/2 and yaw rate r = k ċ > 0.
    """

    radius: float
    rate: float
    center: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        for name in ("radius", "rate"):
            _require_finite("CirclePath", name, getattr(self, name))
            if not getattr(self, name) > 0:
                raise ValueError(f"CirclePath.{name} must be > 0, got {getattr(self, name)!r}")
        if len(self.center) != 2:
            raise ValueError(f"CirclePath.center must have 2 entries, got {self.center!r}")

    def position(self, c, ops):
        a = self.rate * c
        return (self.center[0] + self.radius * ops.cos(a), self.center[1] + self.radius * ops.sin(a))

    def derivative(self, c, ops):
        a, g = self.rate * c, self.radius * self.rate
        return (-g * ops.sin(a), g * ops.cos(a))

    def second_derivative(self, c, ops):
        a, g = self.rate * c, self.radius * self.rate * self.rate
        return (-g * ops.cos(a), -g * ops.sin(a))

    def tangent_angle(self, c, ops):
        """ψ_t = k c + π/2, continuous in c (not wrapped; heading errors are wrapped downstream)."""
        return self.rate * c + math.pi / 2

    def unit_tangent(self, c, ops):
        a = self.rate * c
        return (-ops.sin(a), ops.cos(a))

    def heading_rate_per_parameter(self, c, ops):
        """p_e = k, exactly (no round-off from the general formula)."""
        return self.rate + 0.0 * c

    def parametric_speed(self, c, ops):
        """|p'| = R k, a constant."""
        return self.radius * self.rate + 0.0 * c


@dataclass(frozen=True)
class PolynomialPath(PlanarPath):
    """x_D(c) = Σ p_i c^i, y_D(c) = Σ q_i c^i (Section 5.1, Table 4).

    c is not arc length: |p'(c)| varies along the path.
    """

    x_coefficients: tuple[float, ...]
    y_coefficients: tuple[float, ...]

    def __post_init__(self):
        for name in ("x_coefficients", "y_coefficients"):
            coefficients = tuple(float(v) for v in getattr(self, name))
            if not coefficients:
                raise ValueError(f"PolynomialPath.{name} must not be empty")
            for value in coefficients:
                _require_finite("PolynomialPath", name, value)
            object.__setattr__(self, name, coefficients)

    @staticmethod
    def _horner(coefficients: Sequence[float], c):
        result = 0.0 * c + coefficients[-1]
        for value in reversed(coefficients[:-1]):
            result = result * c + value
        return result

    @staticmethod
    def _differentiate(coefficients: Sequence[float]) -> tuple[float, ...]:
        return tuple(i * v for i, v in enumerate(coefficients))[1:] or (0.0,)

    def position(self, c, ops):
        return (self._horner(self.x_coefficients, c), self._horner(self.y_coefficients, c))

    def derivative(self, c, ops):
        return (self._horner(self._differentiate(self.x_coefficients), c),
                self._horner(self._differentiate(self.y_coefficients), c))

    def second_derivative(self, c, ops):
        dx, dy = (self._differentiate(self.x_coefficients), self._differentiate(self.y_coefficients))
        return (self._horner(self._differentiate(dx), c), self._horner(self._differentiate(dy), c))


@dataclass(frozen=True)
class StraightLinePath(PlanarPath):
    """x_D = x_0 + c cos ψ_0, y_D = y_0 + c sin ψ_0 (arc length, p_e = 0)."""

    heading: float = 0.0
    origin: tuple[float, float] = (0.0, 0.0)

    def position(self, c, ops):
        return (self.origin[0] + c * math.cos(self.heading), self.origin[1] + c * math.sin(self.heading))

    def derivative(self, c, ops):
        return (math.cos(self.heading) + 0.0 * c, math.sin(self.heading) + 0.0 * c)

    def tangent_angle(self, c, ops):
        return self.heading + 0.0 * c

    def parametric_speed(self, c, ops):
        return 1.0 + 0.0 * c

    def second_derivative(self, c, ops):
        return (0.0 * c, 0.0 * c)


# ----------------------------------------------------------------------
class ScalarReference(abc.ABC):
    """A commanded signal of time (depth z_D [m] or heading ψ_D [rad])."""

    @abc.abstractmethod
    def value(self, t, ops: Ops):
        """The reference at time ``t`` [s]."""


@dataclass(frozen=True)
class ConstantReference(ScalarReference):
    """A constant command (the 10 m depth of Fig. 9)."""

    level: float

    def __post_init__(self):
        _require_finite("ConstantReference", "level", self.level)

    def value(self, t, ops):
        return self.level + 0.0 * t


@dataclass(frozen=True)
class PiecewiseConstantReference(ScalarReference):
    """Steps ``((t_start, t_end, level), ...)``, as ``aurv_drake.model.paper.DEPTH_STEPS``.

    The intervals must be contiguous and increasing; before the first interval
    the first level holds, after the last one the last level holds.  Written
    as ``level_0 + Σ_k (level_k - level_{k-1}) · [t >= t_k]`` with
    ``ops.select_less`` (symbolic-friendly).
    """

    steps: tuple[tuple[float, float, float], ...]

    def __post_init__(self):
        steps = tuple(tuple(float(v) for v in step) for step in self.steps)
        if not steps:
            raise ValueError("PiecewiseConstantReference.steps must not be empty")
        for index, step in enumerate(steps):
            if len(step) != 3:
                raise ValueError(
                    f"PiecewiseConstantReference.steps[{index}] must be (t_start, t_end, level), got {step!r}")
            for value in step:
                _require_finite("PiecewiseConstantReference", f"steps[{index}]", value)
            if not step[1] > step[0]:
                raise ValueError(f"PiecewiseConstantReference.steps[{index}]: t_end must exceed t_start")
            if index and abs(step[0] - steps[index - 1][1]) > 1e-9:
                raise ValueError(
                    f"PiecewiseConstantReference.steps[{index}] starts at {step[0]} but the previous "
                    f"interval ends at {steps[index - 1][1]} (intervals must be contiguous)")
        object.__setattr__(self, "steps", steps)

    def value(self, t, ops):
        result = self.steps[0][2] + 0.0 * t
        for previous, step in zip(self.steps[:-1], self.steps[1:]):
            # [t >= t_k] written as "-t_k < -t": the first argument of select_less stays a float
            # (ops.DRAKE wraps it in Expression(), which pydrake does not accept for an Expression).
            result = result + ops.select_less(-step[0], -t, 0.0, step[2] - previous[2])
        return result


@dataclass(frozen=True)
class SineReference(ScalarReference):
    """``mean + amplitude · sin(2π t / period)`` (the sine depth of Fig. 6)."""

    mean: float
    amplitude: float
    period: float

    def __post_init__(self):
        for name in ("mean", "amplitude", "period"):
            _require_finite("SineReference", name, getattr(self, name))
        if not self.period > 0:
            raise ValueError(f"SineReference.period must be > 0, got {self.period!r}")

    def value(self, t, ops):
        return self.mean + self.amplitude * ops.sin(2.0 * math.pi / self.period * t)
