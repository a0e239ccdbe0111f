"""Recording a session of runs, streaming, into one HDF5 file that stays readable throughout.

Every run the session plans is laid out when it starts (`Recorder(path, SessionSetup)`), so
the file is in SWMR mode from then until it is closed: readers in other processes see each
flush, and a writer killed at any moment leaves a file any HDF5 tool opens (with
``swmr=True``), holding everything flushed. A sequence of more than `layout.BATCH_RUNS` runs
is laid out in batches, the file leaving SWMR only between two batches; see
docs/hdf5-format.md for that window and for what a crash leaves.

Samples, step rows and log lines are buffered in memory and appended at each flush, so a
sensor that delivers many small blocks costs one HDF5 write per dataset per flush. These
calls do I/O: the run engine makes them on a `WriterThread` (labrig.run_record).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from types import TracebackType
from typing import Self

import h5py
import numpy as np

from drivers.errors import LabrigError, one_line
from drivers.types import SampleBlock
from labrig.analysis.steps import CYCLE_COLUMNS, CycleResult, cycle_rows
from labrig.recording import heap, layout, sweep
from labrig.recording.create import RunTemplates, check_root, init_root, new_run, new_session
from labrig.recording.opening import (
    create_for_writing,
    disk_full,
    layout_window,
    open_for_appending,
)
from labrig.recording.positioner import PositionerWriter
from labrig.recording.provenance import Provenance, utc_now
from labrig.recording.spec import RunSetup, RunStart, SessionSetup, StreamSetup
from labrig.run_state import RunStatus, SafeState, SessionEnd

DRIVE = "drive"  # the key of the drive in `RunWriter.flushed`

# Flush when any stream has this much acquisition (sample) time unflushed; with blocks of at
# most this length, every second of acquisition is flushed at least once.
FLUSH_INTERVAL_S = 0.5

# Per appended dataset: room for its largest chunk (layout.chunk_samples: <= 512 KiB).
CHUNK_CACHE_BYTES = 2**20

# The metadata cache of a file being recorded: see _bound_metadata_cache.
METADATA_CACHE_BYTES = 256 * 2**10

CLOSED_EARLY = "the recording was closed before the run finished"


class Recorder:
    """One session of runs: in a new HDF5 file, or appended to a labrig file (``append``).

    Never overwrites: without ``append`` a file that exists is refused with a one-line
    `ConfigError`, as is appending to a file that is not a labrig recording of this format
    or that another writer has open. I/O failures while recording are `LabrigError`s; the
    first one is kept in `failure`, and `close()` after it does not fail again.
    """

    def __init__(
        self,
        path: Path | str,
        session: SessionSetup,
        *,
        append: bool = False,
        operator: str = "",
        provenance: Provenance | None = None,
        flush_interval_s: float = FLUSH_INTERVAL_S,
        batch_runs: int = layout.BATCH_RUNS,
    ) -> None:
        heap.large_blocks_from_the_os()  # or the C heap grows with a long recording
        self.path = Path(path)
        self.setup = session
        self.provenance = provenance or Provenance.current(operator)
        self.failure: LabrigError | None = None
        self._flush_interval_s = flush_interval_s
        self._batch_runs = batch_runs
        self._laid_out = 0  # runs of the session laid out so far
        self._runs = 0  # runs started
        self._run: RunWriter | None = None
        self._ended = False
        started = utc_now()
        if append:
            with open_for_appending(self.path) as file, self._io():
                check_root(file, self.path)
                self.session = self._lay_out(file, started)
        else:  # laid out under a temporary name: no window at all

            def lay_out(file: h5py.File) -> str:
                init_root(file, self.provenance, started)
                return self._lay_out(file, started)

            self.session = create_for_writing(self.path, lay_out)
        self._file: h5py.File | None = _open_swmr(self.path)
        self._space = _SpaceGuard(self, self._file)

    @property
    def runs_started(self) -> int:
        return self._runs

    def _lay_out(self, file: h5py.File, started: str | None = None) -> str:
        """The session (when ``started`` is given) and its next batch of runs, before SWMR."""
        if started is not None:
            name = new_session(file, self.setup, self.provenance, started).name.strip("/")
        else:
            name = self.session
        session = file[name]
        first = self._laid_out + 1
        last = min(len(self.setup.runs), self._laid_out + self._batch_runs)
        templates = RunTemplates(self.provenance)
        try:
            for number in range(first, last + 1):
                new_run(session, number, self.setup.runs[number - 1], templates)
        finally:
            templates.close()
        numbers = range(first, last + 1)
        index = file[layout.RUN_INDEX]
        for key, values in (
            ("run", [session[layout.run_name(n)].ref for n in numbers]),
            ("name", [f"{name}/{layout.run_name(n)}".encode() for n in numbers]),
        ):
            _append(index[key], np.array(values, dtype=index[key].dtype))
        self._laid_out = last
        return name

    def start_run(self, start: RunStart) -> RunWriter:
        """The next planned run starts: its writer. Lays out the next batch first if needed."""
        if self._run is not None and not self._run.finished:
            raise RuntimeError(f"{self._run.name}: finish() it before starting the next run")
        if self._runs >= len(self.setup.runs):
            raise RuntimeError(f"{self.path}: all {self._runs} planned runs already started")
        file = self._open()
        if self._runs >= self._laid_out:  # the only time the file leaves SWMR
            file.close()
            self._file = None
            with self._io(), layout_window(self.path) as window:
                self._lay_out(window)
            file = self._file = _open_swmr(self.path)
            self._space = _SpaceGuard(self, file)
        self._runs += 1
        group = file[f"{self.session}/{layout.run_name(self._runs)}"]
        with self._io():
            _set_text(group, layout.START_TIME, start.start_time)
            _set_text(group, layout.END_STATE, layout.INCOMPLETE)
            for key, value in start.confirmed.items():
                group[layout.CONFIRMED][key][()] = value  # laid out as `confirmable`
            if layout.SIMULATION in group:
                start_json = json.dumps(dict(start.simulation_start))
                _set_text(group[layout.SIMULATION], layout.START, start_json)
            group.file.flush()
        self._run = RunWriter(self, group, self.setup.runs[self._runs - 1], self._runs)
        return self._run

    def end_session(self, end: SessionEnd) -> None:
        """How the session ended: the runs it never ran are "not-run", its status, who ended
        it and why, how many runs ran, and the safe state's confirmed level."""
        if self._run is not None and not self._run.finished:
            self._run.finish(RunStatus.FAILED, CLOSED_EARLY, str(end.ended_by))
        file = self._open()
        session = file[self.session]
        with self._io():
            states = session[layout.POINTS][layout.END_STATE]
            left = len(self.setup.runs) - self._runs
            not_run = np.array([layout.NOT_RUN.encode()] * left, dtype=states.dtype)
            if not_run.size:
                states[self._runs :] = not_run
            how = f"{end.status}: {end.reason}" if end.reason else str(end.status)
            why = f"the session ended before it ({how})"
            for number in range(self._runs + 1, self._laid_out + 1):
                _end(session[layout.run_name(number)], layout.NOT_RUN, why, str(end.ended_by))
            session[layout.RUNS_DONE][()] = self._runs
            _write_safe_state(session[layout.SAFE_STATE], end.safe, end.problems)
            _end(session, str(end.status), end.reason, str(end.ended_by))
            file.flush()
        self._ended = True

    def close(self) -> None:
        """Close the file; a run still going is recorded as failed, a session not ended as
        failed too. Safe to call twice, and quiet after a failure (the first one is kept)."""
        try:
            if self._file is not None:
                if self._run is not None and not self._run.finished:
                    self._run.finish(RunStatus.FAILED, CLOSED_EARLY, "exception")
                if not self._ended:
                    self._end_unended()
        except LabrigError:
            pass  # kept in `failure`
        finally:
            if self._file is not None:
                with suppress(Exception):  # after a failed flush HDF5 may fail again here
                    self._file.close()
                self._file = None

    def _end_unended(self) -> None:
        session = self._open()[self.session]
        with self._io():
            reason = "the recording was closed before the session ended"
            _end(session, str(RunStatus.FAILED), reason, "exception")
            session[layout.RUNS_DONE][()] = self._runs
        self._ended = True

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._run is not None and not self._run.finished and exc is not None:
            with suppress(LabrigError):
                self._run.finish(*_ending_for(exc))
        self.close()

    def _open(self) -> h5py.File:
        if self._file is None:
            raise RuntimeError(f"{self.path}: the recorder was closed")
        return self._file

    def _fail(self, message: str) -> LabrigError:
        failure = LabrigError(message)
        if self.failure is None:
            self.failure = failure
        return failure

    @contextmanager
    def _io(self) -> Iterator[None]:
        """HDF5 I/O failures as one-line `LabrigError`s naming the file; the first is kept."""
        try:
            yield
        except (OSError, RuntimeError) as exc:  # h5py raises either for a failed write
            raise self._fail(_describe_io_failure(self.path, exc)) from None


