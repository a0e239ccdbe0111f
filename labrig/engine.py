"""The run engine: drive-and-measure runs of a sequence on a rig, leaving 0 V on every exit.

Each sequence point is one run: a continuous, non-regenerating AO task fed from a
`labrig.drive_source.DriveSource`, `daq.write_ahead_s` ahead of the output, with the sensor
streaming on the AO start trigger's timebase and every block it measures passed back to the
source. A sequence's source is `OpenLoopSource` (whole drive periods; pausing writes hold
blocks, the level a period ends at, so a pause falls exactly between cycles and the rotor
rests through it); a move's is the closed-loop positioner (labrig.positioning). Every way
out — the end, `abort()`, a device fault, a stalled sensor, an exception, the watchdog —
takes `labrig.safe_state.make_safe` (stop, release to 0 V, disable the amplifier); each
run's `RunStatus` says how it ended and its `EndedBy` which path it took, and the session's
`SessionEnd` carries the `SafeState` the driver confirmed (docs/safety.md). A session starts
from what the card holds: an unknown level is refused before any output, a level an earlier
process left is released first.

The engine's thread touches devices only with `_devices` held, and calls listeners without
it, so the watchdog's thread can take it and make the bench safe while the engine is stuck
in a listener; stuck inside a device call, the watchdog disables the amplifier without it.
Nothing here depends on Qt: the CLI and the GUI attach as `RunListener`s.
"""

from __future__ import annotations

import enum
import logging
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from drivers.errors import DeviceFault, LabrigError, LimitError, OutputLevelUnknown, one_line
from drivers.types import OutputMode, OutputSetup, SampleBlock
from labrig.analysis.measured import MeasuredCycles
from labrig.analysis.steps import CycleResult, StepSummary
from labrig.drive_source import DriveBlock, DriveSource, StreamTime
from labrig.plan import PointPlan, plan_point
from labrig.rig import Rig
from labrig.run_state import (
    AmplifierState,
    EndedBy,
    Notice,
    Paused,
    Resumed,
    RunEvent,
    RunStatus,
    SafeState,
    SafeStateReached,
    SessionEnd,
)
from labrig.safe_state import disable_amplifier, drive_levels, make_safe, release
from labrig.sequence import MECHANICAL, Point, RunSpec
from labrig.sequence import Sequence as SequenceFile
from labrig.watchdog import Watchdog

READ_TIMEOUT_S = 1.0  # at most; a quarter of the watchdog's time when that is shorter

NOT_MEASURED_REASON = "no cycle measured: sensor samples missing or out of range"

_log = logging.getLogger(__name__)  # unconfigured, a warning still reaches stderr

AskOperator = Callable[[str, float], float]  # (parameter, value to set) -> value confirmed
SourceFactory = Callable[["PointPlan"], DriveSource]  # a run's drive, from its plan


class RunControl:
    """Pause, resume and abort from any thread (a signal handler, a GUI button)."""

    def __init__(self) -> None:
        self._paused = threading.Event()
        self._aborted = threading.Event()
        self.abort_reason = ""
        self.abort_by = EndedBy.OPERATOR  # the path that asked first (when `aborted`)
        # a signal and the watchdog may ask at once; re-entrant, since a signal handler that
        # asks runs on the thread that may hold it (a plain Lock would deadlock there)
        self._first = threading.RLock()
        self._followers: list[RunControl] = []

    def follower(self) -> RunControl:
        """A control for a session that follows this one's (a move's read of where the rotor
        rests): every abort asked of this control from now on asks it too, so the Stop that
        ended the first session leaves it running and the next one stops it."""
        follower = RunControl()
        # no lock: a signal handler (an abort) may run in the middle of this, on this thread
        self._followers.append(follower)  # atomic; `abort` asks those appended before it
        return follower

    def pause(self) -> None:
        self._paused.set()

    def resume(self) -> None:
        self._paused.clear()

    def abort(
        self, reason: str = "aborted by the operator", by: EndedBy = EndedBy.OPERATOR
    ) -> None:
        """Ask the engine to stop; the first request decides how the run is recorded."""
        with self._first:
            if not self._aborted.is_set():
                self.abort_reason, self.abort_by = reason, by
                self._aborted.set()
            followers = list(self._followers)
        for follower in followers:
            follower.abort(reason, by)

    @property
    def paused(self) -> bool:
        return self._paused.is_set()

    @property
    def aborted(self) -> bool:
        return self._aborted.is_set()


