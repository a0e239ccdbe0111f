"""Soak: one continuous recorded run of many virtual minutes on the default simulated rig.

    python bench/soak.py                       # 10 virtual minutes, as fast as the CPU goes
    python bench/soak.py --minutes 1 --out soak.h5
    python bench/soak.py --drive triangle      # a drive that keeps the rotor in sensor range
    python bench/soak.py --minutes 3 --trace   # where memory grows: tracemalloc, top lines

The application's own path: `Engine` on `build_rig` of the default rig (configs/sim.toml)
with `RecordingListener` writing HDF5, one sequence point of a 500 Hz power drive (n = 10,
100 V, rise 1 ms, return 20 µs) for minutes x 30,000 cycles. A listener counts the samples
and takes the resident memory every `RSS_EVERY_S` of virtual time, with the depth of the
recorder's writer queue. Afterwards the file is
reopened with `labrig.recording.open` and checked for exactness: end state, sample counts
against what was received and what the virtual duration implies, the time base, the drive.
Prints figures; the exit code is 1 if an exactness check failed (never for time or memory).

The memory figure is the least-squares slope of the raw RSS against virtual time after
`WARM_S` (HDF5's and the heap's pools filled: see there). Nothing is subtracted: the
recorder's queue is bounded at `QUEUE_MIB` here and the simulated bench is not real-time, so
the engine waits for the writer there, and the data in flight (that queue, the writer's half
second of buffers) stay small and bounded however fast the machine runs; sampled every
virtual second, their sawtooth mostly averages out of the slope, and a second slope, of RSS
less the queue's data at each sample, shows how much it did not.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import resource
import sys
import tempfile
import time
import tracemalloc
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from bench_recording import rss_mib  # bench/ is on the path: run as a script, or a test put it

import labrig.recording
from drivers.types import SampleBlock, SampleStatus
from labrig.analysis.steps import CycleResult
from labrig.config import load_rig
from labrig.engine import Engine, PointPlan, PointResult, RunListener
from labrig.rig import Rig, build_rig
from labrig.run_record import STREAM, RecordingListener
from labrig.run_state import RunEvent, SafeStateReached
from labrig.sequence import load_sequence

FREQUENCY_HZ = 500.0
RSS_EVERY_S = 1.0  # virtual seconds between memory samples: many, for a steady slope
# Memory figures start after this much virtual time (half the run if that is shorter). In a
# 10-minute triangle soak RSS rose 1.7 MiB from 1 to 3.5 virtual minutes, then stayed within
# 4 KiB for the remaining 6.5: HDF5's caches and free lists and the heap reaching their
# working size (a slope from 1 minute on read +0.16 MiB/min). On a machine loaded ~10x its
# cores, later rises of 1-5 MiB appeared too, each followed by minutes of flat RSS.
WARM_S = 240.0
# The recorder's queue bound in the soak. Its default (256 MiB, labrig.recording.background)
# lets a real-time rig ride out a slow disk; a simulation faster than the disk fills it, and
# the soak, which looks for leaks, would see those 256 MiB arrive as growth (+16 MiB a
# virtual minute in the power soak, until full). ~1 s of the default rig's data.
QUEUE_MIB = 16
CHECK_SLICE = 1 << 22  # time_s samples checked per slice, so the check stays small in memory

# The [drive] table of the run. "power" steps the rotor ~150 µrad a cycle: it leaves the
# sensor's ±1 mm after ~4.4 s, and from then on every sample is OUT_OF_RANGE and no cycle can
# be measured. "triangle" (a symmetric saw-tooth) sticks both ways and stays in range, so the
# step analysis works through the whole run.
DRIVES = {
    "power": 'waveform = "power"\nn = 10\nrise_s = 1e-3\nreturn_s = 20e-6',
    "triangle": 'waveform = "sawtooth"\nrise_fraction = 0.5',
}
SEQUENCE_TOML = """\
# bench/soak.py: one continuous run
[drive]
amplitude_v = 100.0
frequency_hz = {frequency_hz}
{drive}

