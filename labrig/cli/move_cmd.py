"""`labrig move --to ANGLE_RAD | --by DELTA_RAD`: take the rotor to an angle on the sensor,
closed loop (labrig.positioning), and record the move as a run of kind "move"."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from drivers.errors import ConfigError, LabrigError, one_line
from labrig.cli.run_cmd import _say, safe_state_json

if TYPE_CHECKING:
    from labrig.config import RigConfig
    from labrig.drive_source import DriveSource
    from labrig.engine import Engine, PointResult, RunControl, RunListener
    from labrig.plan import PointPlan
    from labrig.positioning.move import MoveOutcome, MoveSpec
    from labrig.recording.spec import MoveResult, MoveSetup
    from labrig.rig import Rig
    from labrig.run_record import RecordingListener
    from labrig.sequence import MoveSteps, Sequence
    from labrig.where import AngleReading, AngleReference


class Positioner(Protocol):
    """What a move's drive source tells once it ended (`labrig.positioning.Positioner`)."""

    def outcome(self) -> MoveOutcome: ...


class PositionerSource(Protocol):
    """`labrig.positioning.on_rig.positioner_source`'s signature: the engine's source factory
    for one move, each positioner it makes appended to ``made``."""

    def __call__(
        self, rig: Rig, spec: MoveSpec, *, by_rad: float | None, made: list[Any]
    ) -> Callable[[PointPlan], DriveSource]: ...


def _angle_rad(text: str) -> float:
    """A finite angle, refused when the arguments are read: before the rig is loaded or a
    word about it is said, so that bad input is one line."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not an angle in rad")
    return value


def register(sub: Any) -> None:
    p = sub.add_parser(
        "move",
        help="take the rotor to an angle on the sensor, closed loop, and record the move",
        description="Step the rotor toward the target (coarse), servo it on the SPA's own "
        "stroke (fine), hold it, release the SPA to 0 V (park) and read where it rests; the "
        "move is recorded to HDF5 as a run of kind 'move' (NXpositioner). Angles are the "
        "rotor angle on the sensor's absolute scale, (reading - sensor.zero_m) / "
        "sensor.radius_m: `labrig where` reads the same. A target beyond the soft limits is "
        "refused before any output. The last line says the outputs' safe state; exit codes "
        "as `labrig run`'s, and 1 when the rotor parked outside the tolerance.",
    )
    to = p.add_mutually_exclusive_group(required=True)
    to.add_argument("--to", type=_angle_rad, metavar="ANGLE_RAD", help="the target angle, rad")
    to.add_argument("--by", type=_angle_rad, metavar="DELTA_RAD", help="move by this much, rad")
    # the defaults are labrig.positioning.move's, read when the move runs (--help imports
    # nothing heavy)
    p.add_argument(
        "--tolerance-rad", type=float, help="largest allowed final error, rad (default 1e-6)"
    )
    p.add_argument(
        "--hold-s",
        type=float,
        help="hold the target, energised, this long before parking (default 0.05)",
    )
    p.add_argument("--min-rad", type=float, default=None, help="soft limit (default: the sensor's)")
    p.add_argument("--max-rad", type=float, default=None, help="soft limit (default: the sensor's)")
    p.add_argument("--velocity-rad-s", type=float, default=math.inf, help="highest velocity")
    p.add_argument("--timeout-s", type=float, help="fail the move after this (default 30)")
    p.add_argument("--rig", type=Path, default=None, help="rig config (default: the sim rig)")
    p.add_argument("--out", type=Path, default=None, help="HDF5 file (default: out/move-<utc>.h5)")
    p.add_argument("--append", action="store_true", help="add the move as a session to --out")
    p.add_argument("--operator", default="", help="who moves it, for the record")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=move)


def move(args: argparse.Namespace) -> int:
    from labrig.cli.where_cmd import rig_of, run_command
    from labrig.output_name import default_output_path
    from labrig.where import AngleReference

    config, rig_path = rig_of(args)
    reference = AngleReference.of(config)
    spec = move_spec(args, reference)  # a target beyond the limits: refused here, one line
    from labrig.positioning.on_rig import check_memory

    check_memory(config)  # what earlier moves learned: a file that does not read, refused
    out = args.out or default_output_path(Path("out"), "move")
    if out.exists() and not args.append:
        raise ConfigError(f"{out} exists; choose another --out, or --append a new session to it")
    what = f"--to {args.to!r}" if args.to is not None else f"--by {args.by!r}"
    moving = Move(f"labrig move {what}", rig_path, spec, out, args.by, args.append, args.operator)
    ran = run_command(args, config, moving.session)
    end = ran.end
    if ran.escaped is not None or end is None:
        return ran.finish(None)
    if not moving.made:  # stopped before its run started: nothing moved
        return ran.finish(end.reason or str(end.status))
    outcome = moving.made[-1].outcome()
    shown = as_json(out, moving, outcome, ran)
    if args.json:  # strict JSON: a value never known (NaN) is null
        _say(json.dumps(_nan_as_null(shown), indent=2, allow_nan=False), sys.stdout)
    else:
        _say(summary(shown), sys.stdout)
    return ran.finish(moving.failure())


def move_spec(args: argparse.Namespace, reference: AngleReference) -> MoveSpec:
    """The move the arguments ask for, its soft limits within what the sensor sees; a target
    beyond them is a `ConfigError` (one line) before anything is built or output. A
    relative move's target is checked once the rotor is located, before it moves."""
    from labrig.positioning.move import (
        DEFAULT_HOLD_S,
        DEFAULT_TIMEOUT_S,
        DEFAULT_TOLERANCE_RAD,
        MoveSpec,
    )

    seen_low, seen_high = reference.seen_rad
    low = seen_low if args.min_rad is None else args.min_rad
    high = seen_high if args.max_rad is None else args.max_rad
    if low < seen_low or high > seen_high:
        raise ConfigError(
            f"move: soft limits [{low:.9g}, {high:.9g}] rad reach beyond what the sensor sees, "
            f"[{seen_low:.9g}, {seen_high:.9g}] rad (sensor.range_m, sensor.zero_m)"
        )
    by = args.by if args.to is None else None
    if by is not None and not abs(by) <= high - low:  # NaN too: refused before any output
        raise ConfigError(
            f"move: --by {by:.9g} rad is not a move within the soft limits "
            f"[{low:.9g}, {high:.9g}] rad (at most {high - low:.9g} rad either way)"
        )
    target = args.to if args.to is not None else (low + high) / 2  # --by: checked later
    return MoveSpec(
        target_rad=target,
        tolerance_rad=_given(args.tolerance_rad, DEFAULT_TOLERANCE_RAD),
        hold_s=_given(args.hold_s, DEFAULT_HOLD_S),
        soft_limit_min_rad=low,
        soft_limit_max_rad=high,
        velocity_rad_s=args.velocity_rad_s,
        timeout_s=_given(args.timeout_s, DEFAULT_TIMEOUT_S),
    )


