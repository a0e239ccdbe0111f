"""Reading recordings: sessions, runs, their metadata and their arrays, loaded on access.

Works on files being recorded (SWMR: every array read sees the latest flush), on files whose
writer was killed, and on every format version with major version `layout.FORMAT_MAJOR`.
Any file it cannot read gives a one-line `ConfigError`, never a traceback.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import h5py
import numpy as np

from drivers.errors import ConfigError
from drivers.types import DeviceInfo, SampleBlock
from labrig.analysis.steps import CYCLE_COLUMNS, StepStats, StepSummary, cycles_of
from labrig.recording import layout, positioner
from labrig.recording.opening import FileState, one_line, open_for_reading
from labrig.recording.positioner import MoveRecord
from labrig.recording.reanalysis import recorded_mode
from labrig.recording.spec import KIND_MEASURE, KIND_MOVE, Simulation
from labrig.recording.sweep import SWEEP_COLUMNS
from labrig.recording.tree import python_value, read_tree


def open(path: Path | str) -> Recording:
    """Open a labrig recording read-only. Close it, or use it as a context manager.

    Named like the builtin on purpose: callers write ``labrig.recording.open(path)``.
    """
    path = Path(path)
    file, state, view = open_for_reading(path)
    try:
        return Recording(path, file, state, view)
    except BaseException:
        file.close()
        if view is not None:
            view.close()
        raise


class Recording:
    """A labrig HDF5 file: its sessions, and all their runs numbered 1, 2, ... in file order.

    Runs started after the file was opened appear only when it is opened again (they were
    laid out outside SWMR); runs already there grow with every read while being recorded.
    """

    def __init__(
        self, path: Path, file: h5py.File, state: FileState, view: io.RawIOBase | None = None
    ) -> None:
        self.path, self.state, self._file, self._view = path, state, file, view
        with _reading(path, "/"):
            kind = _text(file.attrs.get("labrig_format", ""))
            version = _text(file.attrs.get("labrig_format_version", ""))
        if kind != layout.FORMAT_NAME:
            raise ConfigError(f"{path}: not a labrig recording (no labrig_format attribute at /)")
        major = version.split(".")[0]
        if not re.fullmatch("[0-9]{1,9}", major) or int(major) < 1:
            raise ConfigError(f"{path}: unknown labrig format version {version!r}")
        if int(major) > layout.FORMAT_MAJOR:
            raise ConfigError(
                f"{path}: labrig format {version} is newer than this labrig reads "
                f"({', '.join(f'{m}.x' for m in layout.READS_MAJORS)}); open it with a newer "
                "labrig"
            )
        self.format_version = version
        self.format_major = int(major)
        with _reading(path, "/"):
            groups = _run_groups(file)
        sessions: list[Session] = []
        runs: list[Run] = []
        for (session_name, start_time), names in groups.items():
            session_runs = [
                Run(self, group, name, len(runs) + i) for i, (name, group) in enumerate(names, 1)
            ]
            record = _session_record(file, session_name) if self.format_major >= 2 else None
            sessions.append(Session(session_name, start_time, tuple(session_runs), record))
            runs.extend(session_runs)
        self.sessions: tuple[Session, ...] = tuple(sessions)
        self.runs: tuple[Run, ...] = tuple(runs)

    def run(self, number: int) -> Run:
        """Run ``number`` (1-based, counted over all sessions in file order)."""
        if not 1 <= number <= len(self.runs):
            have = f"1 to {len(self.runs)}" if self.runs else "none"
            raise ConfigError(f"{self.path}: no run {number}; runs in the file: {have}")
        return self.runs[number - 1]

    @property
    def default_run(self) -> Run | None:
        """The run the file's NeXus `default` chain points at (the latest one written)."""
        return self.runs[-1] if self.runs else None

    def close(self) -> None:
        self._file.close()
        if self._view is not None:
            self._view.close()  # h5py leaves a file object it was given open

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


@dataclass(frozen=True)
class SafeStateRecord:
    """What the session's safe state confirmed (format 2.0), as the file holds it."""

    levels_v: dict[str, tuple[float, float]]  # per drive channel: (low, high) at the DAQ
    at_zero: bool | None  # None: the session never reached its safe state (crashed)
    amplifier: str  # a `labrig.run_state.AmplifierState` value; "" if not reached
    problems: str


