"""`labrig export FILE.h5 --run N --csv OUT`: one run's samples or step table as CSV;
`--summary`: one row per run of the file; `--csv -`: to standard output."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from labrig.cli.run_args import add_file_and_run

if TYPE_CHECKING:  # the module itself must not import h5py or numpy: `labrig --help`
    import numpy as np

    from labrig.recording import Recording, Run

ROWS_PER_WRITE = 100_000  # bounds memory on a 60 s, 1 MS/s drive


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "export",
        help="write one run's sensor stream, drive or step table, or a summary of every run, "
        "as CSV",
        description="Write one run of a labrig recording as CSV, one row per sample (or per "
        "cycle for --data steps), a header row naming each column with its unit; with "
        "--summary, one row per run of the file with every parameter and result. "
        "Refuses to overwrite OUT; --csv - writes to standard output.",
    )
    add_file_and_run(parser, "the run, numbered from 1 as `labrig inspect` lists them")
    parser.add_argument(
        "--summary",
        action="store_true",
        help="one row per run: its record, every parameter, its step results (SI units)",
    )
    parser.add_argument(
        "--csv", dest="out", type=Path, metavar="OUT", required=True, help="a new file, or -"
    )
    parser.add_argument(
        "--data",
        choices=("sensor", "drive", "steps"),
        default="sensor",
        help="what to export (default: sensor)",
    )
    parser.add_argument(
        "--stream", metavar="NAME", help="sensor stream (default: the run's first, e.g. rotor)"
    )
    parser.set_defaults(run=export_run)


def export_run(args: argparse.Namespace) -> int:
    from drivers.errors import ConfigError
    from labrig import recording

    to_stdout = str(args.out) == "-"
    if args.summary and args.run_number is not None:
        raise ConfigError("--summary exports every run: drop --run, or drop --summary")
    if not args.summary and args.run_number is None:
        raise ConfigError("which run? --run N (labrig inspect lists them), or --summary")
    if not to_stdout and args.out.exists():
        raise ConfigError(f"{args.out}: file exists; choose another name")
    with recording.open(args.file) as rec:
        if args.summary:
            what = f"the summary of {len(rec.runs)} runs"
            write = partial(_write_rows, header_rows=summary(rec))
        else:
            run = rec.run(args.run_number)
            what = f"{args.data} from run {run.number} ({run.name})"
            write = partial(_write_csv, table=_columns(run, args.data, args.stream))
        # to stdout: the data alone there, the report on stderr
        rows = write(sys.stdout) if to_stdout else _write_new(args.out, write)
    report = sys.stderr if to_stdout else sys.stdout
    where = "standard output" if to_stdout else args.out
    print(f"wrote {rows} rows of {what} to {where}", file=report)
    return 0


def summary(rec: Recording) -> tuple[list[str], list[list[Any]]]:
    """One row per run: where it is, how it ended, every parameter (and confirmed value) of
    any run, its step results and, for a move, its record; "" where a run has none."""
    import dataclasses

    from labrig.recording.positioner import MoveRecord

    runs = rec.runs
    parameters = [r.parameters for r in runs]
    names = list(dict.fromkeys(k for p in parameters for k in p))
    steps = [r.decided_steps() for r in runs]  # the mode `labrig run` said
    moves = [r.move for r in runs]
    move_fields = [f.name for f in dataclasses.fields(MoveRecord) if f.name not in _NOT_SCALAR]
    move_fields = move_fields if any(moves) else []
    header = ["run", "name", "kind", "point_index", "status", "end_reason", "ended_by"]
    header += ["start_time", "end_time", *names, *STEP_RESULTS, *move_fields]
    rows = []
    for run, values, step, move in zip(runs, parameters, steps, moves, strict=True):
        row: list[Any] = [run.number, run.name, run.kind, run.point_index, run.status]
        row += [run.end_reason, run.ended_by, run.start_time, run.end_time or ""]
        row += [values.get(k, "") for k in names]
        row += [_step_result(step, k) for k in STEP_RESULTS]
        row += [getattr(move, k) if move else "" for k in move_fields]
        rows.append(row)
    return header, rows


_NOT_SCALAR = ("name", "phases")  # a move's fields a row has no column for
# The step results' columns and their `StepSummary` attributes; named apart from the
# parameters (a run's "cycles" parameter is the cycles driven, "cycles_analysed" measured).
STEP_RESULTS = {
    "cycles_analysed": "count",
    "analysis_frequency_hz": "frequency_hz",
    "mean_step_rad": "mean_step_rad",
    "std_step_rad": "std_step_rad",
    "mean_velocity_rad_s": "mean_velocity_rad_s",
    "mode": "mode",
}


def _step_result(steps: Any, key: str) -> Any:
    return "" if steps is None else getattr(steps, STEP_RESULTS[key])


def _write_rows(out: TextIO, header_rows: tuple[list[str], Sequence[Sequence[Any]]]) -> int:
    """Quoted where a value needs it (text may hold commas); floats with 17 digits."""
    import csv

    header, rows = header_rows
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([repr(v) if isinstance(v, float) else v for v in row] for row in rows)
    return len(rows)


def _write_new(path: Path, write: Callable[[TextIO], int]) -> int:
    """``write`` into a temporary file beside ``path``, then give it the name ``path``: a
    full disk or an error leaves neither a partial ``path`` nor the temporary file."""
    import os

    from drivers.errors import ConfigError, LabrigError
    from labrig.recording.opening import disk_full, publish

    temporary = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        out = temporary.open("x", newline="", encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    try:
        with out:
            rows = write(out)
        publish(temporary, path)
    except FileExistsError:
        raise ConfigError(f"{path}: file exists; choose another name") from None
    except OSError as exc:
        if disk_full(exc):
            raise LabrigError(f"disk full: {path}: not written ({exc.strerror or exc})") from None
        raise ConfigError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    finally:
        temporary.unlink(missing_ok=True)
    return rows


def _columns(run: Run, data: str, stream_name: str | None) -> tuple[list[str], list[np.ndarray]]:
    import numpy as np

    from drivers.errors import ConfigError

    if data == "steps":
        from labrig.analysis.steps import CYCLE_COLUMNS

        steps = run.steps
        if steps is None:
            raise ConfigError(f"run {run.number} ({run.name}) has no step analysis")
        header = [c.name for c in CYCLE_COLUMNS]  # the per-cycle columns, declared once
        return header, [np.array([c.of(cycle) for cycle in steps.cycles]) for c in CYCLE_COLUMNS]
    if data == "drive":
        drive = run.drive
        if drive is None:
            raise ConfigError(f"run {run.number} ({run.name}) has no drive")
        header, columns = ["time_s"], [drive.time_s()]
        for channel in drive.channels:
            header += [f"{channel}_daq_v", f"{channel}_spa_v"]
            columns += [drive.daq_v(channel), drive.spa_v(channel)]
        return header, columns
    streams = run.streams
    if not streams:
        raise ConfigError(f"run {run.number} ({run.name}) has no sensor stream")
    name = stream_name or next(iter(streams))
    if name not in streams:
        raise ConfigError(
            f"run {run.number} ({run.name}) has no stream {name!r}; streams: {', '.join(streams)}"
        )
    stream = streams[name]
    header = ["index", "time_s", "displacement_m", "status"]
    columns = [stream.index, stream.time_s, stream.displacement_m, stream.status]
    if stream.raw is not None:
        header.append("raw")
        columns.append(stream.raw)
    return header, columns


def _write_csv(out: TextIO, table: tuple[list[str], list[np.ndarray]]) -> int:
    """Floats with 17 significant digits, so every value reads back exactly."""
    header, columns = table
    out.write(",".join(header) + "\n")
    rows = len(columns[0]) if columns else 0
    for start in range(0, rows, ROWS_PER_WRITE):
        chunk = [_text(c[start : start + ROWS_PER_WRITE]) for c in columns]
        out.writelines(",".join(fields) + "\n" for fields in zip(*chunk, strict=True))
    return rows


def _text(values: np.ndarray) -> list[str]:
    if values.dtype.kind == "f":
        return [repr(v) for v in values.tolist()]
    return [str(v) for v in values.tolist()]
