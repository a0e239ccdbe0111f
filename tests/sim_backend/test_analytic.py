"""The paper's analytic model, checked against its own defining equations and the numbers of
PHYSICS.md for the paper drive (100 V, T1 = 1 ms, Δt1 = 20 µs)."""

from __future__ import annotations

import pytest

from drivers.errors import ConfigError
from sim_backend.physics import (
    PRESETS,
    FrictionParams,
    Mode,
    critical_n,
    omega1_rad_s,
    peak_accel_rad_s2,
    phi0_rad,
    predicted_mode,
    shoot_time_s,
    slip_onset_s,
    step_without_loss_rad,
    stick_shoot_overshoot_rad,
    stick_shoot_step_rad,
)

V0, T1, DT1 = 100.0, 1e-3, 20e-6
# PHYSICS.md's table (I = 1.7e-9, before calibration), so every number here can be checked
# by hand against it; the calibrated preset is tested in test_integrator.py.
PAPER = PRESETS["paper"].with_values(inertia_kg_m2=1.7e-9)
ONE_G = PAPER.with_values(load_kg=1e-3)


def test_ideal_step_is_117_urad() -> None:
    assert phi0_rad(PAPER, V0) == pytest.approx(117e-6)


def test_ramp_end_velocity_and_peak_acceleration() -> None:
    assert omega1_rad_s(PAPER, V0, T1, 16) == pytest.approx(117e-6 * 16 / T1)
    assert peak_accel_rad_s2(PAPER, V0, T1, 16) == pytest.approx(117e-6 * 16 * 15 / T1**2)
    with pytest.raises(ConfigError, match="n >= 2"):
        peak_accel_rad_s2(PAPER, V0, T1, 1.5)
    with pytest.raises(ConfigError, match="n=0"):
        omega1_rad_s(PAPER, V0, T1, 0)


@pytest.mark.parametrize(("params", "expected"), [(PAPER, 16.04), (ONE_G, 7.04)])
def test_critical_n_solves_its_equation(params: FrictionParams, expected: float) -> None:
    n_star = critical_n(params, V0, T1)
    assert n_star == pytest.approx(expected, abs=0.01)
    # at n* the peak SPA acceleration is exactly the critical one
    assert peak_accel_rad_s2(params, V0, T1, n_star) == pytest.approx(
        params.critical_accel_rad_s2, rel=1e-12
    )


def test_slip_onset_t4() -> None:
    n_star = critical_n(PAPER, V0, T1)
    assert slip_onset_s(PAPER, V0, T1, 16) is None  # below n*: sticks through the rise
    t4 = slip_onset_s(PAPER, V0, T1, 20)
    assert t4 is not None and 0 < t4 < T1
    # the SPA acceleration φ0·n(n−1)·t^(n−2)/T1^n reaches ε_c exactly at T4
    accel = phi0_rad(PAPER, V0) * 20 * 19 * t4**18 / T1**20
    assert accel == pytest.approx(PAPER.critical_accel_rad_s2, rel=1e-12)
    # T4 → T1 as n → n* from above
    just_above = slip_onset_s(PAPER, V0, T1, n_star * (1 + 1e-9))
    assert just_above == pytest.approx(T1, rel=1e-6)


def test_slip_onset_for_small_n() -> None:
    assert slip_onset_s(PAPER, V0, T1, 1) is None  # the ideal ramp has no acceleration
    assert slip_onset_s(PAPER, V0, T1, 1.5) == 0.0  # unbounded acceleration at t = 0
    assert slip_onset_s(PAPER, V0, T1, 2) is None  # 234 rad/s² ≪ ε_c
    assert slip_onset_s(PAPER, V0, 0.05e-3, 2) == 0.0  # 2φ0/T1² = 94,000 rad/s² > ε_c


def test_stick_shoot_step_and_shoot_time() -> None:
    eps_d = PAPER.shoot_decel_rad_s2
    w1 = omega1_rad_s(PAPER, V0, T1, 16)
    assert stick_shoot_overshoot_rad(PAPER, V0, T1, 16) == pytest.approx(w1**2 / (2 * eps_d))
    assert stick_shoot_step_rad(PAPER, V0, T1, 16) == pytest.approx(117e-6 + w1**2 / (2 * eps_d))
    assert shoot_time_s(PAPER, V0, T1, 16) == pytest.approx(w1 / eps_d)
    # the overshoot at n = 16, 0 g is more than half the ideal step (PHYSICS.md finding 3)
    assert stick_shoot_overshoot_rad(PAPER, V0, T1, 16) > 0.5 * 117e-6


def test_predicted_modes() -> None:
    assert predicted_mode(PAPER, V0, T1, DT1, 16) is Mode.STICK_SHOOT
    assert predicted_mode(PAPER, V0, T1, DT1, 20) is Mode.STICK_SLIP_SHOOT
    assert predicted_mode(ONE_G, V0, T1, DT1, 10) is Mode.STICK_SLIP_SHOOT
    # the saw-tooth coasts only ω1/ε_d ≈ 5.5 µs, shorter than the 20 µs return: step loss
    assert shoot_time_s(PAPER, V0, T1, 1) < DT1
    assert predicted_mode(PAPER, V0, T1, DT1, 1) is Mode.STICK_SHOOT_LOSS


def test_step_without_loss_matches_both_modes_of_the_paper() -> None:
    # below n* it is the stick-shoot step
    assert step_without_loss_rad(PAPER, V0, T1, 12) == pytest.approx(
        stick_shoot_step_rad(PAPER, V0, T1, 12), rel=1e-12
    )
    # above n*: stick until T4, slip at (M_k − M_L)/I_eff until T1, coast at ε_d
    n = 10
    t4 = slip_onset_s(ONE_G, V0, T1, n)
    assert t4 is not None
    phi0 = phi0_rad(ONE_G, V0)
    eps_r = (ONE_G.kinetic_torque_n_m - ONE_G.load_torque_n_m) / ONE_G.inertia_eff_kg_m2
    w4 = phi0 * n * t4 ** (n - 1) / T1**n
    w1 = w4 + eps_r * (T1 - t4)
    angle = phi0 * (t4 / T1) ** n + w4 * (T1 - t4) + 0.5 * eps_r * (T1 - t4) ** 2
    assert step_without_loss_rad(ONE_G, V0, T1, n) == pytest.approx(
        angle + w1**2 / (2 * ONE_G.shoot_decel_rad_s2), rel=1e-12
    )
    # the step is continuous across n*
    n_star = critical_n(PAPER, V0, T1)
    below = step_without_loss_rad(PAPER, V0, T1, n_star * (1 - 1e-9))
    above = step_without_loss_rad(PAPER, V0, T1, n_star * (1 + 1e-9))
    assert above == pytest.approx(below, rel=1e-6)


def test_sampling_correction_ends_the_rise_half_a_sample_early() -> None:
    rate_hz = 1e6
    early = T1 - 0.5 / rate_hz
    expected = 117e-6 * (early / T1) ** 16 + (117e-6 * 16 * early**15 / T1**16) ** 2 / (
        2 * PAPER.shoot_decel_rad_s2
    )
    assert step_without_loss_rad(PAPER, V0, T1, 16, rate_hz) == pytest.approx(expected)
    with pytest.raises(ConfigError, match="n = 1 or n >= 2"):
        step_without_loss_rad(PAPER, V0, T1, 1.5)
