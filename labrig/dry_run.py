"""A sequence planned and preflighted on a rig without the bench: `labrig check` and
`labrig run --dry-run`.

Every point goes through `labrig.plan.plan_point`, the planning the run engine refuses with,
against the DAQ's own limits (both DAQ backends are a PCI-6733: `drivers.ni_products`), and
through the measurement checks (`labrig.measurement_check`). No device is built, opened or
written to, so a real-bench rig config is checked on any machine. `labrig run` hands the
plans made here to its engine (`DryRun.plans_for`): a point is planned once per run.

What it says per point and in total: how long the drive runs, the peak and RMS current the
amplifier model predicts (`drivers.amplifier_model.predict`), the data the recording will
hold, the sensor samples per rest window, and the step and travel the drive is predicted to
make: simulated (3 cycles of the bare physics) on a simulated rig, the ideal step φ0 of the
motor on a real one, where no friction is known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from drivers.amplifier_model import predict
from drivers.errors import ConfigError, LabrigError
from drivers.ni_products import PCI_6733
from labrig.config import RigConfig, load_rig
from labrig.examples import resolve as resolve_example
from labrig.measurement_check import (
    measurement_warnings,
    plausibility,
    rest_samples,
    sequence_plausibility,
    travel_warning,
)
from labrig.rig import amplifier_spec

if TYPE_CHECKING:
    from drivers.types import OutputLimits
    from labrig.plan import PointPlan
    from labrig.sequence import Point, Sequence

SIMULATED_CYCLES = 3  # cycles of the bare physics that predict a simulated rig's step
# Bytes per sample as the recording stores them (labrig.recording.create): a drive sample is
# daq_v and spa_v (float64) per channel; a sensor sample displacement_m and time_s (float64),
# status (uint8) and raw (int32); an analysed cycle its CYCLE_COLUMNS row (5 × 8 + 16).
DRIVE_SAMPLE_BYTES = 2 * 8
SENSOR_SAMPLE_BYTES = 8 + 8 + 1 + 4
CYCLE_ROW_BYTES = 5 * 8 + 16


@dataclass(frozen=True)
class PointCheck:
    number: int  # 1-based, as a run counts them
    parameters: str  # the swept values, "n=4"
    duration_s: float  # settle, cycles, settle: the drive's own time
    cycles_s: float  # of which the cycles
    peak_current_a: float
    rms_current_a: float  # while the cycles run (what amplifier.rms_current_a bounds)
    data_bytes: int  # uncompressed
    rest_samples: int  # sensor samples in each rest window
    step_rad: float  # predicted, along the drive's direction
    refusals: tuple[str, ...]


@dataclass(frozen=True)
class DryRun:
    sequence: Path
    rig: str  # the rig file, or "(default rig)"
    rig_name: str
    step_basis: str  # how the steps were predicted
    points: tuple[PointCheck, ...]
    warnings: tuple[str, ...]
    refusals: tuple[str, ...] = field(default=())  # the sequence's own (e.g. a missing rig)
    # each point's plan (None: it could not be built), for `labrig run` to run as planned here
    plans: tuple[PointPlan | None, ...] = field(default=(), repr=False)

    def plans_for(self, limits: OutputLimits) -> list[PointPlan] | None:
        """The plans, for an engine whose output has ``limits``: None (the engine plans, and
        refuses as it does) if a point could not be planned or the plans' checks were made
        with other limits."""
        if not self.plans or any(plan is None or plan.limits != limits for plan in self.plans):
            return None
        return [plan for plan in self.plans if plan is not None]

    @property
    def refused(self) -> list[str]:
        return [*self.refusals, *(r for p in self.points for r in p.refusals)]

    @property
    def duration_s(self) -> float:
        return sum(p.duration_s for p in self.points)

    @property
    def data_bytes(self) -> int:
        return sum(p.data_bytes for p in self.points)

    @property
    def peak_current_a(self) -> float:
        return max((p.peak_current_a for p in self.points), default=0.0)

    @property
    def rms_current_a(self) -> float:
        """Over the whole session's drive time (rests draw no current)."""
        total_s = self.duration_s
        if not total_s:
            return 0.0
        energy = sum(p.rms_current_a**2 * p.cycles_s for p in self.points)
        return math.sqrt(energy / total_s)