@dataclass(frozen=True)
class SessionRecord:
    """How a session went (format 2.0): what it planned, what ran, how it ended."""

    planned: int
    runs_done: int
    status: str  # a `RunStatus` value, or "incomplete" (running, or its writer crashed)
    reason: str
    ended_by: str  # an `EndedBy` value; "" until the session ends
    end_time: str
    points: dict[str, list[Any]]  # the planned points' parameters, one value per point
    point_index: tuple[int, ...]  # each planned point's index in the sequence
    point_states: tuple[str, ...]  # each planned point's end state ("planned", "not-run", ...)
    safe_state: SafeStateRecord

    @property
    def end_state(self) -> str:
        return _end_state_text(self.status, self.reason)


@dataclass(frozen=True)
class Session:
    name: str  # "session_0001"
    start_time: str  # ISO 8601 UTC; "" if the session group is unreadable
    runs: tuple[Run, ...]
    record: SessionRecord | None = None  # None before format 2.0, or if unreadable


class Run:
    """One run. Metadata are read from attributes; arrays from datasets, on each access."""

    def __init__(self, recording: Recording, group: h5py.Group, name: str, number: int) -> None:
        self.number = number
        self.name = name  # "session_0001/run_0001"
        self.path = "/" + name
        self._recording, self._group = recording, group
        self._decided: tuple[int, str | None] | None = None  # (cycles, mode): decided_steps

    # --- metadata ---------------------------------------------------------------------

    def _attr(self, key: str) -> str:
        return _text(self._group.attrs.get(key, ""))

    @property
    def _v2(self) -> bool:
        return self._recording.format_major >= 2

    @property
    def start_time(self) -> str:
        """ISO 8601 UTC; "" for a run not started."""
        return self._scalar_text(layout.START_TIME) if self._v2 else self._attr("start_time")

    @property
    def end_time(self) -> str | None:
        """ISO 8601 UTC; None until the run is finished."""
        return self._scalar_text(layout.END_TIME) or None

    @property
    def status(self) -> str:
        """A `labrig.run_state.RunStatus` value, or planned (laid out, not started),
        incomplete (running, or its writer crashed), not-run (the session ended before it)."""
        state = self._scalar_text(layout.END_STATE) or layout.INCOMPLETE
        return state if self._v2 else state.partition(":")[0]

    @property
    def end_reason(self) -> str:
        """Why the run ended so, for people; "" when complete."""
        if self._v2:
            return self._scalar_text(layout.END_REASON)
        return self._scalar_text(layout.END_STATE).partition(":")[2].strip()

    @property
    def end_state(self) -> str:
        """For people: complete, aborted, "failed: <why>", "not-measured: <why>", not-run,
        planned or incomplete."""
        if not self._v2:
            return self._scalar_text(layout.END_STATE) or layout.INCOMPLETE
        return _end_state_text(self.status, self.end_reason)

    @property
    def point_index(self) -> int | None:
        """The run's point in its sequence, from 0 (format 2.0)."""
        with self._reading(layout.POINT_INDEX):
            value = self._group.attrs.get(layout.POINT_INDEX)
            return None if value is None else int(value)

    @property
    def kind(self) -> str:
        """ "move" (a closed-loop move, format 2.1) or "measure" (every other run)."""
        with self._reading(layout.POSITIONER):
            return KIND_MOVE if layout.POSITIONER in self._group else KIND_MEASURE

    @property
    def move(self) -> MoveRecord | None:
        """A move's target, tolerance, limits, phases and result; None for other runs."""
        if self.kind != KIND_MOVE:
            return None
        with self._reading(layout.POSITIONER):
            group = _require_group(self._group[layout.POSITIONER])
            return positioner.read(group, self._recording.state is FileState.WRITING)

    @property
    def log(self) -> tuple[tuple[str, bool], ...]:
        """The run's log lines (format 2.0): (text, warning)."""
        if layout.LOG not in self._group:
            return ()
        with self._reading(layout.LOG):
            group = self._group[layout.LOG]
            text, warning = self.read(group["text"]), self.read(group["warning"])
            n = min(len(text), len(warning))
            return tuple((_text(text[i]), bool(warning[i])) for i in range(n))

    @property
    def ended_by(self) -> str:
        """The path to the safe state that ended the run ("end", "operator", "sigterm",
        "watchdog", "device-fault", ...); "" while running, and in files before format 1.2."""
        return self._scalar_text(layout.ENDED_BY) if layout.ENDED_BY in self._group else ""

    @property
    def labrig_version(self) -> str:
        return self._attr("labrig_version")

    @property
    def git_commit(self) -> str:
        return self._attr("git_commit")

    @property
    def host(self) -> str:
        return self._attr("host")

    @property
    def operator(self) -> str:
        return self._attr("operator")

    @property
    def parameters(self) -> dict[str, Any]:
        """The point's parameters, and "<name>_confirmed" for each value the operator
        confirmed as the run started."""
        tree = self._tree(layout.PARAMETERS)
        if layout.CONFIRMED in self._group:
            with self._reading(layout.CONFIRMED):
                group = self._group[layout.CONFIRMED]
                for key in group:
                    value = float(self.read(group[key]))
                    if not math.isnan(value):
                        tree[f"{key}_confirmed"] = value
        return tree

    @property
    def rig_config_toml(self) -> str:
        """The resolved rig config as TOML text, as `labrig.config.to_toml` wrote it."""
        with self._reading(layout.RIG_CONFIG):
            return _text(self._group[layout.RIG_CONFIG].attrs.get("source_text", ""))

    @property
    def rig_config(self) -> dict[str, Any]:
        tree = self._tree(layout.RIG_CONFIG)
        tree.pop("source_text", None)
        return tree

    @property
    def sequence_text(self) -> str:
        with self._reading(layout.SEQUENCE):
            return _text(self._group[layout.SEQUENCE].attrs.get("source_text", ""))

    @property
    def sequence(self) -> dict[str, Any]:
        tree = self._tree(layout.SEQUENCE)
        tree.pop("source_text", None)
        return tree

    @property
    def simulation(self) -> Simulation | None:
        """Seed and physics parameters of a simulated run; None for a real one."""
        if layout.SIMULATION not in self._group:
            return None
        with self._reading(layout.SIMULATION):
            group = self._group[layout.SIMULATION]
            physics = read_tree(_require_group(group[layout.PHYSICS]))
            start: dict[str, Any] = {}
            if layout.START in group and isinstance(group[layout.START], h5py.Dataset):
                text = _text(self.read(group[layout.START])[()]).rstrip("\x00")
                start = json.loads(text) if text else {}  # 2.0: written as the run starts
            elif layout.START in group:
                start = read_tree(_require_group(group[layout.START]))
            return Simulation(seed=int(group.attrs["seed"]), physics=physics, start=start)

    @property
    def devices(self) -> tuple[DeviceInfo, ...]:
        known = {f.name for f in dataclasses.fields(DeviceInfo)}
        with self._reading(layout.DEVICES):
            group = self._group[layout.DEVICES]
            names = sorted(group, key=lambda n: layout.number_of(n, "device_") or 0)
            trees = [read_tree(_require_group(group[n])) for n in names]
            return tuple(DeviceInfo(**{k: v for k, v in t.items() if k in known}) for t in trees)

    # --- data -------------------------------------------------------------------------

    @property
    def drive(self) -> Drive | None:
        with self._reading("drive"):
            groups = [self._group[n] for n in self._group if n.startswith(layout.DRIVE_PREFIX)]
            return Drive(self, groups) if groups else None

    @property
    def streams(self) -> dict[str, Stream]:
        """Sensor streams by name, the one the default plot shows first."""
        with self._reading("sensor streams"):
            names = [n for n in self._group if n.startswith(layout.SENSOR_PREFIX)]
            default = self._attr("default")
            names.sort(key=lambda n: n != default)
            return {
                n.removeprefix(layout.SENSOR_PREFIX): Stream(self, self._group[n]) for n in names
            }

    @property
    def steps(self) -> StepSummary | None:
        """The step analysis table as recorded; None if the run recorded none (yet). Its
        mode is its cycles' most frequent one: no sample is read (`decided_steps` gives the
        mode the run's analysis decided)."""
        with self._reading(layout.STEPS):
            group = self._group[layout.STEPS]
            frequency_hz = float(self.read(group["frequency_hz"]))
            if math.isnan(frequency_hz):
                return None
            names = [c.name for c in CYCLE_COLUMNS if c.name in group]  # derived: if recorded
            cycles = cycles_of({name: self.read(group[name]) for name in names})
        return StepSummary(cycles, frequency_hz, StepStats.of(cycles))

    def decided_steps(self) -> StepSummary | None:
        """`steps` with the mode the run's analysis decided, as `labrig run` printed it (the
        ensemble of its cycles, analysed again from the recorded sensor blocks:
        `labrig.recording.reanalysis`). That reads the run's whole sensor stream, so only
        what reports a run's mode calls it (inspect, export --summary, run --json); it is
        decided once per Run and step table (a run being recorded adds cycles)."""
        steps = self.steps
        if steps is None:
            return None
        if self._decided is None or self._decided[0] != steps.count:
            self._decided = (steps.count, recorded_mode(self, steps.stats, steps.cycles))
        return dataclasses.replace(steps, point_mode=self._decided[1])

    def read(self, dataset: h5py.Dataset, stop: int | None = None) -> np.ndarray:
        """A dataset's values (the first ``stop``), fresh if the file is being recorded."""
        with self._reading(dataset.name):
            _require_dataset(dataset)
            if self._recording.state is FileState.WRITING:
                dataset.refresh()
            return np.asarray(dataset[()] if dataset.ndim == 0 else dataset[:stop])

    def length(self, dataset: h5py.Dataset) -> int:
        with self._reading(dataset.name):
            _require_dataset(dataset)
            if self._recording.state is FileState.WRITING:
                dataset.refresh()
            if dataset.ndim == 0:
                raise TypeError(f"{dataset.name} is a single value, not a series")
            return int(dataset.shape[0])

    def _scalar_text(self, name: str) -> str:
        with self._reading(name):
            if name not in self._group:
                return ""
            return _text(self.read(self._group[name])[()]).rstrip("\x00")

    def _tree(self, name: str) -> dict[str, Any]:
        with self._reading(name):
            return read_tree(_require_group(self._group[name]))

    @contextmanager
    def _reading(self, what: str) -> Iterator[None]:
        with _reading(self._recording.path, what):
            yield


