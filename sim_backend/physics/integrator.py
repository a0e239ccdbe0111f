"""Hybrid stick/slip Coulomb integrator of the rotor, driven by SPA displacement samples.

The drive is a sequence of tangential SPA displacements x[k] [m], one per DAQ sample period
dt = 1/rate_hz, held by the DAQ (zero-order hold). The held staircase has infinite
acceleration at every sample edge, so it cannot be fed to a stick test directly.

Drive continuity (the design decision, see docs/physics.md): the amplifier and SPA smooth
the staircase. We model the SPA displacement as the staircase passed twice through a
one-sample moving average: a C¹ quadratic spline, one sample behind the staircase
(`SPA_DELAY_SAMPLES` = 1.5 behind the sample instants). On the sample interval
[j·dt, (j+1)·dt) that follows the DAQ writing x[j], the SPA acceleration is constant,

    a_j = (x[j] − 2·x[j−1] + x[j−2]) / dt²,

and at the interval start the SPA sits at (x[j−2] + x[j−1])/2 moving at (x[j−1] − x[j−2])/dt.
Before the first sample the SPA is assumed idle at the drive values held in `RotorState`
(0 m by default).

Within an interval the SPA acceleration is constant and a slipping rotor's acceleration is
constant too, ((±M_k − M_L)/I_eff), so the relative velocity is linear in time and every
event is found exactly, not snapped to the sample grid:

* slip → stick: the relative velocity reaches zero at t* inside the interval. The stick test
  |I_eff·θ̈_s + M_L| ≤ M_s is applied; if it passes the rotor moves with the SPA for the rest
  of the interval, otherwise it keeps slipping in the direction the required friction
  demands (a reversal, without chattering).
* stick → slip: the SPA acceleration only changes at interval starts, so that is the only
  place a stuck rotor can break free.

sgn() is not smoothed, so a stuck rotor under a holdable load with a constant drive stays
exactly still. While stuck the rotor angle follows θ_s = x_s/R.

numba is imported only when the first `Rotor` is created (the compiled kernel is cached on
disk), so importing this module stays cheap.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.errors import ConfigError
from sim_backend.physics.params import FrictionParams

SPA_DELAY_SAMPLES = 1.5
"""Delay of the modelled SPA motion behind the drive sample instants k·dt [samples]: half a
sample from the DAQ's hold, one from the smoothing."""


@dataclass(frozen=True)
class RotorState:
    """Everything the integrator carries from one block of samples to the next.

    `slip_direction` is 0 while the rotor sticks to the SPA, +1 while the SPA slides forward
    over it (friction drives the rotor forward) and −1 while the rotor slides forward over the
    SPA (friction brakes it). `velocity_rad_s` of a stuck rotor is ignored: it moves with the
    SPA. `drive_prev_m` and `drive_prev2_m` are the last two drive samples x[k−1], x[k−2] [m].
    """

    angle_rad: float = 0.0
    velocity_rad_s: float = 0.0
    slip_direction: int = 0
    drive_prev_m: float = 0.0
    drive_prev2_m: float = 0.0

    def __post_init__(self) -> None:
        if self.slip_direction not in (-1, 0, 1):
            raise ConfigError(
                f"slip_direction={self.slip_direction!r} is not allowed: "
                f"it must be -1, 0 (stuck) or +1"
            )

    @property
    def stuck(self) -> bool:
        """True while the rotor sticks to the SPA."""
        return self.slip_direction == 0


@dataclass(frozen=True)
class Trajectory:
    """The rotor at the end of each sample interval, one value per input sample.

    `slip_start_s` (stuck → slipping) and `stick_s` (slipping → stuck) are event times [s]
    measured from the start of the block's first sample interval; they are None unless
    `Rotor.advance(..., events=True)` was asked for them.
    """

    angle_rad: np.ndarray
    velocity_rad_s: np.ndarray
    stuck: np.ndarray
    slip_start_s: np.ndarray | None = None
    stick_s: np.ndarray | None = None