def _given(value: float | None, default: float) -> float:
    return default if value is None else value


def step_spec(
    reference: AngleReference, target_rad: float, tolerance_rad: float, hold_s: float
) -> MoveSpec:
    """A sequence's move step (`[move]`): the soft limits what the sensor sees."""
    from labrig.positioning.move import MoveSpec

    low, high = reference.seen_rad
    return MoveSpec(target_rad, tolerance_rad, hold_s, low, high)


@dataclass
class Move:
    """One closed-loop move on a rig, recorded in ``out`` as a session of one run of kind
    "move": `labrig move`, and a sequence's move step (`labrig run`, `[move]`)."""

    what: str  # the command that asked for it, the first line of its recorded sequence
    rig_path: Path | None
    spec: MoveSpec
    out: Path
    by_rad: float | None = None  # a relative move: this far from where the rotor starts
    append: bool = False  # add the session to ``out``
    operator: str = ""
    made: list[Any] = field(default_factory=list)  # the move's positioner, once made
    run_name: str = ""  # "session_0001/run_0001": where the move is in the file
    engine: Engine | None = None  # once its session ran
    rest: AngleReading | None = None  # after a move that did not complete: where it rests
    rest_run: str = ""  # ... and where the file says so
    listeners: list[RunListener] = field(default_factory=list)  # more for its engines: the GUI

    def session(self, rig: Rig, control: RunControl) -> Engine:
        """The move, recorded; when it did not complete (an abort, a failure) and the
        outputs are at 0 V, where the rotor rests after the release, read and recorded as
        the next session of the file (`_read_rest`)."""
        from labrig.recording.spec import MoveSetup
        from labrig.run_state import EndedBy, RunStatus

        spec = self.spec
        source = POSITIONER_SOURCE(rig, spec, by_rad=self.by_rad, made=self.made)
        setup = MoveSetup(
            target_rad=spec.target_rad if self.by_rad is None else math.nan,
            tolerance_rad=spec.tolerance_rad,
            soft_limit_min_rad=spec.soft_limit_min_rad,
            soft_limit_max_rad=spec.soft_limit_max_rad,
            velocity_rad_s=spec.velocity_rad_s,
        )

        def record(point: PointResult) -> MoveRecordValues | None:  # aborted or not
            return move_record(self.made[-1].outcome()) if self.made else None

        self.out.parent.mkdir(parents=True, exist_ok=True)
        engine, self.run_name = self._recorded(rig, control, self.what, source, setup, record)
        self.engine = engine
        end = engine.end
        stopped_short = end is not None and end.status is not RunStatus.COMPLETE
        if self.made and end is not None and not stopped_short:
            self._keep_learned()
        # it moved, and stopped short: where is it now? Not after a stuck engine or a
        # device fault: nothing more is run on that bench
        trusted = end is not None and end.ended_by not in (EndedBy.WATCHDOG, EndedBy.DEVICE_FAULT)
        if self.made and stopped_short and end is not None and end.safe.at_zero and trusted:
            self._read_rest(rig, control, setup)
        return engine

    def _warn(self, text: str) -> None:
        """A warning about the move, to its listeners as a `Notice` (the GUI's log), or on
        stderr with none (the command line)."""
        from labrig.run_state import Notice

        for listener in self.listeners:
            listener.event(Notice(text, warning=True))
        if not self.listeners:
            _say(f"labrig: warning: {text}", sys.stderr)

    def _keep_learned(self) -> None:
        """What the move learned, kept for the next command's (`positioning.memory`)."""
        from labrig.positioning.controller import Positioner
        from labrig.positioning.on_rig import keep_learned

        positioner = self.made[-1]
        if not isinstance(positioner, Positioner):  # a test's stand-in: it learns nothing
            return
        failed = keep_learned(positioner)
        if failed:
            self._warn(failed)

    def _recorded(
        self,
        rig: Rig,
        control: RunControl,
        what: str,
        source: Callable[[PointPlan], DriveSource],
        setup: MoveSetup,
        record: Callable[[PointResult], MoveRecordValues | None],
        energise: bool = True,
    ) -> tuple[Engine, str]:
        """One engine session from ``source``, recorded in ``out`` with ``record``'s
        values in its positioner; the engine and the run's place in the file. ``energise``
        False: the amplifier stays disabled (a read at 0 V), and the drive recorded is the
        plan's; True: the drive recorded is the one the positioner sends (its n)."""
        from labrig.engine import Engine
        from labrig.positioning.on_rig import drive_parameters
        from labrig.recording.layout import run_name
        from labrig.run_record import RecordingListener
        from labrig.where import command_sequence

        sequence = command_sequence(self.rig_path, what)
        engine = Engine(
            rig, sequence, control=control, source=source, zero_sensor=False, energise=energise
        )
        append = self.append or self.out.exists()  # the rest follows the move in its file
        recording = RecordingListener(
            self.out,
            sequence,
            append=append,
            operator=self.operator,
            move=setup,
            drive_parameters=drive_parameters if energise else None,
        )
        engine.listeners = [_move_record(recording, record), recording, *self.listeners]
        try:
            engine.run()
        finally:
            recording.close()
        recorder = recording.recorder
        return engine, f"{recorder.session}/{run_name(1)}" if recorder is not None else ""

    def _read_rest(self, rig: Rig, control: RunControl, setup: MoveSetup) -> None:
        """Where the rotor rests after the release: `labrig where`'s read (the outputs held
        at 0 V), its angle the positioner value of a run whose one phase is "rest". It runs
        under a follower of the move's ``control``: the abort that ended the move is done,
        the next one (Stop, Esc or Ctrl-C again, the window closed) ends the read. What
        fails here, or is not read, is said (`_warn`), never the move's verdict."""
        from labrig.recording.spec import MoveResult
        from labrig.run_state import RunStatus
        from labrig.where import AngleReference, HoldAndRead

        reader = HoldAndRead(AngleReference.of(rig.config))
        unread = ""  # why the read's samples give no angle

        def record(point: PointResult) -> MoveRecordValues | None:
            nonlocal unread
            if point.status is not RunStatus.COMPLETE:  # its window not read whole
                return None
            try:
                r = reader.reading()
            except LabrigError as exc:
                unread = one_line(exc)
                return None
            self.rest = r
            result = MoveResult(r.angle_rad, r.uncertainty_rad, r.from_s, r.to_s, math.nan, 0)
            return self.target_rad(), [("rest", r.from_s, r.to_s)], result

        what = f"{self.what} (where the rotor rests after it)"
        try:
            engine, run = self._recorded(
                rig, control.follower(), what, lambda _: reader, setup, record, energise=False
            )
        except LabrigError as exc:
            self._warn(f"where the rotor rests: not read: {one_line(exc)}")
            return
        if self.rest is not None:
            self.rest_run = run
            return
        end = engine.end
        if end is not None and end.status is not RunStatus.COMPLETE:  # its end says why
            unread = end.reason or str(end.status)
        self._warn(f"where the rotor rests: not read: {unread or 'no angle'}")

    def target_rad(self) -> float:
        outcome = self.made[-1].outcome() if self.made else None
        return outcome.target_rad if outcome is not None else self.spec.target_rad

    def failure(self) -> str | None:
        """Why the move did not reach its target (its run's end, or a park outside the
        tolerance); None when it did."""
        from labrig.run_state import RunStatus

        end = self.engine.end if self.engine is not None else None
        if end is None:
            return "the move did not run"
        if end.status is not RunStatus.COMPLETE:
            return end.reason or str(end.status)
        outcome = self.made[-1].outcome() if self.made else None
        if outcome is None or not outcome.within_tolerance:
            error_rad = math.nan if outcome is None else outcome.final_error_rad
            return (
                f"the rotor parked {error_rad * 1e6:+.3f} µrad from the target, outside the "
                f"tolerance ({self.spec.tolerance_rad * 1e6:g} µrad)"
            )
        return None


