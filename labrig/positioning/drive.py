"""The positioner's drive on a rig: its stick-slip cycles, slow scans and fast edges, in volts
at the SPA, and what the physics predicts of them before anything is measured.

* A cycle is one period of the run's planned drive (forward) or its mirror V0 − v(t)
  (backward); a forward cycle rests at 0 V, a backward one at V0.
* A scan is a raised cosine from one level to another, slow enough that the rotor follows
  the SPA without slipping: its peak angular acceleration k·ΔV·π²/(2T²) is `SCAN_SHARE` of
  the stick limit ε_c = (M_s − M_L)/I_eff (PHYSICS.md), which it holds for both signs of
  the acceleration (backward, the load helps the friction).
* An edge is a straight ramp at the fastest slew the rig allows a ramp (the engine's own ramp
  and the release: `Rig.ramp_slew_v_per_s`, no sample steps more than
  ``safety.release_max_step_v`` at the DAQ, as the drive's return edge): the SPAs slip
  under the rotor, which moves only by the drag (1–3 µrad from 10 V at 0–1 g on the paper
  bench, proportional to the edge's volts; `learning.DragLearner`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labrig.config import RigConfig

SCAN_SHARE = 0.1  # "well below" the stick limit: a tenth of ε_c
# Without physics (a real rig, no identified twin) the stick limit is not known: scan as a
# rig with ε_c twenty times that would, 1/20 of the paper bench's 2.3e3 rad/s² at 1.5 g
FALLBACK_SCAN_ACCEL_RAD_S2 = 100.0
MIN_SCAN_S = 20e-6


@dataclass(frozen=True)
class PositionerDrive:
    rate_hz: float
    gain_v_per_v: float  # DAQ volts = SPA volts / gain
    spa_min_v: float  # the levels a write may reach at the SPA
    spa_max_v: float
    forward_cycle_v: np.ndarray  # one forward period, SPA volts
    rest_from_samples: int  # within a period, the rotor rests from here
    stroke_rad_per_v: float  # the SPA's stroke in rotor angle, as calibrated
    step_prior_rad: float  # the forward step the physics predicts (magnitude)
    scan_accel_rad_s2: float
    edge_slew_v_per_s: float  # at the SPA
    base_n: float | None = None  # the power drive's base number (None: another shape)

    @property
    def amplitude_v(self) -> float:
        return float(self.forward_cycle_v.max())

    @property
    def period_samples(self) -> int:
        return int(self.forward_cycle_v.size)

    def cycle(self, direction: int) -> np.ndarray:
        if direction > 0:
            return self.forward_cycle_v
        return self.amplitude_v - self.forward_cycle_v

    def rest_v(self, direction: int) -> float:
        """Where a cycle of ``direction`` starts and ends."""
        return float(self.cycle(direction)[-1])

    def scan(self, from_v: float, to_v: float, max_velocity_rad_s: float = math.inf) -> np.ndarray:
        """From ``from_v`` (not included) to exactly ``to_v``, the rotor carried along, its
        peak velocity (π/2 × the span over the duration) at most ``max_velocity_rad_s``."""
        span_rad = self.stroke_rad_per_v * abs(to_v - from_v)
        duration_s = max(
            MIN_SCAN_S,
            math.pi * math.sqrt(span_rad / (2.0 * self.scan_accel_rad_s2)),
            math.pi * span_rad / (2.0 * max_velocity_rad_s),
        )
        n = max(2, math.ceil(duration_s * self.rate_hz))
        phase = np.arange(1, n + 1) / n
        return self._exact(from_v + (to_v - from_v) * (1.0 - np.cos(np.pi * phase)) / 2.0, to_v)

    def edge(self, from_v: float, to_v: float) -> np.ndarray:
        """From ``from_v`` (not included) to exactly ``to_v`` as fast as allowed."""
        step_v = self.edge_slew_v_per_s / self.rate_hz
        n = max(1, math.ceil(abs(to_v - from_v) / step_v * (1 - 1e-12)))
        return self._exact(from_v + (to_v - from_v) * np.arange(1, n + 1) / n, to_v)

    def _exact(self, spa_v: np.ndarray, to_v: float) -> np.ndarray:
        """Ends exactly at ``to_v``, and no round-off takes a sample past the SPA's limits
        (a release to 0 V that ends at -2e-15 V is refused by the guard)."""
        spa_v[-1] = to_v
        return np.clip(spa_v, self.spa_min_v, self.spa_max_v)

    @classmethod
    def of(
        cls,
        config: RigConfig,
        cycle_daq_v: np.ndarray,
        rest_from_s: float,
        phi0_rad: float,
        ramp_slew_daq_v_per_s: float,
        physics: PhysicsPrediction | None = None,
        base_n: float | None = None,
    ) -> PositionerDrive:
        """From a run's plan on a rig: its forward period (DAQ volts), when in a period the
        rotor rests, φ0, the rig's ramp slew, and the physics when the rig is simulated."""
        gain = config.amplifier.gain_v_per_v
        radius_m = config.motor.contact_radius_m
        stroke_m_per_v = config.motor.stroke_m_per_v
        step_rad = phi0_rad
        accel = FALLBACK_SCAN_ACCEL_RAD_S2
        if physics is not None:
            radius_m, stroke_m_per_v = physics.radius_m, physics.stroke_m_per_v
            step_rad, accel = physics.step_rad, SCAN_SHARE * physics.critical_accel_rad_s2
        return cls(
            rate_hz=config.daq.rate_hz,
            gain_v_per_v=gain,
            spa_min_v=max(config.spa.min_v, config.amplifier.output_min_v),
            spa_max_v=min(config.spa.max_v, config.amplifier.output_max_v),
            forward_cycle_v=np.asarray(cycle_daq_v, dtype=np.float64) * gain,
            rest_from_samples=round(rest_from_s * config.daq.rate_hz),
            stroke_rad_per_v=stroke_m_per_v / radius_m,
            step_prior_rad=abs(step_rad),
            scan_accel_rad_s2=accel,
            edge_slew_v_per_s=ramp_slew_daq_v_per_s * gain,
            base_n=base_n,
        )