class Drive:
    """The drive as written to the DAQ, per channel; sample i at t0_s + i / rate_hz."""

    def __init__(self, run: Run, groups: list[h5py.Group]) -> None:
        self._run = run
        self._groups = {_text(g.attrs["channel"]): g for g in groups}
        first = groups[0].attrs
        self.channels = tuple(self._groups)
        self.rate_hz = float(first["rate_hz"])
        self.t0_s = float(first["t0_s"])
        self.gain_v_per_v = float(first["gain_v_per_v"])
        self.regeneration = bool(first["regeneration"])

    @property
    def samples(self) -> int:
        """Samples per channel present in every drive dataset."""
        with self._run._reading("drive"):
            return min(
                self._run.length(g[k]) for g in self._groups.values() for k in ("daq_v", "spa_v")
            )

    def daq_v(self, channel: str) -> np.ndarray:
        return self._values(channel, "daq_v")

    def spa_v(self, channel: str) -> np.ndarray:
        return self._values(channel, "spa_v")

    def _values(self, channel: str, name: str) -> np.ndarray:
        group, samples = self._channel(channel), self.samples
        with self._run._reading(f"drive {channel}"):
            return self._run.read(group[name], samples)

    def time_s(self) -> np.ndarray:
        return self.t0_s + np.arange(self.samples, dtype=np.float64) / self.rate_hz

    def _channel(self, channel: str) -> h5py.Group:
        try:
            return self._groups[channel]
        except KeyError:
            raise ConfigError(
                f"{self._run.name}: no drive channel {channel!r}; channels: {self.channels}"
            ) from None