def _positioner_source(
    rig: Rig, spec: MoveSpec, *, by_rad: float | None, made: list[Any]
) -> Callable[[PointPlan], DriveSource]:
    from labrig.positioning.on_rig import positioner_source

    return positioner_source(rig, spec, by_rad=by_rad, made=made)


POSITIONER_SOURCE: PositionerSource = _positioner_source  # a test puts a source of its own


MoveRecordValues = tuple[float, list[tuple[str, float, float]], "MoveResult"]


def _move_record(
    recording: RecordingListener, record: Callable[[PointResult], MoveRecordValues | None]
) -> RunListener:
    """A listener that writes a move's record (format 2.1, NXpositioner) as its run ends,
    before the recorder (next in the engine's list) writes how the run ended."""
    from labrig.engine import RunListener

    class MoveRecord(RunListener):
        def point_finished(self, result: PointResult) -> None:
            values = record(result)
            if values is not None:
                recording.record_move(*values)

    return MoveRecord()


def move_record(outcome: MoveOutcome) -> MoveRecordValues:
    """The target, the phases and the result of a move, as its file records them."""
    from labrig.recording.spec import MoveResult

    parked = outcome.parked
    result = MoveResult(
        value_rad=math.nan if parked is None else parked.angle_rad,
        value_uncertainty_rad=math.nan if parked is None else parked.uncertainty_rad,
        value_from_s=math.nan if parked is None else parked.from_s,
        value_to_s=math.nan if parked is None else parked.to_s,
        settle_s=outcome.settle_s,
        steps=outcome.steps,
        learned_step_forward_rad=outcome.learned_step_forward_rad,
        learned_step_backward_rad=outcome.learned_step_backward_rad,
    )
    phases = [(p.name, p.start_s, p.end_s) for p in outcome.phases]
    return outcome.target_rad, phases, result


