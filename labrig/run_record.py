"""Records every run of the engine to HDF5: the bridge from `RunListener` to `Recorder`.

The session's every planned run is laid out when it starts (before any output); from then on
each hook only hands its data to the recorder's `WriterThread` and returns, so a slow disk
delays nothing real-time. A recording that fails (a full disk) or falls too far behind is
raised from the engine's next hook, once: the run fails with that reason and the bench goes
to its safe state by the engine's usual path, while the writer records the failure where the
file still can be written.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from drivers.errors import LabrigError, one_line
from drivers.types import SampleBlock
from labrig.analysis.steps import CycleResult
from labrig.engine import PointPlan, PointResult, RunListener
from labrig.recording import (
    DriveSetup,
    Recorder,
    RunSetup,
    RunStart,
    RunWriter,
    SessionSetup,
    Simulation,
    StreamSetup,
    WriterThread,
)
from labrig.recording.background import QUEUE_BYTES
from labrig.recording.provenance import utc_now
from labrig.recording.spec import MoveResult, MoveSetup
from labrig.rig import Rig
from labrig.run_state import (
    EndedBy,
    Notice,
    Paused,
    Resumed,
    RunEvent,
    RunStatus,
    SafeStateReached,
    SessionEnd,
)
from labrig.sequence import MECHANICAL, Value
from labrig.sequence import Sequence as SequenceFile

STREAM = "displacement"  # the rotor sensor's stream in each run group
_CYCLE_BYTES = 64  # what a queued step row costs, roughly


class RecordingListener(RunListener):
    def __init__(
        self,
        path: Path,
        sequence: SequenceFile,
        *,
        append: bool = False,
        operator: str = "",
        queue_bytes: int = QUEUE_BYTES,
        move: MoveSetup | None = None,
        drive_parameters: Callable[[PointPlan], Mapping[str, Value]] | None = None,
    ) -> None:
        """``move``: the session's runs are closed-loop moves (kind "move", `record_move`).
        ``drive_parameters``: those of the drive a run's source sends, when it is not the
        plan's (a move's positioner chooses n for the load): the file describes what went out."""
        self.path, self.sequence = path, sequence
        self._append, self._operator, self._move = append, operator, move
        self._drive_parameters = drive_parameters
        self.thread = WriterThread(max_bytes=queue_bytes)
        self.recorder: Recorder | None = None
        self._writer: RunWriter | None = None  # used on the writer thread only

    # --- the engine's hooks (its thread): hand over and return ----------------------------

    def record_move(
        self, target_rad: float, phases: Sequence[tuple[str, float, float]], result: MoveResult
    ) -> None:
        """A move's record (its target, phases and result) into the run that moved, before
        `point_finished`; never raises (a failure is the writer's, raised as usual)."""
        self.thread.submit(self._record_move, target_rad, tuple(phases), result)

    def session_started(self, plans: Sequence[PointPlan], rig: Rig) -> None:
        """Lay out every planned run now, before any output: refusals are one line here."""
        setups = tuple(self._setup(plan, rig) for plan in plans)
        sim = rig.simulated
        self.thread.wait_when_full = sim is not None and not sim.realtime  # a virtual clock
        self.recorder = Recorder(
            self.path, SessionSetup(setups), append=self._append, operator=self._operator
        )

    def point_started(
        self, plan: PointPlan, number: int, total: int, rig: Rig, confirmed: dict[str, float]
    ) -> None:
        sim = rig.simulated
        simulated = dict(sim.run_start) if sim is not None and plan.seed is not None else {}
        self.thread.submit(self._start_run, RunStart(utc_now(), dict(confirmed), simulated))

    def drive_written(self, samples_daq_v: np.ndarray) -> None:
        samples = np.array(samples_daq_v, dtype=np.float64)  # the engine may reuse its buffer
        self.thread.submit(self._drive, samples, nbytes=2 * samples.nbytes)  # daq_v and spa_v

    def sensor_block(self, block: SampleBlock) -> None:
        copied = dataclasses.replace(
            block,
            displacement_m=block.displacement_m.copy(),
            status=block.status.copy(),
            raw=block.raw.copy(),
        )
        size = copied.displacement_m.nbytes * 2 + copied.status.nbytes + copied.raw.nbytes
        self.thread.submit(self._sensor, copied, nbytes=size)

    def cycle_analysed(self, cycle: CycleResult) -> None:
        self.thread.submit(self._cycle, cycle, nbytes=_CYCLE_BYTES)

    def event(self, event: RunEvent) -> None:
        line = _log_line(event)
        if line is not None:
            self.thread.submit(self._log, *line)

    def point_finished(self, result: PointResult) -> None:
        """Record how the run ended; never raises. A recording that failed in the run makes
        it failed (its data are not all in the file): the engine learns it at its next hook."""
        self._wait_for_writer()
        status, reason, by = result.status, result.reason, result.ended_by
        failure = self.thread.failure
        if failure is not None and status is RunStatus.COMPLETE:
            status, reason, by = RunStatus.FAILED, _reason(failure), EndedBy.ERROR
        self.thread.submit(self._finish, status, reason, by)

    def session_finished(self, end: SessionEnd) -> None:
        """Record how the session ended, the runs never run and the safe state; never raises."""
        self._wait_for_writer()
        failure = self.thread.failure
        if failure is not None and end.status is RunStatus.COMPLETE:
            end = dataclasses.replace(
                end, status=RunStatus.FAILED, ended_by=EndedBy.ERROR, reason=_reason(failure)
            )
        self.thread.submit(self._end_session, end)

    def close(self) -> None:
        """Finish the writer's work and close the file. Raises (one line) a recording failure
        the engine never heard of: a run can read complete only if its data are on disk."""
        failure = self.thread.close()
        reported = self.thread.reported
        if self.recorder is not None:
            self.recorder.close()
        if failure is not None and not reported:
            raise LabrigError(_reason(failure))

    @property
    def queue_depth_max(self) -> int:
        """The most calls that waited for the writer at once."""
        return self.thread.max_depth

    # --- the writer's thread ----------------------------------------------------------------

    def _start_run(self, start: RunStart) -> None:
        assert self.recorder is not None
        self._writer = self.recorder.start_run(start)

    def _drive(self, samples: np.ndarray) -> None:
        if self._writer is not None:
            self._writer.write_drive(samples)

    def _sensor(self, block: SampleBlock) -> None:
        if self._writer is not None:
            self._writer.write_sensor(STREAM, block)

    def _cycle(self, cycle: CycleResult) -> None:
        if self._writer is not None:
            self._writer.add_cycles([cycle])

    def _log(self, text: str, warning: bool) -> None:
        if self._writer is not None and not self._writer.finished:
            self._writer.log(text, warning)

    def _record_move(
        self, target_rad: float, phases: tuple[tuple[str, float, float], ...], result: MoveResult
    ) -> None:
        positioner = self._writer.positioner if self._writer is not None else None
        if positioner is None or self._writer is None or self._writer.finished:
            return
        positioner.started(target_rad)
        for name, start_s, end_s in phases:
            positioner.phase(name, start_s, end_s)
        positioner.finished(result)

    def _finish(self, status: RunStatus, reason: str, ended_by: EndedBy) -> None:
        if self._writer is not None and not self._writer.finished:
            self._writer.finish(status, reason, str(ended_by))

    def _end_session(self, end: SessionEnd) -> None:
        if self.recorder is not None:
            self.recorder.end_session(end)

    # ----------------------------------------------------------------------------------------

    def _wait_for_writer(self) -> None:
        """Between runs (the drive is stopped): let the writer catch up, so that a failure
        in the run's last flush is seen (and raised at the engine's next hook)."""
        self.thread.drain()

    def _setup(self, plan: PointPlan, rig: Rig) -> RunSetup:
        cfg = rig.config
        parameters: dict[str, float | str | int] = {
            **(
                plan.point.drive.parameters()
                if self._drive_parameters is None
                else self._drive_parameters(plan)
            ),
            "cycles": self.sequence.run.cycles,
            **plan.point.swept,
        }
        return RunSetup(
            rig=cfg,
            parameters=parameters,
            drive=DriveSetup(cfg.daq.drive_channels, cfg.daq.rate_hz, cfg.amplifier.gain_v_per_v),
            streams=(StreamSetup(STREAM, cfg.sensor.rate_hz),),
            sequence_text=self.sequence.text,
            sequence=tomllib.loads(self.sequence.text),
            simulation=(
                Simulation(plan.seed, plan.physics)
                if plan.seed is not None and rig.simulated is not None
                else None
            ),
            devices=(rig.output.info, rig.amplifier.info, rig.sensor.info),
            point_index=plan.point.index,
            frequency_hz=1.0 / plan.timing.period_s,
            confirmable=tuple(k for k in plan.point.physics if k in MECHANICAL),
            move=self._move,
        )


def _log_line(event: RunEvent) -> tuple[str, bool] | None:
    """What the user saw, as a line of the run's log."""
    if isinstance(event, Notice):
        return (event.text, event.warning) if event.text else None
    if isinstance(event, Paused):
        return "paused between cycles", False
    if isinstance(event, Resumed):
        return "resumed", False
    if isinstance(event, SafeStateReached):
        return str(event.state), not event.state.at_zero
    return None


def _reason(failure: BaseException) -> str:
    return one_line(failure) if isinstance(failure, LabrigError) else repr(failure)
