"""A recording's memory stays flat however long the run (issue 13 item 9, "Done means": the
soak's RSS trend). What the writer may hold is bounded by its configuration, so these tests
check the bounds themselves, never a time or a machine's speed; bench/soak.py measures RSS."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tracemalloc
from pathlib import Path

import h5py
import numpy as np
import pytest

import labrig.recording
from drivers.types import SampleBlock
from labrig.config import load_rig
from labrig.engine import Engine, PointPlan, RunListener
from labrig.recording import Recorder, RunWriter, heap
from labrig.recording.writer import FLUSH_INTERVAL_S, METADATA_CACHE_BYTES
from labrig.rig import build_rig
from labrig.run_record import RecordingListener
from labrig.sequence import load_sequence
from tests.labrig.recording import example
from tests.labrig.recording.conftest import PROVENANCE

ROOT = Path(__file__).resolve().parents[3]


def test_every_dataset_a_run_appends_to_caches_one_chunk(tmp_path: Path) -> None:
    """HDF5 2.0 gives each dataset an 8 MiB, 8191-slot chunk cache by default, and appends
    leave every chunk they filled in it: ~20 datasets a run, each growing to 8 MiB (the
    triangle soak grew MiBs per virtual minute). The writer opens each appended dataset with
    one slot, the chunk being filled; HDF5 reports the cache of the dataset as opened first."""
    with Recorder(tmp_path / "r.h5", example.session(), provenance=PROVENANCE) as recorder:
        run = recorder.start_run(example.start())
        cycles = example.steps(3).cycles
        run.add_cycles(list(cycles))  # a few rows, flushed: the datasets are in use
        run.write_drive(example.drive_v(0, 1000))
        run.write_sensor("rotor", example.sensor_block(0, 100))
        run.flush()
        appended: dict[str, tuple[int, int, float]] = {}

        def note(name: str, item: object) -> None:
            if isinstance(item, h5py.Dataset) and item.maxshape == (None,):
                appended[name] = item.id.get_access_plist().get_chunk_cache()

        run._group.visititems(note)
        # the drive's two series, the stream's four and its block table's four, the steps, log
        assert len(appended) >= 2 + 4 + 4 + 6 + 2, sorted(appended)
        slots = {name: cache[0] for name, cache in appended.items()}
        assert slots == dict.fromkeys(appended, 1)
        assert all(cache[1] >= 512 * 2**10 for cache in appended.values())  # a whole chunk
        run.finish("complete")
    with h5py.File(tmp_path / "r.h5", "r") as f:  # what was written is all there
        (index,) = [k for k in f if k.startswith("session_")]
        steps = f[index]["run_0001"]["steps"]["index"][()]
        assert np.array_equal(steps, [c.index for c in cycles])


class QueueBound(RunListener):
    """After the recorder: the bound its writer queue has while the run goes."""

    def __init__(self, recording: RecordingListener) -> None:
        self.recording = recording
        self.bounds: list[tuple[int, bool]] = []

    def point_started(self, plan: PointPlan, *args: object) -> None:
        thread = self.recording.thread
        self.bounds.append((thread.max_bytes, thread.wait_when_full))


def _bounds(tmp_path: Path, queue_bytes: int) -> list[tuple[int, bool]]:
    path = tmp_path / "run.toml"
    path.write_text(
        f'rig = "{ROOT / "configs" / "sim.toml"}"\n[drive]\nn = 8\n[run]\ncycles = 5\n',
        encoding="utf-8",
    )
    sequence = load_sequence(path)
    config = load_rig(sequence.rig_path)
    rig = build_rig(config)
    assert rig.simulated is not None and not rig.simulated.realtime
    recording = RecordingListener(tmp_path / "run.h5", sequence, queue_bytes=queue_bytes)
    watch = QueueBound(recording)
    try:
        Engine(rig, sequence, listeners=[recording, watch]).run()
    finally:
        recording.close()
        rig.close()
    return watch.bounds


def test_a_simulation_on_its_virtual_clock_waits_for_the_writer_at_the_queue_bound(
    tmp_path: Path,
) -> None:
    """A simulated bench that is not real-time outruns the disk: its engine waits for the
    writer at the queue's bound (bench/soak.py sets a small one), instead of failing the run,
    so what waits in memory is at most that bound however fast the simulation runs."""
    assert _bounds(tmp_path, 2**20) == [(2**20, True)]


def _traced_peak_bytes(run: RunWriter, drive: list[np.ndarray], blocks: list[SampleBlock]) -> int:
    """What Python's allocators (numpy's arrays among them) held at most, above what they
    held before, while ``run`` took these blocks and flushed them."""
    tracemalloc.start()
    try:
        before, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for samples, block in zip(drive, blocks, strict=True):
            run.write_drive(samples)
            run.write_sensor("rotor", block)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak - before


def test_a_flush_reuses_its_buffers_instead_of_allocating_one_per_flush(tmp_path: Path) -> None:
    """Each flush concatenated its blocks into a new array per dataset (4 MB per drive
    series at 1 MS/s), and copied each drive block twice more, all freed again after the
    write: large, varied, short-lived blocks that the C heap kept growing on (bench/soak.py).
    Values now wait in one buffer per dataset, kept from flush to flush: once it holds a
    flush, taking and flushing more blocks allocates no array of a block's size."""
    drive_n = int(example.DRIVE_RATE_HZ * example.BLOCK_S)
    sensor_n = int(example.SENSOR_RATE_HZ * example.BLOCK_S)
    per_flush = round(FLUSH_INTERVAL_S / example.BLOCK_S)  # blocks per automatic flush
    count = 4 * per_flush
    drive = [example.drive_v(k * drive_n, (k + 1) * drive_n) for k in range(count)]
    blocks = [example.sensor_block(k * sensor_n, sensor_n) for k in range(count)]
    half = count // 2
    with Recorder(tmp_path / "r.h5", example.session(), provenance=PROVENANCE) as recorder:
        run = recorder.start_run(example.start())
        assert _traced_peak_bytes(run, drive[:half], blocks[:half]) > drive[0].nbytes  # filled
        daq, spa = run._drive_series[0]
        buffers = [daq._buffer, spa._buffer]
        peak = _traced_peak_bytes(run, drive[half:], blocks[half:])
        assert [daq._buffer, spa._buffer] == buffers and daq.capacity >= per_flush * drive_n
        # less than one drive block: a sensor block's temporaries (its time_s) and h5py's
        # objects of a write (in the whole suite up to 55 kB, against 80 kB a block; the
        # concatenation per flush this replaces held a whole flush, 5 blocks, and each block was
        # copied twice more)
        assert peak < drive[0].nbytes, f"{peak:,} bytes for blocks of {drive[0].nbytes:,}"
        run.finish("complete")
    with labrig.recording.open(tmp_path / "r.h5") as recording:  # all there, in order
        (run_read,) = recording.runs
        written = np.concatenate(drive, axis=1)[0]
        assert run_read.drive is not None
        assert np.array_equal(run_read.drive.daq_v("ao0"), written)
        assert np.array_equal(run_read.drive.spa_v("ao0"), example.GAIN_V_PER_V * written)
        stream = run_read.streams["rotor"]
        expected = np.concatenate([b.displacement_m for b in blocks])
        assert np.array_equal(stream.displacement_m, expected, equal_nan=True)
        raw = stream.raw
        assert raw is not None and np.array_equal(raw, np.concatenate([b.raw for b in blocks]))


