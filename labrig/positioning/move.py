"""What a move asks (`MoveSpec`, checked before any output) and how it ended (`MoveOutcome`).

Angles are the rotor angle on the sensor's absolute scale (`labrig.where.AngleReference`),
rad; times are on the run's drive timebase (t = 0 at the AO start trigger), s.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from drivers.errors import ConfigError
from labrig.phases import PhaseSpan

DEFAULT_TOLERANCE_RAD = 1e-6  # one hundredth of a step of the paper bench
DEFAULT_HOLD_S = 0.05
DEFAULT_TIMEOUT_S = 30.0
PARKED_WINDOW_S = 0.03  # the final angle: the sensor's mean over this long after parking


class MovePhase(enum.Enum):
    """Where a move is; the names are those its record's phase table holds."""

    LOCATE = "locate"  # at rest, reading where the rotor starts
    COARSE = "coarse"  # bursts of stick-slip cycles toward the target
    FINE = "fine"  # the SPA's own stroke, servoed on the sensor (re-centred by slips)
    HOLD = "hold"  # within tolerance, energised, for `hold_s`
    PARK = "park"  # the SPA released to 0 V by a fast edge, the rotor read after it
    REAPPROACH = "re-approach"  # fine again from 0 V after a park outside tolerance
    DONE = "done"


@dataclass(frozen=True)
class MoveSpec:
    """A closed-loop move. ``velocity_rad_s``: the highest velocity the rotor may take, the
    coarse phase's mean over its cycles and every scan's peak (inf: the drive's own)."""

    target_rad: float
    tolerance_rad: float = DEFAULT_TOLERANCE_RAD
    hold_s: float = DEFAULT_HOLD_S
    soft_limit_min_rad: float = -math.inf
    soft_limit_max_rad: float = math.inf
    velocity_rad_s: float = math.inf
    timeout_s: float = DEFAULT_TIMEOUT_S
    park_attempts: int = 5  # releases tried before the move ends outside tolerance

    def __post_init__(self) -> None:
        """`ConfigError` in one line, before anything is output."""
        for name in ("target_rad", "soft_limit_min_rad", "soft_limit_max_rad"):
            value = getattr(self, name)
            if math.isnan(value) or (name == "target_rad" and not math.isfinite(value)):
                raise ConfigError(f"move: {name} = {value!r} is not an angle")
        for name in ("tolerance_rad", "velocity_rad_s", "timeout_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"move: {name} = {getattr(self, name)!r}: must be > 0")
        if not (math.isfinite(self.hold_s) and self.hold_s >= 0):
            raise ConfigError(f"move: hold_s = {self.hold_s!r}: must be >= 0")
        if self.park_attempts < 1:
            raise ConfigError(f"move: park_attempts = {self.park_attempts}: must be >= 1")
        if self.soft_limit_min_rad > self.soft_limit_max_rad:
            raise ConfigError(
                f"move: soft limits {self.soft_limit_min_rad:g} > {self.soft_limit_max_rad:g} rad"
            )
        self.require_within_limits(self.target_rad)

    def require_within_limits(self, angle_rad: float, what: str = "target") -> None:
        low, high = self.soft_limit_min_rad, self.soft_limit_max_rad
        if not low <= angle_rad <= high:
            raise ConfigError(
                f"move: {what} {angle_rad:.9g} rad is outside the soft limits "
                f"[{low:.9g}, {high:.9g}] rad; nothing was output"
            )


@dataclass(frozen=True)
class AngleWindow:
    """The mean of the sensor's valid samples over [from_s, to_s): any reader of the file
    can recompute it."""

    angle_rad: float
    uncertainty_rad: float  # standard error of the mean
    from_s: float
    to_s: float


@dataclass(frozen=True)
class MoveOutcome:
    target_rad: float
    tolerance_rad: float
    parked: AngleWindow | None  # the final angle, after the last release
    held: AngleWindow | None  # the hold, energised (None: no hold reached)
    held_drift_rad: float  # last minus first 10-50 ms (a quarter) of the hold
    settle_s: float  # when the sensor first showed the target within tolerance (to stay)
    steps: int  # stick-slip cycles driven, both directions
    learned_step_forward_rad: float
    learned_step_backward_rad: float
    park_attempts: int
    park_drag_rad_per_v: tuple[float, float]  # learned release drag: falling, rising edges
    phases: tuple[PhaseSpan, ...] = field(default=())
    drive_n: float = math.nan  # the base number of the move's power drive (NaN: another shape)

    @property
    def final_error_rad(self) -> float:
        return math.nan if self.parked is None else self.parked.angle_rad - self.target_rad

    @property
    def held_error_rad(self) -> float:
        return math.nan if self.held is None else self.held.angle_rad - self.target_rad

    @property
    def within_tolerance(self) -> bool:
        return abs(self.final_error_rad) <= self.tolerance_rad
