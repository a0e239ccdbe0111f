"""One simulated run of the bare physics: a drive, the rotor, and its step analysis.

No devices and no noise: the drive's volts go straight to the SPA stroke. This is what
`labrig simulate`, `labrig reproduce` and the design calculator build on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labrig.analysis import StepSummary, analyse_cycles
from labrig.waveforms import Waveform
from sim_backend.physics import SPA_DELAY_SAMPLES, FrictionParams, Rotor, Trajectory, phi0_rad
from sim_backend.physics.spa import SpaResponse

Drive = Waveform  # any registered shape
LOSS_TOLERANCE = 1e-3  # backward travel below this share of φ0 does not make a stick-slip cycle


@dataclass(frozen=True, eq=False)
class SimulatedRun:
    params: FrictionParams
    drive: Drive
    rate_hz: float
    drive_v: np.ndarray  # volts at the SPA, one per sample
    trajectory: Trajectory
    summary: StepSummary

    @property
    def time_s(self) -> np.ndarray:
        """Time of each trajectory value: the end of its sample interval."""
        return (np.arange(self.drive_v.size) + 1) / self.rate_hz


def simulate(params: FrictionParams, drive: Drive, rate_hz: float, cycles: int) -> SimulatedRun:
    """Drive the rotor from rest for ``cycles`` periods and analyse every cycle."""
    drive_v = drive.samples(rate_hz, cycles)
    trajectory = Rotor(params, rate_hz).advance(SpaResponse(params, rate_hz)(drive_v))
    summary = analyse_cycles(
        trajectory.angle_rad,
        rate_hz,
        period_samples=drive.period_samples(rate_hz),
        rise_samples=round(drive.rise_s * rate_hz),
        stuck=trajectory.stuck,
        direction=1 if drive.direction == "forward" else -1,
        # the SPA's turn at the end of the rise acts in the interval after that sample
        lag_samples=math.floor(SPA_DELAY_SAMPLES),
        # the SPA's ringing after the return drags a few nrad back: not a step loss
        loss_tolerance_rad=LOSS_TOLERANCE * phi0_rad(params, drive.amplitude_v),
    )
    return SimulatedRun(params, drive, rate_hz, drive_v, trajectory, summary)


def cycle_steps(params: FrictionParams, drive: Drive, rate_hz: float, cycles: int) -> np.ndarray:
    """The step of every cycle [rad, along the drive direction] of ``simulate(params, drive,
    rate_hz, cycles)``, without keeping the trajectory: the fast path for fits, tuning and
    design studies.

    Same physics, same samples and same cycle windows as `simulate` (its
    ``summary.steps_rad``, to rounding): cycle k's step is the angle at the start of cycle
    k + 1 minus at the start of cycle k, both taken one sample after the drive's period
    edges (the SPA's lag), and the last cycle ends at the run's last sample. Returns a
    float64 array of ``cycles`` values. ConfigError for a drive the rate cannot sample or
    ``cycles`` < 1; unlike `simulate`, there is no cap on the number of samples.
    """
    return simulate(params, drive, rate_hz, cycles).summary.steps_rad