@dataclass(frozen=True)
class PointResult:
    plan: PointPlan
    status: RunStatus
    summary: StepSummary
    reason: str = ""  # why, for people, when not complete
    confirmed: dict[str, float] = field(default_factory=dict)  # mechanical values set by hand
    ended_by: EndedBy = EndedBy.END  # the path to the safe state


class RunListener:
    """Hooks the engine calls, all on the engine's thread; override what you need.

    A session: `session_started` (every run it plans, before any output), then per run
    `point_started` … `point_finished`, then `session_finished` — always, whatever ended it,
    after the bench was made safe. `event` tells what a user sees happen (paused, resumed,
    the safe state reached, a notice)."""

    def session_started(self, plans: Sequence[PointPlan], rig: Rig) -> None: ...
    def point_started(
        self, plan: PointPlan, number: int, total: int, rig: Rig, confirmed: dict[str, float]
    ) -> None: ...
    def drive_written(self, samples_daq_v: np.ndarray) -> None: ...
    def sensor_block(self, block: SampleBlock) -> None: ...
    def cycle_analysed(self, cycle: CycleResult) -> None: ...
    def point_finished(self, result: PointResult) -> None: ...
    def event(self, event: RunEvent) -> None: ...
    def session_finished(self, end: SessionEnd) -> None: ...


