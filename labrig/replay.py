"""Re-run a recorded drive through the simulated bench and analyse it like the original.

The drive is replayed exactly as it was written to the DAQ, from the bench state the record
holds (format 1.1), with the recorded physics and the run's own noise seed — so a simulated
run comes back step for step — or with a physics preset, to hold a measured run against the
model. The rig's injected [faults] are left out.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from drivers.errors import ConfigError
from drivers.types import OutputMode, OutputSetup
from labrig.analysis.measured import MeasuredCycles
from labrig.analysis.steps import CycleResult, StepSummary
from labrig.config import rig_from_text
from labrig.config.resolve import physics_params
from labrig.config.schema import FaultsConfig
from labrig.recording.reader import Run
from labrig.recording.reanalysis import recorded_physics, run_timing
from labrig.rig import sim_bench
from labrig.sequence import MECHANICAL

STREAM = "displacement"


@dataclass(frozen=True)
class Replay:
    recorded: StepSummary
    replayed: StepSummary
    physics_from: str  # "the record" or "preset <name>"


def replay(run: Run, preset: str | None = None) -> Replay:
    from sim_backend.devices import SimAnalogOutput, SimSensor

    recorded, drive_record = run.steps, run.drive
    if recorded is None or drive_record is None or STREAM not in run.streams:
        raise ConfigError(f"run {run.number}: no drive, sensor stream or step table to replay")
    config = rig_from_text(run.rig_config_toml, f"run {run.number} rig config")
    simulation = run.simulation
    if preset is None and simulation is None:
        raise ConfigError(f"run {run.number} was measured, not simulated: give --preset NAME")
    if preset is None:
        assert simulation is not None
        params = recorded_physics(run)
        assert params is not None  # simulated
        seed, start, source = simulation.seed, dict(simulation.start), "the record"
    else:
        mechanics = {k: float(run.parameters[k]) for k in MECHANICAL if k in run.parameters}
        params = physics_params(preset, mechanics)
        seed, start, source = config.sim.seed, {}, f"preset {preset}"

    # the faults' times count from when the recording's bench was built, not from this run's
    # start: on a fresh bench they would land elsewhere, so the drive is replayed fault-free
    bench = sim_bench(dataclasses.replace(config, faults=FaultsConfig()), params)
    bench.restore(start, seed)
    output = SimAnalogOutput(bench)
    sensor = SimSensor(
        bench, config.sensor.model, sync_on_ao=config.sensor.sync == "ao-start-trigger"
    )
    channels = drive_record.channels
    samples = np.stack([drive_record.daq_v(c) for c in channels])
    output.configure(OutputSetup(channels, drive_record.rate_hz, OutputMode.CONTINUOUS))
    output.write(samples)
    sensor.start()
    output.start()

    analysis = MeasuredCycles(run_timing(run, config, params))  # the engine's
    for cycle in recorded.cycles:
        analysis.add_cycle(cycle.start_s)
    wanted, got = run.streams[STREAM].samples, 0
    replayed: list[CycleResult] = []  # one recorded run's cycles: few enough to keep
    while got < wanted and output.samples_generated < samples.shape[1]:
        block = sensor.read(timeout_s=1.0)
        if got + len(block) > wanted:  # the original stopped here
            block = dataclasses.replace(
                block,
                displacement_m=block.displacement_m[: wanted - got],
                status=block.status[: wanted - got],
                raw=block.raw[: wanted - got],
            )
        got += len(block)
        replayed += analysis.add_block(block)
    return Replay(recorded, StepSummary(tuple(replayed), analysis.summary().frequency_hz), source)