class RunWriter:
    """Streams one run's drive and sensor blocks, step rows and log lines, and records how
    it ended.

    Values are buffered and written at each flush: automatically whenever any stream has
    `flush_interval_s` of acquisition time unflushed, and on `flush()` and `finish()`.
    """

    def __init__(self, recorder: Recorder, group: h5py.Group, setup: RunSetup, number: int) -> None:
        self.name: str = group.name
        self.number = number
        self._recorder, self._group = recorder, group
        self._flush_interval_s = recorder._flush_interval_s
        self._drive = setup.drive
        self._drive_series: list[tuple[_Series, _Series]] = []
        if setup.drive is not None:
            for channel in setup.drive.channels:
                g = group[layout.DRIVE_PREFIX + channel]
                self._drive_series.append((_Series(g, "daq_v"), _Series(g, "spa_v")))
        self._streams = {
            s.name: _Stream(group[layout.SENSOR_PREFIX + s.name], s) for s in setup.streams
        }
        steps, log = group[layout.STEPS], group[layout.LOG]
        self._steps = {c.name: _Series(steps, c.name) for c in CYCLE_COLUMNS}
        self._log = {k: _Series(log, k) for k in ("text", "warning")}
        self.positioner = (  # a move's record (format 2.1)
            PositionerWriter(group[layout.POSITIONER], recorder._io) if setup.move else None
        )
        self._unflushed_s = dict.fromkeys([DRIVE, *self._streams], 0.0)
        self._flushed = dict.fromkeys(self._unflushed_s, 0)
        self.finished = False

    @property
    def flushed(self) -> dict[str, int]:
        """Samples per stream ("drive": per channel) that readers can see and a crash keeps."""
        return dict(self._flushed)

    def write_drive(self, samples_v: np.ndarray) -> None:
        """Append samples exactly as written to the DAQ: (channels, n), or (n,) for one channel.

        Volts at the DAQ; the volts at the SPA are recorded as these times the gain.
        """
        if self._drive is None:
            raise ValueError(f"{self.name}: the run was set up without a drive")
        samples = np.asarray(samples_v, dtype=np.float64)
        if samples.ndim == 1:
            samples = samples[np.newaxis, :]
        if samples.ndim != 2 or samples.shape[0] != len(self._drive_series):
            raise ValueError(
                f"{self.name}: drive samples of shape {np.shape(samples_v)} for channels "
                f"{self._drive.channels}; expected (channels, n)"
            )
        for (daq, spa), row in zip(self._drive_series, samples, strict=True):
            daq.add(row)
            spa.add(row, scale=self._drive.gain_v_per_v)
        self._unflushed_s[DRIVE] += samples.shape[1] / self._drive.rate_hz
        self._flush_if_due()

    def write_sensor(self, stream: str, block: SampleBlock) -> None:
        """Append one block of a sensor stream as received (a first_index jump is a gap)."""
        try:
            target = self._streams[stream]
        except KeyError:
            raise ValueError(
                f"{self.name}: no sensor stream {stream!r}; set up: {sorted(self._streams)}"
            ) from None
        if len(block):
            target.add(block)
            self._unflushed_s[stream] += len(block) / target.setup.rate_hz
            self._flush_if_due()

    def add_cycles(self, cycles: list[CycleResult]) -> None:
        """Step rows, appended to the step table at the next flush."""
        for name, values in cycle_rows(cycles).items():
            self._steps[name].add(values)

    def log(self, text: str, warning: bool = False) -> None:
        """One line of the run's log, appended at the next flush (cut to 512 bytes)."""
        self._log["text"].add(np.array([_cut(" ".join(text.split()), layout.LOG_LINE_BYTES)]))
        self._log["warning"].add(np.array([warning], dtype=np.uint8))

    def flush(self) -> None:
        """Write everything buffered and make it visible to readers (and safe from a crash)."""
        self._check_open()
        self._write_buffered()

    def _write_buffered(self) -> None:
        series = [
            *(x for pair in self._drive_series for x in pair),
            *(x for s in self._streams.values() for x in s.series),
            *self._steps.values(),
            *self._log.values(),
        ]
        self._recorder._space.check(sum(x.pending_bytes for x in series))
        with self._recorder._io():
            for x in series:
                x.write()
            self._group.file.flush()
        self._recorder._space.flushed()
        if self._drive_series:
            self._flushed[DRIVE] = min(min(d.length, s.length) for d, s in self._drive_series)
        for name, s in self._streams.items():
            self._flushed[name] = s.length
        self._unflushed_s = dict.fromkeys(self._unflushed_s, 0.0)

    def finish(self, status: RunStatus | str, reason: str = "", ended_by: str = "") -> None:
        """Record how the run ended: a `RunStatus`, why (for people; required when failed)
        and ``ended_by``, the path to the safe state it took (`labrig.run_state.EndedBy`).

        The end state is written last, after everything else is flushed: a run that reads
        "complete" holds all of its data. Until then it reads "incomplete". After a failed
        flush the buffers are dropped and only the ending is written, where it still can be.
        """
        status = RunStatus(status)
        if status is RunStatus.FAILED and not reason.strip():
            raise ValueError(f"{self.name}: a failed run needs its reason")
        self._check_open()
        self.finished = True
        recorder = self._recorder
        try:
            if recorder.failure is None:
                self._write_buffered()
        finally:
            with recorder._io():
                session = self._group.parent
                if recorder.failure is None:  # the run's point of the sweep result (2.1)
                    sweep.record_run(session, self.number, self._group)
                _end(self._group, str(status), reason, ended_by)
                session[layout.POINTS][layout.END_STATE][self.number - 1] = str(status).encode()
                session[layout.RUNS_DONE][()] = self.number
                self._group.file.flush()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if not self.finished and self._group.id.valid:
            if exc is None:
                self.finish(RunStatus.FAILED, "the run ended without finish()", "exception")
            else:
                self.finish(*_ending_for(exc))

    def _flush_if_due(self) -> None:
        if max(self._unflushed_s.values()) >= self._flush_interval_s:
            self.flush()

    def _check_open(self) -> None:
        if self.finished:
            raise RuntimeError(f"{self.name}: the run is already finished")
        if not self._group.id.valid:
            raise RuntimeError(f"{self.name}: the recorder was closed")


