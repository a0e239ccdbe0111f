"""One simulated run of the bare physics: a drive, the rotor, and its step analysis.

No devices and no noise: the drive's volts go straight to the SPA stroke. This is what
`labrig simulate`, `labrig reproduce`, identify, tune, study and the design calculator
build on. Every path here runs the drive through one compiled loop, `kernels.spa_rotor`
(SPA response, integrator and per-cycle step extraction fused): `simulate` keeps the
trajectory, `simulate_cycles` streams the cycles in constant memory (`simulate_blocks` the
same as columns, for a reader of many cycles), `cycle_steps` gives the steps alone. All give
the same numbers as the stages run one after the other (`SpaResponse`, `Rotor.advance`,
`analyse_cycles`: tests/sim_backend/test_fused.py).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from drivers.errors import ConfigError
from labrig.analysis import CycleResult, StepSummary
from labrig.analysis.steps import MODES
from labrig.waveforms import MAX_SAMPLES, Waveform
from sim_backend.physics import SPA_DELAY_SAMPLES, FrictionParams, Rotor, Trajectory, phi0_rad
from sim_backend.physics.spa import SpaResponse

Drive = Waveform  # any registered shape
LOSS_TOLERANCE = 1e-3  # backward travel below this share of φ0 does not make a stick-slip cycle
CHUNK_SAMPLES = 1 << 20  # drive samples per compiled call when streaming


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
    """Drive the rotor from rest for ``cycles`` periods and analyse every cycle; the run's
    volts and trajectory are kept (so at most `waveforms.MAX_SAMPLES` samples)."""
    drive_v = drive.samples(rate_hz, cycles)
    run = _FusedRun(params, drive, rate_hz, cycles)
    trajectory, rows = run.advance(drive_v.size, keep=True)
    summary = StepSummary(tuple(run.block(rows).cycles()), frequency_hz=rate_hz / run.period)
    return SimulatedRun(params, drive, rate_hz, drive_v, trajectory, summary)


def simulate_cycles(
    params: FrictionParams,
    drive: Drive,
    rate_hz: float,
    cycles: int,
    *,
    chunk_samples: int = CHUNK_SAMPLES,
) -> Iterator[CycleResult]:
    """The cycles of ``simulate(params, drive, rate_hz, cycles).summary``, one by one as
    they are computed, in memory that does not grow with the run (``chunk_samples`` drive
    samples at a time; any chunking gives the same cycles): no cap on the run's samples,
    only `cycle_steps`'s limits. A bad drive or count raises here, before the first cycle
    is asked for."""
    blocks = simulate_blocks(params, drive, rate_hz, cycles, chunk_samples=chunk_samples)
    return (cycle for block in blocks for cycle in block.cycles())


def simulate_blocks(
    params: FrictionParams,
    drive: Drive,
    rate_hz: float,
    cycles: int,
    *,
    chunk_samples: int = CHUNK_SAMPLES,
) -> Iterator[CycleBlock]:
    """`simulate_cycles`'s cycles as they come, a block of columns per ``chunk_samples``
    drive samples: for a reader of many cycles, which a Python object per cycle would
    slow (`labrig simulate` formats its rows a block at a time). Raises as it does."""
    run = _FusedRun(params, drive, rate_hz, cycles)
    return (run.block(rows) for rows in run.stream(chunk_samples))


@dataclass(frozen=True, eq=False)
class CycleBlock:
    """Consecutive cycles of a run as columns: cycle ``first`` + k is row k."""

    first: int
    start_s: np.ndarray
    step_rad: np.ndarray
    overshoot_rad: np.ndarray
    loss_rad: np.ndarray
    mode_index: np.ndarray  # into `analysis.steps.MODES`

    def __len__(self) -> int:
        return int(self.step_rad.size)

    @property
    def mode_counts(self) -> np.ndarray:
        """Cycles of each of `MODES`, in its order."""
        return np.bincount(self.mode_index, minlength=len(MODES))

    def cycles(self) -> Iterator[CycleResult]:
        columns = (self.start_s, self.step_rad, self.overshoot_rad, self.loss_rad)
        values = zip(*(c.tolist() for c in columns), self.mode_index.tolist(), strict=True)
        for k, (start_s, step, overshoot, loss, mode) in enumerate(values, self.first):
            yield CycleResult(k, start_s, step, overshoot, loss, MODES[mode])


def cycle_steps(params: FrictionParams, drive: Drive, rate_hz: float, cycles: int) -> np.ndarray:
    """The step of every cycle [rad, along the drive direction] of ``simulate(params, drive,
    rate_hz, cycles)``, without keeping the trajectory: the fast path for fits, tuning and
    design studies.

    Same physics, same samples and same cycle windows as `simulate` (its
    ``summary.steps_rad``, to rounding): cycle k's step is the angle at the start of cycle
    k + 1 minus at the start of cycle k, both taken one sample after the drive's period
    edges (the SPA's lag), and the last cycle ends at the run's last sample. Returns a
    float64 array of ``cycles`` values. ConfigError for a drive the rate cannot sample, a
    period over `waveforms.MAX_SAMPLES` samples, or ``cycles`` outside 1 … MAX_SAMPLES (a
    sequence point's limit); unlike `simulate`, no cap on the run's samples.
    """
    run = _FusedRun(params, drive, rate_hz, cycles)
    return np.concatenate([rows[:, 0] for rows in run.stream(CHUNK_SAMPLES)])


class _FusedRun:
    """One drive from rest through `kernels.spa_rotor`, block by block; the drive is one
    period of volts that the loop repeats."""

    def __init__(self, params: FrictionParams, drive: Drive, rate_hz: float, cycles: int) -> None:
        if isinstance(cycles, bool) or not (isinstance(cycles, int) and 1 <= cycles <= MAX_SAMPLES):
            raise ConfigError(
                f"cycles={cycles!r} is not allowed: it must be an integer from 1 to "
                f"{MAX_SAMPLES:,} (as a sequence point's)"
            )
        self.period = drive.period_samples(rate_hz)
        if self.period > MAX_SAMPLES:  # one period is built at once, the run is not
            raise ConfigError(
                f"frequency_hz={drive.frequency_hz:g} at rate_hz={rate_hz:g} gives "
                f"{self.period:.3g} samples a period: at most {MAX_SAMPLES:,} (a higher "
                f"frequency_hz or a lower rate_hz)"
            )
        self.volts = drive.samples(rate_hz, 1)
        self.rise = round(drive.rise_s * rate_hz)
        if not 1 <= self.rise < self.period:
            raise ConfigError(
                f"rise_s={drive.rise_s:g} s at rate_hz={rate_hz:g} is {self.rise} samples: "
                f"the step analysis needs 1 to {self.period - 1} (a higher rate_hz)"
            )
        self.rate_hz = rate_hz
        self.total = self.period * cycles
        # the SPA's turn at the end of the rise acts in the interval after that sample
        self.lag = math.floor(SPA_DELAY_SAMPLES)
        self.direction = 1 if drive.direction == "forward" else -1
        # the SPA's ringing after the return drags a few nrad back: not a step loss
        self.loss_tolerance_rad = LOSS_TOLERANCE * phi0_rad(params, drive.amplitude_v)
        self.spa = SpaResponse(params, rate_hz)
        self.rotor = Rotor(params, rate_hz)
        self.state = self.rotor.state_array()
        # intervals done, place in the cycle, open cycle (see kernels.spa_rotor)
        self.cycle_state = np.array([0.0, -self.lag, 0.0, 0.0, 0.0, 0.0, 0.0])
        self.src = 0
        self.done = 0
        self.closed = 0

    def advance(self, count: int, *, keep: bool) -> tuple[Trajectory, np.ndarray]:
        """The next ``count`` samples: their trajectory (empty unless ``keep``) and a row
        [step, overshoot, loss, any stuck, stuck at the rise's end] per cycle closed."""
        from sim_backend import kernels  # numba: imported on first use

        if not 0 <= count <= self.total - self.done:  # past the run's end the loop never ends
            raise ValueError(f"{count} samples asked, {self.total - self.done} left in the run")
        kept = count if keep else 0
        angle, velocity, stuck = np.empty(kept), np.empty(kept), np.empty(kept, dtype=np.bool_)
        rows = np.empty((count // self.period + 2, 5))
        shape = (self.period, self.rise, self.direction, self.total)
        self.src, closed, bad = kernels.spa_rotor(
            self.volts, self.src, count, self.spa.kernel_args, self.spa.resonance_state,
            self.rotor.kernel_args, self.state, keep, angle, velocity, stuck,
            shape, self.cycle_state, rows,
        )  # fmt: skip
        if bad >= 0:  # a waveform's volts are finite; the SPA and its faults keep them so
            raise ConfigError(f"drive sample {self.done + bad}: SPA displacement not finite")
        self.done += count
        return Trajectory(angle, velocity, stuck), rows[:closed]

    def stream(self, chunk_samples: int) -> Iterator[np.ndarray]:
        """The cycle rows of the whole run, ``chunk_samples`` samples at a time."""
        while self.done < self.total:
            yield self.advance(min(chunk_samples, self.total - self.done), keep=False)[1]

    def block(self, rows: np.ndarray) -> CycleBlock:
        """Rows as cycles, numbered on from the ones already given; the modes as
        `analyse_cycles` decides them."""
        step, overshoot, loss, any_stuck, stuck_at_rise_end = rows.T
        mode = np.select(
            [any_stuck == 0.0, loss > self.loss_tolerance_rad, stuck_at_rise_end == 0.0],
            [_SLIP_SLIP, _STICK_SLIP, _STICK_SLIP_SHOOT],
            _STICK_SHOOT,
        )
        first = self.closed
        self.closed += rows.shape[0]
        start_s = (np.arange(first, self.closed) * self.period + self.lag) / self.rate_hz
        return CycleBlock(first, start_s, step, overshoot, loss, mode)


_SLIP_SLIP, _STICK_SLIP, _STICK_SLIP_SHOOT, _STICK_SHOOT = (
    MODES.index(m) for m in ("slip-slip", "stick-slip", "stick-slip-shoot", "stick-shoot")
)
