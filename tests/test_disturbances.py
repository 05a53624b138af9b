"""Disturbance systems: values, statistics, determinism, parameters in the Context, validation."""

import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from aurv_drake.fast.compiled import compile_loop
from aurv_drake.loops.diagrams import ScenarioLoop
from aurv_drake.model.disturbances import CurrentSettings, NoiseSettings, measurement_noise, ocean_current


def _current_at(system, t, context=None):
    context = context or system.CreateDefaultContext()
    context.SetTime(t)
    return system.GetOutputPort("current").Eval(context)


def test_current_values():
    system = ocean_current(CurrentSettings(constant=(0.2, -0.1, 0.0), amplitude=(0.1, 0.0, 0.02),
                                           period_s=100.0, phase=(0.0, 0.0, math.pi / 2)))
    assert system.get_name() == "current" and system.num_input_ports() == 0
    out = _current_at(system, 25.0)
    np.testing.assert_allclose([float(v) for v in out], [0.3, -0.1, 0.0], atol=1e-12)
    # The settings are numeric parameters: another constant part in the Context shifts the current by it.
    context = system.CreateDefaultContext()
    values = context.get_numeric_parameter(0).CopyToVector()
    values[:3] = [0.0, 0.1, -0.05]
    context.get_mutable_numeric_parameter(0).SetFromVector(values)
    np.testing.assert_allclose(_current_at(system, 25.0, context), [0.1, 0.1, -0.05], atol=1e-12)


def _noise_samples(settings, size, t, clean):
    """``measured`` of the noise system at the sample times ``t`` (compiled to numpy, aurv_drake.fast.compiled),
    its ``clean`` input held by a constant source; and the system itself."""
    builder = DiagramBuilder()
    noise = builder.AddNamedSystem("sensor_noise", measurement_noise(settings, size=size))
    source = builder.AddNamedSystem("clean", ConstantVectorSource(np.asarray(clean, dtype=float)))
    builder.Connect(source.get_output_port(), noise.GetInputPort("clean"))
    compiled = compile_loop(ScenarioLoop(None, builder.Build(), {"sensor_noise": noise}, {}),
                            ports=("sensor_noise.measured",))
    return compiled.outputs(t, np.zeros(0))["sensor_noise.measured"], noise


def test_noise_statistics_and_determinism():
    settings = NoiseSettings(std=(0.1, 0.02), indices=(0, 2), bandwidth_hz=1.0, components=32, seed=3)
    t = np.linspace(0, 2000, 200001)
    measured, system = _noise_samples(settings, 3, t, [0.0, 1.0, 0.0])
    assert measured.shape == (3, t.size)
    assert np.std(measured[0]) == pytest.approx(0.1, rel=0.1)
    assert np.std(measured[2]) == pytest.approx(0.02, rel=0.1)
    assert abs(np.mean(measured[0])) < 0.01
    np.testing.assert_array_equal(measured[1], 1.0)  # untouched entry
    # The compiled samples are the system's own output (a float Context at a few times).
    context = system.CreateDefaultContext()
    system.GetInputPort("clean").FixValue(context, [0.0, 1.0, 0.0])
    for k in (0, 1, 12345, 200000):
        context.SetTime(t[k])
        np.testing.assert_allclose(system.GetOutputPort("measured").Eval(context), measured[:, k],
                                   rtol=1e-12, atol=1e-15)
    # The standard deviations are numeric parameters: doubling one in the Context doubles that noise.
    context.SetTime(t[12345])
    context.get_mutable_numeric_parameter(0).SetFromVector([0.2, 0.02])
    np.testing.assert_allclose(system.GetOutputPort("measured").Eval(context),
                               [2.0 * measured[0, 12345], 1.0, measured[2, 12345]], rtol=1e-12, atol=1e-15)
    again, _ = _noise_samples(settings, 3, t, [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(measured[0], again[0])
    other, _ = _noise_samples(NoiseSettings(std=(0.1, 0.02), indices=(0, 2), seed=4), 3, t, [0.0, 1.0, 0.0])
    assert not np.allclose(other[0], measured[0])


def test_validation_messages():
    with pytest.raises(ValueError, match="peak current"):
        CurrentSettings(constant=(2.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="NoiseSettings.std"):
        NoiseSettings(std=(-1.0,), indices=(0,))
    with pytest.raises(ValueError, match="indices entry 5"):
        measurement_noise(NoiseSettings(std=(1.0,), indices=(5,)), size=3)
