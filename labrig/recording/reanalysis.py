"""A recorded run's mode as its analysis decided it, computed again from the file.

`labrig run` decides a run's mode from the ensemble of its cycles (`labrig.analysis.measured`):
the cycles' lags at T1 and the rest windows' spread, which the step table does not hold. The
file holds what the analysis read (the cycles' starts, the sensor's blocks) and what its
timing came from (the rig config, the drive's parameters, a simulated rig's physics), so the
reader runs the same analysis on them (`run_mode`, with the engine's `analysis_timing`).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import TYPE_CHECKING

from drivers.errors import ConfigError

if TYPE_CHECKING:
    from labrig.analysis.measured import CycleTiming
    from labrig.analysis.steps import CycleResult, StepStats
    from labrig.config import RigConfig
    from labrig.recording.reader import Run
    from sim_backend.physics import FrictionParams


def recorded_mode(run: Run, stats: StepStats, cycles: Sequence[CycleResult]) -> str | None:
    """The run's mode decided by its cycles' ensemble; None where their most frequent mode
    is the run's (the analysis' rule), where the file cannot be analysed again (no sensor
    stream or a damaged one, a rig config or drive this labrig does not read), or where the
    analysis does not give the recorded cycles' modes again (a table another labrig's rule
    wrote, or not from these samples)."""
    from labrig.analysis.measured import analysed, decided_by_ensemble

    if not cycles or not decided_by_ensemble(stats):
        return None
    try:  # a damaged stream or an old config: the step table is still read
        streams = run.streams
        if not streams:
            return None
        stream = next(iter(streams.values()))  # the default: the rig's sensor, analysed
        timing, blocks = _timing(run), stream.sample_blocks(raw=False)
    except ConfigError:
        return None
    again = analysed(timing, (c.start_s for c in cycles), blocks)
    if _modes(again.cycles) != _modes(cycles):  # not this analysis' table (another labrig's)
        return None
    return again.point_mode


def _modes(cycles: Sequence[CycleResult]) -> list[tuple[float, str]]:
    return [(c.start_s, c.mode) for c in cycles]


def _timing(run: Run) -> CycleTiming:
    """The timing the engine's plan read the run by, from its recorded rig and physics."""
    return run_timing(run, _rig(run.rig_config_toml), recorded_physics(run))


def recorded_physics(run: Run) -> FrictionParams | None:
    """The physics a simulated run was recorded with (None: a measured run); a ConfigError
    for a physics parameter this labrig does not know (an older or newer file)."""
    from sim_backend.physics import FrictionParams

    simulation = run.simulation
    try:
        return None if simulation is None else FrictionParams(**simulation.physics)  # type: ignore[arg-type]
    except TypeError as exc:
        raise ConfigError(f"run {run.number}: {exc}") from None


def run_timing(run: Run, config: RigConfig, params: FrictionParams | None) -> CycleTiming:
    """The timing the engine's plan (`labrig.plan.analysis_timing`) reads a run of the
    recorded drive by, on ``config`` with physics ``params`` (None: a real rig's motor);
    `labrig.replay` reads a replay by it too. A ConfigError for a drive parameter this
    labrig does not know (an older file)."""
    from labrig.plan import analysis_timing
    from labrig.sequence import DriveSpec, drive_keys

    names = {p.name for p in drive_keys()}
    try:
        drive = DriveSpec(**{k: v for k, v in run.parameters.items() if k in names}).build()
    except TypeError as exc:
        raise ConfigError(f"run {run.number}: {exc}") from None
    return analysis_timing(drive, config, params)


@functools.lru_cache(maxsize=8)
def _rig(text: str) -> RigConfig:
    """The recorded rig config, parsed once per text (a sweep's runs share one)."""
    from labrig.config import rig_from_text

    return rig_from_text(text, "recorded rig config")