@dataclass(frozen=True, eq=False)
class BlockTable:
    """One row per received `SampleBlock`; its samples start at ``row`` of the stream."""

    first_index: np.ndarray  # int64, samples since the stream started
    t0_s: np.ndarray
    dt_s: np.ndarray
    row: np.ndarray  # int64

    def counts(self, samples: int) -> np.ndarray:
        """Samples in each block, the last one ending at ``samples``."""
        return np.diff(np.append(self.row, samples))


class Stream:
    """A sensor stream as received: arrays clipped to the samples present in all of them."""

    def __init__(self, run: Run, group: h5py.Group) -> None:
        self._run, self._group = run, group
        self.name = _text(group.attrs["name"])
        self.rate_hz = float(group.attrs["rate_hz"])
        self.has_raw = "raw" in group

    @property
    def samples(self) -> int:
        names = ["displacement_m", "time_s", "status"] + (["raw"] if self.has_raw else [])
        with self._run._reading(self._group.name):
            return min(self._run.length(self._group[n]) for n in names)

    @property
    def displacement_m(self) -> np.ndarray:
        return self._read("displacement_m")

    @property
    def time_s(self) -> np.ndarray:
        return self._read("time_s")

    @property
    def status(self) -> np.ndarray:
        """uint8 `drivers.types.SampleStatus` flags."""
        return self._read("status")

    @property
    def raw(self) -> np.ndarray | None:
        return self._read("raw") if self.has_raw else None

    @property
    def blocks(self) -> BlockTable:
        return self._blocks(self.samples)

    def _blocks(self, samples: int) -> BlockTable:
        with self._run._reading(f"{self._group.name}/{layout.BLOCKS}"):
            group = self._group[layout.BLOCKS]
            cols = {k: self._run.read(group[k]) for k in ("first_index", "t0_s", "dt_s", "row")}
            n = min(len(v) for v in cols.values())
            table = BlockTable(**{k: v[:n] for k, v in cols.items()})
        keep = table.row < samples  # rows whose samples all made it to the file
        return BlockTable(*(c[keep] for c in dataclasses.astuple(table)))

    @property
    def index(self) -> np.ndarray:
        """Each sample's index since the stream started (jumps where there are gaps)."""
        samples, table = self.samples, self.blocks
        counts = table.counts(samples)
        return np.repeat(table.first_index - table.row, counts) + np.arange(samples)

    @property
    def gaps(self) -> tuple[tuple[int, int], ...]:
        """(first missing index, number of samples missing) for each jump in first_index."""
        table = self.blocks
        expected = table.first_index[:-1] + np.diff(table.row)
        jumps = np.nonzero(table.first_index[1:] != expected)[0]
        return tuple((int(expected[i]), int(table.first_index[i + 1] - expected[i])) for i in jumps)

    def sample_blocks(self, raw: bool = True) -> list[SampleBlock]:
        """The blocks as the sensor delivered them (for replay and re-analysis); without
        the raw sensor words if not ``raw`` (the analysis reads displacements)."""
        samples = self.samples  # once: each read of it opens every series
        table = self._blocks(samples)
        displacement, status = self._read("displacement_m", samples), self._read("status", samples)
        codes = self._read("raw", samples) if raw and self.has_raw else None
        blocks = []
        for i, count in enumerate(table.counts(samples)):
            start = int(table.row[i])
            stop = start + int(count)
            blocks.append(
                SampleBlock(
                    t0_s=float(table.t0_s[i]),
                    dt_s=float(table.dt_s[i]),
                    first_index=int(table.first_index[i]),
                    displacement_m=displacement[start:stop],
                    status=status[start:stop],
                    **({"raw": codes[start:stop]} if codes is not None else {}),
                )
            )
        return blocks

    def _read(self, name: str, samples: int | None = None) -> np.ndarray:
        samples = self.samples if samples is None else samples
        with self._run._reading(self._group.name):
            return self._run.read(self._group[name], samples)


