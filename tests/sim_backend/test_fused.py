"""The fused loops (`sim_backend.kernels.spa_rotor`, `bench_chain`) give the numbers of the
stages run one after the other: SPA response (faults, resonance, stroke), `Rotor.advance`,
`analyse_cycles`; on the bench also the amplifier (slew, bandwidth) and the sensor's
bandwidth. Drives and loads span the motion modes; creep and hysteresis on and off."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from drivers.types import AmplifierSpec
from labrig.analysis import StepSummary, analyse_cycles
from labrig.simulation import (
    LOSS_TOLERANCE,
    _FusedRun,
    cycle_steps,
    simulate,
    simulate_cycles,
)
from labrig.waveforms import MAX_SAMPLES, PowerDrive, SawtoothDrive, Waveform
from sim_backend.bench import SensorModel, SimBench
from sim_backend.physics import FrictionParams, Rotor, Trajectory, phi0_rad
from sim_backend.physics.spa import SpaResponse

RATE_HZ = 1e6
# creep and hysteresis of a PZT shear plate (PI's piezo tutorial, see piezo_faults)
FAULTY: dict[str, Any] = {"spa_creep_fraction_per_decade": 0.02, "spa_hysteresis_fraction": 0.12}
CASES: dict[str, tuple[FrictionParams, Waveform]] = {
    "n16 0 g (stick-slip-shoot)": (FrictionParams(), PowerDrive(100.0, 500.0, 16, 1e-3, 20e-6)),
    "n10 1 g": (
        FrictionParams(load_kg=1e-3),
        PowerDrive(100.0, 500.0, 10, 1e-3, 20e-6),
    ),
    "n4 1 g backward (stick-shoot)": (
        FrictionParams(load_kg=1e-3),
        PowerDrive(100.0, 500.0, 4, 1e-3, 20e-6, "backward"),
    ),
    "saw-tooth 1.5 g (stick-slip)": (
        FrictionParams(load_kg=1.5e-3),
        SawtoothDrive(100.0, 500.0, 0.99),
    ),
    "n16 0 g, creep and hysteresis": (
        FrictionParams(**FAULTY),
        PowerDrive(100.0, 500.0, 16, 1e-3, 20e-6),
    ),
    "n8 0.5 g, hysteresis, no resonance": (
        FrictionParams(load_kg=0.5e-3, spa_resonance_hz=0.0, spa_hysteresis_fraction=0.1),
        PowerDrive(100.0, 500.0, 8, 1e-3, 20e-6),
    ),
    "n2 at 5 kHz, 1 g, creep": (
        FrictionParams(load_kg=1e-3, spa_creep_fraction_per_decade=0.02),
        PowerDrive(60.0, 5000.0, 2, 150e-6, 20e-6),
    ),
    "saw-tooth at 20 kHz (slip-slip)": (FrictionParams(), SawtoothDrive(100.0, 20e3, 0.5)),
}


def unfused(params: FrictionParams, drive: Waveform, cycles: int) -> tuple[Trajectory, StepSummary]:
    """The stages one after the other, as `simulate` ran them before they were fused."""
    volts = drive.samples(RATE_HZ, cycles)
    trajectory = Rotor(params, RATE_HZ).advance(SpaResponse(params, RATE_HZ)(volts))
    summary = analyse_cycles(
        trajectory.angle_rad,
        RATE_HZ,
        period_samples=drive.period_samples(RATE_HZ),
        rise_samples=round(drive.rise_s * RATE_HZ),
        stuck=trajectory.stuck,
        direction=1 if drive.direction == "forward" else -1,
        lag_samples=1,
        loss_tolerance_rad=LOSS_TOLERANCE * phi0_rad(params, drive.amplitude_v),
    )
    return trajectory, summary


def same_cycles(fused: list, reference: StepSummary) -> None:
    """Index, start and mode exactly; the angles to rounding."""
    assert len(fused) == len(reference.cycles)
    for got, want in zip(fused, reference.cycles, strict=True):
        assert (got.index, got.start_s, got.mode) == (want.index, want.start_s, want.mode)
        for name in ("step_rad", "overshoot_rad", "loss_rad"):
            assert getattr(got, name) == pytest.approx(getattr(want, name), rel=1e-12, abs=1e-18)


@pytest.mark.parametrize("case", CASES)
def test_simulate_equals_the_stages_one_after_the_other(case: str) -> None:
    params, drive = CASES[case]
    run = simulate(params, drive, RATE_HZ, 6)
    trajectory, summary = unfused(params, drive, 6)
    np.testing.assert_allclose(run.trajectory.angle_rad, trajectory.angle_rad, rtol=1e-12)
    np.testing.assert_allclose(
        run.trajectory.velocity_rad_s, trajectory.velocity_rad_s, rtol=1e-12, atol=1e-12
    )
    np.testing.assert_array_equal(run.trajectory.stuck, trajectory.stuck)
    same_cycles(list(run.summary.cycles), summary)


def test_the_cases_span_the_motion_modes() -> None:
    """Else the fused cycle analysis would not be checked on every branch of its mode."""
    modes = {c.mode for p, d in CASES.values() for c in simulate(p, d, RATE_HZ, 3).summary.cycles}
    assert {"stick-shoot", "stick-slip-shoot", "stick-slip", "slip-slip"} <= modes


@pytest.mark.parametrize("chunk_samples", [1, 7, 1999, 2001, 1 << 20])
@pytest.mark.parametrize("case", ["n16 0 g, creep and hysteresis", "saw-tooth 1.5 g (stick-slip)"])
def test_streamed_cycles_do_not_depend_on_the_chunks(case: str, chunk_samples: int) -> None:
    params, drive = CASES[case]
    _, summary = unfused(params, drive, 5)
    streamed = list(simulate_cycles(params, drive, RATE_HZ, 5, chunk_samples=chunk_samples))
    same_cycles(streamed, summary)


@pytest.mark.parametrize("case", CASES)
def test_cycle_steps_are_the_steps_of_simulate(case: str) -> None:
    params, drive = CASES[case]
    steps = cycle_steps(params, drive, RATE_HZ, 6)
    assert steps.shape == (6,) and steps.dtype == np.float64
    np.testing.assert_allclose(steps, unfused(params, drive, 6)[1].steps_rad, rtol=1e-12)


def test_cycle_steps_run_past_the_cap_on_samples_built_at_once() -> None:
    """A 50 Hz drive at 1 MS/s: 501 periods are 1.002e7 samples, more than `simulate` keeps;
    the steps settle to the steady step a short run gives (the rotor starts from rest)."""
    drive = PowerDrive(100.0, 50.0, 10, 1e-3, 20e-6)
    cycles = MAX_SAMPLES // drive.period_samples(RATE_HZ) + 1
    steps = cycle_steps(FrictionParams(load_kg=1e-3), drive, RATE_HZ, cycles)
    short = cycle_steps(FrictionParams(load_kg=1e-3), drive, RATE_HZ, 4)
    assert steps.size == cycles
    np.testing.assert_allclose(steps[1:-1], short[2], rtol=1e-9)


def test_a_run_refuses_samples_past_its_end() -> None:
    """The loop closes its last cycle at the run's last sample; asked for more, its stretch
    would be empty and it would spin forever (found in review), so the run refuses."""
    params, drive = CASES["n10 1 g"]
    run = _FusedRun(params, drive, RATE_HZ, 2)
    run.advance(run.total - 3, keep=False)
    with pytest.raises(ValueError, match="4 samples asked, 3 left"):
        run.advance(4, keep=False)
    _, rows = run.advance(3, keep=False)
    assert rows.shape[0] == 1 and run.done == run.total  # the last cycle, closed at the end


def bench(params: FrictionParams) -> SimBench:
    """An MX200 (gain 20, 0–200 V, 0.2 A peak, 200 kHz) into a 30 nF stack: slews at most
    6.7 V/µs; a capaNCDT 6200 with its 20 kHz bandwidth at 100 kS/s."""
    sensor = SensorModel("analog", 100e3, 2e-3, 3e-3, 30e-9, 20e3)
    amplifier = AmplifierSpec(20.0, -10.0, 10.0, 0.0, 200.0, 0.2, 0.05, 30e-9, 200e3)
    return SimBench(params, amplifier, sensor, rate_hz=RATE_HZ)


@pytest.mark.parametrize("faults", [False, True])
def test_bench_chain_equals_its_devices_one_after_the_other(faults: bool) -> None:
    """DAQ volts of a drive whose return (150 V in 20 µs) is faster than the amplifier can
    slew, blocks of uneven size, and the amplifier switched off for one block."""
    params = FrictionParams(load_kg=0.5e-3, **(FAULTY if faults else {}))
    daq_v = PowerDrive(150.0, 500.0, 12, 1e-3, 20e-6).samples(RATE_HZ, 4) / 20.0
    fused, staged = bench(params), bench(params)
    start = 0
    for k, size in enumerate([1, 999, 3001, 2500, 1499]):
        block = daq_v[start : start + size]
        start += size
        fused.amp.enabled = staged.amp.enabled = k != 3
        sheet_m = fused._chain(block)
        spa_v = staged.amp.output(block)
        angle = staged.rotor.advance(staged.spa(spa_v)).angle_rad
        np.testing.assert_allclose(sheet_m, staged.sensor.front_end(angle), rtol=1e-12)
        assert fused.spa_v == pytest.approx(float(spa_v[-1]), rel=1e-12)
    assert fused.amp.slew.limited_samples == staged.amp.slew.limited_samples > 0
    for got, want in zip(
        dataclasses.astuple(fused.rotor.state), dataclasses.astuple(staged.rotor.state), strict=True
    ):
        assert got == pytest.approx(want, rel=1e-12, abs=1e-18)
    assert fused.amp.low_pass.level == pytest.approx(staged.amp.low_pass.level, rel=1e-12)
    assert fused.sensor.low_pass.level == pytest.approx(staged.sensor.low_pass.level, rel=1e-12)


def test_labrig_simulate_streams_a_run_past_the_cap(capsys: pytest.CaptureFixture[str]) -> None:
    """1.002e7 samples (`simulate` keeps at most 1e7): every cycle printed, then the mean."""
    from labrig.cli.main import main

    argv = ["--frequency-hz", "50", "--n", "10", "--load-g", "1", "--cycles", "501"]
    assert main(["simulate", *argv]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line.split() for line in lines if line[:5].strip().isdigit()]
    assert [int(r[0]) for r in rows] == list(range(501))
    assert len({r[-1] for r in rows}) == 1 and lines[-1].startswith("mean step")  # steady


@pytest.mark.parametrize("output", ["analog", "digital"])
def test_sensor_readout_quantises_as_numpy_rounds(output: str) -> None:
    """The capaNCDT's readout in the loop against numpy's clip/round (half to even) of the
    same readings: across the range, past both ends, and on exact half-codes."""
    from sim_backend import kernels

    range_m = 2e-3
    codes = 2**15 if output == "analog" else 0xFFFFFF  # full scale: 10 V of ±10 V, or 24 bit
    halves = (np.arange(0, 40) + 0.5) / codes * range_m  # ties between two codes
    readings = np.concatenate([np.linspace(-1e-4, range_m + 1e-4, 1001), halves])
    raw, measured = np.empty(readings.size, np.int32), np.empty(readings.size)
    status = np.empty(readings.size, np.uint8)
    kernels.sensor_readout(readings, range_m, output == "analog", 1, 0, raw, measured, status)
    clipped = np.clip(readings, 0.0, range_m)
    if output == "analog":
        want_raw = np.round(clipped / range_m * 10.0 / (20.0 / 2**16)).astype(np.int32)
        want_m = want_raw * (20.0 / 2**16) / 10.0 * range_m
    else:
        want_raw = np.round(clipped / range_m * 0xFFFFFF).astype(np.int32)
        want_m = want_raw / 0xFFFFFF * range_m
    np.testing.assert_array_equal(raw, want_raw)
    np.testing.assert_array_equal(measured, want_m)
    np.testing.assert_array_equal(status, (readings < 0) | (readings > range_m))