[run]
cycles = {cycles}
"""


@dataclass
class Watch(RunListener):
    """Counts what the engine hands out and takes RSS every ``every_s`` of virtual time."""

    every_s: float = RSS_EVERY_S
    trace: bool = False
    drive_samples: int = 0  # per channel
    sensor_samples: int = 0
    missing: int = 0
    cycles: int = 0
    first_tick: int = 0
    last_tick: int = 0
    rate_hz: float = 0.0
    end_state: str = ""  # the run's status as the engine reported it
    said: list[str] = field(default_factory=list)  # what the engine told the user
    rss: list[tuple[float, float]] = field(default_factory=list)  # (virtual s, MiB)
    queued: list[tuple[int, float]] = field(default_factory=list)  # calls, MiB: with rss
    recording: RecordingListener | None = None
    growth: tracemalloc.Snapshot | None = None  # what was allocated after WARM_S and kept
    feed_gap_s: float = 0.0  # the longest wall time between two drive writes of the engine
    _last_write_s: float | None = None
    _rig: Rig | None = None

    def point_started(
        self, plan: PointPlan, number: int, total: int, rig: Rig, confirmed: dict[str, float]
    ) -> None:
        assert rig.bench is not None, "the soak runs on the simulated bench"
        self._rig, self.rate_hz = rig, rig.bench.rate_hz
        self.first_tick = rig.bench.tick  # the sensor triggers on the AO start, at this tick

    def drive_written(self, samples_daq_v: np.ndarray) -> None:
        self.drive_samples += samples_daq_v.shape[1]
        now_s = time.perf_counter()
        if self._last_write_s is not None:
            self.feed_gap_s = max(self.feed_gap_s, now_s - self._last_write_s)
        self._last_write_s = now_s

    def sensor_block(self, block: SampleBlock) -> None:
        self.sensor_samples += len(block)
        self.missing += int(np.count_nonzero(block.status & SampleStatus.MISSING))
        end_s = block.t0_s + len(block) * block.dt_s
        if end_s >= len(self.rss) * self.every_s:
            self.rss.append((end_s, rss_mib()))
            if self.recording is not None:  # data on its way to the disk, not a leak
                thread = self.recording.thread
                self.queued.append((thread.depth, thread.queued_bytes / 2**20))
            if self.trace and end_s >= WARM_S and not tracemalloc.is_tracing():
                # traced from here on only: traced from the start, the first blocks ran
                # slowly enough for the engine's watchdog (2 s) to stop the run
                tracemalloc.start()

    def cycle_analysed(self, cycle: CycleResult) -> None:
        self.cycles += 1

    def event(self, event: RunEvent) -> None:
        self.said.append(str(event.state) if isinstance(event, SafeStateReached) else str(event))

    def point_finished(self, result: PointResult) -> None:
        assert self._rig is not None and self._rig.bench is not None
        self.last_tick = self._rig.bench.tick  # before the ramp to 0 V, which is not recorded
        if tracemalloc.is_tracing():  # the run's objects are all still alive here
            self.growth = tracemalloc.take_snapshot()
            tracemalloc.stop()
        self.end_state = result.status
        self._rig = None

    @property
    def virtual_s(self) -> float:
        return (self.last_tick - self.first_tick) / self.rate_hz


@dataclass(frozen=True)
class Soak:
    path: Path
    cycles: int
    sensor_rate_hz: float
    wall_s: float
    watch: Watch
    queue_depth_max: int  # the most calls waiting for the recorder's writer thread at once
    queue_mib_max: float  # ... and the most data they held


def soak(
    minutes: float,
    out: Path,
    *,
    drive: str = "power",
    trace: bool = False,
    watchdog_s: float | None = None,
) -> Soak:
    """One recorded run of ``minutes`` virtual minutes into ``out`` (which must not exist);
    ``watchdog_s`` replaces the rig's (see `main`)."""
    cycles = round(minutes * 60.0 * FREQUENCY_HZ)
    config = load_rig(None)
    if watchdog_s is not None:
        safety = dataclasses.replace(config.safety, watchdog_s=watchdog_s)
        config = dataclasses.replace(config, safety=safety)
    watch = Watch(trace=trace)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "soak.toml"
        text = SEQUENCE_TOML.format(frequency_hz=FREQUENCY_HZ, drive=DRIVES[drive], cycles=cycles)
        path.write_text(text, encoding="utf-8")
        sequence = load_sequence(path)
    rig = build_rig(config)
    recording = RecordingListener(
        out, sequence, operator="bench/soak.py", queue_bytes=QUEUE_MIB * 2**20
    )
    watch.recording = recording
    try:
        start = time.perf_counter()
        Engine(rig, sequence, listeners=[recording, watch]).run()
        wall_s = time.perf_counter() - start
    finally:
        recording.close()
        rig.close()
    queue_mib = recording.thread.max_queued_bytes / 2**20
    return Soak(
        out, cycles, config.sensor.rate_hz, wall_s, watch, recording.queue_depth_max, queue_mib
    )


