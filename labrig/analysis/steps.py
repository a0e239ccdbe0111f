"""Per-cycle step, overshoot, step loss and motion mode of a rotor angle trajectory.

Definitions (the paper's Fig. 3, signs taken along the drive direction):
- step: angle at the start of the next cycle minus angle at the start of this one;
- overshoot: the furthest forward travel after the rise ends (t > T1), the "a" of φ = φ0 + a − b;
- loss: the backward travel from that furthest point to the cycle's end, the "b";
- mode: ``stick-shoot`` (stuck through the rise, no loss), ``stick-slip-shoot`` (slipping at
  the end of the rise), ``stick-slip`` (with step loss, saw-tooth-like), ``slip-slip`` (never
  sticks in the cycle).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

MODES = ("stick-shoot", "stick-slip-shoot", "stick-slip", "slip-slip")


@dataclass(frozen=True)
class CycleResult:
    index: int
    start_s: float
    step_rad: float
    overshoot_rad: float
    loss_rad: float
    mode: str


@dataclass(frozen=True)
class StepSummary:
    cycles: tuple[CycleResult, ...]
    frequency_hz: float

    @property
    def steps_rad(self) -> np.ndarray:
        return np.array([c.step_rad for c in self.cycles])

    @property
    def mean_step_rad(self) -> float:
        return float(np.mean(self.steps_rad)) if self.cycles else float("nan")

    @property
    def std_step_rad(self) -> float:
        return float(np.std(self.steps_rad)) if self.cycles else float("nan")

    @property
    def mean_velocity_rad_s(self) -> float:
        """Average angular velocity: one mean step per drive period."""
        return self.mean_step_rad * self.frequency_hz

    @property
    def mode(self) -> str:
        """The most frequent cycle mode (ties: the first in `MODES` order)."""
        counts = Counter(c.mode for c in self.cycles)
        return max(MODES, key=lambda m: (counts[m], -MODES.index(m))) if counts else "none"


def analyse_cycles(
    angle_rad: np.ndarray,
    rate_hz: float,
    period_samples: int,
    rise_samples: int,
    stuck: np.ndarray,
    *,
    direction: int = 1,
    start_angle_rad: float = 0.0,
    lag_samples: int = 0,
    loss_tolerance_rad: float = 1e-9,
) -> StepSummary:
    """Analyse every whole drive cycle of a trajectory sampled at ``rate_hz``.

    ``angle_rad[i]`` and ``stuck[i]`` describe the rotor at the end of sample interval i, so the
    angle at the start of cycle k is ``angle_rad[k * period_samples - 1]`` (``start_angle_rad``
    for k = 0). ``direction`` is +1 for a forward drive, -1 for the mirrored backward one.
    ``lag_samples`` shifts the cycle windows by the response delay between the drive samples
    and the motion (amplifier, SPA, sensor); the last window is cut at the trajectory's end.
    """
    along = direction * np.asarray(angle_rad, dtype=np.float64)
    before = np.concatenate([[direction * start_angle_rad], along])  # before[i]: at time i/rate
    cycles = []
    for k in range(along.size // period_samples):
        start = k * period_samples + lag_samples
        end = min(start + period_samples, along.size)
        rise_end = start + rise_samples
        after_rise = before[rise_end : end + 1]
        peak = float(after_rise.max())
        in_cycle = stuck[start:end]
        loss = peak - before[end]
        if not in_cycle.any():
            mode = "slip-slip"
        elif loss > loss_tolerance_rad:
            mode = "stick-slip"
        elif not stuck[rise_end - 1]:
            mode = "stick-slip-shoot"
        else:
            mode = "stick-shoot"
        cycles.append(
            CycleResult(
                index=k,
                start_s=start / rate_hz,
                step_rad=float(before[end] - before[start]),
                overshoot_rad=peak - float(before[rise_end]),
                loss_rad=float(loss),
                mode=mode,
            )
        )
    return StepSummary(tuple(cycles), frequency_hz=rate_hz / period_samples)