class _Series:
    """A growable 1-D dataset and the values waiting to be appended to it.

    The values wait in one buffer of the dataset's dtype that is kept and reused from flush
    to flush (it grows to the largest flush, ~0.5 s of data, and stays): each flush used to
    concatenate its blocks into a new array of up to 4 MB per drive series, freed again
    after the write, and such large, varied, short-lived allocations are what a C heap
    fragments on (bench/soak.py).
    """

    def __init__(self, group: h5py.Group, name: str) -> None:
        self.dataset = _open_appending(group, name)
        self.length = int(self.dataset.shape[0])
        self._buffer = np.empty(0, dtype=self.dataset.dtype)
        self._used = 0  # values waiting at the buffer's start

    def add(self, values: np.ndarray, scale: float | None = None) -> None:
        """Copy ``values`` (times ``scale`` if given) into the buffer: the caller may
        reuse its array."""
        end = self._used + values.shape[0]
        if end > self._buffer.shape[0]:
            grown = np.empty(max(end, 2 * self._buffer.shape[0]), dtype=self._buffer.dtype)
            grown[: self._used] = self._buffer[: self._used]
            self._buffer = grown
        room = self._buffer[self._used : end]
        if scale is None:
            room[...] = values
        else:
            np.multiply(values, scale, out=room)
        self._used = end

    @property
    def pending_bytes(self) -> int:
        return self._used * self._buffer.itemsize

    @property
    def capacity(self) -> int:
        """Values the buffer holds without growing."""
        return int(self._buffer.shape[0])

    def write(self) -> None:
        if not self._used:
            return
        used, self._used = self._used, 0  # dropped even if the write fails
        self.length = _append(self.dataset, self._buffer[:used], self.length)


