"""The measured-mode classifier against the simulator's own mode (issue 15.7), on the simulated
rig: the Fig. 10 sweep's 72 points and a second sweep at other loads and preloads.

The simulator labels a cycle from the rotor's own state (stuck or not at the end of the rise,
any backward travel); the run's classifier sees only the sensor's noisy samples, and decides
a run's slip at T1 from the ensemble average of its 20 cycles (the lag at T1 above 3 sigma of
its noise, 1.5 µrad here). They must agree wherever |n − n*| > 1, and for step losses above
the loss floor the analysis draws (3 sigma of the smoothed peak, at least 2 % of φ0); "near
n* (not resolved)" is allowed only within 1 of n* or where the slip starts in the last
`NEAR_SHARE` of the rise, never a wrong label (docs/physics.md, "The measured mode and its
noise floor").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drivers.types import SampleBlock, SampleStatus
from labrig.analysis import analyse_cycles
from labrig.analysis.measured import CycleTiming, MeasuredCycles
from labrig.analysis.steps import NEAR_N_STAR
from labrig.config import load_rig
from labrig.engine import Engine, PointResult
from labrig.rig import build_rig
from labrig.sequence import load_sequence
from labrig.simulation import simulate
from sim_backend.physics import SPA_DELAY_SAMPLES
from sim_backend.physics.analytic import critical_n

ROOT = Path(__file__).resolve().parents[2]
FIG10 = ROOT / "configs" / "sequences" / "paper-fig10.toml"
# slip starting later than this share of the rise may be "near n*": its lag by T1, 4 µrad
# at 96.9 % (0.25 g, 0.05 N, n = 12), is below 3 sigma of 20 cycles' ensemble (4.6 µrad)
NEAR_SHARE = 0.965


def sensor_loss_floor_rad(phi0_rad: float) -> float:
    """The smallest loss the run's analysis reports: 3 sigma of the angle smoothed over 10
    samples (100 µs at 100 kS/s), the sample's sigma being the sim sensor's 30 nm noise and
    its 61 nm AI step (20 V / 2^16 over 10 V = 2 mm), at the 3 mm sheet radius; at least
    2 % of φ0 (labrig.analysis.measured)."""
    sample_m = math.hypot(30e-9, 2e-3 / 10 * 20 / 2**16 / math.sqrt(12))
    return max(3 * sample_m / 3e-3 / math.sqrt(10), 0.02 * phi0_rad)


def simulator_mode(result: PointResult) -> str:
    """The simulator's mode of the point (its last of 3 cycles), with step losses below the
    sensor's loss floor not counted as losses (the simulator counts any above 0.1 % of φ0)."""
    plan = result.plan
    assert plan.params is not None
    run = simulate(plan.params, plan.drive, 1e6, 3)
    summary = analyse_cycles(
        run.trajectory.angle_rad,
        1e6,
        period_samples=plan.drive.period_samples(1e6),
        rise_samples=round(plan.drive.rise_s * 1e6),
        stuck=run.trajectory.stuck,
        lag_samples=math.floor(SPA_DELAY_SAMPLES),
        loss_tolerance_rad=sensor_loss_floor_rad(plan.timing.phi0_rad),
    )
    return summary.cycles[-1].mode


def sweep(tmp_path: Path, text: str) -> list[PointResult]:
    path = tmp_path / "sweep.toml"
    path.write_text(text, encoding="utf-8")
    engine = Engine(build_rig(load_rig(None)), load_sequence(path))
    return engine.run()


def disagreements(results: list[PointResult]) -> list[str]:
    """Points whose measured mode is neither the simulator's nor an allowed "near n*"."""
    wrong = []
    for r in results:
        measured, simulated = r.summary.mode, simulator_mode(r)
        onset, params, drive = r.plan.timing.slip_onset_share, r.plan.params, r.plan.drive
        assert params is not None
        n_star = critical_n(params, drive.amplitude_v, drive.rise_s)
        late = onset is not None and onset >= NEAR_SHARE
        close = abs(float(r.plan.point.swept["n"]) - n_star) <= 1
        near = (late or close) and simulated == "stick-slip-shoot"
        if measured != simulated and not (near and measured == NEAR_N_STAR):
            wrong.append(f"{dict(r.plan.point.swept)}: measured {measured}, simulated "
                         f"{simulated}, slip onset {onset}")  # fmt: skip
    return wrong


@pytest.fixture(scope="module")
def fig10(tmp_path_factory: pytest.TempPathFactory) -> list[PointResult]:
    text = FIG10.read_text(encoding="utf-8").replace('rig = "../sim.toml"', "")
    return sweep(tmp_path_factory.mktemp("fig10"), text)


def test_the_72_points_of_fig_10_agree_with_the_simulator(fig10: list[PointResult]) -> None:
    assert len(fig10) == 72 and all(r.summary.count == 20 for r in fig10)
    # n < 2 is outside the lag rule: the ramp's corner slips at t = 0, and the rotor re-sticks
    # behind the SPA, so its lag at T1 is an early slip's, not a slip at T1
    checked = [r for r in fig10 if float(r.plan.point.swept["n"]) >= 2]
    assert disagreements(checked) == []


