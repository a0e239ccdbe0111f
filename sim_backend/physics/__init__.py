"""Physics of the friction-inertial rotor: parameters, the stick/slip integrator, and the
paper's analytic model. Importing this package does not import numba (a `Rotor` does)."""

from sim_backend.physics.analytic import (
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
from sim_backend.physics.integrator import SPA_DELAY_SAMPLES, Rotor, RotorState, Trajectory
from sim_backend.physics.params import PRESETS, FrictionParams, gram_force_n

__all__ = [
    "PRESETS",
    "SPA_DELAY_SAMPLES",
    "FrictionParams",
    "Mode",
    "Rotor",
    "RotorState",
    "Trajectory",
    "critical_n",
    "gram_force_n",
    "omega1_rad_s",
    "peak_accel_rad_s2",
    "phi0_rad",
    "predicted_mode",
    "shoot_time_s",
    "slip_onset_s",
    "step_without_loss_rad",
    "stick_shoot_overshoot_rad",
    "stick_shoot_step_rad",
]