@dataclass(frozen=True)
class PhysicsPrediction:
    """What the physics of a simulated rig (or an identified twin) says before measuring."""

    radius_m: float
    stroke_m_per_v: float
    step_rad: float  # the forward step of the drive (the paper's analytic model)
    critical_accel_rad_s2: float  # ε_c


def suited_n(params: object, drive: object) -> float | None:
    """The base number of a power ``drive`` that suits the load of ``params`` (a
    `FrictionParams`): the one whose forward step the paper's analytic model predicts
    largest (`step_without_loss_rad`; PHYSICS.md, Fig. 10), among 1 and the integers from 2
    up to the drive's own n, so no rise is faster than the drive the engine's preflight
    passed. On the paper bench: 16, 10, 7, 5 at 0, 0.5, 1, 1.5 g (the paper's measured
    best: 16, 10, 8, 4). None for another shape or without physics."""
    from sim_backend.physics import FrictionParams
    from sim_backend.physics.analytic import step_without_loss_rad

    n = getattr(drive, "n", None)
    if not isinstance(params, FrictionParams) or n is None:
        return None
    amplitude_v = float(getattr(drive, "amplitude_v"))  # noqa: B009 (a PowerDrive)
    rise_s = float(getattr(drive, "rise_s"))  # noqa: B009
    candidates = {1.0, *(float(k) for k in range(2, math.floor(n) + 1))} | (
        {n} if n >= 2 else set()
    )
    return max(
        sorted(candidates),
        key=lambda k: step_without_loss_rad(params, amplitude_v, rise_s, k),
    )


def predict(params: object, drive: object) -> PhysicsPrediction | None:
    """The analytic prediction for a power drive on ``params`` (a `FrictionParams`), None
    for another shape (its step is taken as φ0)."""
    from sim_backend.physics import FrictionParams
    from sim_backend.physics.analytic import step_without_loss_rad

    if not isinstance(params, FrictionParams):
        return None
    n = getattr(drive, "n", None)
    amplitude_v = float(getattr(drive, "amplitude_v"))  # noqa: B009 (a Waveform)
    rise_s = float(getattr(drive, "rise_s"))  # noqa: B009
    step_rad = (
        step_without_loss_rad(params, amplitude_v, rise_s, float(n))
        if n is not None
        else params.stroke_m_per_v * amplitude_v / params.radius_m
    )
    return PhysicsPrediction(
        params.radius_m, params.stroke_m_per_v, step_rad, params.critical_accel_rad_s2
    )