def rig_of(sequence: Sequence, rig: Path | None) -> tuple[RigConfig, str]:
    """The rig a run of ``sequence`` uses (``rig``, else the sequence's ``rig = ...``, else
    the default) and its name for messages; a rig the sequence points to that fails to load
    is said with the sequence's file and key."""
    if rig is not None:
        path = resolve_example(rig, "rig")  # a bare name: the bundled rig
        return load_rig(path), str(path)
    if sequence.rig_path is None:
        return load_rig(None), "(default rig)"
    try:
        return load_rig(sequence.rig_path), str(sequence.rig_path)
    except ConfigError as exc:
        raise ConfigError(f"{sequence.path}: rig = {str(_rig_key(sequence))!r}: {exc}") from None


def _rig_key(sequence: Sequence) -> Path:
    """The rig as the sequence wrote it (relative to the sequence file)."""
    assert sequence.rig_path is not None
    try:
        return sequence.rig_path.relative_to(sequence.path.parent)
    except ValueError:
        return sequence.rig_path


def dry_run(sequence: Sequence, config: RigConfig, rig: str) -> DryRun:
    """Plan and check every point of ``sequence`` on ``config``; nothing is output."""
    from labrig.cli.config_cmd import unconfirmed

    warnings = [*plausibility(config, rig), *sequence_plausibility(sequence)]
    if rig != "(default rig)":
        warnings += unconfirmed(Path(rig))
    simulated = config.uses_sim
    points, plans, travel = [], [], []
    for number, point in enumerate(sequence.points(), start=1):
        checked, plan = _check_point(sequence, config, number, point, simulated)
        points.append(checked)
        plans.append(plan)
        if plan is not None:
            warnings += [w for w in measurement_warnings(config, plan.timing) if w not in warnings]
            settle_s = sequence.run.settle_s
            signed = checked.step_rad * plan.timing.direction
            travel.append(
                (f"run {number}", settle_s, plan.drive.period_s, sequence.run.cycles, signed)
            )
            travel.append((f"run {number}", settle_s, 0.0, 0, 0.0))  # its tail
    leaves = travel_warning(config, travel)
    basis = "simulated, bare physics" if simulated else "ideal step φ0 (no physics on a real rig)"
    return DryRun(
        sequence.path,
        rig,
        config.name,
        basis,
        tuple(points),
        tuple(warnings + ([leaves] if leaves else [])),
        plans=tuple(plans),
    )


def _check_point(
    sequence: Sequence, config: RigConfig, number: int, point: Point, simulated: bool
) -> tuple[PointCheck, PointPlan | None]:
    from labrig.cli.progress import describe_point
    from labrig.plan import plan_point

    name = describe_point(point)
    where = f"{sequence.path}: point {number} ({name})"
    try:
        plan = plan_point(config, PCI_6733.ao, sequence.run, point, simulated=simulated)
    except LabrigError as exc:
        refused = (f"{where}: {exc}",)
        empty = PointCheck(number, name, 0.0, 0.0, 0.0, 0.0, 0, 0, math.nan, refused)
        return empty, None
    refusals = tuple(f"{where}: {c}; change {c.advice}" for c in plan.refused)
    rate_hz, run = config.daq.rate_hz, sequence.run
    current = predict(amplifier_spec(config), plan.drive_daq_v, rate_hz)
    cycles_s = run.cycles * plan.drive.period_s
    duration_s = 2 * run.settle_s + cycles_s
    # the drive goes on a write-ahead past the tail, until the sensor has seen it
    drive_samples = (duration_s + config.daq.write_ahead_s) * rate_hz
    sensor_samples = duration_s * config.sensor.rate_hz
    data = (
        drive_samples * DRIVE_SAMPLE_BYTES * len(config.daq.drive_channels)
        + sensor_samples * SENSOR_SAMPLE_BYTES
        + run.cycles * CYCLE_ROW_BYTES
    )
    checked = PointCheck(
        number,
        name,
        duration_s,
        cycles_s,
        current.peak_current_a,
        current.rms_current_a,
        math.ceil(data),
        rest_samples(plan.timing, config.sensor.rate_hz),
        _step_rad(plan, config, simulated) if not refusals else math.nan,
        refusals,
    )
    return checked, plan


def _step_rad(plan: PointPlan, config: RigConfig, simulated: bool) -> float:
    """The step a cycle is predicted to make, along the drive's direction."""
    if not simulated or plan.params is None:
        return plan.timing.phi0_rad
    from labrig.simulation import simulate

    run = simulate(plan.params, plan.drive, config.daq.rate_hz, SIMULATED_CYCLES)
    return run.summary.mean_step_rad
