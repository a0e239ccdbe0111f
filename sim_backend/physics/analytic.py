"""The paper's analytic step model for the power-function drive V0·(t/T1)^n (PHYSICS.md).

Pure functions of `FrictionParams` and the drive: `amplitude_v` V0 [V], `rise_s` T1 [s],
`return_s` Δt1 [s] and the base number `n`. They describe the ideal continuous drive, so
they are the limit the sampled simulation approaches as the sample rate grows (see
docs/physics.md for the size of the sampling correction).
"""

from __future__ import annotations

import math
from enum import StrEnum

from drivers.errors import ConfigError
from sim_backend.physics.params import FrictionParams


class Mode(StrEnum):
    """How the rotor moves during one period of the power-function drive."""

    STICK_SHOOT = "stick-shoot"
    """No slip in the rise, and the rotor still coasts forward when the SPA has returned."""
    STICK_SHOOT_LOSS = "stick-shoot with step loss"
    """No slip in the rise, but the return (Δt1 > Δt2) drags the stopped rotor back."""
    STICK_SLIP_SHOOT = "stick-slip-shoot"
    """The rotor starts slipping during the rise, at T4."""


def _require_n(n: float) -> None:
    if not (math.isfinite(n) and n > 0):
        raise ConfigError(f"n={n!r} is not allowed: the base number must be a finite number > 0")


def phi0_rad(params: FrictionParams, amplitude_v: float) -> float:
    """Ideal step φ0 = S0/R of the SPA stroke at `amplitude_v` [rad]."""
    return params.stroke_m_per_v * amplitude_v / params.radius_m


def omega1_rad_s(params: FrictionParams, amplitude_v: float, rise_s: float, n: float) -> float:
    """SPA angular velocity at the end of the rise, ω1 = φ0·n/T1 [rad/s]."""
    _require_n(n)
    return phi0_rad(params, amplitude_v) * n / rise_s


def peak_accel_rad_s2(params: FrictionParams, amplitude_v: float, rise_s: float, n: float) -> float:
    """Largest SPA angular acceleration in the rise, ε_max = φ0·n(n−1)/T1², reached at T1
    [rad/s²]. Only defined for n ≥ 2: for n < 2 the acceleration is largest (unbounded for
    n ≠ 1) at t = 0."""
    _require_n(n)
    if n < 2:
        raise ConfigError(
            f"n={n} is not allowed for peak_accel_rad_s2: it needs n >= 2 (for "
            f"n < 2 the acceleration peaks at t = 0)"
        )
    return phi0_rad(params, amplitude_v) * n * (n - 1) / rise_s**2


def critical_n(params: FrictionParams, amplitude_v: float, rise_s: float) -> float:
    """Critical base number n*, solving n*(n*−1) = ε_c·T1²/φ0: for 2 ≤ n ≤ n* the rotor
    sticks through the whole rise."""
    c = params.critical_accel_rad_s2 * rise_s**2 / phi0_rad(params, amplitude_v)
    return 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * c))


def shoot_time_s(params: FrictionParams, amplitude_v: float, rise_s: float, n: float) -> float:
    """Time Δt2 = ω1/ε_d the rotor coasts forward after the rise (stick-shoot) [s]."""
    return omega1_rad_s(params, amplitude_v, rise_s, n) / params.shoot_decel_rad_s2


def slip_onset_s(
    params: FrictionParams, amplitude_v: float, rise_s: float, n: float
) -> float | None:
    """Time T4 in the rise at which the rotor starts to slip [s], or None if it sticks.

    n > 2: T4 = T1·[ε_c·T1²/(φ0·n(n−1))]^(1/(n−2)) when ε_max > ε_c. n = 2 (constant
    acceleration): 0 if that acceleration exceeds ε_c. n < 2, n ≠ 1: 0, since the ideal
    acceleration is unbounded at t = 0. n = 1: None (the ideal ramp has no acceleration; the
    corner at t = 0 is outside the analytic model).
    """
    _require_n(n)
    if n == 1:
        return None
    if n < 2:
        return 0.0
    eps_c = params.critical_accel_rad_s2
    if peak_accel_rad_s2(params, amplitude_v, rise_s, n) <= eps_c:
        return None
    if n == 2:
        return 0.0
    ratio = eps_c * rise_s**2 / (phi0_rad(params, amplitude_v) * n * (n - 1))
    return rise_s * ratio ** (1.0 / (n - 2))


