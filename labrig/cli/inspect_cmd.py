"""`labrig inspect FILE.h5 [--run N] [--json]`: what a recording holds; a run's samples are
read only to decide its mode (`Run.decided_steps`) and, with --run, its streams' flags."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the module itself must not import h5py: `labrig --help` stays light
    from labrig.analysis.steps import Column
    from labrig.recording import Recording, Run, SessionRecord, Stream

# `labrig inspect --json` and `labrig run --json` print one JSON shape, docs/json/
# result.schema.json (docs/json.md): these name it and its version. A minor version only adds.
RESULT_SCHEMA, RESULT_SCHEMA_VERSION = "labrig-result", "1.0"


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "inspect",
        help="show the sessions, runs, parameters and results in a recording",
        description="Show the sessions and runs of a labrig HDF5 recording: parameters, how "
        "each run ended and its step summary; with --run, everything recorded about one run.",
    )
    parser.add_argument("file", type=Path, help="a labrig recording, e.g. out/session.h5")
    parser.add_argument(
        "--run", dest="run_number", type=int, metavar="N", help="details of run N (from 1)"
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.set_defaults(run=inspect_file)


def inspect_file(args: argparse.Namespace) -> int:
    from labrig import recording

    with recording.open(args.file) as rec:
        if args.run_number is not None:
            run = rec.run(args.run_number)
            report = run_details(run)
            print(as_json(_document(rec, run=report)) if args.json else _details_text(report))
        else:
            overview = file_overview(rec)
            print(as_json(overview) if args.json else _overview_text(overview))
    return 0


def as_json(document: dict[str, Any]) -> str:
    """JSON text (no NaN or infinity: JSON has none, they are null)."""
    return json.dumps(_finite_values(document), indent=2, allow_nan=False)


def file_overview(rec: Recording, session: str | None = None) -> dict[str, Any]:
    """Every session of the file (or only ``session``, e.g. "session_0002") and its runs."""
    return _document(
        rec,
        sessions=[
            {
                "name": s.name,
                "start_time": s.start_time,
                "record": _session_record(s.record),
                "runs": [_run_summary(r) for r in s.runs],
            }
            for s in rec.sessions
            if session is None or s.name == session
        ],
    )


def _document(rec: Recording, **content: Any) -> dict[str, Any]:
    return {
        "schema": RESULT_SCHEMA,
        "schema_version": RESULT_SCHEMA_VERSION,
        "file": str(rec.path),
        "format_version": rec.format_version,
        "state": rec.state.value,
        **content,
    }


def _session_record(record: SessionRecord | None) -> dict[str, Any] | None:
    """How the session went (format 2.0); None for older files."""
    if record is None:
        return None
    safe = record.safe_state
    return {
        "planned": record.planned,
        "runs_done": record.runs_done,
        "status": record.status,
        "reason": record.reason,
        "ended_by": record.ended_by,
        "end_time": record.end_time,
        "safe_state": {
            "at_zero": safe.at_zero,
            "levels_v": {
                c: {"low_v": _finite(lo), "high_v": _finite(hi)}
                for c, (lo, hi) in safe.levels_v.items()
            },
            "amplifier": safe.amplifier,
            "problems": safe.problems,
        },
        "points": [
            {"point_index": i, "end_state": state, **{k: v[row] for k, v in record.points.items()}}
            for row, (i, state) in enumerate(
                zip(record.point_index, record.point_states, strict=True)
            )
        ],
    }


def run_details(run: Run) -> dict[str, Any]:
    from labrig.analysis.steps import cycle_values

    details = _run_summary(run)
    simulation = run.simulation
    drive = run.drive
    steps = run.steps
    details.update(
        labrig_version=run.labrig_version,
        git_commit=run.git_commit,
        host=run.host,
        operator=run.operator,
        simulation=None
        if simulation is None
        else {"seed": simulation.seed, "physics": dict(simulation.physics)},
        devices=[dataclasses.asdict(d) for d in run.devices],
        drive=None
        if drive is None
        else {
            "channels": list(drive.channels),
            "rate_hz": drive.rate_hz,
            "gain_v_per_v": drive.gain_v_per_v,
            "t0_s": drive.t0_s,
            "regeneration": drive.regeneration,
            "samples": drive.samples,
        },
        streams=[_stream_details(s) for s in run.streams.values()],
        steps=None if steps is None else [cycle_values(c) for c in steps.cycles],
        log=[{"text": text, "warning": warning} for text, warning in run.log],
        rig_config=run.rig_config,
        sequence=run.sequence,
    )
    return details


def _run_summary(run: Run) -> dict[str, Any]:
    steps = run.decided_steps()  # the mode `labrig run` said: reads the run's samples
    move = run.move
    return {
        "number": run.number,
        "name": run.name,
        "kind": run.kind,
        "start_time": run.start_time,
        "end_time": run.end_time,
        "end_state": run.end_state,
        "status": run.status,
        "end_reason": run.end_reason,
        "ended_by": run.ended_by,
        "point_index": run.point_index,
        "parameters": run.parameters,
        "step_summary": None
        if steps is None
        else {
            "cycles": steps.count,
            "frequency_hz": steps.frequency_hz,
            "mean_step_rad": _finite(steps.mean_step_rad),
            "std_step_rad": _finite(steps.std_step_rad),
            "mean_velocity_rad_s": _finite(steps.mean_velocity_rad_s),
            "mode": steps.mode,
        },
        "move": None if move is None else dataclasses.asdict(move),
    }


def _stream_details(stream: Stream) -> dict[str, Any]:
    import numpy as np

    status = stream.status
    return {
        "name": stream.name,
        "rate_hz": stream.rate_hz,
        "samples": int(status.size),
        "out_of_range": int(np.count_nonzero(status & 1)),
        "missing": int(np.count_nonzero(status & 2)),
        "gaps": [{"first_missing_index": i, "samples": n} for i, n in stream.gaps],
    }


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None  # JSON has no NaN


def _finite_values(value: Any) -> Any:
    """``value`` with every NaN or infinite float (a parameter, a move's unset field) None."""
    if isinstance(value, float):
        return _finite(value)
    if isinstance(value, dict):
        return {k: _finite_values(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_values(v) for v in value]
    return value


def _overview_text(overview: dict[str, Any]) -> str:
    sessions = overview["sessions"]
    runs = sum(len(s["runs"]) for s in sessions)
    lines = [
        f"{overview['file']}: labrig format {overview['format_version']}, "
        f"{len(sessions)} session(s), {runs} run(s); file {_state_text(overview['state'])}"
    ]
    for session in sessions:
        lines.append(f"{session['name']}  started {session['start_time']}")
        if session["record"] is not None:
            lines += _record_text(session["record"])
        for run in session["runs"]:
            lines.append(
                f"  run {run['number']:<3d} {run['end_state']:<10s} {run['start_time']}  "
                f"{_parameters_text(run['parameters'])}"
            )
            if run["step_summary"] is not None:
                lines.append(f"          {_steps_text(run['step_summary'])}")
    return "\n".join(lines)


def _record_text(r: dict[str, Any]) -> list[str]:
    ended = r["status"] + (f": {r['reason']}" if r["reason"] else "")
    by = f" (ended by {r['ended_by']})" if r["ended_by"] else ""
    safe = r["safe_state"]
    if safe["at_zero"] is None:
        level = "safe state not recorded (the session is running, or its writer was killed)"
    else:
        levels = ", ".join(
            f"{c} {v['low_v']:g} V"
            if v["low_v"] == v["high_v"]
            else f"{c} {v['low_v']}…{v['high_v']} V"
            for c, v in safe["levels_v"].items()
        )
        zero = "outputs at 0 V" if safe["at_zero"] else "outputs NOT at 0 V"
        level = f"safe state: {zero} ({levels}), amplifier {safe['amplifier']}"
        if safe["problems"]:
            level += f"; {safe['problems']}"
    return [
        f"  {ended}{by}: {r['runs_done']} of {r['planned']} planned runs ran",
        f"  {level}",
    ]


def _details_text(d: dict[str, Any]) -> str:
    from labrig.analysis.steps import CYCLE_COLUMNS

    lines = [
        f"run {d['number']}: {d['name']}",
        f"  end state   {d['end_state']}"
        + (f" (ended by {d['ended_by']})" if d["ended_by"] else ""),
        f"  started     {d['start_time']}",
        f"  ended       {d['end_time'] or '-'}",
        f"  recorded by {d['operator']} on {d['host']}, labrig {d['labrig_version']} "
        f"({d['git_commit']})",
        f"  parameters  {_parameters_text(d['parameters'])}",
    ]
    if d["simulation"] is not None:
        sim = d["simulation"]
        lines.append(f"  simulation  seed {sim['seed']}; {_parameters_text(sim['physics'])}")
    for device in d["devices"]:
        ident = " ".join(
            str(device[k])
            for k in ("backend", "model", "serial", "firmware", "address")
            if device[k]
        )
        lines.append(f"  device      {device['kind']}: {ident}")
    if d["drive"] is not None:
        drive = d["drive"]
        lines.append(
            f"  drive       {', '.join(drive['channels'])}: {drive['samples']} samples at "
            f"{drive['rate_hz']:g} Hz, gain {drive['gain_v_per_v']:g} V/V"
        )
    for s in d["streams"]:
        gaps = sum(g["samples"] for g in s["gaps"])
        lines.append(
            f"  stream      {s['name']}: {s['samples']} samples at {s['rate_hz']:g} Hz, "
            f"{s['missing']} missing, {s['out_of_range']} out of range, "
            f"{len(s['gaps'])} gap(s) of {gaps} samples"
        )
    for line in d["log"]:
        lines.append(f"  {'warning' if line['warning'] else 'log':<11} {line['text']}")
    if d["step_summary"] is not None:
        lines.append(f"  steps       {_steps_text(d['step_summary'])}")
        lines.append("    " + " ".join(f"{_header(c):>{_width(c)}}" for c in CYCLE_COLUMNS))
        for cycle in d["steps"]:
            lines.append("    " + " ".join(_cell(c, cycle[c.name]) for c in CYCLE_COLUMNS))
    return "\n".join(lines)


# A column in rad is shown in µrad (a step is ~100 µrad), as `labrig run` shows steps.
_SHOWN = {"rad": ("µrad", 1e6, ".3f")}


def _header(column: Column) -> str:
    if column.units in _SHOWN:
        return f"{column.name.removesuffix('_' + column.units)} {_SHOWN[column.units][0]}"
    return column.name


def _width(column: Column) -> int:
    return max(len(_header(column)), 12 if column.dtype.kind == "f" else 5)


def _cell(column: Column, value: Any) -> str:
    if column.dtype.kind == "f":
        _, scale, spec = _SHOWN.get(column.units, ("", 1.0, ".4e"))
        return f"{value * scale:>{_width(column)}{spec}}"
    return f"{value:>{_width(column)}}"


def _parameters_text(parameters: dict[str, Any]) -> str:
    return " ".join(
        f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in parameters.items()
    )


def _steps_text(s: dict[str, Any]) -> str:
    if not s["cycles"]:
        return "0 cycles"
    return (  # in µrad and mrad/s, as `labrig run` prints them
        f"{s['cycles']} cycles at {s['frequency_hz']:g} Hz, step "
        f"{_micro(s['mean_step_rad'])} ± {_micro(s['std_step_rad'])} µrad, "
        f"{_milli(s['mean_velocity_rad_s'])} mrad/s, {s['mode']}"
    )


def _micro(rad: float | None) -> str:
    return "-" if rad is None else f"{rad * 1e6:.2f}"


def _milli(rad_s: float | None) -> str:
    return "-" if rad_s is None else f"{rad_s * 1e3:.2f}"


def _state_text(state: str) -> str:
    return {
        "closed": "closed",
        "writing": "open for writing (being recorded, or its writer was killed)",
        "recovered": "left open by a writer that was killed; read as last flushed",
    }[state]