def test_near_n_star_is_said_only_where_the_slip_starts_late_in_the_rise(
    fig10: list[PointResult],
) -> None:
    near = {
        (float(r.plan.point.swept["load_kg"]) * 1e3, float(r.plan.point.swept["n"]))
        for r in fig10
        if r.summary.mode == NEAR_N_STAR
    }
    # n* = 14.5, 9.4, 6.8, 5.0 at 0, 0.5, 1, 1.5 g: the first n past each, whose slip starts
    # after 98.5 % of the rise and lags 0.3-2.4 µrad (1.5 g n = 5, from 99.3 %, lags 5.5
    # µrad: resolved); n = 16 at 0 g was labelled "stick-shoot" (issue 15.7), and 0 g n = 18,
    # 20, 0.5 g n = 12, 1 g n = 8 "near n*" before the ensemble average (session 4)
    assert near <= {(0.0, 16.0), (0.5, 10.0), (1.0, 7.0), (1.5, 5.0)}
    assert (0.0, 16.0) in near
    resolved = {(0.0, 18.0), (0.0, 20.0), (0.5, 12.0), (1.0, 8.0)}
    assert all(
        r.summary.mode == "stick-slip-shoot"
        for r in fig10
        if (float(r.plan.point.swept["load_kg"]) * 1e3, float(r.plan.point.swept["n"])) in resolved
    )


def test_a_second_sweep_at_other_loads_and_preloads_agrees(tmp_path: Path) -> None:
    results = sweep(
        tmp_path,
        "[drive]\nn = 4\n[run]\ncycles = 20\n[sweep]\nmode = 'grid'\n"
        "load_kg = [0.25e-3, 0.75e-3]\npreload_n = [0.05, 0.07]\nn = [2, 4, 8, 12, 16, 20]\n",
    )
    assert len(results) == 24
    assert disagreements(results) == []


def synthetic_run(lag_rad: float, cycles: int, seed: int = 1) -> MeasuredCycles:
    """A power drive's rotor (n = 8, φ0 = 117 µrad, 500 Hz, T1 = 1 ms) that reaches φ0 less
    ``lag_rad`` at T1 and rests there, seen by a 100 kS/s sensor with the paper bench's
    11.6 µrad of white noise a sample, read a sample late (as a sensor lag would be), where
    the rotor rests."""
    phi0, period, rise, rate = 117e-6, 2e-3, 1e-3, 100e3
    analysis = MeasuredCycles(CycleTiming(period, rise, 1.02e-3, 1, phi0, 1.0, 1 / rate))
    t = np.arange(round((cycles + 2) * period * rate)) / rate
    k, phase = np.floor(t / period) - 1, np.mod(t, period)
    rise_share = np.clip(phase / rise, 0.0, 1.0) ** 8
    angle = np.where(k < 0, 0.0, np.clip(k, 0, cycles) * (phi0 - lag_rad))
    angle += np.where((k >= 0) & (k < cycles), rise_share * (phi0 - lag_rad), 0.0)
    angle += np.random.default_rng(seed).normal(0.0, 11.6e-6, t.size)
    for c in range(cycles):
        analysis.add_cycle((c + 1) * period)
    status = np.full(t.size, SampleStatus.VALID, dtype=np.uint8)
    analysis.add_block(SampleBlock(0.0, 1 / rate, 0, angle, status))
    return analysis


def resolved(lag_rad: float, cycles: int) -> int:
    """Of 20 noise realisations, how many runs read "stick-slip-shoot"."""
    return sum(
        synthetic_run(lag_rad, cycles, seed).summary().mode == "stick-slip-shoot"
        for seed in range(20)
    )


def test_the_ensemble_average_resolves_a_lag_below_one_cycles_noise() -> None:
    """A 6 µrad lag at T1 is under one cycle's floor (10 % of φ0 = 11.7 µrad; its noise is
    11.6 µrad·√(1/3 + 1/39) = 7 µrad), so most cycles read "stick-shoot"; the mean of 20
    cycles has 7/√20 = 1.55 µrad of noise, estimated from the rest windows, and the run
    reads "stick-slip-shoot" above 3 sigma (4.6 µrad): 6 µrad is 3.9 sigma, resolved in ~80 %
    of runs; no lag in ~0.1 %."""
    lagging = synthetic_run(6e-6, 20)
    assert lagging.summary().stats.mode == "stick-shoot"  # most cycles; noise makes some slip
    mean_rad, noise_rad = lagging.ensemble_lag_rad
    # from the rest windows' spread; the few cycles read as losses are not in the mean
    expected_rad = 11.6e-6 * math.sqrt(1 / 3 + 1 / 39) / math.sqrt(20)
    assert noise_rad == pytest.approx(expected_rad, rel=0.2)
    assert mean_rad == pytest.approx(6e-6, abs=3 * noise_rad)
    assert resolved(0.0, 20) <= 1
    assert resolved(6e-6, 20) >= 14
    # four times the cycles halve the noise: 3 µrad is 1.9 sigma of 20 cycles, 3.9 of 80
    assert resolved(3e-6, 20) <= 8
    assert resolved(3e-6, 80) >= 14
