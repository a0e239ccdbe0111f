"""One sequence point made concrete before anything is output: the one `plan_point`.

Build the waveform → sample one period → the rig's preflight → the cycle timing the
analysis reads the steps by. The run engine plans every point with it before the first
output (and refuses the session on the first violated limit); the GUI's drive check and
`labrig check` plan with it too, so they accept and refuse exactly what a run would. A GUI
run hands the plans its check made to the engine, which preflights them again (a point is
planned once per run).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drivers.errors import ConfigError
from drivers.types import OutputLimits
from labrig.analysis.measured import CycleTiming
from labrig.config import RigConfig
from labrig.config.resolve import physics_params
from labrig.measurement_check import measurement_checks
from labrig.rig import Check, preflight, require_preflight
from labrig.sequence import MECHANICAL, Point, RunSpec
from labrig.waveforms import PowerDrive, Waveform

if TYPE_CHECKING:
    from sim_backend.physics import FrictionParams

# The settle rest goes out a write-ahead at a time, so its length costs no memory; a rest of
# more than 10 s at 1 MS/s (the default is 10 ms) is a typo, refused before any output.
MAX_SETTLE_SAMPLES = 10_000_000
# Checks that need the connected output's own limits; left out of a plan made without them.
DEVICE_CHECKS = ("DAQ sample rate", "DAQ codes over the drive")


@dataclass(frozen=True, eq=False)
class PointPlan:
    """A point made concrete before anything is output: drive, physics, checked limits."""

    point: Point
    drive: Waveform
    spa_v: np.ndarray  # one period, volts at the SPA
    drive_daq_v: np.ndarray  # the same period, volts at the DAQ (the amplifier's gain taken)
    timing: CycleTiming
    checks: tuple[Check, ...]  # the preflight's verdicts (without DEVICE_CHECKS: no limits)
    limits: OutputLimits | None  # the output's limits the checks were made with
    physics: dict[str, float | int]  # every physics parameter (simulated rigs), SI, recorded
    seed: int | None
    config: RigConfig  # the rig config it was planned and checked with (gain, SPA limits, ...)
    simulated: bool  # planned for a simulated rig (its physics resolved)
    params: FrictionParams | None = None  # the same physics, as the simulated bench takes it

    def made_for(self, config: RigConfig, limits: OutputLimits | None, simulated: bool) -> bool:
        """Planned and checked with this rig's config, output limits and simulation."""
        return (self.config, self.limits, self.simulated) == (config, limits, simulated)

    @property
    def refused(self) -> list[Check]:
        return [c for c in self.checks if not c.ok]

    def require_preflight(self) -> None:
        """`LimitError` naming the first violated limit and what to change."""
        require_preflight(list(self.checks))


def plan_point(
    config: RigConfig,
    limits: OutputLimits | None,
    run: RunSpec,
    point: Point,
    *,
    simulated: bool,
) -> PointPlan:
    """Plan ``point`` of a sequence on a rig; nothing is output and no device is touched.

    ``config``: the rig's config. ``limits``: the connected output's `OutputLimits`
    (`AnalogOutput.limits`), or None before a rig is connected: the checks that need them
    (`DEVICE_CHECKS`) are then left out. ``run``: the sequence's [run] (`Sequence.run`).
    ``point``: one of `Sequence.points()`. ``simulated``: the rig simulates its devices
    (`Rig.simulated is not None`, or `RigConfig.uses_sim` before it is built): the point's
    physics are then resolved for the simulated bench, where on a real rig only the
    mechanical ones (`MECHANICAL`) may be set.

    `ConfigError` (no location: the caller names the point) if the point cannot be built:
    its drive, a settle time past `MAX_SETTLE_SAMPLES`, physics a real rig cannot set. The
    preflight does not raise: its verdicts are in `PointPlan.checks`, and
    `PointPlan.require_preflight()` refuses as the engine does."""
    rate_hz = config.daq.rate_hz
    settle_s = run.settle_s
    if settle_s * rate_hz > MAX_SETTLE_SAMPLES:  # refused before it is built
        raise ConfigError(
            f"run.settle_s = {settle_s:g} is {settle_s * rate_hz:.3g} samples at "
            f"daq.rate_hz = {rate_hz:g}; allowed: at most {MAX_SETTLE_SAMPLES:,} samples "
            f"({MAX_SETTLE_SAMPLES / rate_hz:g} s)"
        )
    drive = point.drive.build()
    spa_v = drive.samples(rate_hz, 1)  # refuses a period past waveforms.MAX_SAMPLES
    if limits is None:
        unchecked = preflight(config, spa_v, rate_hz, rate_hz, 1.0)
        checks = [c for c in unchecked if c.name not in DEVICE_CHECKS]
    else:
        checks = preflight(config, spa_v, rate_hz, limits.max_rate_hz, limits.lsb_v)
    physics: dict[str, float | int] = {}
    params = None
    if simulated:
        params = physics_params(config.sim.preset, {**config.sim.physics, **point.physics})
        physics = params.to_dict()
    else:
        stray = sorted(set(point.physics) - set(MECHANICAL))
        if stray:
            raise ConfigError(
                f"{stray[0]} can only be set on a simulated rig; on the bench it is a "
                "property of the motor"
            )
    timing = analysis_timing(drive, config, params)
    return PointPlan(
        point=point,
        drive=drive,
        spa_v=spa_v,
        drive_daq_v=spa_v / config.amplifier.gain_v_per_v,
        timing=timing,
        checks=(*checks, *measurement_checks(config, timing)),  # the sensor must see it too
        limits=limits,
        physics=physics,
        seed=config.sim.seed if simulated else None,
        config=config,
        simulated=simulated,
        params=params,
    )


def analysis_timing(
    drive: Waveform, config: RigConfig, params: FrictionParams | None
) -> CycleTiming:
    """The timing the step analysis reads a run of ``drive`` by: from the simulated bench's
    physics ``params``, or from the motor's config on a real rig (None). The engine's plan
    and `labrig.replay` both read steps by it."""
    if params is None:
        stroke_m_per_v, radius_m = config.motor.stroke_m_per_v, config.motor.contact_radius_m
        return cycle_timing(drive, config, stroke_m_per_v, radius_m)
    timing = cycle_timing(drive, config, params.stroke_m_per_v, params.radius_m)
    # where the model puts the slip's start: the analysis' "near n*"
    return dataclasses.replace(timing, slip_onset_share=slip_onset_share(params, drive))


def slip_onset_share(params: FrictionParams, drive: Waveform) -> float | None:
    """T4/T1, where the paper's model starts the slip in a power drive's rise; None for no
    slip in the rise, or a drive it has no T4 for."""
    from sim_backend.physics.analytic import slip_onset_s

    if not isinstance(drive, PowerDrive):
        return None
    onset_s = slip_onset_s(params, drive.amplitude_v, drive.rise_s, drive.n)
    return None if onset_s is None else onset_s / drive.rise_s


def cycle_timing(
    drive: Waveform, config: RigConfig, stroke_m_per_v: float, radius_m: float
) -> CycleTiming:
    """What the measured-step analysis needs to know of a drive on a rig."""
    return CycleTiming(
        period_s=drive.period_s,
        rise_s=drive.rise_s,
        hold_from_s=drive.rest_from_s,
        direction=1 if drive.direction == "forward" else -1,
        phi0_rad=stroke_m_per_v * drive.amplitude_v / radius_m,
        sensor_radius_m=config.sensor.radius_m,
        sensor_lag_s=1.0 / (2.0 * np.pi * config.sensor.bandwidth_hz),
    )