def predicted_mode(
    params: FrictionParams, amplitude_v: float, rise_s: float, return_s: float, n: float
) -> Mode:
    """The motion mode the analytic model predicts for one period."""
    if slip_onset_s(params, amplitude_v, rise_s, n) is not None:
        return Mode.STICK_SLIP_SHOOT
    if return_s <= shoot_time_s(params, amplitude_v, rise_s, n):
        return Mode.STICK_SHOOT
    return Mode.STICK_SHOOT_LOSS


def stick_shoot_overshoot_rad(
    params: FrictionParams, amplitude_v: float, rise_s: float, n: float
) -> float:
    """Overshoot a = ω1²/(2·ε_d) after the rise in stick-shoot mode [rad]."""
    omega1 = omega1_rad_s(params, amplitude_v, rise_s, n)
    return omega1**2 / (2.0 * params.shoot_decel_rad_s2)


def stick_shoot_step_rad(
    params: FrictionParams, amplitude_v: float, rise_s: float, n: float
) -> float:
    """Step φ = φ0 + ω1²/(2·ε_d) per period in stick-shoot mode (no step loss) [rad]."""
    return phi0_rad(params, amplitude_v) + stick_shoot_overshoot_rad(params, amplitude_v, rise_s, n)


def step_without_loss_rad(
    params: FrictionParams,
    amplitude_v: float,
    rise_s: float,
    n: float,
    rate_hz: float | None = None,
) -> float:
    """Step per period when the return causes no step loss, in either mode [rad].

    The rotor follows the SPA until T4 (or the end of the rise), slips forward at
    (M_k − M_L)/I_eff until the rise ends, then coasts to rest at ε_d: the paper's Eq. (16)
    with the shooting section. Defined for n = 1 and n ≥ 2 (for other n < 2 a slipping rotor
    can catch up with the SPA within the rise, which the formula ignores).

    With `rate_hz`, the rise is taken to end half a sample early, at T1 − dt/2: that is where
    the sampled drive, smoothed by the integrator's spline, leaves the ramp. This is the
    first-order effect of the DAQ rate on the step (docs/physics.md).
    """
    _require_n(n)
    if n < 2 and n != 1:
        raise ConfigError(
            f"n={n} is not allowed for step_without_loss_rad: it needs n = 1 or n >= 2"
        )
    phi0 = phi0_rad(params, amplitude_v)
    end_s = rise_s if rate_hz is None else rise_s - 0.5 / rate_hz
    onset_s = slip_onset_s(params, amplitude_v, rise_s, n)
    if onset_s is None or onset_s >= end_s:
        angle_rad = phi0 * (end_s / rise_s) ** n
        velocity_rad_s = phi0 * n * end_s ** (n - 1) / rise_s**n
    else:
        slip_accel = (params.kinetic_torque_n_m - params.load_torque_n_m) / params.inertia_eff_kg_m2
        slip_s = end_s - onset_s
        onset_velocity = phi0 * n * onset_s ** (n - 1) / rise_s**n
        angle_rad = (
            phi0 * (onset_s / rise_s) ** n + onset_velocity * slip_s + 0.5 * slip_accel * slip_s**2
        )
        velocity_rad_s = onset_velocity + slip_accel * slip_s
    return angle_rad + velocity_rad_s**2 / (2.0 * params.shoot_decel_rad_s2)
