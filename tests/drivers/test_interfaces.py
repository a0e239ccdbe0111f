"""The driver contract, exercised through a small real implementation (tests/doubles.py)."""

from __future__ import annotations

import numpy as np
import pytest

from drivers import (
    AmplifierSpec,
    AnalogOutput,
    DeviceFault,
    LimitError,
    OutputMode,
    OutputSetup,
    SampleStatus,
    SensorSettings,
)
from tests.doubles import FaultyAmplifier, MemoryOutput, StageSensor

RATE_HZ = 100_000.0


def finite_setup(n: int, channels: tuple[str, ...] = ("ao0",)) -> OutputSetup:
    return OutputSetup(channels, RATE_HZ, OutputMode.FINITE, samples_per_channel=n)


def test_an_incomplete_device_cannot_be_made() -> None:
    class HalfOutput(AnalogOutput):  # no methods implemented
        pass

    with pytest.raises(TypeError):
        HalfOutput()  # type: ignore[abstract]


def test_output_refuses_unknown_channel_and_excess_rate() -> None:
    ao = MemoryOutput()
    with pytest.raises(LimitError, match=r"ao7.*allowed: ao0, ao1"):
        ao.configure(finite_setup(10, ("ao7",)))
    with pytest.raises(LimitError, match="2e\\+06 Hz"):
        ao.configure(OutputSetup(("ao0",), 2e6))


def test_out_of_range_write_outputs_nothing() -> None:
    ao = MemoryOutput()
    ao.configure(finite_setup(3))
    with pytest.raises(LimitError, match=r"10\.5 V is outside the output range \[-10, 10\] V"):
        ao.write(np.array([0.0, 10.5, 1.0]))
    ao.start()
    ao.wait_until_done(timeout_s=1.0)
    assert ao.emitted == []


def test_drive_idle_ramps_to_zero_within_the_slew_limit() -> None:
    with MemoryOutput() as ao:
        ao.configure(finite_setup(1))
        ao.write(np.array([5.0]))
        ao.start()
        ao.wait_until_done(timeout_s=1.0)
        ao.drive_idle(max_slew_v_per_s=1e4)  # 0.1 V per sample at 100 kS/s
        ramp = np.concatenate([b[0] for b in ao.emitted])
    assert ramp[-1] == 0.0
    assert np.max(np.abs(np.diff(ramp))) <= 0.1 + 1e-12
    assert ramp.size == 1 + 50


def test_sensor_blocks_are_timed_on_the_drive_timebase() -> None:
    ao = MemoryOutput()
    sensor = StageSensor(ao, m_per_v=1e-6)
    assert sensor.configure(SensorSettings(rate_hz=10_000.0, range_m=20e-6)).rate_hz == 10_000.0
    ao.configure(finite_setup(1000))
    ao.write(np.linspace(0.0, 9.99, 1000))  # 10 ms ramp
    sensor.start()
    ao.start()
    ao.wait_until_done(timeout_s=1.0)
    first = sensor.read(timeout_s=0.1)
    assert len(first) == 100
    assert first.dt_s == pytest.approx(1e-4)
    assert first.first_index == 0
    # sample i at t = i * 0.1 ms sees the ramp value of that instant
    np.testing.assert_allclose(first.displacement_m, 1e-6 * 9.99 / 999 * 10 * np.arange(100))
    assert np.all(first.status == SampleStatus.VALID)
    assert len(sensor.read(timeout_s=0.1)) == 0


def test_sensor_flags_out_of_range() -> None:
    ao = MemoryOutput()
    sensor = StageSensor(ao, m_per_v=2e-6)  # 10 V -> 20 um, beyond +-10 um
    ao.configure(finite_setup(10))
    ao.write(np.full(10, 9.0))
    sensor.start()
    ao.start()
    ao.wait_until_done(timeout_s=1.0)
    block = sensor.read(timeout_s=0.1)
    assert np.all(block.status == SampleStatus.OUT_OF_RANGE)


def test_amplifier_fault_refuses_enable() -> None:
    spec = AmplifierSpec(20.0, -10, 10, 0, 200, 0.2, 0.05, 6e-9, 2e5)
    amp = FaultyAmplifier(spec)
    amp.enable()
    assert amp.enabled and amp.fault is None
    amp.inject("over-current")
    with pytest.raises(DeviceFault, match="over-current"):
        amp.enable()
