"""The amplifier prediction that preflight relies on: gain, clipping, slew and current."""

from __future__ import annotations

import numpy as np
import pytest

from drivers import AmplifierSpec
from drivers.amplifier_model import predict

RATE_HZ = 1_000_000.0


def spec(peak_current_a: float = 0.2, capacitance_f: float = 10e-9) -> AmplifierSpec:
    return AmplifierSpec(20.0, -10.0, 10.0, 0.0, 200.0, peak_current_a, 0.05, capacitance_f, 2e5)


def sawtooth(amplitude_v: float, rise_s: float, return_s: float) -> np.ndarray:
    rise = np.linspace(0.0, amplitude_v, int(rise_s * RATE_HZ), endpoint=False)
    fall = np.linspace(amplitude_v, 0.0, int(return_s * RATE_HZ), endpoint=False)
    return np.concatenate([rise, fall])


def test_gain_and_clipping() -> None:
    slow_rate_hz = 1000.0  # slow enough that the current limit plays no part
    out = predict(spec(), np.array([0.0, 5.0, 11.0, -1.0]), slow_rate_hz)
    assert out.clipped_samples == 2
    assert out.output_v[1] == 100.0
    assert out.output_v.max() <= 200.0 and out.output_v.min() >= 0.0


def test_peak_current_of_a_fast_edge() -> None:
    # HARDWARE.md worked example: 10 nF, 200 V in 2 us needs 1 A peak.
    edge = sawtooth(10.0, 98e-6, 2e-6)  # 200 V at the output
    out = predict(spec(peak_current_a=2.0), edge, RATE_HZ)
    assert out.peak_current_a == pytest.approx(1.0, rel=1e-9)
    assert out.slew_limited_samples == 0


def test_rms_current_matches_the_sawtooth_formula() -> None:
    # I_rms = C dV sqrt(f (1/T_rise + 1/t_return)) for a periodic saw-tooth.
    rise_s, return_s = 1.9e-3, 100e-6
    wave = sawtooth(5.0, rise_s, return_s)  # 100 V, 500 Hz
    out = predict(spec(), wave, RATE_HZ)
    expected = 10e-9 * 100.0 * np.sqrt(500.0 * (1 / rise_s + 1 / return_s))
    assert out.rms_current_a == pytest.approx(expected, rel=1e-3)


def test_current_limit_stretches_the_return_edge() -> None:
    # 0.1 A into 10 nF: 1e7 V/s, so a 100 V return takes 10 us however fast it is asked.
    wave = np.concatenate([np.full(5, 5.0), np.zeros(20)])
    out = predict(spec(peak_current_a=0.1), wave, RATE_HZ)
    falling = np.flatnonzero((out.output_v > 0) & (out.output_v < 100))
    assert falling.size == 9  # 10 us edge: 9 intermediate samples at 1 MS/s
    assert np.max(np.abs(np.diff(out.output_v))) == pytest.approx(10.0)
    assert out.slew_limited_samples == 9  # the last 10 V step is exactly at the limit