class Engine:
    def __init__(
        self,
        rig: Rig,
        sequence: SequenceFile,
        *,
        listeners: Sequence[RunListener] = (),
        control: RunControl | None = None,
        ask_operator: AskOperator | None = None,
        source: SourceFactory | None = None,
        zero_sensor: bool = True,
        energise: bool = True,
        plans: Sequence[PointPlan] | None = None,
    ) -> None:
        """``source``: each run's `DriveSource`, made from its plan (default: the open-loop
        drive of the sequence, `OpenLoopSource`, its cycles analysed). ``zero_sensor``: the
        sensor reads 0 where the session starts (open-loop sequences); False keeps its
        absolute reading, the reference of a move (``sensor.zero_m``). ``energise`` False:
        the amplifier stays disabled (a read of the rotor at rest, outputs at 0 V: after an
        abort nothing may energise the SPAs again). ``plans``: the plan of every point of
        ``sequence``, made already by `plan_point` with this rig's config, output limits and
        simulation (the GUI's check): preflighted here, not planned again; a plan made for
        another rig is refused (`LimitError`: a bug of the caller)."""
        self.rig, self.sequence = rig, sequence
        self.source, self.zero_sensor, self.energise = source, zero_sensor, energise
        self.listeners = list(listeners)
        self.control = control or RunControl()
        self.ask_operator = ask_operator
        points = sequence.points()
        given = plans if plans is not None else [None] * len(points)
        # refuses before any output
        self.plans = [self._plan(p, plan) for p, plan in zip(points, given, strict=True)]
        self.results: list[PointResult] = []  # of the runs done, as `run` goes
        self.end: SessionEnd | None = None  # how the session ended, once `run` is done
        self._mechanics: dict[str, float] = {}
        self._devices = threading.Lock()  # held while the engine's thread touches a device
        self._watchdog_problem = ""  # what the watchdog could not do, said again at the end
        self._holding = False  # ... by this engine's thread, inside `_stream`

    # --- planning: everything that can be refused is refused here ---------------------

    def _plan(self, point: Point, plan: PointPlan | None) -> PointPlan:
        """``point`` planned (or its ``plan``, made already), preflighted."""
        where = f"{self.sequence.path}: sequence point {point.index} {point.swept}"
        config, limits = self.rig.config, self.rig.output.limits
        simulated = self.rig.simulated is not None
        if plan is not None and not (
            plan.point == point and plan.made_for(config, limits, simulated)
        ):  # its checks hold for another rig: a bug of the caller, refused before any output
            raise LimitError(
                f"{where}: the plan given was made for another point, rig config, output "
                "or simulation (a bug): not run"
            )
        try:
            if plan is None:
                plan = plan_point(config, limits, self.sequence.run, point, simulated=simulated)
            plan.require_preflight()
        except LabrigError as exc:
            raise type(exc)(f"{where}: {exc}") from None
        return plan

    # --- running -------------------------------------------------------------------------

    def run(self) -> list[PointResult]:
        """Run every point; returns their results, the last one saying why it stopped early.
        `end` says how the session ended, and `session_finished` is called, on every way out;
        a refusal at the start (`OutputLevelUnknown`, an amplifier that will not enable) and a
        bug are raised after that."""
        results = self.results
        failure: tuple[EndedBy, str] | None = None  # what ended the session outside a run
        try:
            for listener in self.listeners:
                listener.session_started(self.plans, self.rig)
            if not self.control.aborted:  # asked before the start (the GUI's Stop after Go):
                self._start()  # nothing energised; the finally makes safe and records it
            for number, plan in enumerate(self.plans, start=1):
                if self.control.aborted:
                    break
                confirmed = self._set_mechanics(plan)  # the operator may abort here
                if self.control.aborted:
                    break
                result = self._run_point(plan, number, confirmed)
                results.append(result)
                if result.status is not RunStatus.COMPLETE:
                    break
        except KeyboardInterrupt:  # no handler of ours installed (a test, an embedding)
            self.control.abort("interrupted (Ctrl-C)", EndedBy.CTRL_C)
        except (LabrigError, OSError) as exc:
            by = EndedBy.DEVICE_FAULT if isinstance(exc, DeviceFault) else EndedBy.ERROR
            failure = (by, one_line(exc))
            raise
        except BaseException as exc:
            failure = (EndedBy.EXCEPTION, f"internal error: {type(exc).__name__}: {one_line(exc)}")
            raise
        finally:
            safe = self._safe_state()
            self.end = self._session_end(results, failure, safe)
            for listener in self.listeners:
                listener.session_finished(self.end)
        return results

    def _start(self) -> None:
        """From what the card holds to the amplifier enabled and the sensor zeroed."""
        self._start_from_held_level()
        if self.energise:
            self.rig.amplifier.enable()
        if self.zero_sensor:
            self.rig.sensor.zero()

    def _start_from_held_level(self) -> None:
        """Before the first output: refuse a level nobody knows; release one an earlier
        process left (a card keeps its level across a crash of labrig)."""
        levels = drive_levels(self.rig)
        if not all(level.confirmed for level in levels.values()):
            raise OutputLevelUnknown(f"{self.rig.output.info.model}: before the run", levels)
        held = {c: level for c, level in levels.items() if not level.at_zero}
        if not held:
            return
        shown = ", ".join(f"{c} {level}" for c, level in held.items())
        self._event(Notice(f"the DAQ holds {shown} from before: releasing it to 0 V first"))
        problems = release(self.rig)
        after = drive_levels(self.rig)
        if problems or not all(level.at_zero for level in after.values()):
            where = f"{self.rig.output.info.model}: releasing the level held from before"
            if not all(level.confirmed for level in after.values()):
                raise OutputLevelUnknown(where, after)
            raise DeviceFault(f"{where}: {'; '.join(problems) or 'not at 0 V'}")

    def _safe_state(self) -> SafeState:
        """Make the bench safe (the one `make_safe`), with the devices held, and say so."""
        with self._devices:
            safe = make_safe(self.rig)
        if self._watchdog_problem:
            self._event(Notice(self._watchdog_problem, warning=True))
        self._event(SafeStateReached(safe))
        return safe

    def _session_end(
        self, results: list[PointResult], failure: tuple[EndedBy, str] | None, safe: SafeState
    ) -> SessionEnd:
        """The session's verdict: what ended it outside a run, else the first run that did not
        complete, else an abort between runs (fewer runs than planned), else complete."""
        planned, done = len(self.plans), len(results)
        problems = (self._watchdog_problem,) if self._watchdog_problem else ()
        if failure is not None:
            by, reason = failure
            return SessionEnd(RunStatus.FAILED, by, reason, planned, done, safe, problems)
        last = next((r for r in results if r.status is not RunStatus.COMPLETE), None)
        if last is not None:
            return SessionEnd(
                last.status, last.ended_by, last.reason, planned, done, safe, problems
            )
        if done < planned:
            control = self.control
            status = RunStatus.FAILED if control.abort_by is EndedBy.WATCHDOG else RunStatus.ABORTED
            return SessionEnd(
                status, control.abort_by, control.abort_reason, planned, done, safe, problems
            )
        return SessionEnd(RunStatus.COMPLETE, EndedBy.END, "", planned, done, safe, problems)

    def _watchdog_expired(self, silent_s: float) -> None:
        """On the watchdog's thread: the engine is stuck; make the bench safe from here, and
        say so from here if that fails (the engine may never come back to report it)."""
        reason = f"watchdog: the run engine made no progress for {silent_s:.1f} s"
        self.control.abort(reason, EndedBy.WATCHDOG)
        try:
            if self._devices.acquire(timeout=2 * self._read_timeout_s):
                try:
                    safe = make_safe(self.rig)
                finally:
                    self._devices.release()
                problem = "" if safe.at_zero else str(safe)
                problem = "; ".join(filter(None, (problem, *safe.problems)))
            else:  # stuck inside a device call: the amplifier is all there is to reach
                problems: list[str] = []
                disable_amplifier(self.rig, problems)
                problem = "; ".join(
                    ["the DAQ is busy in a stuck call: outputs may NOT be at 0 V", *problems]
                )
        except Exception as exc:  # this thread must report, whatever went wrong
            problem = f"making the bench safe failed: {type(exc).__name__}: {one_line(exc)}"
        if problem:
            self._watchdog_problem = f"{reason}; {problem}"
            _log.warning("labrig: WARNING: %s", self._watchdog_problem)

    @property
    def _read_timeout_s(self) -> float:
        return min(READ_TIMEOUT_S, self.rig.config.safety.watchdog_s / 4)

    def _run_point(self, plan: PointPlan, number: int, confirmed: dict[str, float]) -> PointResult:
        analysis = MeasuredCycles(plan.timing)
        simulated = self.rig.simulated
        if simulated is not None and plan.seed is not None:
            simulated.start_run(plan.seed, number)  # each run its own, repeatable noise
        for listener in self.listeners:
            listener.point_started(plan, number, len(self.plans), self.rig, confirmed)
        crash: Exception | None = None
        measured = 0  # cycles the analysis measured
        try:
            measured = self._stream(plan, analysis, number)
            error: BaseException | None = None
        except KeyboardInterrupt:  # no handler of ours installed (a test, an embedding)
            self.control.abort("interrupted (Ctrl-C)", EndedBy.CTRL_C)
            error = None
        except (LabrigError, OSError) as exc:
            error = exc
        except Exception as exc:  # a bug: record the run as failed, then let it surface
            crash = error = exc
        status, ended_by, reason = self._outcome(error)
        for stop in (self.rig.output.stop, self.rig.sensor.stop):
            try:
                stop()
            except (LabrigError, OSError) as exc:  # the first failure is the one to report
                if status is RunStatus.COMPLETE:
                    status, ended_by, reason = RunStatus.FAILED, EndedBy.ERROR, one_line(exc)
                else:
                    self._event(Notice(f"run {number}: {one_line(exc)}", warning=True))
        summary = analysis.summary()
        if status is RunStatus.ABORTED:
            self._event(Notice(f"run {number}: {reason}"))
        elif status is RunStatus.COMPLETE and not measured and self.source is None:
            status, reason = RunStatus.NOT_MEASURED, NOT_MEASURED_REASON
        if analysis.unmeasured:
            lost = f"run {number}: {analysis.unmeasured} cycle(s) not measured"
            self._event(Notice(f"{lost} (sensor samples missing or out of range)", warning=True))
        result = PointResult(plan, status, summary, reason, confirmed, ended_by)
        for listener in self.listeners:
            listener.point_finished(result)
        if crash is not None:
            raise crash
        return result

    def _outcome(self, error: BaseException | None) -> tuple[RunStatus, EndedBy, str]:
        """(status, ended_by, reason) of a run that left `_stream` with ``error`` (None: it
        returned). An abort asked before the error decides: the first cause is the record."""
        control = self.control
        if control.aborted and control.abort_by is EndedBy.WATCHDOG:
            return RunStatus.FAILED, EndedBy.WATCHDOG, control.abort_reason
        if error is None or (control.aborted and isinstance(error, LabrigError | OSError)):
            if control.aborted:
                if error is not None:
                    self._event(Notice(f"after the abort: {one_line(error)}", warning=True))
                return RunStatus.ABORTED, control.abort_by, control.abort_reason
            return RunStatus.COMPLETE, EndedBy.END, ""
        if isinstance(error, DeviceFault):
            return RunStatus.FAILED, EndedBy.DEVICE_FAULT, one_line(error)
        if isinstance(error, LabrigError | OSError):
            return RunStatus.FAILED, EndedBy.ERROR, one_line(error)
        reason = f"internal error: {type(error).__name__}: {one_line(error)}"
        return RunStatus.FAILED, EndedBy.EXCEPTION, reason

    def _set_mechanics(self, plan: PointPlan) -> dict[str, float]:
        """Simulated: set the physics. Real (or rehearsed): ask the operator for each change,
        with the bench made safe to touch first and the amplifier enabled again after the
        answers (an abort at the prompt leaves it disabled: the session ends there)."""
        wanted = {k: v for k, v in plan.point.physics.items() if k in MECHANICAL}
        changes = {k: v for k, v in wanted.items() if self._mechanics.get(k) != v}
        simulated = self.rig.simulated
        ask = self.ask_operator
        if simulated is not None and not self.rig.config.sim.ask_operator:
            ask = None
        confirmed = {}
        if ask is not None and changes:
            self._safe_to_touch(", ".join(changes))
        for name, value in changes.items():
            if ask is not None:
                confirmed[name] = ask(name, value)
                if self.control.aborted:
                    return confirmed
            self._mechanics[name] = value
        if ask is not None and changes:
            with self._devices:
                self.rig.amplifier.enable()
        if simulated is not None and plan.params is not None:
            simulated.set_physics(plan.params)
        return confirmed

    def _safe_to_touch(self, names: str) -> None:
        """Before the operator's hands go to the bench: every output released to 0 V and the
        amplifier disabled, as the driver confirms, or nothing is asked."""
        with self._devices:
            safe = make_safe(self.rig)
        if safe.at_zero and safe.amplifier is not AmplifierState.NOT_DISABLED:
            return
        where = f"{self.rig.output.info.model}: before asking the operator to set {names}"
        if not safe.level_known:
            raise OutputLevelUnknown(where, safe.levels)
        raise DeviceFault(f"{where}: {'; '.join(safe.problems) or safe}")

    def _stream(self, plan: PointPlan, analysis: MeasuredCycles, number: int) -> int:
        """One run's drive and measurement, under the watchdog and with the devices held;
        returns how many cycles the analysis measured."""
        watchdog = Watchdog(self.rig.config.safety.watchdog_s, self._watchdog_expired)
        with watchdog, self._devices:  # the lock is let go before the watchdog is joined
            self._holding = True
            try:
                return self._feed_and_measure(plan, analysis, watchdog, number)
            finally:
                self._holding = False

    def _feed_and_measure(
        self, plan: PointPlan, analysis: MeasuredCycles, watchdog: Watchdog, number: int
    ) -> int:
        out, sensor, cfg = self.rig.output, self.rig.sensor, self.rig.config
        source: DriveSource
        if self.source is None:
            source = OpenLoopSource(plan, analysis, self.sequence.run, cfg.daq.rate_hz)
        else:  # its drive is not whole cycles: no cycle to analyse
            source = self.source(plan)
        feed = _Feed(self, source, number)
        first_v = source.first_v
        ramp = self._ramp_from_held(first_v, feed.rate_hz)  # no step into the SPA
        feed.write(np.concatenate([ramp, np.full((len(feed.channels), 1), first_v)], axis=1))
        measured = 0
        try:
            source.start(feed.stream())
            feed.fill()
            if self.control.aborted:
                return measured
            sensor.start()
            out.start()
            stall = _StallCheck(cfg.safety.sensor_stall_s, feed.rate_hz)
            while True:
                watchdog.feed()
                feed.fill()
                if self.control.aborted:
                    return measured
                if self.rig.amplifier.fault:
                    raise DeviceFault(f"amplifier: {self.rig.amplifier.fault}")
                block = sensor.read(self._read_timeout_s)
                stall.check(block, out.samples_generated)
                feed.sensor_s = stall.sensor_time_s
                if len(block):
                    with self._listening():
                        for listener in self.listeners:
                            listener.sensor_block(block)
                    for done in analysis.add_block(block) if self.source is None else ():
                        measured += 1
                        with self._listening():
                            for listener in self.listeners:
                                listener.cycle_analysed(done)
                    source.measured(block, feed.stream())
                end_s = source.end_s
                if end_s is not None and stall.sensor_time_s >= end_s:
                    return measured
        finally:
            source.finished(feed.stream())

    def _ramp_from_held(self, target_v: float, rate_hz: float) -> np.ndarray:
        """(channels, n): from the level each drive channel's DAC holds (its driver says) to
        ``target_v`` at the slew allowed at ``rate_hz`` (the rate it goes out at, not the
        release's); refuses a level that is not known, on any channel."""
        levels = drive_levels(self.rig)
        if not all(level.confirmed for level in levels.values()):
            raise OutputLevelUnknown(f"{self.rig.output.info.model}: before the run", levels)
        held_v = np.array([levels[c].low_v for c in self.rig.config.daq.drive_channels])
        span_v = float(np.max(np.abs(target_v - held_v)))
        steps = int(np.ceil(span_v / self.rig.ramp_slew_v_per_s(rate_hz) * rate_hz))
        fraction = np.arange(1, steps + 1) / steps if steps else np.zeros(0)
        return held_v[:, None] + (target_v - held_v)[:, None] * fraction[None, :]

    # --- listeners: called on the engine's thread, inside `_stream` without the devices ---

    @contextmanager
    def _listening(self) -> Iterator[None]:
        held = self._holding
        if held:
            self._devices.release()
        try:
            yield
        finally:
            if held:
                self._devices.acquire()

    def _drive_written(self, block: np.ndarray) -> None:
        with self._listening():
            for listener in self.listeners:
                listener.drive_written(block)

    def _event(self, event: RunEvent) -> None:
        with self._listening():
            for listener in self.listeners:
                listener.event(event)