class _Stream:
    """The datasets of one sensor stream and its table of received blocks."""

    def __init__(self, group: h5py.Group, setup: StreamSetup) -> None:
        self.setup = setup
        self.displacement = _Series(group, "displacement_m")
        self.time = _Series(group, "time_s")
        self.status = _Series(group, "status")
        self.raw = _Series(group, "raw") if setup.raw_dtype is not None else None
        blocks = group[layout.BLOCKS]
        self.block_columns = {k: _Series(blocks, k) for k in ("first_index", "t0_s", "dt_s", "row")}
        self._rows = 0  # samples received, flushed or not

    @property
    def length(self) -> int:
        return self.displacement.length

    def add(self, block: SampleBlock) -> None:
        n = len(block)
        if self.raw is not None:
            if block.raw.shape != (n,):
                raise ValueError(
                    f"stream {self.setup.name!r}: block of {n} samples with {block.raw.size} "
                    "raw values; set raw_dtype=None for a sensor without raw values"
                )
            self.raw.add(block.raw)  # copied, converted to the dataset's dtype
        self.displacement.add(block.displacement_m)
        self.time.add(block.time_s)
        self.status.add(block.status)
        row = {"first_index": block.first_index, "t0_s": block.t0_s, "dt_s": block.dt_s}
        row["row"] = self._rows
        for key, value in row.items():
            self.block_columns[key].add(np.array([value]))
        self._rows += n

    @property
    def series(self) -> list[_Series]:
        # Samples before the block rows that point at them: a reader clips to what exists.
        samples = (self.displacement, self.time, self.status, self.raw)
        return [*(s for s in samples if s is not None), *self.block_columns.values()]


