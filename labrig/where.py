"""Where the rotor is: its angle on the sensor's absolute scale, and the run that reads it.

The reference holds across commands, as the issue asks: the sensor's absolute reading (a
capaNCDT measures absolute distance; `labrig move` and `labrig where` never zero it, where
a sequence's runs do at their start) and ``sensor.zero_m``, the reading where the angle is 0
(unset: mid-range, where the simulated target starts). So

    angle_rad = (reading_m - zero_m) / sensor.radius_m

and the sensor sees angles from ``-zero_m / radius_m`` to ``(range_m - zero_m) / radius_m``.

An angle "now" is the mean of the valid samples over a window with the DAQ holding 0 V (the
rotor at rest), its uncertainty the standard error of that mean (the sample-to-sample scatter
over the square root of the count: white sensor noise, which the sensor's bandwidth above
the sample rate's half keeps nearly so). `mean_angle` is the one computation, for the
command, the controller's final angle and any reader of a recorded file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from drivers.errors import LabrigError
from drivers.types import SampleBlock, SampleStatus
from labrig.drive_source import DriveBlock, StreamTime

if TYPE_CHECKING:  # `labrig --help` reads WHERE_WINDOW_S: the config package is not for it
    from labrig.config import RigConfig
    from labrig.sequence import Sequence

WHERE_WINDOW_S = 0.05  # `labrig where` averages this long: 5000 samples at 100 kS/s
WHERE_SETTLE_S = 0.005  # after the start, before the window (the sensor's filter settles)


@dataclass(frozen=True)
class AngleReference:
    """How a sensor reading (m, absolute) is a rotor angle (rad), from the rig's config."""

    zero_m: float
    radius_m: float
    range_m: float

    @classmethod
    def of(cls, config: RigConfig) -> AngleReference:
        s = config.sensor
        return cls(s.range_m / 2 if s.zero_m is None else s.zero_m, s.radius_m, s.range_m)

    def angle_rad(self, reading_m: np.ndarray) -> np.ndarray:
        return (np.asarray(reading_m, dtype=np.float64) - self.zero_m) / self.radius_m

    @property
    def seen_rad(self) -> tuple[float, float]:
        """The angles the sensor can see (its range), lowest first."""
        return -self.zero_m / self.radius_m, (self.range_m - self.zero_m) / self.radius_m


@dataclass(frozen=True)
class AngleReading:
    angle_rad: float
    uncertainty_rad: float  # standard error of the mean
    samples: int  # valid samples averaged
    from_s: float  # the window, on the run's timebase
    to_s: float


def mean_angle(
    reference: AngleReference,
    time_s: np.ndarray,
    reading_m: np.ndarray,
    status: np.ndarray,
    from_s: float,
    to_s: float,
) -> AngleReading:
    """The mean angle of the valid samples taken in ``[from_s, to_s)``; `LabrigError` if
    there are fewer than two (no mean, or no scatter to say how sure it is)."""
    inside = (time_s >= from_s) & (time_s < to_s) & (status == SampleStatus.VALID)
    angles = reference.angle_rad(reading_m[inside])
    if angles.size < 2:
        raise LabrigError(
            f"sensor: {angles.size} valid sample(s) from {from_s:.4f} s to {to_s:.4f} s: "
            "no angle to give (out of range, or samples missing)"
        )
    spread = float(np.std(angles, ddof=1))
    return AngleReading(
        float(np.mean(angles)), spread / np.sqrt(angles.size), int(angles.size), from_s, to_s
    )


class HoldAndRead:
    """A `DriveSource` that holds the DAQ at 0 V and reads the angle: the sensor's samples
    from `settle_s` for `window_s` (`labrig where`, the rotor at rest)."""

    def __init__(
        self,
        reference: AngleReference,
        window_s: float = WHERE_WINDOW_S,
        settle_s: float = WHERE_SETTLE_S,
    ) -> None:
        self.reference, self.window_s, self.settle_s = reference, window_s, settle_s
        self._time: list[np.ndarray] = []
        self._reading: list[np.ndarray] = []
        self._status: list[np.ndarray] = []

    first_v = 0.0
    unit_samples = 1

    @property
    def end_s(self) -> float:
        return self.settle_s + self.window_s

    def start(self, stream: StreamTime) -> None:
        pass

    def next_block(self, room: int, stream: StreamTime) -> DriveBlock:
        return DriveBlock(np.zeros(max(1, min(room, stream.write_ahead))), "hold")

    def measured(self, block: SampleBlock, stream: StreamTime) -> None:
        self._time.append(block.time_s)
        self._reading.append(block.displacement_m)
        self._status.append(block.status)

    def finished(self, stream: StreamTime) -> None:
        pass

    def reading(self) -> AngleReading:
        """The angle over the window; `LabrigError` if the run ended before it was read."""
        if not self._time:
            raise LabrigError("sensor: no samples read: no angle to give")
        return mean_angle(
            self.reference,
            np.concatenate(self._time),
            np.concatenate(self._reading),
            np.concatenate(self._status),
            self.settle_s,
            self.settle_s + self.window_s,
        )


def command_sequence(rig_path: Path | None, what: str) -> Sequence:
    """The sequence of one point the engine runs a command's source on (`labrig where`,
    `labrig move`): the rig and the default [drive] (the paper's forward power drive: a
    move's stick-slip cycle, planned and preflighted by the engine before any output), no
    settle (the source rests as it needs). Its text, recorded with the run, says ``what``
    the run is on its first line and loads as that same sequence."""
    from labrig.sequence import DriveSpec, RunSpec, Sequence

    lines = [f"# {what}"]
    if rig_path is not None:
        lines.append(f"rig = {json.dumps(str(rig_path.resolve()))}")
    lines += ["[run]", "cycles = 1", "settle_s = 0.0"]
    run = RunSpec(cycles=1, settle_s=0.0)
    name = Path(f"{what.split()[1]}.toml")  # "labrig where ...": where.toml, in messages
    return Sequence(name, "\n".join(lines) + "\n", rig_path, DriveSpec(), run, {}, "grid", ())
