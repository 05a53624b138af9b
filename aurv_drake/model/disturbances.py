"""Disturbances as Drake systems: ocean current and band-limited measurement noise.

Both are written with :class:`~aurv_drake.model.ops.Ops`, so they run in the
readable Diagram, in the all-C++ symbolic loop and in the numpy batch alike,
and both are deterministic functions of time (the noise of a seed), so a
run is reproducible bit for bit.

* :class:`OceanCurrent_`: earth-fixed water velocity (NED, m/s), a
  constant part plus a slowly varying sinusoid on each axis; it feeds the
  ``current`` input of :class:`aurv_drake.model.plant.Vehicle3D_`.  The paper
  has no current.
* :class:`MeasurementNoise_`: adds zero-mean noise to selected entries
  of a vector signal.  The noise is a sum of ``components`` sinusoids with
  frequencies spread uniformly over ``(0, bandwidth_hz]`` and random phases
  (a standard spectral representation of stationary Gaussian noise,
  Shinozuka & Deodatis 1991); each has amplitude ``std * sqrt(2 /
  components)`` so the signal has the requested standard deviation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pydrake.systems.framework import BasicVector_, LeafSystem_

from aurv_drake.model.ops import DRAKE
from aurv_drake.model.leaf import template_system

__all__ = ["CurrentSettings", "NoiseSettings", "OceanCurrent_", "OceanCurrent", "ocean_current",
           "MeasurementNoise_", "MeasurementNoise", "measurement_noise"]


@dataclass(frozen=True)
class CurrentSettings:
    """Ocean current, NED components [m/s].

    ``constant`` plus ``amplitude[i] * sin(2π t / period_s + phase[i])``.
    """

    constant: tuple[float, float, float] = (0.0, 0.0, 0.0)
    amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    period_s: float = 300.0
    phase: tuple[float, float, float] = (0.0, math.pi / 2, 0.0)

    def __post_init__(self):
        for name in ("constant", "amplitude", "phase"):
            value = getattr(self, name)
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ValueError(f"CurrentSettings.{name} must be 3 finite numbers, got {value!r}")
        speed = math.sqrt(sum(c * c for c in self.constant)) + math.sqrt(sum(a * a for a in self.amplitude))
        if speed > 1.5:
            raise ValueError(f"CurrentSettings: peak current {speed:.2f} m/s exceeds 1.5 m/s "
                             "(the vehicle moves at 2 m/s)")
        if not (self.period_s > 0 and math.isfinite(self.period_s)):
            raise ValueError(f"CurrentSettings.period_s must be > 0, got {self.period_s!r}")


@dataclass(frozen=True)
class NoiseSettings:
    """Band-limited measurement noise on named entries of a signal."""

    std: tuple[float, ...]
    indices: tuple[int, ...]
    bandwidth_hz: float = 1.0
    components: int = 16
    seed: int = 0

    def __post_init__(self):
        if len(self.std) != len(self.indices):
            raise ValueError("NoiseSettings.std and NoiseSettings.indices must have the same length")
        if any(not (s >= 0 and math.isfinite(s)) for s in self.std):
            raise ValueError(f"NoiseSettings.std must be finite and >= 0, got {self.std!r}")
        if not (0 < self.bandwidth_hz <= 50):
            raise ValueError(f"NoiseSettings.bandwidth_hz must be in (0, 50], got {self.bandwidth_hz!r}")
        if not (1 <= self.components <= 256):
            raise ValueError(f"NoiseSettings.components must be in [1, 256], got {self.components!r}")


@template_system("OceanCurrent_")
def OceanCurrent_(T):  # noqa: N802
    """Earth-fixed current [m/s] as a function of time: output ``current`` (3, NED).

    Constructor: ``OceanCurrent(settings)`` (a :class:`CurrentSettings`).
    Numeric parameter 0: [constant (3), amplitude (3), phase (3), ω = 2π/period].
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, settings: CurrentSettings, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._init = (settings,)
            self.parameter_names = {0: ("c_x", "c_y", "c_z", "a_x", "a_y", "a_z", "phase_x", "phase_y", "phase_z",
                                        "omega")}
            self.DeclareNumericParameter(BasicVector_[T](
                list(settings.constant) + list(settings.amplitude) + list(settings.phase)
                + [2 * math.pi / settings.period_s]))
            self.DeclareVectorOutputPort("current", 3, self._calc, prerequisites_of_calc={self.time_ticket()})
            self.description = "ocean current (constant + slowly varying)"

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def _calc(self, context, output):
            values = context.get_numeric_parameter(0).CopyToVector()
            t, omega = context.get_time(), values[9]
            output.SetFromVector(np.array([values[i] + values[3 + i] * DRAKE.sin(omega * t + values[6 + i])
                                           for i in range(3)]))

    return Impl


OceanCurrent = OceanCurrent_[None]


def ocean_current(settings: CurrentSettings, name: str = "current"):
    """An :class:`OceanCurrent` named ``name``."""
    system = OceanCurrent(settings)
    system.set_name(name)
    return system


@template_system("MeasurementNoise_")
def MeasurementNoise_(T):  # noqa: N802
    """Pass-through of ``clean`` (``size``) with noise added on ``settings.indices`` (output ``measured``).

    Constructor: ``MeasurementNoise(settings, size)``.  The frequencies and
    phases are drawn once from ``settings.seed`` (module docstring), so the
    noise is a deterministic function of time; numeric parameter 0 holds the
    standard deviations of the noisy entries.
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, settings: NoiseSettings, size: int, converter=None):
            LeafSystem_[T].__init__(self, converter)
            for index in settings.indices:
                if not 0 <= index < size:
                    raise ValueError(f"NoiseSettings.indices entry {index} outside [0, {size})")
            self._init = (settings, int(size))
            rng = np.random.default_rng(settings.seed)
            k = settings.components
            self._frequencies = 2 * math.pi * settings.bandwidth_hz * (np.arange(k) + rng.uniform(size=k)) / k
            self._phases = rng.uniform(0, 2 * math.pi, size=(len(settings.indices), k))
            self._amplitude = math.sqrt(2.0 / k)
            self.parameter_names = {0: tuple(f"std_{i}" for i in settings.indices)}
            self.DeclareNumericParameter(BasicVector_[T](list(settings.std)))
            self.DeclareVectorInputPort("clean", int(size))
            self.DeclareVectorOutputPort("measured", int(size), self._calc)
            self.description = "band-limited measurement noise (sum of sinusoids)"

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def _calc(self, context, output):
            settings, size = self._init
            std = context.get_numeric_parameter(0).CopyToVector()
            clean = self.get_input_port(0).Eval(context)
            t = context.get_time()
            noisy = {index: j for j, index in enumerate(settings.indices)}
            measured = []
            for i in range(size):
                value = clean[i]
                if i in noisy:
                    j = noisy[i]
                    value = value + std[j] * self._amplitude * sum(
                        DRAKE.sin(float(self._frequencies[m]) * t + float(self._phases[j][m]))
                        for m in range(settings.components))
                measured.append(value)
            output.SetFromVector(np.array(measured))

    return Impl


MeasurementNoise = MeasurementNoise_[None]


def measurement_noise(settings: NoiseSettings, size: int, name: str = "sensor_noise"):
    """A :class:`MeasurementNoise` named ``name``."""
    system = MeasurementNoise(settings, size)
    system.set_name(name)
    return system