class _SpaceGuard:
    """Stops the recording *before* a write that may not fit: after a write HDF5 could not
    complete (ENOSPC, EFBIG), closing the file fails and HDF5 1.14/2.0 then crash the process
    (SIGSEGV while freeing its objects, seen on a full tmpfs). Checked at each flush: the
    free space, and the size limit of this process (RLIMIT_FSIZE), must leave room for twice
    what the last flush added (compressed), an eighth of what is buffered (incompressible
    data), and `MARGIN_BYTES` for the metadata and the run's ending."""

    MARGIN_BYTES = 256 * 2**10

    def __init__(self, recorder: Recorder, file: h5py.File) -> None:
        self._recorder, self._file = recorder, file
        self._size = file.id.get_filesize()
        self._growth = 0

    def check(self, pending_bytes: int) -> None:
        need = max(2 * self._growth, pending_bytes // 8) + self.MARGIN_BYTES
        path = self._recorder.path
        free = shutil.disk_usage(path.parent).free
        limit = _file_size_limit()
        room = min(free, limit - self._size) if limit is not None else free
        if room < need:
            what = "the file size limit" if limit is not None and room < free else "free space"
            raise self._recorder._fail(
                f"disk full: {path}: {room / 2**20:.2f} MiB left ({what}), the next flush "
                f"needs up to {need / 2**20:.2f} MiB; the recording stopped at its last flush"
            )

    def flushed(self) -> None:
        size = self._file.id.get_filesize()
        self._growth, self._size = max(0, size - self._size), size


def _file_size_limit() -> int | None:
    """This process's limit on a file's size (POSIX RLIMIT_FSIZE), None if unlimited."""
    try:
        import resource
    except ImportError:  # Windows
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return None if soft == resource.RLIM_INFINITY else soft


def _open_swmr(path: Path) -> h5py.File:
    """The file opened for writing straight into SWMR mode (H5F_ACC_SWMR_WRITE): its
    superblock never says "open for writing" without "SWMR" as well, so a writer killed at
    any moment after this leaves a file HDF5 readers open with ``swmr=True``."""
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_V110, h5py.h5f.LIBVER_V110)
    fapl.set_file_locking(False, True)
    try:
        fid = h5py.h5f.open(
            str(path).encode(), h5py.h5f.ACC_RDWR | h5py.h5f.ACC_SWMR_WRITE, fapl=fapl
        )
    except (OSError, RuntimeError) as exc:
        raise LabrigError(f"{path}: cannot open the file for writing ({one_line(exc)})") from None
    _bound_metadata_cache(fid)
    return h5py.File(fid)