def _run_groups(file: h5py.File) -> dict[tuple[str, str], list[tuple[str, h5py.Group]]]:
    """Every readable run group by session (name, start time), in recording order.

    Runs are found by name and, for any a damaged session group hides, through the run
    index; a run that can be reached neither way (its layout never reached the disk) is left
    out.
    """
    found: dict[str, h5py.Group] = {}
    starts: dict[str, str] = {}
    for session in _numbered(file, layout.SESSION_PREFIX):
        try:
            group = file[session]
            starts[session] = _text(group.attrs.get("start_time", ""))
            for run in _numbered(group, layout.RUN_PREFIX):
                with contextlib.suppress(*_DAMAGE):
                    found[f"{session}/{run}"] = group[run]
        except _DAMAGE:  # a crash while laying out a run damaged it: see the index
            continue
    if layout.RUN_INDEX in file:
        index = file[layout.RUN_INDEX]
        if file.swmr_mode:
            index["name"].refresh()
            index["run"].refresh()
        names, refs = index["name"][()], index["run"][()]
        for name, ref in zip(names[: len(refs)], refs, strict=False):
            key = _text(name)
            if key not in found:
                with contextlib.suppress(*_DAMAGE):
                    found[key] = file[ref]
    order = sorted(found, key=lambda k: [p.rpartition("_")[2].zfill(12) for p in k.split("/")])
    grouped: dict[tuple[str, str], list[tuple[str, h5py.Group]]] = {}
    for key in order:
        session = key.split("/")[0]
        grouped.setdefault((session, starts.get(session, "")), []).append((key, found[key]))
    return grouped