class Phase(enum.Enum):
    """Where an open-loop run's drive is: what its next write holds."""

    SETTLE = "settle"  # rest at the first sample's level before the first cycle
    CYCLES = "cycles"  # whole drive periods
    HOLD = "hold"  # paused between cycles: hold where a period ended
    TAIL = "tail"  # after the last cycle: rest until the sensor has seen the settle time


class OpenLoopSource:
    """One sequence point's drive, a `DriveSource`: SETTLE → CYCLES ⇄ HOLD → TAIL, each phase a
    write-ahead at a time at most, as the cycles are, so no single write holds the engine's
    loop (and the watchdog) for long, and smaller writes never fall behind a card that
    generates while they are made. A pause falls between cycles: the rotor rests through it."""

    def __init__(
        self, plan: PointPlan, analysis: MeasuredCycles, run: RunSpec, rate_hz: float
    ) -> None:
        self.analysis = analysis
        self.cycle = plan.drive_daq_v
        self.settle_s = run.settle_s
        # the engine's ramp ends on the first sample of the settle (`first_v`)
        self.settle_left = max(1, round(run.settle_s * rate_hz)) - 1
        self.cycles_left = run.cycles
        self._end_s: float | None = None  # when the sensor has seen all of it: set in TAIL
        self._paused = False  # the operator's pause, as the last `next_block` saw it

    @property
    def first_v(self) -> float:
        return float(self.cycle[0])

    @property
    def unit_samples(self) -> int:
        return int(self.cycle.size)

    @property
    def end_s(self) -> float | None:
        return self._end_s

    @property
    def phase(self) -> Phase:
        if self.settle_left:
            return Phase.SETTLE
        if self.cycles_left:
            return Phase.HOLD if self._paused else Phase.CYCLES
        return Phase.TAIL

    def start(self, stream: StreamTime) -> None:
        pass  # the whole drive is known before the output starts

    def next_block(self, room: int, stream: StreamTime) -> DriveBlock:
        self._paused = stream.paused
        phase = self.phase
        if phase is Phase.SETTLE:
            samples = min(self.settle_left, stream.write_ahead)
            self.settle_left -= samples
            return DriveBlock(np.full(samples, float(self.cycle[0])), phase.value)
        if phase is Phase.CYCLES:
            # as many whole periods as the write-ahead has room for, in one write
            periods = min(self.cycles_left, max(1, room // self.cycle.size))
            for k in range(periods):
                start = stream.written + k * self.cycle.size
                self.analysis.add_cycle(start / stream.rate_hz)
            self.cycles_left -= periods
            return DriveBlock(np.tile(self.cycle, periods), phase.value)
        if phase is Phase.TAIL and self._end_s is None:
            self._end_s = stream.next_write_s + self.settle_s
        hold = np.full(stream.write_ahead, self.cycle[-1])
        return DriveBlock(hold, phase.value, paused=phase is Phase.HOLD)

    def measured(self, block: SampleBlock, stream: StreamTime) -> None:
        pass  # open loop: the engine's analysis measures the cycles

    def finished(self, stream: StreamTime) -> None:
        pass


class _Feed:
    """The engine's side of a `DriveSource`: the output's queue, `daq.write_ahead_s` ahead of
    the card, the writes (each through the rig's guard and to the listeners), and the
    Paused/Resumed events at the edges of a source's paused blocks."""

    def __init__(self, engine: Engine, source: DriveSource, number: int) -> None:
        cfg = engine.rig.config
        self.engine, self.source, self.number = engine, source, number
        self.out = engine.rig.output
        self.rate_hz, self.channels = cfg.daq.rate_hz, cfg.daq.drive_channels
        self.ahead = max(source.unit_samples, round(cfg.daq.write_ahead_s * self.rate_hz))
        # a write goes out when less than `ahead` waits, and is at most `ahead` long
        setup = OutputSetup(self.channels, self.rate_hz, OutputMode.CONTINUOUS, 2 * self.ahead)
        self.out.configure(setup)
        self.written = 0
        self.generated = 0  # at the last pass's one read of the card
        self.sensor_s = 0.0  # how far the sensor's samples reach (the engine's loop sets it)
        self.paused = False  # a paused block was reported (Paused), its end not yet (Resumed)
        # a virtual clock runs as fast as the sensor is read: held to the wall while paused
        simulated = engine.rig.simulated
        self.virtual_clock = simulated is not None and not simulated.realtime

    def stream(self) -> StreamTime:
        control = self.engine.control
        return StreamTime(
            self.rate_hz, self.written, self.generated, self.sensor_s, self.ahead, control.paused
        )

    def fill(self) -> None:
        """Write until `ahead` samples wait in the output, or the run is paused or aborted."""
        # one device read a pass (a gRPC round trip on the real card): the card generates
        # on meanwhile, so the room counted down from it is never more than there is
        self.generated = self.out.samples_generated
        room = self.ahead - (self.written - self.generated)
        while room > 0 and not self.engine.control.aborted:
            block = self.source.next_block(room, self.stream())
            samples = block.samples_daq_v
            if not 0 < samples.size <= self.ahead:
                raise ValueError(
                    f"drive source: a block of {samples.size} samples in phase "
                    f"{block.phase!r}; allowed: 1 to {self.ahead} (the write-ahead)"
                )
            if self.paused and not block.paused:
                self.paused = False
                self.engine._event(Resumed(self.number))
            self.write(samples)
            room -= samples.size
            if block.paused:
                if not self.paused:
                    self.paused = True
                    self.engine._event(Paused(self.number))
                if self.virtual_clock:
                    time.sleep(samples.size / self.rate_hz)
                return  # the sensor is read through a pause, as the devices go on

    def write(self, samples: np.ndarray) -> None:
        """``samples``: one row for every channel, or (channels, n)."""
        shape = (len(self.channels), samples.shape[-1])
        block = np.ascontiguousarray(np.broadcast_to(samples, shape))
        self.out.write(block)
        self.written += block.shape[1]
        self.engine._drive_written(block)


class _StallCheck:
    """Reads that come back empty — for `stall_s` of drive time, or of wall time when the
    drive stops too — are a stalled sensor (`DeviceFault`), not a run that waits forever;
    a drive that stops while the sensor goes on is one too. A slow engine is neither: its
    next read finds the samples waiting."""

    def __init__(self, stall_s: float, rate_hz: float) -> None:
        self.stall_s, self.rate_hz = stall_s, rate_hz
        self.sensor_time_s = 0.0  # how far the samples reach, on the drive's timebase
        self._last_sample_s = 0.0  # the last sample's own time
        self._allowed_s = stall_s  # at least three sample periods of a slow sensor
        self._last_wall_s = time.monotonic()  # when the last samples came ...
        self._last_generated_s = 0.0  # ... and how far the drive was then

    def check(self, block: SampleBlock, samples_generated: int) -> None:
        now_s, generated_s = time.monotonic(), samples_generated / self.rate_hz
        if len(block):
            self.sensor_time_s = block.t0_s + len(block) * block.dt_s
            self._last_sample_s = self.sensor_time_s - block.dt_s
            self._allowed_s = max(self.stall_s, 3 * block.dt_s)
            self._last_wall_s, self._last_generated_s = now_s, generated_s
        silent_s = max(generated_s - self._last_generated_s, now_s - self._last_wall_s)
        if silent_s > self._allowed_s:
            raise DeviceFault(f"sensor: no samples for {silent_s:.2f} s (stalled)")
        if self._last_sample_s - generated_s > self._allowed_s:
            raise DeviceFault(
                f"DAQ: the output stopped at {generated_s:.3f} s while the sensor went on"
            )
