"""Per-cycle step, overshoot, step loss and motion mode of a rotor angle trajectory.

Definitions (the paper's Fig. 3, signs taken along the drive direction):
- step: angle at the start of the next cycle minus angle at the start of this one;
- overshoot: the furthest forward travel after the rise ends (t > T1), the "a" of φ = φ0 + a − b;
- loss: the backward travel from that furthest point to the cycle's end, the "b";
- mode: ``stick-shoot`` (stuck through the rise, no loss), ``stick-slip-shoot`` (slipping at
  the end of the rise), ``stick-slip`` (with step loss, saw-tooth-like), ``slip-slip`` (never
  sticks in the cycle), ``near n* (not resolved)`` (measured only: the drive is predicted to
  slip late in the rise, but the lag at T1 is below the sensor's noise floor).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

NEAR_N_STAR = "near n* (not resolved)"
MODES = ("stick-shoot", "stick-slip-shoot", "stick-slip", "slip-slip", NEAR_N_STAR)
MODE_BYTES = 24  # longest mode, NEAR_N_STAR (22), as fixed-length text in a file


def _column(units: str, long_name: str) -> Any:
    return field(metadata={"units": units, "long_name": long_name})


@dataclass(frozen=True)
class CycleResult:
    """One analysed drive cycle. Its fields are THE declaration of the per-cycle columns:
    the recorder's step table, the reader, `inspect --json`, `export` and the GUI take them
    from `CYCLE_COLUMNS`, so a new column is one field here, or one derived `Column` entry
    in `CYCLE_COLUMNS` (its values, as recorded or read back, in ``derived``)."""

    index: int = _column("", "cycle number in the run, from 0")
    start_s: float = _column("s", "cycle start on the run timebase")
    step_rad: float = _column("rad", "step: angle at the next cycle's start minus at this one's")
    overshoot_rad: float = _column("rad", "overshoot: furthest travel after the rise")
    loss_rad: float = _column("rad", "step loss: back travel from the furthest point")
    mode: str = _column("", "motion mode: " + " | ".join(MODES))
    derived: Mapping[str, Any] = field(default_factory=dict, compare=False)  # not a column


@dataclass(frozen=True)
class Column:
    name: str
    dtype: np.dtype[Any]  # in memory and in the file
    units: str  # "" for indices and text
    long_name: str
    # A derived column's value from the cycle's fields; None: the field of this name.
    value: Callable[[CycleResult], Any] | None = None

    def of(self, cycle: CycleResult) -> Any:
        """This column's value for ``cycle`` (a derived one: as read back, else computed)."""
        if self.value is None:
            return getattr(cycle, self.name)
        return cycle.derived[self.name] if self.name in cycle.derived else self.value(cycle)


_DTYPES: Mapping[str, np.dtype[Any]] = {  # annotations are text here
    "int": np.dtype(np.int64),
    "float": np.dtype(np.float64),
    "str": np.dtype(f"S{MODE_BYTES}"),
}
# THE per-cycle columns, in file order: CycleResult's fields, then any derived column
# appended (one entry: a `Column` with its ``value``). Readers iterate it when they run.
CYCLE_COLUMNS: list[Column] = [
    Column(f.name, _DTYPES[str(f.type)], f.metadata["units"], f.metadata["long_name"])
    for f in dataclasses.fields(CycleResult)
    if f.name != "derived"
]


def cycle_values(cycle: CycleResult) -> dict[str, Any]:
    """Every column's value for ``cycle``, by name, in `CYCLE_COLUMNS` order."""
    return {c.name: c.of(cycle) for c in CYCLE_COLUMNS}


def cycle_rows(cycles: Iterable[CycleResult]) -> dict[str, np.ndarray]:
    """Cycles as one array per column of `CYCLE_COLUMNS` (text as UTF-8 bytes)."""
    cycles = list(cycles)
    return {
        c.name: np.array([_encoded(c.of(cycle)) for cycle in cycles], dtype=c.dtype).reshape(
            len(cycles)
        )
        for c in CYCLE_COLUMNS
    }


def cycles_of(columns: Mapping[str, np.ndarray]) -> tuple[CycleResult, ...]:
    """The inverse of `cycle_rows`: columns (possibly of unequal length) back to cycles."""
    present = [c for c in CYCLE_COLUMNS if c.value is None or c.name in columns]
    n = min(len(columns[c.name]) for c in present) if present else 0
    values = {c.name: columns[c.name][:n].tolist() for c in present}
    derived = {c.name for c in present if c.value is not None}
    return tuple(
        CycleResult(
            **{k: _decoded(v[i]) for k, v in values.items() if k not in derived},
            derived={k: _decoded(values[k][i]) for k in derived},
        )
        for i in range(n)
    )


