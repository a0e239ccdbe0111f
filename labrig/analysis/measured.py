"""Step analysis of measured (noisy, sampled) rotor data, cycle by cycle as it streams in.

The drive periods come from the recorded command: the run engine reports where each cycle
starts in the drive stream, and sensor samples carry times on the same timebase. Per cycle:
- the start and end angles are means over a rest window where the drive holds still (the
  last 40 % of the hold after the return), or, for a drive without a hold (saw-tooth), over
  ±`BOUNDARY_WINDOW_S` around the cycle boundary;
- the peak is the maximum of the angle smoothed over `SMOOTH_S` after the rise; overshoot is
  peak − angle at T1 (read one sensor lag late), loss is peak − end angle;
- the mode follows from kinematics, with thresholds set by the measured noise: slip at the
  end of the rise is seen as the rotor's lag behind φ0 at T1, where that lag is above its
  noise floor (`LAG_FLOOR_SIGMAS` sigma of its noise, at least `LAG_FLOOR_SHARE` of φ0);
  a cycle whose drive is predicted to slip (`CycleTiming.slip_onset_share`) but whose lag
  is not above it is `NEAR_N_STAR`, not resolved, rather than a label the data cannot
  back (docs/physics.md).
The run's mode is decided from all its cycles together where they stick through the rise or
slip at its end: the drive is periodic, so the mean of the cycles' lags (each read at the
same phase of the drive: the ensemble average of the sensor, read at T1) has √cycles less
noise than one cycle's; the run slips at T1 if that mean is above `ENSEMBLE_SIGMAS` of its
noise, the rest windows' spread over √cycles.
Memory is bounded: samples older than the cycle being analysed are dropped.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from drivers.types import SampleBlock, SampleStatus
from labrig.analysis.steps import NEAR_N_STAR, CycleResult, StepStats, StepSummary

SMOOTH_S = 100e-6  # peak-finding smoothing: longer than a sample, shorter than Δt2
BOUNDARY_WINDOW_S = 20e-6
REST_SHARE = 0.4
# Slip at T1 is resolved when the rotor's lag behind φ0 there is above 1.5 sigma of its
# noise (a mean of 3 samples at T1 less the start window's mean, with the rest window's
# spread) and 10 % of φ0: the cycles of a stick run (the read off by up to 4 µrad, the
# sensor's lag compensation and the SPA's delay) then stay below it, 20 of 20 in most runs
LAG_FLOOR_SIGMAS = 1.5
LAG_FLOOR_SHARE = 0.1  # of φ0: 11.7 µrad at the paper bench
# The run's ensemble lag is a slip above 3 sigma of its noise (1.5 µrad for 20 cycles of the
# paper bench): the stick runs of the Fig. 10 sweep and a second one read 2.6 sigma at most
# (an offset of ~1 sigma, the SPA's delay), the slips past n* + 1 from 3.7 sigma
ENSEMBLE_SIGMAS = 3.0
RISE_MODES = ("stick-shoot", "stick-slip-shoot", NEAR_N_STAR)  # what the lag decides between


@dataclass(frozen=True)
class CycleTiming:
    """What the analysis needs to know about the drive, in seconds on the run timebase."""

    period_s: float
    rise_s: float  # T1
    hold_from_s: float  # when the drive stops moving within the period (end of the return)
    direction: int  # +1 forward, -1 backward
    phi0_rad: float  # ideal step of the drive (S0/R)
    sensor_radius_m: float  # angle = displacement / radius
    sensor_lag_s: float = 0.0  # the sensor's delay (1 / (2π bandwidth) for a first-order one)
    # T4/T1 where the rig's physics put the slip's start in the rise (a simulated rig's
    # model); None: no prediction (a real rig), or no slip in the rise
    slip_onset_share: float | None = None


class MeasuredCycles:
    """Feed `add_cycle(t_start_s)` and sensor blocks; completed cycles come out as they close."""

    def __init__(self, timing: CycleTiming) -> None:
        self.timing = timing
        self._starts: deque[float] = deque()  # of the cycles not closed yet
        self._closed = 0  # cycles whose end has been seen, measured or not
        self._stats = StepStats()  # running statistics: memory stays flat for hours
        self.unmeasured = 0  # closed cycles without valid samples in a rest window
        self._t = np.zeros(0)
        self._angle = np.zeros(0)
        self._last_sample_s = -np.inf  # time of the last sample received, valid or not
        self._dt_s = timing.period_s  # the sensor's sample period, from its blocks
        self._lags = _LagSums()  # of the cycles whose mode the lag decides

    def add_cycle(self, start_s: float) -> None:
        self._starts.append(start_s)

    def add_block(self, block: SampleBlock) -> list[CycleResult]:
        self._dt_s = block.dt_s
        valid = block.status == SampleStatus.VALID
        self._t = np.concatenate([self._t, block.time_s[valid]])
        angle = self.timing.direction * block.displacement_m[valid] / self.timing.sensor_radius_m
        self._angle = np.concatenate([self._angle, angle])
        if len(block):
            self._last_sample_s = block.t0_s + (len(block) - 1) * block.dt_s
        closed = []
        while self._starts:
            start = self._starts[0]
            end_window = self._rest_window(start + self.timing.period_s)
            # a cycle closes once the sensor is past it, valid samples or not: with the rotor
            # out of range for good, every later cycle would otherwise wait, and be kept
            if self._last_sample_s < end_window[1]:
                break
            measured = self._analyse(self._closed, start)
            self._starts.popleft()
            self._closed += 1
            if measured is None:
                self.unmeasured += 1
            else:
                closed.append(measured)
                self._stats = self._stats.added(measured)
            keep = self._t >= end_window[0]  # the next cycle starts from this window
            self._t, self._angle = self._t[keep], self._angle[keep]
        return closed

    def summary(self) -> StepSummary:
        """The run's results; its mode from the ensemble of its cycles where it sticks
        through the rise or slips at its end (the module's docstring)."""
        mode = None
        if decided_by_ensemble(self._stats) and self._lags.count:
            if self._lags.mean_rad > ENSEMBLE_SIGMAS * self._lags.noise_rad:
                mode = "stick-slip-shoot"
            else:
                mode = NEAR_N_STAR if self._slip_predicted else "stick-shoot"
        return StepSummary.running(self._stats, 1.0 / self.timing.period_s, mode)

    @property
    def ensemble_lag_rad(self) -> tuple[float, float]:
        """The lag at T1 of the cycles' ensemble average and its noise (NaN without cycles
        the lag decides): what the run's "stick-slip-shoot" is read from."""
        if not self._lags.count:
            return math.nan, math.nan
        return self._lags.mean_rad, self._lags.noise_rad

    @property
    def _slip_predicted(self) -> bool:
        onset = self.timing.slip_onset_share
        return onset is not None and 0 < onset < 1

    def _rest_window(self, boundary_s: float) -> tuple[float, float]:
        return rest_window(self.timing, boundary_s)

    def _values_in(self, window: tuple[float, float]) -> np.ndarray:
        return self._angle[(self._t >= window[0]) & (self._t < window[1])]

    def _analyse(self, index: int, start_s: float) -> CycleResult | None:
        """The cycle's step and mode; None if a rest window has no valid sample (a step
        from flagged samples would be a guess, not a measurement)."""
        tm = self.timing
        before = self._values_in(self._rest_window(start_s))
        rest = self._values_in(self._rest_window(start_s + tm.period_s))
        after = self._values_in((start_s + tm.rise_s, start_s + tm.period_s))
        if not (before.size and rest.size and after.size):
            return None
        begin = float(before.mean())
        end, rest_var = _mean_var(rest)
        width = max(1, min(after.size, round(SMOOTH_S / self._dt_s)))
        smooth = np.convolve(after, np.ones(width) / width, mode="valid")
        peak = float(smooth.max())
        # the angle at T1, read one sensor lag later, from the three nearest samples
        t_rise_end = start_s + tm.rise_s + tm.sensor_lag_s
        at = int(np.searchsorted(self._t, t_rise_end))  # times are sorted
        near = self._angle[max(0, at - 1) : at + 2]
        at_rise_end = float(near.mean())
        # a difference of smoothed values is real only above ~3 sigma of their noise
        floor = 3.0 * float(np.sqrt(rest_var)) / np.sqrt(width)  # rest.std()
        loss = max(0.0, peak - end)
        lag = tm.phi0_rad - (at_rise_end - begin)
        lag_var = rest_var * (1 / max(1, near.size) + 1 / before.size)
        lag_floor = max(LAG_FLOOR_SIGMAS * np.sqrt(lag_var), LAG_FLOOR_SHARE * tm.phi0_rad)
        if _drifts(rest):
            mode = "slip-slip"
        elif loss > max(floor, 0.02 * tm.phi0_rad):
            mode = "stick-slip"
        elif lag > lag_floor:
            mode = "stick-slip-shoot"
        elif self._slip_predicted:  # a slip the model sees, this cycle's data cannot
            mode = NEAR_N_STAR
        else:
            mode = "stick-shoot"
        if mode in RISE_MODES:
            self._lags = self._lags.added(lag, lag_var)
        return CycleResult(index, start_s, end - begin, max(0.0, peak - at_rise_end), loss, mode)


@dataclass(frozen=True)
class _LagSums:
    """The cycles' lags at T1 summed: their mean is the ensemble average's lag."""

    count: int = 0
    sum_rad: float = 0.0
    var_sum_rad2: float = 0.0  # of the cycles' lag noise, from their rest windows

    def added(self, lag_rad: float, var_rad2: float) -> _LagSums:
        return _LagSums(self.count + 1, self.sum_rad + lag_rad, self.var_sum_rad2 + var_rad2)

    @property
    def mean_rad(self) -> float:
        return self.sum_rad / self.count

    @property
    def noise_rad(self) -> float:
        """The mean's noise: √(Σ var) / count (independent noise from cycle to cycle)."""
        return float(np.sqrt(self.var_sum_rad2)) / self.count


def decided_by_ensemble(stats: StepStats) -> bool:
    """Whether the ensemble of a run's cycles decides its mode: where most of them stick
    through the rise or slip at its end (otherwise it is their most frequent mode)."""
    return stats.mode in RISE_MODES


def analysed(
    timing: CycleTiming, starts_s: Iterable[float], blocks: Iterable[SampleBlock]
) -> StepSummary:
    """A run's cycles and mode as `MeasuredCycles` decides them, from its cycles' starts and
    the sensor's blocks, every cycle kept: a recording read back (`labrig.recording.reader`)
    gets the mode `labrig run` printed by this, not a copy of the rule."""
    analysis = MeasuredCycles(timing)
    for start_s in starts_s:
        analysis.add_cycle(start_s)
    cycles = [cycle for block in blocks for cycle in analysis.add_block(block)]
    summary = analysis.summary()
    return StepSummary(tuple(cycles), summary.frequency_hz, summary.stats, summary.point_mode)


def rest_window(tm: CycleTiming, boundary_s: float) -> tuple[float, float]:
    """Where the angle at a cycle boundary is read: the last `REST_SHARE` of the hold before
    it, or ±`BOUNDARY_WINDOW_S` about it for a drive without a hold (the preflight's
    `labrig.measurement_check` counts the sensor samples it holds)."""
    hold_s = tm.period_s - tm.hold_from_s
    if hold_s >= 0.2 * tm.period_s:
        return boundary_s - REST_SHARE * hold_s, boundary_s
    return boundary_s - BOUNDARY_WINDOW_S, boundary_s + BOUNDARY_WINDOW_S


def _drifts(rest: np.ndarray) -> bool:
    """True if the rotor still moves in its rest window: the halves' means differ by > 5 sigma."""
    half = rest.size // 2
    if half < 4:
        return False
    first, second = rest[:half], rest[half:]
    (first_mean, first_var), (second_mean, second_var) = _mean_var(first), _mean_var(second)
    sigma = np.sqrt(first_var / first.size + second_var / second.size)
    return bool(abs(second_mean - first_mean) > 5.0 * max(sigma, 1e-15))


def _mean_var(x: np.ndarray) -> tuple[float, float]:
    """``x.mean()`` and ``x.var()`` bit for bit as numpy computes them (numpy/_core/
    _methods.py: the pairwise sum over the count; the sum of the squared deviations from that
    mean over the count), in one pass of ufunc calls: per cycle, numpy's own went through its
    Python wrappers five times, a third of the engine's analysis time on a simulated bench."""
    count = x.size
    mean = np.add.reduce(x) / count
    deviation = x - mean
    return float(mean), float(np.add.reduce(deviation * deviation) / count)