@dataclass(frozen=True)
class FileFigures:
    end_state: str
    sensor_samples: int
    missing: int
    gaps: int
    drive_samples: int
    step_rows: int
    max_step_error_s: float  # largest |Δtime_s − dt| over the stream
    monotonic: bool


def read_back(path: Path) -> FileFigures:
    with labrig.recording.open(path) as recording:
        (run,) = recording.runs
        stream = run.streams[STREAM]
        drive, steps = run.drive, run.steps
        time_s, status = stream.time_s, stream.status
        dt_s = 1.0 / stream.rate_hz
        worst_s, monotonic = 0.0, True
        for i in range(0, max(time_s.size - 1, 0), CHECK_SLICE):
            step_s = np.diff(time_s[i : i + CHECK_SLICE + 1])
            monotonic &= bool(np.all(step_s > 0))
            worst_s = max(worst_s, float(np.max(np.abs(step_s - dt_s))))
        return FileFigures(
            end_state=run.end_state,
            sensor_samples=stream.samples,
            missing=int(np.count_nonzero(status & SampleStatus.MISSING)),
            gaps=len(stream.gaps),
            drive_samples=drive.samples if drive is not None else 0,
            step_rows=len(steps.cycles) if steps is not None else 0,
            max_step_error_s=worst_s,
            monotonic=monotonic,
        )


def expected_sensor_samples(result: Soak) -> int:
    # the bench reads whole 10 ms blocks, so duration x rate is a whole number of samples
    return round(result.watch.virtual_s * result.sensor_rate_hz)


def checks(result: Soak, file: FileFigures) -> list[tuple[str, bool]]:
    """The exactness checks: what the run must satisfy, however long and however fast."""
    w, expected = result.watch, expected_sensor_samples(result)
    dt_s = 1.0 / result.sensor_rate_hz
    return [
        (f"run status {w.end_state!r}, end_state in the file {file.end_state!r}",
         w.end_state == file.end_state == "complete"),
        (f"sensor samples in the file {file.sensor_samples:,} = received {w.sensor_samples:,}",
         file.sensor_samples == w.sensor_samples),
        (f"sensor samples in the file {file.sensor_samples:,} = duration x rate {expected:,}",
         file.sensor_samples == expected),
        (f"no gaps in the stream's block indices ({file.gaps})", file.gaps == 0),
        (f"no samples flagged MISSING (file {file.missing}, received {w.missing})",
         file.missing == w.missing == 0),
        (f"time_s monotonic, constant step: |Δt − {dt_s:g} s| <= {file.max_step_error_s:.1e} s",
         file.monotonic and file.max_step_error_s <= 1e-6 * dt_s),
        (f"drive samples in the file {file.drive_samples:,} = written {w.drive_samples:,}",
         file.drive_samples == w.drive_samples),
        (f"step rows in the file {file.step_rows:,} = cycles analysed {w.cycles:,}",
         file.step_rows == w.cycles),
    ]  # fmt: skip


def memory_figures(
    rss: list[tuple[float, float]], warm_s: float = WARM_S
) -> tuple[float, float, float, float]:
    """RSS after warm-up, its peak, at the end (MiB), and its trend in MiB per virtual minute."""
    warm_s = min(warm_s, rss[-1][0] / 2)
    points = np.array([p for p in rss if p[0] >= warm_s])
    t_min, mib = points[:, 0] / 60.0, points[:, 1]
    slope = float(np.polyfit(t_min, mib, 1)[0]) if len(points) > 2 else float("nan")
    return float(mib[0]), float(mib.max()), float(mib[-1]), slope