def as_json(out: Path, move: Move, outcome: MoveOutcome, ran: Any) -> dict[str, Any]:
    """The move's JSON contract (`labrig move --json`)."""
    run, rest, rest_run = move.run_name, move.rest, move.rest_run
    status, reason = ran.end.status, ran.end.reason
    parked = outcome.parked
    end = ran.end
    return {
        "file": str(out),
        "run": run,
        "target_rad": outcome.target_rad,
        "final_angle_rad": math.nan if parked is None else parked.angle_rad,
        "final_error_rad": outcome.final_error_rad,
        "error_uncertainty_rad": math.nan if parked is None else parked.uncertainty_rad,
        "final_window_s": [math.nan, math.nan] if parked is None else [parked.from_s, parked.to_s],
        "tolerance_rad": outcome.tolerance_rad,
        "within_tolerance": outcome.within_tolerance,
        "held_error_rad": outcome.held_error_rad,
        "held_drift_rad": outcome.held_drift_rad,
        "settle_s": outcome.settle_s,
        "steps": outcome.steps,
        "drive_n": outcome.drive_n,
        "learned_step_forward_rad": outcome.learned_step_forward_rad,
        "learned_step_backward_rad": outcome.learned_step_backward_rad,
        "park_attempts": outcome.park_attempts,
        "phases": [
            {"name": p.name, "start_s": p.start_s, "end_s": p.end_s} for p in outcome.phases
        ],
        "end_state": str(status),
        "reason": reason,
        "ended_by": str(end.ended_by) if end is not None else "",
        "safe_state": safe_state_json(ran.safe),
        "rest": None  # a move that did not complete: where the rotor rests after the release
        if rest is None
        else {
            "run": rest_run,
            "angle_rad": rest.angle_rad,
            "uncertainty_rad": rest.uncertainty_rad,
            "window_s": [rest.from_s, rest.to_s],
        },
    }