def _advance_kernel(
    x: Any,
    dt: float,
    inv_r: float,
    eps_load: float,
    eps_static: float,
    eps_kinetic: float,
    state: Any,
    angle_out: Any,
    vel_out: Any,
    stuck_out: Any,
    record: bool,
    slip_t: Any,
    stick_t: Any,
) -> tuple[int, int, int]:
    """Advance the rotor over the samples `x` [m]; accelerations are in rad/s² of the rotor.

    eps_load = M_L/I_eff, eps_static = M_s/I_eff, eps_kinetic = M_k/I_eff. `state` is
    [angle, velocity, slip_direction, x[k−1], x[k−2]] and is updated in place. Returns
    (number of slip starts, number of sticks, index of the first non-finite sample or −1).
    """
    theta = state[0]
    omega = state[1]
    d = int(state[2])
    x1 = state[3]
    x2 = state[4]
    inv_dt = 1.0 / dt
    k_v = inv_dt * inv_r
    half_dt2 = 0.5 * dt * dt
    v0 = (x1 - x2) * k_v  # SPA angular velocity at the start of the interval
    n_slip = 0
    n_stick = 0
    for j in range(x.shape[0]):
        x0 = x[j]
        if not abs(x0) < math.inf:
            return n_slip, n_stick, j
        v1 = (x0 - x1) * k_v
        a = (v1 - v0) * inv_dt  # SPA angular acceleration on this interval
        demand = a + eps_load  # friction/I_eff needed to move with the SPA
        if d == 0:
            if abs(demand) <= eps_static:
                theta += 0.5 * (x0 - x2) * inv_r
                omega = v1
            else:
                d = 1 if demand > 0.0 else -1
                if record:
                    slip_t[n_slip] = j * dt
                n_slip += 1
                eps_r = d * eps_kinetic - eps_load
                theta += v0 * dt + eps_r * half_dt2
                omega = v0 + eps_r * dt
        else:
            eps_r = d * eps_kinetic - eps_load
            u0 = v0 - omega  # relative velocity SPA − rotor; has the sign d while slipping
            b = a - eps_r  # its rate of change
            if u0 * d <= 0.0:
                t_c = 0.0
            elif b * d < 0.0:
                t_c = -u0 / b
            else:
                t_c = 2.0 * dt  # no zero crossing in this interval
            if t_c <= dt:
                theta_c = theta + omega * t_c + 0.5 * eps_r * t_c * t_c
                omega_c = v0 + a * t_c
                tau = dt - t_c
                if abs(demand) <= eps_static:
                    d = 0
                    if record:
                        stick_t[n_stick] = j * dt + t_c
                    n_stick += 1
                    spa_travel = 0.5 * (x0 - x2) * inv_r - (v0 * t_c + 0.5 * a * t_c * t_c)
                    theta = theta_c + spa_travel
                    omega = v1
                else:
                    d = 1 if demand > 0.0 else -1
                    eps_r = d * eps_kinetic - eps_load
                    theta = theta_c + omega_c * tau + 0.5 * eps_r * tau * tau
                    omega = omega_c + eps_r * tau
            else:
                theta += omega * dt + eps_r * half_dt2
                omega += eps_r * dt
        angle_out[j] = theta
        vel_out[j] = omega
        stuck_out[j] = d == 0
        x2 = x1
        x1 = x0
        v0 = v1
    state[0] = theta
    state[1] = omega
    state[2] = d
    state[3] = x1
    state[4] = x2
    return n_slip, n_stick, -1


_compiled: Callable[..., tuple[int, int, int]] | None = None


def _kernel() -> Callable[..., tuple[int, int, int]]:
    """The numba-compiled kernel; numba is imported (and the disk cache read) on first use."""
    global _compiled
    if _compiled is None:
        from numba import njit

        _compiled = njit(cache=True, nogil=True)(_advance_kernel)
    return _compiled


class Rotor:
    """The friction-inertial rotor on a virtual clock of `rate_hz` drive samples per second.

    Feed it SPA tangential displacements [m] (volts × `FrictionParams.stroke_m_per_v`) block
    by block; the trajectory does not depend on how the samples are split into blocks.
    """

    def __init__(
        self, params: FrictionParams, rate_hz: float, state: RotorState | None = None
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"rate_hz={rate_hz!r} is not allowed: it must be a finite number > 0")
        self._params = params
        self._rate_hz = float(rate_hz)
        self._state = state if state is not None else RotorState()
        i_eff = params.inertia_eff_kg_m2
        self._eps_load = params.load_torque_n_m / i_eff
        self._eps_static = params.static_torque_n_m / i_eff
        self._eps_kinetic = params.kinetic_torque_n_m / i_eff
        self._kernel = _kernel()

    @property
    def params(self) -> FrictionParams:
        """The mechanical constants."""
        return self._params

    @property
    def rate_hz(self) -> float:
        """Drive sample rate [Hz]."""
        return self._rate_hz

    @property
    def state(self) -> RotorState:
        """The state after the last sample fed."""
        return self._state

    def advance(self, spa_displacement_m: np.ndarray, *, events: bool = False) -> Trajectory:
        """Integrate over the next samples of SPA displacement [m].

        Returns the rotor angle [rad], velocity [rad/s] and stuck flag at the end of each
        sample interval; with `events=True` also the slip-start and stick times [s] from the
        start of this block. Raises ConfigError on a non-finite sample (state unchanged).
        """
        x = np.ascontiguousarray(spa_displacement_m, dtype=np.float64)
        if x.ndim != 1:
            raise ConfigError(f"spa_displacement_m must be a 1-D array, got shape {x.shape}")
        n = x.shape[0]
        s = self._state
        state = np.array(
            [
                s.angle_rad,
                s.velocity_rad_s,
                float(s.slip_direction),
                s.drive_prev_m,
                s.drive_prev2_m,
            ]
        )
        angle = np.empty(n)
        velocity = np.empty(n)
        stuck = np.empty(n, dtype=np.bool_)
        capacity = n if events else 0
        slip_t = np.empty(capacity)
        stick_t = np.empty(capacity)
        n_slip, n_stick, bad = self._kernel(
            x,
            1.0 / self._rate_hz,
            1.0 / self._params.radius_m,
            self._eps_load,
            self._eps_static,
            self._eps_kinetic,
            state,
            angle,
            velocity,
            stuck,
            events,
            slip_t,
            stick_t,
        )
        if bad >= 0:
            raise ConfigError(f"spa_displacement_m[{bad}]={float(x[bad])!r} is not a finite number")
        self._state = RotorState(
            angle_rad=float(state[0]),
            velocity_rad_s=float(state[1]),
            slip_direction=int(state[2]),
            drive_prev_m=float(state[3]),
            drive_prev2_m=float(state[4]),
        )
        if not events:
            return Trajectory(angle, velocity, stuck)
        return Trajectory(angle, velocity, stuck, slip_t[:n_slip].copy(), stick_t[:n_stick].copy())