def print_growth(growth: tracemalloc.Snapshot | None, top: int = 12) -> None:
    if growth is None:
        print(f"tracemalloc: the run was shorter than {WARM_S:g} virtual seconds")
        return
    print(f"tracemalloc: allocated after {WARM_S:g} s of virtual time, alive at the run's end")
    for stat in growth.statistics("lineno")[:top]:
        print(f"  {stat.size / 2**20:8.2f} MiB {stat.count:9,d} blocks  {stat.traceback}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="virtual minutes of run")
    parser.add_argument("--drive", choices=sorted(DRIVES), default="power", help="waveform")
    parser.add_argument("--out", type=Path, default=None, help="HDF5 file (default: a temp)")
    parser.add_argument("--trace", action="store_true", help="tracemalloc: where memory grows")
    # The watchdog counts wall time: on a machine loaded many times its cores, the engine
    # waiting for the writer at the queue's bound went > 2 s unfed and the run ended early
    # (failed: watchdog), before its 10 virtual minutes. The feed gap is printed either way.
    parser.add_argument(
        "--watchdog-s", type=float, default=None, help="the rig's watchdog (default 2 s)"
    )
    args = parser.parse_args()
    print(
        f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} CPUs, "
        f"python {platform.python_version()}"
    )
    with tempfile.TemporaryDirectory() as folder:
        out = args.out or Path(folder) / "soak.h5"
        result = soak(
            args.minutes, out, drive=args.drive, trace=args.trace, watchdog_s=args.watchdog_s
        )
        run_peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10  # Linux: KiB
        file = read_back(out)
        size_mib = out.stat().st_size / 2**20
    w = result.watch
    start_mib, peak_mib, end_mib, slope = memory_figures(w.rss)
    print(
        f"virtual time {w.virtual_s / 60:.3f} min ({args.drive} drive, {FREQUENCY_HZ:g} Hz) in "
        f"{result.wall_s:.1f} s of wall time ({w.virtual_s / result.wall_s:.2f}x real time); "
        f"file {size_mib:.0f} MiB"
    )
    print(f"cycles driven {result.cycles:,}, measured {w.cycles:,}; the engine said: {w.said}")
    print(f"drive samples written {w.drive_samples:,}; in the file {file.drive_samples:,}")
    print(f"sensor samples received {w.sensor_samples:,}; in the file {file.sensor_samples:,}")
    lost = expected_sensor_samples(result) - file.sensor_samples
    print(f"lost samples (duration x rate - in the file): {lost}; flagged MISSING: {file.missing}")
    print(
        f"RSS at {min(WARM_S, w.rss[-1][0] / 2):.0f} s: {start_mib:.0f} MiB, peak {peak_mib:.0f}"
        f" MiB, at the end {end_mib:.0f} MiB ({len(w.rss)} samples, every {RSS_EVERY_S:g} s "
        f"of virtual time); process peak to the run's end {run_peak_mib:.0f} MiB"
    )
    print(
        f"RSS trend: {slope:+.3f} MiB per virtual minute (least squares after the warm-up; "
        f"from 1 virtual minute on: {memory_figures(w.rss, 60.0)[3]:+.3f})"
    )
    # the queue's data are resident while they wait (their large blocks are mmaps of their
    # own: labrig.recording.heap), so its sawtooth moves RSS by up to QUEUE_MIB; the same
    # slope without them shows whether where the samples fell in it made the figure
    net = [(t, mib - queued) for (t, mib), (_, queued) in zip(w.rss, w.queued, strict=True)]
    print(
        f"RSS trend without the data waiting in the writer's queue: "
        f"{memory_figures(net)[3]:+.3f} MiB per virtual minute "
        f"(from 1 virtual minute on: {memory_figures(net, 60.0)[3]:+.3f})"
    )
    end_calls, end_mib = w.queued[-1] if w.queued else (0, 0.0)
    print(
        f"recorder's writer thread: queue depth max {result.queue_depth_max} calls "
        f"({result.queue_mib_max:.1f} MiB), at the run's end {end_calls} calls "
        f"({end_mib:.1f} MiB); the engine's longest feed gap "
        f"{w.feed_gap_s * 1e3:.1f} ms of wall time between two drive writes"
    )
    if args.trace:
        print_growth(w.growth)
    results = checks(result, file)
    for text, ok in results:
        print(f"{'ok    ' if ok else 'FAILED'} {text}")
    return 0 if all(ok for _, ok in results) else 1


if __name__ == "__main__":
    sys.exit(main())
