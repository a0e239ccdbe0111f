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

The loop is `sim_backend.kernels.advance`, one `rotor_step` per sample (the same step the
fused loops of `labrig.simulation` and the simulated bench take); numba is imported only
when the first `Rotor` is created (the compiled kernel is cached on disk), so importing
this module stays cheap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
        self._state: RotorState | None = state if state is not None else RotorState()
        # the state as a `state_array` when one is in step with it (see `take_state` and
        # `loop_state`); `_state` is None until asked for after a loop advanced it
        self._carried: np.ndarray | None = None
        i_eff = params.inertia_eff_kg_m2
        # what the loops take: dt, 1/R, and M_L, M_s, M_k over I_eff [rad/s²]
        self.kernel_args = (
            1.0 / self._rate_hz,
            1.0 / params.radius_m,
            params.load_torque_n_m / i_eff,
            params.static_torque_n_m / i_eff,
            params.kinetic_torque_n_m / i_eff,
        )
        from sim_backend import kernels  # numba: imported (or its cache read) on first use

        self._kernel = kernels.advance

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
        if self._state is None:  # made when asked, not after every block
            assert self._carried is not None
            angle, velocity, direction, prev, prev2 = self._carried.tolist()
            self._state = RotorState(angle, velocity, int(direction), prev, prev2)
        return self._state

    def state_array(self) -> np.ndarray:
        """The state as the loops carry it: [angle, velocity, slip direction, x[k−1], x[k−2]]."""
        if self._carried is not None:
            return self._carried.copy()
        s = self._state
        assert s is not None
        return np.array(
            [
                s.angle_rad,
                s.velocity_rad_s,
                float(s.slip_direction),
                s.drive_prev_m,
                s.drive_prev2_m,
            ]
        )

    def take_state(self, state: np.ndarray) -> None:
        """Carry on from ``state`` (a `state_array` a loop advanced; the rotor keeps it, the
        caller lets it go)."""
        self._carried, self._state = state, None

    def loop_state(self) -> np.ndarray:
        """The rotor's own `state_array`, for a loop that advances it in place and then
        hands it to `take_state` (or leaves it untouched, as the loops do when they stop at
        a non-finite sample): no copy per block."""
        if self._carried is None:
            self._carried = self.state_array()
        return self._carried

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
        state = self.state_array()
        angle = np.empty(n)
        velocity = np.empty(n)
        stuck = np.empty(n, dtype=np.bool_)
        capacity = n if events else 0
        slip_t = np.empty(capacity)
        stick_t = np.empty(capacity)
        n_slip, n_stick, bad = self._kernel(
            x, self.kernel_args, state, angle, velocity, stuck, events, slip_t, stick_t
        )
        if bad >= 0:
            raise ConfigError(f"spa_displacement_m[{bad}]={float(x[bad])!r} is not a finite number")
        self.take_state(state)
        if not events:
            return Trajectory(angle, velocity, stuck)
        return Trajectory(angle, velocity, stuck, slip_t[:n_slip].copy(), stick_t[:n_stick].copy())
