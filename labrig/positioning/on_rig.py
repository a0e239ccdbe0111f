"""A move's positioner on a rig: its drive from the run's plan, the angle's reference from
the rig's config, and the physics' prediction when the rig is simulated.

The stick-slip cycle is the plan's drive, with the base number that suits the rig's load
when the physics is known (`drive.suited_n`: at 1.5 g the paper bench's n = 16 steps 43 µrad
forward, n = 5 about 137 µrad); without physics (a real rig) it is the plan's own.

Without a ``knowledge`` of the caller's, a move starts from what earlier commands learned
under the same condition (`memory`: beside the simulated rotor's state) and
`keep_learned` keeps what it learned for the next.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from labrig.config import RigConfig
from labrig.plan import PointPlan
from labrig.positioning import memory
from labrig.positioning.controller import Positioner
from labrig.positioning.drive import PositionerDrive, predict, suited_n
from labrig.positioning.learning import Knowledge
from labrig.positioning.move import MoveSpec
from labrig.rig import Rig
from labrig.waveforms import PowerDrive, Waveform
from labrig.where import AngleReference

SPA_DELAY_S = 1.5e-6  # the SPA's motion behind the DAQ's samples (amplifier and resonance)


def positioner_source(
    rig: Rig,
    spec: MoveSpec,
    *,
    knowledge: Knowledge | None = None,
    by_rad: float | None = None,
    made: list[Positioner] | None = None,
) -> Callable[[PointPlan], Positioner]:
    """The engine's source factory for one move (``Engine(..., source=...)``); each
    positioner made is appended to ``made`` (its outcome is read after the run)."""
    config = rig.config
    reference = AngleReference.of(config)

    def make(plan: PointPlan) -> Positioner:
        timing, (waveform, cycle_daq_v) = plan.timing, move_cycle(plan, config)
        drive = PositionerDrive.of(
            config,
            cycle_daq_v,
            waveform.rest_from_s,
            timing.phi0_rad,
            rig.ramp_slew_v_per_s(config.daq.rate_hz),
            predict(plan.params, waveform) if plan.params is not None else None,
            base_n=getattr(waveform, "n", None),
        )
        known, kept_in = knowledge, None
        path = memory.path_of(config)
        if known is None and path is not None:
            key = memory.condition(repr(waveform), dict(plan.physics))  # a frozen dataclass
            known, kept_in = memory.load(path, key), (path, key)
        positioner = Positioner(
            spec,
            drive,
            zero_m=reference.zero_m,
            sensor_radius_m=reference.radius_m,
            sensor_lag_s=timing.sensor_lag_s + SPA_DELAY_S,
            knowledge=known,
            by_rad=by_rad,
        )
        positioner.kept_in = kept_in
        if made is not None:
            made.append(positioner)
        return positioner

    return make


def move_cycle(plan: PointPlan, config: RigConfig) -> tuple[Waveform, np.ndarray]:
    """The stick-slip cycle a move of ``plan`` drives (its waveform, its DAQ volts): the
    plan's, with the base number that suits the load when the physics is known."""
    waveform, cycle_daq_v = plan.drive, plan.drive_daq_v
    n = suited_n(plan.params, waveform)
    if isinstance(waveform, PowerDrive) and n is not None and n != waveform.n:
        waveform = dataclasses.replace(waveform, n=n)
        cycle_daq_v = waveform.samples(config.daq.rate_hz, 1) / config.amplifier.gain_v_per_v
    return waveform, cycle_daq_v


def drive_parameters(plan: PointPlan) -> dict[str, float | str | int]:
    """The drive parameters of the cycle a move of ``plan`` drives (`move_cycle`), as a
    run records them: the point's, with the n the positioner chose for the load."""
    parameters = plan.point.drive.parameters()
    n = suited_n(plan.params, plan.drive)
    if isinstance(plan.drive, PowerDrive) and n is not None:
        parameters["n"] = n
    return parameters


def keep_learned(positioner: Positioner) -> str | None:
    """Keep what ``positioner`` learned for the next command's move on its rig (when its
    knowledge came from the rig's `memory`); a save that fails is returned as one line (the
    move is done: it is said, not raised)."""
    if positioner.kept_in is None:
        return None
    path, key = positioner.kept_in
    try:
        memory.save(path, key, positioner.remember())
    except OSError as exc:
        return f"{path}: what the move learned was not kept: {exc.strerror or exc}"
    return None


def check_memory(rig_config: RigConfig) -> None:
    """`ConfigError` in one line, before any output, when the rig's memory does not read."""
    path = memory.path_of(rig_config)
    if path is not None:
        memory.check(path)
