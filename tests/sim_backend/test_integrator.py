"""The stick/slip integrator: exact events, exact rest, friction signs, block invariance,
agreement with the paper's analytic model, the DAQ-rate dependence, and the six findings of
PHYSICS.md for the calibrated "paper" preset (drive 100 V, 500 Hz, T1 = 1 ms, Δt1 = 20 µs)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.errors import ConfigError
from labrig.waveforms import PowerDrive, SawtoothDrive
from sim_backend.physics import (
    PRESETS,
    SPA_DELAY_SAMPLES,
    FrictionParams,
    Mode,
    Rotor,
    RotorState,
    Trajectory,
    predicted_mode,
    slip_onset_s,
    step_without_loss_rad,
    stick_shoot_step_rad,
)

V0, F_HZ, T1, DT1 = 100.0, 500.0, 1e-3, 20e-6
RATE = 1e6
# PHYSICS.md's table values (I = 1.7e-9) on the bare integrator (rigid SPA): the numbers
# below are checkable by hand. The calibrated preset's six findings, through the whole
# simulation (SPA resonance included), are tested with `labrig reproduce`.
PAPER = PRESETS["paper"].with_values(inertia_kg_m2=1.7e-9)
PHI0 = 117e-6

Drive = PowerDrive | SawtoothDrive


def power(n: float, direction: str = "forward") -> PowerDrive:
    return PowerDrive(V0, F_HZ, n, T1, DT1, direction)  # type: ignore[arg-type]


def simulate(
    params: FrictionParams, drive: Drive, rate_hz: float = RATE, cycles: int = 3
) -> tuple[np.ndarray, Trajectory]:
    """Steps per cycle [rad] (angle at the start of the next cycle minus at the start of this
    one) and the trajectory, the rotor starting at rest."""
    volts = drive.samples(rate_hz, cycles)
    n = drive.period_samples(rate_hz)
    traj = Rotor(params, rate_hz).advance(volts * params.stroke_m_per_v, events=True)
    at_cycle_start = np.concatenate([[0.0], traj.angle_rad[n - 1 :: n]])
    return np.diff(at_cycle_start), traj


def steady_step(params: FrictionParams, drive: Drive, rate_hz: float = RATE) -> float:
    return float(simulate(params, drive, rate_hz)[0][-1])


def backward_travel_rad(params: FrictionParams, drive: Drive) -> float:
    """How far the rotor moves backward during the last of three cycles [rad] (≥ 0)."""
    _, traj = simulate(params, drive)
    n = drive.period_samples(RATE)
    last = traj.angle_rad[-n - 1 :]
    return float(-np.minimum(np.diff(last), 0.0).sum())


def loaded(load_g: float, preload_n: float = 0.06) -> FrictionParams:
    return PAPER.with_values(load_kg=load_g * 1e-3, preload_n=preload_n)


# --- events and rest -------------------------------------------------------------------------


def test_events_are_found_exactly_inside_the_sample_interval() -> None:
    """An SPA that jumps to a constant velocity, then stops: the rotor slips at the start
    (ε_k catches it up), rides along, then shoots on and stops after v/ε_d, all exact."""
    p = PAPER
    dt = 1 / RATE
    v = 0.5  # rad/s, so v/dt = 5e5 rad/s² ≫ ε_c: the rotor breaks free at both corners
    k_stop = 400
    k = np.arange(1000)
    x = p.radius_m * v * dt * np.minimum(k, k_stop)
    traj = Rotor(p, RATE).advance(x, events=True)
    eps_k = p.kinetic_torque_n_m / p.inertia_eff_kg_m2
    eps_d = p.shoot_decel_rad_s2
    assert traj.slip_start_s is not None and traj.stick_s is not None
    # slip starts on interval 1 (the first with acceleration); the rotor reaches v at dt + v/ε_k
    # (not on a sample boundary: 24.6 µs)
    np.testing.assert_allclose(traj.slip_start_s, [dt, (k_stop + 1) * dt], rtol=1e-12)
    np.testing.assert_allclose(
        traj.stick_s, [dt + v / eps_k, (k_stop + 1) * dt + v / eps_d], rtol=1e-12
    )
    # the shoot: from the knot where the SPA starts stopping, v²/(2ε_d) further, then at rest
    assert traj.angle_rad[-1] == pytest.approx(
        traj.angle_rad[k_stop] + v**2 / (2 * eps_d), rel=1e-12
    )
    assert traj.velocity_rad_s[-1] == 0.0 and traj.stuck[-1]


@pytest.mark.parametrize("load_g", [0.0, 1.0, 1.5])
@pytest.mark.parametrize("held_v", [0.0, 100.0])
def test_rotor_at_rest_under_a_holdable_load_stays_exactly_still(
    load_g: float, held_v: float
) -> None:
    p = loaded(load_g)
    x_m = held_v * p.stroke_m_per_v
    state = RotorState(angle_rad=0.25, drive_prev_m=x_m, drive_prev2_m=x_m)
    rotor = Rotor(p, RATE, state)
    traj = rotor.advance(np.full(int(RATE), x_m), events=True)  # 1 s
    assert np.all(traj.angle_rad == 0.25)
    assert np.all(traj.velocity_rad_s == 0.0)
    assert traj.stuck.all()
    assert traj.slip_start_s is not None and traj.slip_start_s.size == 0
    assert rotor.state.angle_rad == 0.25 and rotor.state.stuck


def test_load_at_the_holding_limit_still_holds() -> None:
    p = PAPER.with_values(preload_n=0.04, kinetic_friction=0.2)
    p = p.with_values(load_kg=p.static_torque_n_m / (p.gravity_m_s2 * p.radius_m) * (1 - 1e-12))
    traj = Rotor(p, RATE).advance(np.zeros(100_000))
    assert np.all(traj.angle_rad == 0.0) and traj.stuck.all()


# --- friction signs --------------------------------------------------------------------------


@pytest.mark.parametrize("load_g", [0.0, 1.0])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_friction_only_ever_reduces_the_relative_sliding_speed(load_g: float, seed: int) -> None:
    """While slipping, d|u|/dt = sgn(u)·(a_s + M_L/I_eff) − M_k/I_eff for the relative velocity
    u = θ̇_s − θ̇: whatever the SPA and the load do to |u|, friction always takes M_k/I_eff
    away, never adds. Checked on every slipping interval of a rough random drive."""
    p = loaded(load_g)
    dt = 1 / RATE
    rng = np.random.default_rng(seed)
    # a random walk in SPA velocity: accelerations up to ~10 ε_c of both signs, with calm
    # stretches where the rotor can stick again
    accel = rng.normal(0.0, 1.0, 20_000) * 3e5 * (rng.random(20_000) < 0.05)
    accel -= accel.mean()
    x = np.cumsum(np.cumsum(accel) * dt) * dt * p.radius_m
    traj = Rotor(p, RATE).advance(x)
    xp = np.concatenate([[0.0, 0.0], x])  # x[j−2], x[j−1] available for every j
    v_spa = np.diff(xp) / dt / p.radius_m  # v_spa[j] = SPA velocity at the start of interval j
    a_spa = np.diff(xp, 2) / dt**2 / p.radius_m  # on interval j
    j = np.arange(1, x.size - 1)
    slipping = ~traj.stuck[j - 1] & ~traj.stuck[j]
    u0 = v_spa[j] - traj.velocity_rad_s[j - 1]
    u1 = v_spa[j + 1] - traj.velocity_rad_s[j]
    same_sign = np.sign(u0) * np.sign(u1) > 0  # no zero crossing (no event) in the interval
    sel = slipping & same_sign
    assert sel.sum() > 1000 and (u0[sel] > 0).sum() > 100 and (u0[sel] < 0).sum() > 100
    eps_l = p.load_torque_n_m / p.inertia_eff_kg_m2
    eps_k = p.kinetic_torque_n_m / p.inertia_eff_kg_m2
    d_abs_u = (np.abs(u1) - np.abs(u0))[sel] / dt
    expected = np.sign(u0[sel]) * (a_spa[j[sel]] + eps_l) - eps_k
    np.testing.assert_allclose(d_abs_u, expected, rtol=0, atol=1e-6 * eps_k)


def test_slip_slip_when_the_spa_always_outruns_friction() -> None:
    """A fast sinusoid the rotor cannot follow: in half a period friction changes the rotor's
    speed by at most ε_k·T/2 = 0.53 rad/s, the SPA swings ±3.1 rad/s, so after the start the
    relative velocity only passes zero where the SPA acceleration is far beyond ε_c, and the
    rotor never sticks (no stick phase is assumed anywhere)."""
    p = PAPER
    t = np.arange(20_000) / RATE
    omega = 2 * np.pi * 20e3
    x = 50e-9 * np.sin(omega * t)  # 50 nm at 20 kHz
    traj = Rotor(p, RATE).advance(x, events=True)
    assert traj.stick_s is not None and traj.stick_s.size == 0
    assert not traj.stuck[1:].any()
    # once the start-up transient has died away the symmetric drive moves it nowhere
    assert abs(traj.velocity_rad_s[-5000:].mean()) < 1e-9


# --- block invariance ------------------------------------------------------------------------


def _mixed_drive_m(params: FrictionParams) -> np.ndarray:
    """Forward and backward cycles through stick, slip, shoot and step loss."""
    parts = [
        power(20).samples(RATE, 3),
        power(10, "backward").samples(RATE, 3),
        SawtoothDrive(V0, F_HZ, 0.99).samples(RATE, 2),
    ]
    return np.concatenate(parts) * params.stroke_m_per_v


def test_one_block_and_a_thousand_blocks_give_bit_identical_trajectories() -> None:
    p = loaded(1.0)
    x = _mixed_drive_m(p)
    one = Rotor(p, RATE)
    whole = one.advance(x)
    rotor = Rotor(p, RATE)
    pieces = [rotor.advance(block) for block in np.array_split(x, 1000)]
    for name in ("angle_rad", "velocity_rad_s", "stuck"):
        joined = np.concatenate([getattr(t, name) for t in pieces])
        assert np.array_equal(joined, getattr(whole, name)), name
    assert rotor.state == one.state
    assert one.state.angle_rad == whole.angle_rad[-1] and one.state.drive_prev_m == x[-1]


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=14_000), min_size=1, max_size=30))
def test_any_split_gives_the_same_trajectory(cuts: list[int]) -> None:
    p = PAPER
    x = _mixed_drive_m(p)[:14_000]
    whole = Rotor(p, RATE).advance(x)
    rotor = Rotor(p, RATE)
    joined = np.concatenate([rotor.advance(b).angle_rad for b in np.split(x, sorted(cuts))])
    assert np.array_equal(joined, whole.angle_rad)


def test_empty_block_and_bad_samples() -> None:
    rotor = Rotor(PAPER, RATE)
    before = rotor.state
    assert rotor.advance(np.empty(0)).angle_rad.size == 0
    assert rotor.state == before
    with pytest.raises(ConfigError, match=r"spa_displacement_m\[2\]=nan"):
        rotor.advance(np.array([0.0, 1e-9, np.nan, 0.0]))
    assert rotor.state == before
    with pytest.raises(ConfigError, match="rate_hz"):
        Rotor(PAPER, 0.0)


# --- agreement with the analytic model -------------------------------------------------------


def _grid(mode: Mode, ns: list[float]) -> list[tuple[float, float, float]]:
    points = []
    for load_g in (0.0, 0.5, 1.0, 1.5):
        for preload_n in (0.04, 0.06, 0.08):
            try:
                p = loaded(load_g, preload_n)
            except ConfigError:
                continue  # 1.5 g on 0.04 N: not holdable
            points += [
                (load_g, preload_n, n) for n in ns if predicted_mode(p, V0, T1, DT1, n) is mode
            ]
    return points


STICK_SHOOT_GRID = _grid(Mode.STICK_SHOOT, [2, 3, 4, 6, 8, 10, 12, 14, 16])


def test_the_stick_shoot_grid_covers_the_paper_range() -> None:
    assert len(STICK_SHOOT_GRID) > 40
    assert (0.0, 0.06, 16) in STICK_SHOOT_GRID and (1.5, 0.06, 4) in STICK_SHOOT_GRID


@pytest.mark.parametrize(("load_g", "preload_n", "n"), STICK_SHOOT_GRID)
def test_stick_shoot_step_is_phi0_plus_the_overshoot(
    load_g: float, preload_n: float, n: float
) -> None:
    """φ = φ0 + ω1²/(2ε_d) within 1 %, at 4 MS/s where the sampling correction is < 0.3 %;
    and at the bench's 1 MS/s within 0.01 % once the rise is taken to end half a sample early
    (the first-order effect of the sampled drive, docs/physics.md)."""
    p = loaded(load_g, preload_n)
    drive = power(n)
    assert steady_step(p, drive, 4e6) == pytest.approx(stick_shoot_step_rad(p, V0, T1, n), rel=0.01)
    assert steady_step(p, drive, RATE) == pytest.approx(
        step_without_loss_rad(p, V0, T1, n, RATE), rel=1e-4
    )


@pytest.mark.parametrize(
    ("load_g", "n"),
    [(0.0, 18), (0.0, 20), (0.0, 24), (1.0, 8), (1.0, 10), (1.0, 16), (1.5, 6), (1.5, 12)],
)
def test_stick_slip_shoot_step_follows_the_slipping_rise(load_g: float, n: float) -> None:
    """Above n* (Eq. 16 + shoot): stick to T4, slip at (M_k − M_L)/I_eff, coast at ε_d."""
    p = loaded(load_g)
    drive = power(n)
    assert predicted_mode(p, V0, T1, DT1, n) is Mode.STICK_SLIP_SHOOT
    assert backward_travel_rad(p, drive) == 0.0  # no step loss, so Eq. 16 applies
    assert steady_step(p, drive, RATE) == pytest.approx(
        step_without_loss_rad(p, V0, T1, n, RATE), rel=0.01
    )


@pytest.mark.parametrize("rate_hz", [250e3, 1e6])
@pytest.mark.parametrize(
    ("load_g", "n"), [(0.0, 17), (0.0, 20), (0.0, 24), (1.0, 8), (1.0, 10), (1.5, 6), (1.5, 12)]
)
def test_slip_onset_is_t4_within_one_sample(load_g: float, n: float, rate_hz: float) -> None:
    p = loaded(load_g)
    t4 = slip_onset_s(p, V0, T1, n)
    assert t4 is not None
    _, traj = simulate(p, power(n), rate_hz, cycles=1)
    assert traj.slip_start_s is not None
    onset_s = traj.slip_start_s[0] - SPA_DELAY_SAMPLES / rate_hz  # on the drive's clock
    assert abs(onset_s - t4) <= 1 / rate_hz


# --- dependence on the DAQ rate --------------------------------------------------------------


@pytest.mark.parametrize(("load_g", "n"), [(1.0, 2), (1.5, 2)])
def test_steps_agree_within_half_a_percent_from_250_ks_s_to_2_ms_s(load_g: float, n: float) -> None:
    """Where the claim holds for the paper drive: slow ramp ends (ω1·dt ≪ step) and a shoot
    that outlasts the return (Δt2 > Δt1 + one sample), so neither the half-sample corner nor
    the sampled shape of the return matters. Elsewhere see the next test and docs/physics.md."""
    p = loaded(load_g)
    assert steady_step(p, power(n), 250e3) == pytest.approx(steady_step(p, power(n), 2e6), rel=5e-3)


@pytest.mark.parametrize(
    ("load_g", "preload_n", "n"), [pt for pt in STICK_SHOOT_GRID if pt[2] >= 3]
)
def test_rate_dependence_is_the_half_sample_corner(
    load_g: float, preload_n: float, n: float
) -> None:
    """Why the steps of sharper drives move by more than 0.5 % between 250 kS/s and 2 MS/s
    (−3.7 % at n = 16, 0 g): the smoothed staircase leaves the ramp at T1 − dt/2, at
    ≈ φ0 − ω1·dt/2 and ≈ ω1 − ε_max·dt/2. That prediction accounts for the whole change."""
    p = loaded(load_g, preload_n)
    drive = power(n)
    change = steady_step(p, drive, 250e3) - steady_step(p, drive, 2e6)
    predicted = step_without_loss_rad(p, V0, T1, n, 250e3) - step_without_loss_rad(
        p, V0, T1, n, 2e6
    )
    assert change == pytest.approx(predicted, abs=1e-3 * stick_shoot_step_rad(p, V0, T1, n))