# Run in a new process: the setting is per process, and this one may have made a recorder.
_THRESHOLD_PROBE = """
import ctypes, sys
libc = ctypes.CDLL(None)
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, (ctypes.c_size_t,)
libc.free.argtypes = (ctypes.c_void_p,)
class Info(ctypes.Structure):  # glibc's struct mallinfo2 (2.33+)
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks",
                "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
libc.mallinfo2.restype = Info
if sys.argv[1] == "recorder":
    from pathlib import Path
    from labrig.recording import Recorder
    from tests.labrig.recording import example
    from tests.labrig.recording.conftest import PROVENANCE
    Recorder(Path(sys.argv[2]), example.session(), provenance=PROVENANCE).close()
libc.free(libc.malloc(4 << 20))  # a large block from mmap, freed: glibc raises its threshold
before = libc.mallinfo2()
blocks = [libc.malloc(1 << 20) for _ in range(16)]  # larger than the initial 128 KiB
after = libc.mallinfo2()
print(after.hblks - before.hblks, (after.arena - before.arena) >> 20)
for block in blocks:
    libc.free(block)
"""


def _mapped_after_a_large_free(*args: str) -> tuple[int, int]:
    """Of 16 blocks of 1 MiB asked after a block of 4 MiB was freed: how many came from
    mmap, and by how many MiB they grew the heap."""
    env = {
        k: v for k, v in os.environ.items() if k not in ("MALLOC_MMAP_THRESHOLD_", "GLIBC_TUNABLES")
    }
    done = subprocess.run(
        [sys.executable, "-c", _THRESHOLD_PROBE, *args],
        capture_output=True, text=True, cwd=ROOT, env=env, check=True,
    )  # fmt: skip
    mapped, heap_mib = done.stdout.split()
    return int(mapped), int(heap_mib)


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's malloc only")
def test_a_recorder_keeps_large_blocks_off_the_c_heap(tmp_path: Path) -> None:
    """glibc serves blocks of at least its mmap threshold (128 KiB) from mmap and returns
    them to the OS on free, but raises the threshold to the size of each such block freed
    (mallopt(3)): after that, a recorder's drive blocks and HDF5's chunk buffers came from
    the heap, whose arenas grew in bench/soak.py with the memory in use flat. A recorder
    fixes the threshold: large blocks stay mmaps of their own after a larger one was freed,
    so freeing one gives it back, and the heap holds only small ones."""
    mapped, heap_mib = _mapped_after_a_large_free("plain")  # glibc's dynamic threshold
    # on the heap; it grows by the blocks less what free room start-up left at its top
    assert mapped == 0 and heap_mib >= 14
    assert _mapped_after_a_large_free("recorder", str(tmp_path / "r.h5")) == (16, 0)
    assert heap.large_blocks_from_the_os()  # and in this process (once set, it stays)


def test_a_recorded_file_has_a_bounded_metadata_cache(tmp_path: Path) -> None:
    """HDF5's default metadata cache grew with the chunk index of the appended datasets
    (bench/soak.py: linearly, 0.1 MiB at 1 virtual minute, 0.76 MiB at 10); the recorder
    opens its file with a fixed one, and it stays within it while the run appends."""
    with Recorder(tmp_path / "r.h5", example.session(), provenance=PROVENANCE) as recorder:
        run = recorder.start_run(example.start())
        n = int(example.DRIVE_RATE_HZ * example.BLOCK_S)
        for k in range(20):
            run.write_drive(example.drive_v(k * n, (k + 1) * n))
        run.flush()
        file_id = run._group.file.id
        config = file_id.get_mdc_config()
        assert config.max_size == METADATA_CACHE_BYTES
        assert file_id.get_mdc_size()[0] <= METADATA_CACHE_BYTES
        run.finish("complete")