_DAMAGE = (OSError, KeyError, RuntimeError, ValueError, TypeError, IndexError)


def _end_state_text(status: str, reason: str) -> str:
    """ "failed: why" and "not-measured: why"; the other states alone."""
    return f"{status}: {reason}" if reason and status in ("failed", "not-measured") else status


def _session_record(file: h5py.File, name: str) -> SessionRecord | None:
    """The session's record, read once; None if the session group is unreadable."""
    try:
        group = file[name]
        if file.swmr_mode:
            for item in _datasets(group):
                item.refresh()

        def text(g: h5py.Group, key: str) -> str:
            return _text(g[key][()]).rstrip("\x00")

        points = group[layout.POINTS]
        safe = group[layout.SAFE_STATE]
        channels = [_text(c) for c in safe["channel"][()]]
        low, high = safe["low_v"][()], safe["high_v"][()]
        at_zero = int(safe["at_zero"][()])
        skip = (layout.POINT_INDEX, layout.END_STATE, *SWEEP_COLUMNS)
        columns: dict[str, list[Any]] = {
            k: [_value(v) for v in points[k][()]] for k in points if k not in skip
        }
        index = [int(i) for i in points[layout.POINT_INDEX][()]]
        states = [_text(s) for s in points[layout.END_STATE][()]]
        rows = min(len(index), len(states), *(len(v) for v in columns.values()))  # all equal
        return SessionRecord(
            planned=int(group[layout.PLANNED_RUNS][()]),
            runs_done=int(group[layout.RUNS_DONE][()]),
            status=text(group, layout.END_STATE),
            reason=text(group, layout.END_REASON),
            ended_by=text(group, layout.ENDED_BY),
            end_time=text(group, layout.END_TIME),
            points={k: v[:rows] for k, v in columns.items()},
            point_index=tuple(index[:rows]),
            point_states=tuple(states[:rows]),
            safe_state=SafeStateRecord(
                levels_v={c: (float(low[i]), float(high[i])) for i, c in enumerate(channels)},
                at_zero=None if at_zero < 0 else bool(at_zero),
                amplifier=text(safe, "amplifier"),
                problems=text(safe, "problems"),
            ),
        )
    except _DAMAGE:
        return None


def _datasets(group: h5py.Group) -> Iterator[h5py.Dataset]:
    for key in (layout.END_STATE, layout.END_REASON, layout.ENDED_BY, layout.END_TIME,
                layout.RUNS_DONE):  # fmt: skip
        yield group[key]
    yield group[layout.POINTS][layout.END_STATE]
    yield from (
        group[layout.SAFE_STATE][k] for k in ("low_v", "high_v", "at_zero", "amplifier", "problems")
    )


def _value(value: Any) -> Any:
    value = python_value(value)
    return value.rstrip("\x00") if isinstance(value, str) else value


def _numbered(group: h5py.Group, prefix: str) -> list[str]:
    if not isinstance(group, h5py.Group):  # e.g. a dataset where a session group should be
        return []
    numbered = sorted((k, n) for n in group if (k := layout.number_of(n, prefix)) is not None)
    return [n for _, n in numbered]


def _text(value: Any) -> str:
    if isinstance(value, bytes):  # text another program wrote need not be UTF-8
        return value.decode("utf-8", errors="replace")
    value = python_value(value)
    return value if isinstance(value, str) else str(value)


def _require_dataset(item: object) -> None:
    if not isinstance(item, h5py.Dataset):
        raise TypeError(f"{getattr(item, 'name', item)} is not a dataset")


def _require_group(item: object) -> h5py.Group:
    if not isinstance(item, h5py.Group):
        raise TypeError(f"{getattr(item, 'name', item)} is not a group")
    return item


@contextmanager
def _reading(path: Path, what: str) -> Iterator[None]:
    """HDF5 read failures (a damaged or truncated file) as one-line `ConfigError`s.

    h5py raises ValueError and TypeError where an object is of another kind than the format
    says (a group for a dataset, text for a number), as in a file not written by labrig.
    """
    try:
        yield
    except (OSError, KeyError, RuntimeError, ValueError, TypeError) as exc:
        raise ConfigError(f"{path}: cannot read {what} ({one_line(exc)})") from None