def _encoded(value: Any) -> Any:
    return value.encode() if isinstance(value, str) else value


def _decoded(value: Any) -> Any:
    return (
        value.decode("utf-8", errors="replace").rstrip("\x00")
        if isinstance(value, bytes)
        else value
    )


@dataclass(frozen=True)
class StepStats:
    """Running statistics of a run's steps (Welford): what every summary shows, in constant
    memory however long the run; the cycles themselves go to the recording."""

    count: int = 0
    mean_step_rad: float = math.nan
    m2_rad2: float = 0.0  # sum of squared deviations from the mean
    mode_counts: tuple[int, ...] = (0,) * len(MODES)  # per `MODES`

    def added(self, cycle: CycleResult) -> StepStats:
        modes = [0] * len(MODES)
        if cycle.mode in MODES:  # a row a crash cut short has none
            modes[MODES.index(cycle.mode)] = 1
        return self.extended((cycle.step_rad,), modes)

    def extended(self, steps_rad: Iterable[float], mode_counts: Iterable[int]) -> StepStats:
        """These steps added in turn (the same numbers as `added` cycle by cycle), and
        ``mode_counts`` cycles of each of `MODES`: a block of cycles at once."""
        count, m2 = self.count, self.m2_rad2
        mean = 0.0 if count == 0 else self.mean_step_rad
        for step in steps_rad:
            count += 1
            delta = step - mean
            mean += delta / count
            m2 += delta * (step - mean)
        if count == 0:
            return self
        modes = tuple(int(a + b) for a, b in zip(self.mode_counts, mode_counts, strict=True))
        return StepStats(count, mean, m2, modes)

    @classmethod
    def of(cls, cycles: Iterable[CycleResult]) -> StepStats:
        stats = cls()
        for cycle in cycles:
            stats = stats.added(cycle)
        return stats

    @property
    def std_step_rad(self) -> float:
        """Population standard deviation (numpy's default), NaN without cycles."""
        return math.sqrt(self.m2_rad2 / self.count) if self.count else math.nan

    @property
    def mode(self) -> str:
        """The most frequent cycle mode (ties: the first in `MODES` order); "none" if none."""
        if not self.count:
            return "none"
        return max(MODES, key=lambda m: (self.mode_counts[MODES.index(m)], -MODES.index(m)))


@dataclass(frozen=True)
class StepSummary:
    """A run's step results. ``cycles`` holds every cycle where they are few and at hand (a
    simulation, a recording read back); a live run's summary has only ``stats`` (its cycles
    went to the recording as they closed), so its memory does not grow with the run."""

    cycles: tuple[CycleResult, ...]
    frequency_hz: float
    stats: StepStats = field(default_factory=StepStats)
    # the run's mode where its analysis decided it from all cycles together (the ensemble
    # average of `labrig.analysis.measured`); None: the most frequent cycle mode
    point_mode: str | None = None

    def __post_init__(self) -> None:
        if self.cycles and self.stats.count == 0:
            object.__setattr__(self, "stats", StepStats.of(self.cycles))

    @classmethod
    def running(
        cls, stats: StepStats, frequency_hz: float, point_mode: str | None = None
    ) -> StepSummary:
        return cls((), frequency_hz, stats, point_mode)

    @property
    def count(self) -> int:
        """Cycles analysed (whether or not they are kept in ``cycles``)."""
        return self.stats.count

    def column(self, name: str) -> np.ndarray:
        """One field of every kept cycle, e.g. "step_rad"."""
        return np.array([getattr(c, name) for c in self.cycles])

    @property
    def steps_rad(self) -> np.ndarray:
        return self.column("step_rad")

    @property
    def mean_step_rad(self) -> float:
        return self.stats.mean_step_rad if self.count else math.nan

    @property
    def std_step_rad(self) -> float:
        return self.stats.std_step_rad

    @property
    def mean_velocity_rad_s(self) -> float:
        """Average angular velocity: one mean step per drive period."""
        return self.mean_step_rad * self.frequency_hz

    @property
    def mode(self) -> str:
        return self.point_mode or self.stats.mode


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
