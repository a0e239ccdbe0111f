"""`labrig run SEQUENCE.toml`: drive-and-measure a sequence, record it, summarise the steps."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivers.errors import ConfigError, LabrigError, LimitError, one_line

if TYPE_CHECKING:
    from labrig.engine import PointResult
    from labrig.run_state import SafeState, SessionEnd

# `labrig run`'s own exit codes, beside labrig.cli.main's 0, 1, 2 and 70
EXIT_NOT_MEASURED = 3  # the runs went through, but a run measured no cycle
EXIT_CHECK_BENCH = 4  # the outputs are not confirmed at 0 V (level UNKNOWN, or held)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "run",
        help="run a sequence on a rig (simulated by default), record it and report the steps",
        description="Run every point of a sequence file on the rig, record it to HDF5 and "
        "print the step summary; the last line says the outputs' safe state. Exit code 0 when "
        "every run completed; 1 on a device fault or an abort (Ctrl-C, SIGTERM, SIGHUP, SIGQUIT, "
        "SIGUSR1/2 all stop cleanly at 0 V, keeping what was recorded); 2 on bad input; "
        f"{EXIT_NOT_MEASURED} when a run measured no cycle (sensor samples missing or out of "
        f"range); {EXIT_CHECK_BENCH} when the outputs are not confirmed at 0 V at the end "
        "(output level UNKNOWN, or held away from 0 V): check the bench.",
    )
    p.add_argument("sequence", type=Path, help="sequence file, e.g. configs/sequences/demo.toml")
    p.add_argument("--rig", type=Path, default=None, help="rig config (default: the sequence's)")
    p.add_argument(
        "--out", type=Path, default=None, help="HDF5 file (default: out/<name>-<utc>.h5)"
    )
    p.add_argument("--append", action="store_true", help="add a session to an existing --out")
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="FILE",
        help="continue the sweep recorded in FILE from its first point not done, in a new "
        "session of FILE",
    )
    p.add_argument("--seed", type=int, default=None, help="seed of the simulated bench")
    p.add_argument("--operator", default="", help="who runs it, for the record")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="plan and preflight every point as `labrig check` does, then stop: nothing is "
        "output, recorded, or opened (the bench is not needed)",
    )
    p.set_defaults(run=run_sequence)


def run_sequence(args: argparse.Namespace) -> int:
    from labrig.cli.stop_signals import Stopper
    from labrig.engine import RunControl

    if args.dry_run:
        from labrig.cli.check_cmd import check_sequence

        return check_sequence(args)

    stopper = Stopper(RunControl())
    with stopper.installed():  # from here every stop signal takes the safe-state path
        return _run(args, stopper)


def _run(args: argparse.Namespace, stopper: Any) -> int:
    from labrig.cli.progress import Progress
    from labrig.dry_run import dry_run, rig_of
    from labrig.engine import Engine
    from labrig.output_name import output_path_for
    from labrig.rig import build_rig
    from labrig.run_record import RecordingListener
    from labrig.sequence import load_sequence

    sequence = load_sequence(args.sequence)
    config, rig_file = rig_of(sequence, args.rig)
    if args.seed is not None:  # before the dry run: its plans (and their seed) are the run's
        if args.seed < 0:
            raise ConfigError(f"--seed {args.seed}: must be >= 0")
        config = dataclasses.replace(config, sim=dataclasses.replace(config.sim, seed=args.seed))
    checked = dry_run(sequence, config, rig_file)
    for warning in [] if checked.refused else checked.warnings:  # refused: the engine says it
        _say(f"labrig: warning: {warning}", sys.stderr)
    first_point = 0
    if args.resume is not None:
        from labrig.recording.resume import first_point_not_done

        if args.out is not None and args.out != args.resume:
            raise ConfigError(f"--resume {args.resume} records into that file: drop --out")
        args.out, args.append = args.resume, True
        first_point = first_point_not_done(args.resume, sequence.text, len(sequence.points()))
    out = args.out or output_path_for(Path("out"), args.sequence)
    if out.exists() and not args.append:
        raise ConfigError(f"{out} exists; choose another --out, or --append a new session to it")
    moves = {}  # [move]: closed-loop moves before and after the sweep, checked here
    if sequence.move is not None:
        from labrig.cli.move_cmd import sequence_move, sequence_moves

        moves = sequence_moves(config, sequence.move)

    control = stopper.control
    rig = build_rig(config)
    progress = Progress(sys.stderr)
    refusal: LabrigError | None = None  # the session refused at its start
    escaped: Exception | KeyboardInterrupt | None = None  # anything else: said before the end
    engine: Engine | None = None
    session: str | None = None  # the session recorded, for --json
    try:
        engine = Engine(
            rig,
            sequence,
            listeners=[progress],
            control=control,
            ask_operator=lambda name, value: stopper.ask(ask_at_terminal, name, value),
            zero_sensor=not moves,  # around moves, one absolute reference for all (labrig.where)
            plans=checked.plans_for(rig.output.limits),  # planned once: the dry run's plans
        )
        try:  # after planning, so that a refusal leaves no directory behind
            out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            message = f"{out}: cannot create its folder {out.parent}: {exc.strerror}"
            raise ConfigError(message) from None
        if control.aborted:  # a signal before anything was output or recorded
            raise KeyboardInterrupt
        engine.plans = [plan for plan in engine.plans if plan.point.index >= first_point]
        if "before" in moves:  # its own session of the file; the sweep's follows it
            sequence_move(rig, control, out, sequence, moves["before"], args.operator)
        append = args.append or "before" in moves
        recording = RecordingListener(out, sequence, append=append, operator=args.operator)
        engine.listeners.insert(0, recording)
        progress.total = len(engine.plans)
        try:
            engine.run()
        except LabrigError as exc:  # recorded as the session's end; said below
            refusal = exc
        finally:
            session = recording.recorder.session if recording.recorder is not None else None
            recording.close()
        if "after" in moves and engine.end is not None and exit_code(engine.end) == 0:
            sequence_move(rig, control, out, sequence, moves["after"], args.operator)
    except (Exception, KeyboardInterrupt) as exc:  # planning, a bug, the recording's close
        escaped = exc
    finally:  # the safe state is said last, whatever happened before
        safe, problems = rig.shut_down()
    end = engine.end if engine is not None else None
    if end is None:  # nothing ran: refused at planning, or stopped before the start
        return _end_without_session(args, escaped, safe, problems)
    results = engine.results if engine is not None else []
    for problem in end.safe.problems:
        _say(f"labrig: WARNING: {problem}", sys.stderr)
    for problem in problems:
        if problem not in end.safe.problems:
            _say(f"labrig: warning: {problem}", sys.stderr)
    if args.json:
        from labrig.cli.inspect_cmd import as_json as json_text

        _say(json_text(as_json(out, end, results, session)), sys.stdout)
    else:
        _say(summary_table(results), sys.stdout)
        reason = f" ({end.reason})" if end.reason and results else ""
        _say(
            f"\n{end.status}: {end.done} of {end.planned} runs recorded in {out}{reason}",
            sys.stdout,
        )
    if refusal is not None:
        _say(f"labrig: error: {one_line(refusal)}", sys.stderr)
    code = exit_code(end, refusal) if escaped is None else _report(escaped, args)
    return _say_safe_state(args, safe, code)


def _end_without_session(
    args: argparse.Namespace,
    escaped: Exception | KeyboardInterrupt | None,
    safe: SafeState,
    problems: list[str],
) -> int:
    """No session ran (planning refused it, or a signal came first): what closing the rig
    found, the refusal, then the safe state."""
    for problem in problems:
        _say(f"labrig: warning: {problem}", sys.stderr)
    code = _report(escaped, args) if escaped is not None else 0
    return _say_safe_state(args, safe, code)


def _report(exc: Exception | KeyboardInterrupt, args: argparse.Namespace) -> int:
    from labrig.cli.main import report

    if isinstance(exc, BrokenPipeError):
        raise exc  # the reader went away: main() ends quietly
    return report(exc, getattr(args, "argv", sys.argv[1:]))


def _say_safe_state(args: argparse.Namespace, safe: SafeState, code: int) -> int:
    """The last line: the safe state `Rig.close` confirmed; outputs not at 0 V outrank every
    other exit code."""
    if not safe.at_zero:
        _say(f"labrig: WARNING: {safe}", sys.stderr)
    _say(str(safe), sys.stderr if args.json else sys.stdout)
    return code if safe.at_zero else EXIT_CHECK_BENCH


def exit_code(end: SessionEnd, refusal: LabrigError | None = None) -> int:
    """What the shell sees: the safe state first (a bench to check outranks everything),
    then bad input, then how the session ended."""
    from labrig.run_state import AmplifierState, RunStatus

    if not end.safe.at_zero:
        return EXIT_CHECK_BENCH
    if isinstance(refusal, ConfigError | LimitError):
        return 2
    if end.status is RunStatus.NOT_MEASURED:
        return EXIT_NOT_MEASURED
    ok = end.status is RunStatus.COMPLETE and end.safe.amplifier is not AmplifierState.NOT_DISABLED
    return 0 if ok else 1


def _say(text: str, stream: Any) -> None:
    """Print, unless the console is gone (a closed terminal after SIGHUP): the record and the
    exit code are what count then."""
    with contextlib.suppress(OSError):
        print(text, file=stream, flush=True)


def ask_at_terminal(name: str, value: float) -> float:
    """Ask the operator to set a mechanical parameter; Enter confirms, a number corrects."""
    shown = f"{value * 1e3:g} g" if name == "load_kg" else f"{value:g} N"
    try:
        answer = input(
            f"Set {name} to {shown} on the bench, then press Enter "
            f"(or type the value actually set, SI): "
        )
    except EOFError:
        raise ConfigError(
            f"no operator at the terminal to set {name} (standard input is closed); "
            "run it from a terminal, or set sim.ask_operator = false"
        ) from None
    if not answer.strip():
        return value
    try:
        return float(answer)
    except ValueError:
        raise ConfigError(f"operator answer {answer!r} for {name}: expected a number") from None


def summary_table(results: list[PointResult]) -> str:
    from labrig.cli.progress import describe
    from labrig.run_state import end_text

    head = (
        f"{'run':>4}  {'parameters':<28} {'step µrad':>10} {'± µrad':>7} {'mrad/s':>8}  "
        f"{'mode':<22} cycles  status"
    )
    rows = [head]
    for number, r in enumerate(results, start=1):
        s = r.summary
        rows.append(
            f"{number:>4}  {describe(r):<28} {s.mean_step_rad * 1e6:>10.2f} "
            f"{s.std_step_rad * 1e6:>7.2f} {s.mean_velocity_rad_s * 1e3:>8.2f}  "
            f"{s.mode:<22} {s.count:>6}  {end_text(r.status, r.reason)}"  # MODES' longest
        )
    return "\n".join(rows)


def as_json(
    out: Path, end: SessionEnd, results: list[PointResult], session: str | None
) -> dict[str, Any]:
    """The result document of docs/json.md, as `labrig inspect --json` reads it from the file
    for the session just recorded, then the keys `labrig run --json` printed before it
    (deprecated there: they go in result schema 2.0)."""
    from labrig import recording
    from labrig.cli.inspect_cmd import RESULT_SCHEMA, RESULT_SCHEMA_VERSION, file_overview
    from labrig.run_state import end_text

    try:
        with recording.open(out) as rec:
            document = file_overview(rec, session) if session is not None else None
    except LabrigError:  # the recording failed: the deprecated keys still say how it went
        document = None
    if document is None:
        document = {"schema": RESULT_SCHEMA, "schema_version": RESULT_SCHEMA_VERSION}
        document |= {"file": str(out), "format_version": None, "state": None, "sessions": []}
    return document | {
        "status": end_text(end.status, end.reason),  # "failed: why", as before
        "reason": end.reason,
        "ended_by": end.ended_by,
        "planned": end.planned,
        "done": end.done,
        "safe_state": safe_state_json(end.safe),
        "points": [
            {
                "params": dict(r.plan.point.swept),
                "mean_step_rad": r.summary.mean_step_rad,
                "std_step_rad": r.summary.std_step_rad,
                "mean_velocity_rad_s": r.summary.mean_velocity_rad_s,
                "mode": r.summary.mode,
                "cycles": r.summary.count,
                "status": end_text(r.status, r.reason),
                "reason": r.reason,
                "ended_by": r.ended_by,
            }
            for r in results
        ],
    }


def safe_state_json(safe: SafeState) -> dict[str, Any]:
    return {
        "at_zero": safe.at_zero,
        "level_known": safe.level_known,
        "levels_v": {c: [level.low_v, level.high_v] for c, level in safe.levels.items()},
        "amplifier": safe.amplifier,
        "problems": list(safe.problems),
        "text": str(safe),
    }
