"""Moves on the default simulated rig (configs/sim.toml: the paper bench, sensor noise on)
through the engine, as `labrig move` runs them, with every sensor sample and drive sample
kept to check the controller against."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drivers.types import SampleBlock, SampleStatus
from labrig.config import RigConfig, load_rig
from labrig.engine import Engine, PointResult, RunControl, RunListener
from labrig.positioning import Knowledge, MoveSpec, Positioner
from labrig.positioning.on_rig import positioner_source
from labrig.rig import Rig, build_rig
from labrig.run_state import RunEvent
from labrig.sequence import DriveSpec, RunSpec, Sequence
from labrig.where import AngleReference

SIM_RIG = Path(__file__).parents[3] / "configs" / "sim.toml"


def sim_config(**physics: float) -> RigConfig:
    """The sim rig with ``physics``, and a watchdog and a stall check that a loaded machine
    cannot trip (at load ~40 the 2 s watchdog did): the verdicts are on the drive's timebase."""
    config = load_rig(SIM_RIG)
    safety = dataclasses.replace(config.safety, watchdog_s=60.0, sensor_stall_s=60.0)
    sim = dataclasses.replace(config.sim, physics=physics)
    return dataclasses.replace(config, sim=sim, safety=safety)


@contextmanager
def sim_rig(**physics: float) -> Iterator[Rig]:
    rig = build_rig(sim_config(**physics))
    try:
        yield rig
    finally:
        rig.close()


@dataclass
class Recorded(RunListener):
    """Every sensor sample (as angles) and every drive sample (DAQ volts) of a run."""

    reference: AngleReference
    on_block: Callable[[SampleBlock], None] | None = None
    t_s: list[np.ndarray] = field(default_factory=list)
    angle_rad: list[np.ndarray] = field(default_factory=list)
    drive: list[np.ndarray] = field(default_factory=list)
    events: list[RunEvent] = field(default_factory=list)

    def sensor_block(self, block: SampleBlock) -> None:
        ok = block.status == SampleStatus.VALID
        self.t_s.append(block.time_s[ok])
        self.angle_rad.append(self.reference.angle_rad(block.displacement_m[ok]))
        if self.on_block is not None:
            self.on_block(block)

    def event(self, event: RunEvent) -> None:
        self.events.append(event)

    def drive_written(self, samples_daq_v: np.ndarray) -> None:
        self.drive.append(np.asarray(samples_daq_v)[0])

    def angles(self) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate(self.t_s), np.concatenate(self.angle_rad)

    def mean_angle(self, from_s: float, to_s: float) -> float:
        t, a = self.angles()
        return float(np.mean(a[(t >= from_s) & (t < to_s)]))


@dataclass
class Move:
    result: PointResult
    positioner: Positioner
    record: Recorded


def move(
    rig: Rig,
    spec: MoveSpec,
    *,
    knowledge: Knowledge | None = None,
    by_rad: float | None = None,
    on_block: Callable[[SampleBlock], None] | None = None,
    drive: DriveSpec | None = None,
    control: RunControl | None = None,
) -> Move:
    sequence = Sequence(
        Path("move.toml"), "", None, drive or DriveSpec(), RunSpec(cycles=1, settle_s=0.0),
        {}, "grid", (),
    )  # fmt: skip
    made: list[Positioner] = []
    record = Recorded(AngleReference.of(rig.config), on_block)
    source = positioner_source(rig, spec, knowledge=knowledge, by_rad=by_rad, made=made)
    engine = Engine(
        rig, sequence, listeners=[record], source=source, zero_sensor=False, control=control
    )
    (result,) = engine.run()
    return Move(result, made[0], record)