def _nan_as_null(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _nan_as_null(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_nan_as_null(v) for v in value]
    return value


def summary(shown: dict[str, Any]) -> str:
    phases = ", ".join(
        f"{p['name']} {p['start_s'] * 1e3:.1f}-{p['end_s'] * 1e3:.1f} ms" for p in shown["phases"]
    )
    parked = (
        f"parked at {shown['final_angle_rad'] * 1e3:.6f} mrad: error "
        f"{shown['final_error_rad'] * 1e6:+.3f} ± {shown['error_uncertainty_rad'] * 1e6:.3f} µrad"
        if math.isfinite(shown["final_angle_rad"])
        else "not parked"
    )
    return "\n".join(
        [
            f"target {shown['target_rad'] * 1e3:.6f} mrad, {parked} "
            f"(tolerance {shown['tolerance_rad'] * 1e6:g} µrad)",
            f"settled in {shown['settle_s'] * 1e3:.1f} ms, {shown['steps']} steps",
            f"phases: {phases}",
            f"{shown['end_state']}: recorded in {shown['file']} ({shown['run']})",
            *_rest_line(shown["rest"]),
        ]
    )


def _rest_line(rest: dict[str, Any] | None) -> list[str]:
    if rest is None:
        return []
    return [
        f"the rotor rests at {rest['angle_rad'] * 1e3:.6f} mrad ± "
        f"{rest['uncertainty_rad'] * 1e6:.3f} µrad after the release ({rest['run']})"
    ]


def sequence_moves(config: RigConfig, steps: MoveSteps) -> dict[str, MoveSpec]:
    """A sequence's `[move]` steps ("before", "after") as moves on the rig ``config``; a
    target beyond what the sensor sees is a `ConfigError` here, before any output."""
    from labrig.where import AngleReference

    reference = AngleReference.of(config)
    targets = {"before": steps.before_rad, "after": steps.after_rad}
    return {
        when: step_spec(reference, target, steps.tolerance_rad, steps.hold_s)
        for when, target in targets.items()
        if target is not None
    }


def sequence_move(
    rig: Rig, control: RunControl, out: Path, sequence: Sequence, spec: MoveSpec, operator: str
) -> None:
    """One of a sequence's move steps, recorded as a session of ``out`` (appended when the
    file exists); `LabrigError` (one line) when the rotor did not reach the target."""
    from drivers.errors import LabrigError

    what = f"labrig run {sequence.path.name} [move] to {spec.target_rad!r} rad"
    move = Move(what, sequence.rig_path, spec, out, append=out.exists(), operator=operator)
    move.session(rig, control)
    failed = move.failure()
    if failed:
        raise LabrigError(f"[move] to {spec.target_rad:g} rad: {failed}")
    outcome = move.made[-1].outcome()
    _say(
        f"moved to {spec.target_rad:g} rad: parked {outcome.final_error_rad * 1e6:+.3f} µrad "
        f"from it ({move.run_name})",
        sys.stderr,
    )