def _bound_metadata_cache(fid: h5py.h5f.FileID) -> None:
    """A fixed, small metadata cache. HDF5's default one grows with the chunk index of
    the datasets being appended (~80 chunks per second at the default rig's rates): in
    bench/soak.py its size rose linearly (0.1 MiB at 1 virtual minute, 0.76 at 10) with
    the heap's memory in use; appending 10,000 flushes to four compressed datasets, the
    process's malloc'ed memory grew +0.15 MiB per 2,000 flushes after the default cache
    stopped growing, and +0.02 with this bound. Appends touch only each index's end."""
    config = fid.get_mdc_config()
    config.set_initial_size = True
    config.initial_size = config.max_size = METADATA_CACHE_BYTES
    config.min_size = METADATA_CACHE_BYTES // 2
    fid.set_mdc_config(config)


def _open_appending(group: h5py.Group, name: str) -> h5py.Dataset:
    """A growable dataset opened for appending, with a chunk cache of one slot.

    HDF5 2.0's default chunk cache (8 MiB, 8191 slots per dataset) keeps every chunk an
    append filled until its 8 MiB are full: with the small chunks of the step, block and log
    tables that takes hours, and bench/soak.py saw the process grow by MiBs per virtual minute
    (up to ~8 MiB per dataset, ~20 datasets a run). Appending only ever needs the chunk being
    filled; one slot holds just that one (each new chunk evicts, i.e. writes, the full one
    before it), so a recording's memory stays flat. The dataset must not be open yet: HDF5
    applies the access list only where it opens a dataset first.
    """
    dapl = h5py.h5p.create(h5py.h5p.DATASET_ACCESS)
    dapl.set_chunk_cache(1, CHUNK_CACHE_BYTES, 1.0)
    return h5py.Dataset(h5py.h5d.open(group.id, name.encode(), dapl=dapl))


def _append(dataset: h5py.Dataset, values: np.ndarray, length: int | None = None) -> int:
    """Append ``values`` to a growable 1-D dataset; its new length."""
    start = int(dataset.shape[0]) if length is None else length
    end = start + values.shape[0]
    dataset.resize((end,))
    dataset[start:end] = values
    return end


def _set_text(group: h5py.Group, name: str, text: str) -> None:
    dataset = group[name]
    dataset[()] = _cut(text, dataset.dtype.itemsize)


def _end(group: h5py.Group, state: str, reason: str, ended_by: str) -> None:
    """A run's or a session's ending; end_state last, so it is never ahead of the rest."""
    _set_text(group, layout.END_TIME, utc_now())
    _set_text(group, layout.END_REASON, " ".join(reason.split()))
    _set_text(group, layout.ENDED_BY, ended_by)
    _set_text(group, layout.END_STATE, state)


def _write_safe_state(group: h5py.Group, safe: SafeState, problems: tuple[str, ...]) -> None:
    channels = [c.decode() for c in group["channel"][()]]
    for i, channel in enumerate(channels):
        level = safe.levels.get(channel)
        if level is not None:
            group["low_v"][i] = level.low_v
            group["high_v"][i] = level.high_v
    group["at_zero"][()] = 1 if safe.at_zero else 0
    _set_text(group, "amplifier", str(safe.amplifier))
    _set_text(group, "problems", "; ".join((*safe.problems, *problems)))


def _cut(text: str, size: int) -> bytes:
    """``text`` as UTF-8 of at most ``size`` bytes, cut on a character boundary."""
    return text.encode()[:size].decode(errors="ignore").encode()


def _ending_for(exc: BaseException) -> tuple[RunStatus, str, str]:
    if isinstance(exc, KeyboardInterrupt):
        return RunStatus.ABORTED, "interrupted (Ctrl-C)", "ctrl-c"
    reason = f"{type(exc).__name__}: {one_line(exc)}" if str(exc) else repr(exc)
    return RunStatus.FAILED, reason, "exception"


def _describe_io_failure(path: Path, exc: BaseException) -> str:
    full = "disk full: " if disk_full(exc) else ""
    return f"{full}{path}: recording failed ({one_line(exc)})"
