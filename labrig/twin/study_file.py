"""The study's HDF5 file: one row per design point, NeXus-plottable, crash-safe, resumable.

Layout (``labrig_format = "labrig-study"``):
``/study`` (NXentry, @default = results) holds ``study_toml`` (the file as written) and
``/study/results`` (NXdata): one column per axis and per result (@units, @long_name),
``mode``, ``status`` and ``done``; row i is point i of the design. @signal is the first
result, @axes the first axis, every axis column a coordinate of dimension 0.

Crash safety follows the recordings' rules (labrig.recording.opening): the file is laid out
complete under a temporary name and published closed; it is then only ever opened straight
into SWMR mode, and every column is contiguous and allocated at layout, so no write after
that changes HDF5's metadata at all. A batch's rows are written and flushed before their
``done`` flags are, and flushed again: a writer killed at any moment leaves a file that opens,
whose done rows are whole. A lock file beside it (``.NAME.h5.lock``, held with flock while
writing; the OS drops it with the process) tells a resume that the last writer is gone, so
it may clear the "open for writing" flags that writer left, as h5clear would. Without flock
(Windows) nothing proves that writer is gone: a flagged file is refused, never cleared (two
writers on one HDF5 file corrupt it).
"""

from __future__ import annotations

import contextlib
import itertools
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from drivers.errors import ConfigError
from labrig.analysis.steps import MODES
from labrig.recording.opening import checked_superblock, create_for_writing, open_for_reading
from labrig.recording.superblock import cleared
from labrig.recording.writer import _open_swmr
from labrig.twin.points import MODE, RESULTS, STATUS, STATUSES, units_of
from labrig.twin.study_spec import Study

FORMAT_NAME, FORMAT_VERSION = "labrig-study", "1.0"
ENTRY, RESULTS_GROUP, TEXT, DONE = "study", "results", "study_toml", "done"
PATH = f"{ENTRY}/{RESULTS_GROUP}"


def lay_out(path: Path, study: Study) -> None:
    """A new study file for every point of ``study``, no point done."""

    def build(file: h5py.File) -> None:
        file.attrs.update(NX_class="NXroot", default=ENTRY, labrig_format=FORMAT_NAME)
        file.attrs["labrig_format_version"] = FORMAT_VERSION
        entry = file.create_group(ENTRY)
        entry.attrs.update(NX_class="NXentry", default=RESULTS_GROUP)
        entry.create_dataset(TEXT, data=study.text, dtype=h5py.string_dtype("utf-8"))
        data = entry.create_group(RESULTS_GROUP)
        names = study.design.names
        data.attrs.update(NX_class="NXdata", signal=RESULTS[0].name, axes=[names[0]])
        size = study.design.size
        for name in names:
            _column(data, name, size, np.float64, np.nan, units_of(name), f"axis: {name}")
            data.attrs[f"{name}_indices"] = 0
        for r in RESULTS:
            _column(data, r.name, size, np.float64, np.nan, r.units, r.long_name)
        _column(data, MODE, size, np.int8, -1, "", "most frequent cycle mode: index into @modes")
        data[MODE].attrs["modes"] = list(MODES)
        _column(data, STATUS, size, np.int8, 0, "", "index into @statuses")
        data[STATUS].attrs["statuses"] = list(STATUSES)
        _column(data, DONE, size, np.uint8, 0, "", "1: the row is written and final")

    create_for_writing(path, build)


def _column(
    group: h5py.Group, name: str, size: int, dtype: Any, fill: float, units: str, long_name: str
) -> None:
    """A contiguous column allocated now (HDF5 would allocate it at the first write, a
    metadata change under SWMR)."""
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
    dcpl.set_fill_time(h5py.h5d.FILL_TIME_ALLOC)
    dcpl.set_fill_value(np.array(fill, dtype=dtype))
    space = h5py.h5s.create_simple((size,))
    dsid = h5py.h5d.create(
        group.id, name.encode(), h5py.h5t.py_create(np.dtype(dtype)), space, dcpl=dcpl
    )
    ds = h5py.Dataset(dsid)
    ds.attrs.update(units=units, long_name=long_name)


class StudyWriter:
    """The study file open for writing its rows (SWMR), with the lock that says so."""

    def __init__(self, path: Path, study: Study) -> None:
        self.path = path
        self._lock, locked = _take_lock(path)
        try:
            # read-only first: the flags are cleared only on a study file of this study (a
            # recording being written elsewhere is never touched)
            with read_results(path) as data:
                recorded = data.file[f"{ENTRY}/{TEXT}"][()].decode()
            if recorded != study.text:
                raise ConfigError(
                    f"{path}: recorded from another study (its study text differs): resume "
                    "it with the study it was made with, or write to a new file"
                )
            _clear_dead_writer(path, locked)
            self._file = _open_swmr(path)
            data = self._file[PATH]
            self._columns = {name: data[name] for name in data}
            self.done = np.asarray(self._columns[DONE][()], dtype=bool)
        except BaseException:
            self._release()
            raise

    def write(self, rows: np.ndarray, columns: dict[str, np.ndarray]) -> None:
        """Rows ``rows`` (increasing indices) with their columns, then their done flags."""
        for start, stop, part in _runs(rows):
            for name, values in columns.items():
                self._columns[name][start:stop] = values[part]
        self._file.flush()  # the rows reach the file before any flag says they are done
        for start, stop, _ in _runs(rows):
            self._columns[DONE][start:stop] = 1
        self._file.flush()
        self.done[rows] = True

    def close(self) -> None:
        try:
            self._file.close()
        finally:
            self._release()

    def _release(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self._lock)


def _runs(rows: np.ndarray) -> Iterator[tuple[int, int, slice]]:
    """The contiguous stretches of increasing ``rows``: (first row, end row, their slice)."""
    breaks = np.flatnonzero(np.diff(rows) != 1) + 1
    edges = [0, *breaks.tolist(), rows.size]
    for a, b in itertools.pairwise(edges):
        yield int(rows[a]), int(rows[b - 1]) + 1, slice(a, b)


def lock_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.lock")


def _take_lock(path: Path) -> tuple[int, bool]:
    """The lock file's descriptor, and whether it is locked (flock): only a held lock proves
    that a writer which left the file flagged is gone."""
    fd = os.open(lock_path(path), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        import fcntl
    except ImportError:  # Windows: no flock; a flagged file is refused (_clear_dead_writer)
        return fd, False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise ConfigError(
            f"{path}: another labrig study is writing this file; wait for it or write to a new file"
        ) from None
    return fd, True


def _clear_dead_writer(path: Path, locked: bool) -> None:
    """Clear the flags of a writer that died with the file open (we hold the lock: it is
    gone), as h5clear would; nothing if the file was closed. Without the lock the writer may
    be live: refused."""
    block = checked_superblock(path)
    if block.open_for_writing and not locked:
        raise ConfigError(
            f"{path}: marked open for writing, and without a file lock here nothing proves "
            f"its writer is gone: if no labrig study is writing it, run h5clear -s {path}"
        )
    if block.open_for_writing:
        with path.open("r+b") as fh:
            fh.seek(block.offset)
            fh.write(cleared(block))


@contextlib.contextmanager
def read_results(path: Path) -> Iterator[h5py.Group]:
    """The results group of a study file, read-only, whatever state its writer is in."""
    file, _, view = open_for_reading(path)
    try:
        if file.attrs.get("labrig_format") != FORMAT_NAME or PATH not in file:
            raise ConfigError(f"{path}: not a labrig study file")
        yield file[PATH]
    finally:
        file.close()
        if view is not None:
            view.close()
