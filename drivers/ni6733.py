"""NI PCI-6733 analog output on the nidaqmx package, local or through NI gRPC Device Server.

Buffering: a regenerating task's period is kept here until ``start`` and written in one
piece, so the DAQmx buffer is exactly one period. When the period fits the card's 16,384-sample
FIFO (all channels together), the channels are set to use only on-board memory: the card
repeats the period with no bus traffic and cannot underflow. A longer period regenerates from
host memory. Without regeneration the buffer is ``samples_per_channel`` (finite) or the larger
of that hint and the first block (continuous), and every write goes straight to DAQmx.

What each channel holds (`held_levels`) is never a guess. It is exact once DAQmx's count of
samples generated has been read off a stopped task (the sample at that count is the one the
DAC holds); while a task may be outputting, and whenever that count could not be read (a
failed read or stop, a write whose acceptance is unknown, an interrupted ramp), it is the
interval of every level the channel may have reached, the one before the task started
included. A failed read leaves the task in place, so a later ``stop``/``drive_idle``/``close``
reads it again and learns the exact level. Every confirmed level, and before anything goes out
the interval it may reach, is recorded in a per-device state file (`drivers.level_state`) read
back at construction: a process killed while driving leaves "somewhere in a…b V" for the next.

Safe state: ``drive_idle`` ramps every channel whose level is confirmed from there to 0 V
(`drivers.release.release_ramp`) in a short finite task, retrying a failed read or ramp a few
times; a ramp cut short is read back to where the DAC stopped and resumed from there. A level
it cannot confirm at 0 V ends in `OutputLevelUnknown`. ``close`` does it on every exit path.

Routes: the terminals a task exports to or triggers from are checked against the card's route
table (`drivers.ni_products`) before any call to DAQmx.

nidaqmx (and grpc) are imported in the constructor, never at module import.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from drivers import level_state
from drivers.errors import (
    DeviceFault,
    DriverError,
    LabrigError,
    LimitError,
    OutputLevelUnknown,
    one_line,
)
from drivers.interfaces import AnalogOutput
from drivers.limits import check_samples, check_setup
from drivers.ni_products import (
    PCI_6733,
    SAMPLE_CLOCK,
    START_TRIGGER,
    check_export,
    check_start_trigger_source,
)
from drivers.nidaqmx_session import NiSession
from drivers.release import release_ramp
from drivers.types import DeviceInfo, HeldLevel, OutputLimits, OutputMode, OutputSetup

LIMITS = PCI_6733.ao
# drive_idle tries this often, after these pauses: a one-shot fault (one lost RPC, one DAQmx
# error) is passed, a link that is gone is given up on within a second.
_RETRY_DELAYS_S = (0.0, 0.1, 0.5)
# The most samples (all channels) one ramp write carries: gRPC refuses messages over 4 MiB.
_WRITE_SAMPLES = 2**18


class NI6733Output(AnalogOutput):
    """The 8 analog outputs of an NI 6733 (±10 V, 16 bit, 1 MS/s), hardware-timed.

    ``device`` is the NI-DAQmx name ("Dev1"). ``grpc_target`` ("host:port") reaches the card
    through NI gRPC Device Server instead of a local NI-DAQmx. ``export_start_trigger``
    routes every task's AO start trigger to that terminal (e.g. "/Dev1/RTSI0" or
    "/Dev1/PFI6"), unless the `OutputSetup` names its own. ``idle_slew_v_per_s`` is the ramp
    rate ``close`` uses. ``state_dir`` holds the level file of this card (None: the
    machine-wide state folder, `drivers.level_state.default_state_dir`), named by its product
    type and serial number; the driver holds the card's lock there until ``close``.

    Raises `DriverUnavailable` when neither NI-DAQmx nor a gRPC target is there, and
    `DriverError` when ``device`` is not an NI 6733.
    """

    def __init__(
        self,
        device: str = "Dev1",
        grpc_target: str | None = None,
        export_start_trigger: str | None = None,
        idle_slew_v_per_s: float = 1e4,
        state_dir: str | os.PathLike[str] | None = None,
    ) -> None:
        self._device = device
        self._grpc_target = grpc_target
        if export_start_trigger:
            check_export(PCI_6733, START_TRIGGER, export_start_trigger, self._where())
        self._session = NiSession(grpc_target)
        self._ni: Any = self._session.ni
        self._grpc_options: Any = self._session.grpc_options
        self._export_start_trigger = export_start_trigger
        self._idle_slew_v_per_s = idle_slew_v_per_s
        self._task: Any = None
        self._setup: OutputSetup | None = None
        self._pending: list[np.ndarray] = []  # a regenerating task's period, until start
        self._history = _History()
        self._unraised: DeviceFault | None = None  # a fault stop saw, raised once it is read
        self._fault_reported = False  # a DeviceFault of the running task was raised
        self._closed = False
        try:
            self._info = self._read_info()
            # Named by the card, not by how it was reached: every spelling finds its file.
            path = level_state.state_file(state_dir, self._info.model, self._info.serial)
            self._lock = level_state.CardLock(path)  # one process drives the card
        except BaseException:
            self._session.close()
            raise
        self._levels = level_state.LevelState(
            path, LIMITS.channels, HeldLevel(LIMITS.min_v, LIMITS.max_v)
        )
        self._held = self._levels.load_at_open()

    # ---- identity and limits ------------------------------------------------------------
    def _read_info(self) -> DeviceInfo:
        with self._ni_errors("reading the device identity"):
            card = self._ni.system.Device(self._device, grpc_options=self._grpc_options)
            product, serial = str(card.product_type), int(card.serial_num)
        if "6733" not in product:
            raise DriverError(f"{self._where()}: the device is a {product}, not an NI 6733")
        address = self._device
        if self._grpc_target:
            address = f"{self._device} via NI gRPC Device Server at {self._grpc_target}"
        return DeviceInfo("analog-output", "nidaqmx", product, f"{serial:X}", "", address)

    @property
    def info(self) -> DeviceInfo:
        """Product type and serial number (hex, as NI MAX shows it) read from the card."""
        return self._info

    @property
    def level_file(self) -> Path:
        """This card's level file (`drivers.level_state`), named by product and serial."""
        return self._levels.path

    @property
    def limits(self) -> OutputLimits:
        return LIMITS

    # ---- the task -----------------------------------------------------------------------
    def configure(self, setup: OutputSetup) -> None:
        """Set up a new DAQmx task for ``setup``, replacing (stopping) any previous one.

        The previous task's level must be learnt first: if it cannot be, this raises and
        keeps that task, for ``drive_idle`` to read again."""
        self._check_open()
        where = self._where(setup.channels)
        check_setup(setup, LIMITS, where)
        if setup.mode is OutputMode.FINITE and setup.samples_per_channel < 2:
            raise LimitError(
                f"{where}: a finite output needs samples_per_channel >= 2, "
                f"got {setup.samples_per_channel}"
            )
        export_start = setup.export_start_trigger or self._export_start_trigger
        if export_start:
            check_export(PCI_6733, START_TRIGGER, export_start, where)
        if setup.export_sample_clock:
            check_export(PCI_6733, SAMPLE_CLOCK, setup.export_sample_clock, where)
        if setup.start_trigger:
            check_start_trigger_source(PCI_6733, setup.start_trigger, where)
        self.stop()  # so what the channels hold is read off a stopped task
        self._release_task()
        self._setup = setup
        try:
            self._task = self._new_task(setup.channels)
            self._configure_task(setup, export_start)
        except BaseException:
            self._release_task()
            raise

    def _configure_task(self, setup: OutputSetup, export_start: str | None) -> None:
        from nidaqmx.constants import AcquisitionType, RegenerationMode

        task, where = self._task, self._where(setup.channels)
        finite = setup.mode is OutputMode.FINITE
        with self._ni_errors("configuring the sample clock", setup.channels):
            task.timing.cfg_samp_clk_timing(
                setup.rate_hz,
                sample_mode=AcquisitionType.FINITE if finite else AcquisitionType.CONTINUOUS,
                samps_per_chan=setup.samples_per_channel or 1000,
            )
            actual_hz = float(task.timing.samp_clk_rate)
        if not math.isclose(actual_hz, setup.rate_hz, rel_tol=1e-9):
            raise LimitError(
                f"{where}: the card cannot clock {setup.rate_hz:g} Hz exactly, it would run at "
                f"{actual_hz:.9g} Hz; choose a rate that divides its timebase (e.g. 1 MHz / n)"
            )
        with self._ni_errors("configuring regeneration and triggers", setup.channels):
            task.out_stream.regen_mode = (
                RegenerationMode.ALLOW_REGENERATION
                if setup.regeneration
                else RegenerationMode.DONT_ALLOW_REGENERATION
            )
            if finite and not setup.regeneration:
                task.out_stream.output_buf_size = setup.samples_per_channel
            if setup.start_trigger:
                task.triggers.start_trigger.cfg_dig_edge_start_trig(setup.start_trigger)
            if export_start:
                task.export_signals.start_trig_output_term = export_start
            if setup.export_sample_clock:
                task.export_signals.samp_clk_output_term = setup.export_sample_clock

    def write(self, samples_v: np.ndarray) -> None:
        """Queue (channels, n) volts; a regenerating task keeps them until ``start``."""
        setup = self._configured()
        block = check_samples(samples_v, len(setup.channels), LIMITS, self._where(setup.channels))
        if setup.regeneration:
            if self._history.running:
                raise DriverError(
                    f"{self._where(setup.channels)}: a regenerating task's period is fixed at "
                    "start; stop it and write the new period before starting again"
                )
            self._pending.append(block)
            return
        if self._history.written == 0 and setup.mode is OutputMode.CONTINUOUS:
            buffer = max(setup.samples_per_channel, block.shape[1])
            with self._ni_errors("sizing the output buffer", setup.channels):
                self._task.out_stream.output_buf_size = buffer
            self._history.keep_samples = buffer + 1
        self._write(block)

    def _write(self, block: np.ndarray) -> None:
        from nidaqmx.stream_writers import AnalogMultiChannelWriter

        setup, history = self._configured(), self._history
        if history.position_unknown:
            raise DriverError(
                f"{self._where(setup.channels)}: an earlier write failed without saying how "
                "much of it the card took; stop and configure again"
            )
        if history.running:  # on record before it can go out
            self._may_output(setup, block)
        accepted: int | None = None  # samples per channel DAQmx took; None: not known
        try:
            with self._ni_errors("writing samples", setup.channels):
                # the block's shape is checked above (check_samples): nidaqmx's own check
                # would ask the card for its channel count, one more round trip per write
                writer = AnalogMultiChannelWriter(self._task.out_stream, auto_start=False)
                writer.verify_array_shape = False
                try:
                    writer.write_many_sample(np.ascontiguousarray(block, dtype=np.float64))
                    accepted = int(block.shape[1])
                except self._ni.errors.DaqWriteError as partial:  # a timeout, part written
                    accepted = int(partial.samps_per_chan_written)
                    raise
        finally:
            # Samples are generated in order, so a count never points past what the card
            # took: a block of unknown acceptance still tells the sample at any count read.
            history.add(block if accepted is None else block[:, :accepted])
            history.position_unknown = accepted is None

    def start(self) -> None:
        """Start now, or arm for the setup's start trigger."""
        setup = self._configured()
        if self._pending:
            period = np.concatenate(self._pending, axis=1)
            self._pending = []
            self._history = _History(regenerated=True)
            fits_fifo = period.size <= LIMITS.buffer_samples  # all channels share the FIFO
            with self._ni_errors("sizing the output buffer", setup.channels):
                self._task.out_stream.output_buf_size = period.shape[1]
                self._task.ao_channels.all.ao_use_only_on_brd_mem = fits_fifo
            self._write(period)
        history = self._history
        history.before = {c: self._held[c] for c in setup.channels}
        self._may_output(setup, None)
        # Running from here on: a start that fails may still have started the task, and
        # only the count read off it after a stop tells.
        history.running, self._fault_reported = True, False
        with self._ni_errors("starting", setup.channels):
            self._task.start()

    @property
    def held_levels(self) -> dict[str, HeldLevel]:
        return dict(self._held)

    @property
    def samples_generated(self) -> int:
        """Samples per channel output since ``start`` (0 before any task)."""
        if self._task is None:
            return 0
        setup = self._configured()
        with self._ni_errors("reading the samples generated", setup.channels):
            return int(self._task.out_stream.total_samp_per_chan_generated)

    def wait_until_done(self, timeout_s: float) -> None:
        """Wait for a finite task to output every sample, then stop it (ready to restart)."""
        setup = self._configured()
        with self._ni_errors(
            f"waiting up to {timeout_s:g} s for the output to finish", setup.channels
        ):
            self._task.wait_until_done(timeout=timeout_s)
        self.stop()

    def stop(self) -> None:
        """Stop the task, then learn what each channel holds from the count of samples
        generated. A stop or a read that fails raises and keeps the task: the next ``stop``
        tries again, and until one succeeds `held_levels` spans what it may have output."""
        if self._task is None:
            return
        setup = self._configured()
        reported = self._fault_reported
        try:
            with self._ni_errors("stopping", setup.channels):
                self._task.stop()
        except DeviceFault as stopped:
            # The card stopped on its own (an underflow) and says so once; a fault an earlier
            # call already raised is not raised twice. Stop again: the count is read only
            # off a task that a stop returned from.
            if not reported:
                self._unraised = stopped
            with self._ni_errors("stopping", setup.channels):
                self._task.stop()
        self._confirm_held(setup)
        if self._unraised is not None:
            fault, self._unraised = self._unraised, None
            raise fault

    def _confirm_held(self, setup: OutputSetup) -> None:
        """After a stop: the level each channel holds, from the count of samples generated."""
        history = self._history
        if not history.running:
            return
        with self._ni_errors("reading the samples generated", setup.channels):
            generated = int(self._task.out_stream.total_samp_per_chan_generated)
        history.running = False
        last_v = history.last_output(generated)
        if last_v is not None:
            held = {c: HeldLevel.exactly(v) for c, v in zip(setup.channels, last_v, strict=True)}
            self._record(held)
        elif generated == 0:  # nothing went out: they hold what they held before
            self._record(history.before)
        if not history.regenerated:
            # The next run counts its samples from 0 again; a regenerated period is kept.
            self._history = _History()

    def _may_output(self, setup: OutputSetup, block: np.ndarray | None) -> None:
        """Put on record, before it can go out, every level the task may reach: what the
        channels held before it started, everything written, and ``block``."""
        history = self._history
        ranges = [r for r in (history.range_v(), _range_v(block)) if r is not None]
        if not ranges:
            return  # nothing written: nothing can go out
        low_v, high_v = _union(ranges)
        held = {
            c: HeldLevel.spanning(before.low_v, before.high_v, low, high)
            for c, before, low, high in zip(
                setup.channels, history.before.values(), low_v, high_v, strict=True
            )
        }
        self._record(held, refuse=True)

    def _record(self, held: Mapping[str, HeldLevel], refuse: bool = False) -> None:
        """Hold ``held`` as known, and in the level file.

        A file that cannot be written (a full disk, say): with ``refuse`` (before a drive
        goes out) that refuses the drive. Otherwise the level is known here all the same, and
        the file is made to claim no more than that: no file once every channel is at 0 V
        (what no file means), else an empty one (UNKNOWN), never the older record (a release
        from an exact v, killed mid-ramp, must not leave "exactly v" for the next process).
        The release never waits on the disk."""
        levels = {**self._held, **held}
        if levels == self._held:
            return
        try:
            self._levels.save(levels)
        except OSError as exc:
            if refuse:
                raise DriverError(
                    f"{self._where()}: cannot record the output levels in "
                    f"{self._levels.path}: {exc.strerror or exc}; nothing was output"
                ) from None
            self._levels.forget(all(h.at_zero for h in levels.values()))
        self._held = levels

    # ---- safe state -----------------------------------------------------------------------
    def drive_idle(self, max_slew_v_per_s: float) -> None:
        """Stop, then release every channel from the level it holds to 0 V, at most this fast.

        A failed stop, count read or ramp is tried again (a one-shot fault is passed). A
        channel whose level is not confirmed in the end raises `OutputLevelUnknown` (after
        every known channel was released); a known level that could not be released raises
        the failure (`held_levels` says where it is); an underflow the stop reported is raised
        after the release.
        """
        if not max_slew_v_per_s > 0:
            raise LimitError(
                f"{self._where()}: max_slew_v_per_s must be > 0, got {max_slew_v_per_s}"
            )
        fault: DeviceFault | None = None
        failed: LabrigError | None = None
        for attempt, delay_s in enumerate(_RETRY_DELAYS_S):
            time.sleep(delay_s)
            try:
                if attempt == 0 or self._history.running:
                    self.stop()
            except DeviceFault as stopped:  # the level was read: it does not stop the release
                fault = fault or stopped
            except LabrigError as exc:
                failed = exc
            known = {c: h.low_v for c, h in self._held.items() if h.confirmed and not h.at_zero}
            try:
                if known:
                    self._release(known, max_slew_v_per_s)
            except LabrigError as exc:
                failed = exc
            if all(h.at_zero for h in self._held.values()):
                break
            if not self._history.running and not self._known_but_not_zero():
                break  # what is not known cannot become known: the task and its count are gone
        unknown = {c: h for c, h in self._held.items() if not h.confirmed}
        if unknown:
            where = one_line(failed) if failed is not None else self._where(tuple(unknown))
            if failed is None:  # left so by an earlier call, or by the last process
                where += f" (level file {self._levels.path})"
            raise OutputLevelUnknown(where, unknown)
        if failed is not None and self._known_but_not_zero():
            raise failed  # a known level the card could not be released from (held_levels)
        if fault is not None:
            raise fault

    def _known_but_not_zero(self) -> bool:
        return any(h.confirmed and not h.at_zero for h in self._held.values())

    def _release(self, held_v: dict[str, float], max_slew_v_per_s: float) -> None:
        """One ramp of ``held_v``'s channels from there to 0 V, at the card's full rate.

        A finite task written whole before its start: the card's DMA keeps its FIFO fed at
        8 channels × 1 MS/s (16 MB/s, far below the PCI bus), so the FIFO never forces a lower
        rate, and the guard checks the very samples `release_ramp` makes at `release_rate_hz`.
        """
        from nidaqmx.constants import AcquisitionType
        from nidaqmx.stream_writers import AnalogMultiChannelWriter

        channels = tuple(held_v)
        start_v = np.array([held_v[c] for c in channels])
        rate_hz = self.release_rate_hz
        ramp_v = release_ramp(start_v, rate_hz, max_slew_v_per_s)
        if self.release_check is not None:  # the guard's, on every ramp (retries, close)
            self.release_check(channels, start_v, ramp_v, rate_hz)
        n = ramp_v.shape[1]
        task = self._new_task(channels)
        started = False
        try:
            with self._ni_errors("ramping to 0 V", channels):
                task.timing.cfg_samp_clk_timing(
                    rate_hz, sample_mode=AcquisitionType.FINITE, samps_per_chan=n
                )
                writer = AnalogMultiChannelWriter(task.out_stream, auto_start=False)
                step = max(1, _WRITE_SAMPLES // len(channels))
                for first in range(0, n, step):
                    writer.write_many_sample(np.ascontiguousarray(ramp_v[:, first : first + step]))
                self._record({c: HeldLevel.spanning(v, 0.0) for c, v in held_v.items()})
                started = True
                task.start()
                task.wait_until_done(timeout=n / rate_hz + 5.0)
            self._record(dict.fromkeys(channels, HeldLevel.exactly(0.0)))
        except BaseException:  # a KeyboardInterrupt in the wait too: learn where it stopped
            if started:
                self._learn_where_the_ramp_stopped(task, channels, start_v, ramp_v)
            raise
        finally:
            self._close_quietly(task)

    def _learn_where_the_ramp_stopped(
        self, task: Any, channels: tuple[str, ...], start_v: np.ndarray, ramp_v: np.ndarray
    ) -> None:
        """A ramp cut short: stop it, and read how far it got before the task is cleared (a
        clear aborts it where it is), so that the next ramp resumes from there."""
        errors = self._ni.errors.Error
        try:
            task.stop()
            stopped = True
        except errors:
            stopped = False
        generated = None
        for delay_s in _RETRY_DELAYS_S:
            time.sleep(delay_s)
            with contextlib.suppress(errors):
                generated = int(task.out_stream.total_samp_per_chan_generated)
                break
        if generated is None:
            return  # somewhere between the start and 0 V, as recorded before it started
        n = ramp_v.shape[1]
        at_v = start_v if generated == 0 else ramp_v[:, min(generated, n) - 1]
        if stopped or generated >= n:
            held = {c: HeldLevel.exactly(v) for c, v in zip(channels, at_v, strict=True)}
        else:  # still running when read: somewhere from there on down to 0 V
            held = {c: HeldLevel.spanning(v, 0.0) for c, v in zip(channels, at_v, strict=True)}
        self._record(held)

    def close(self) -> None:
        """Release to 0 V and let go of the card; safe to call twice. Raises if the release
        failed (`OutputLevelUnknown`: the level file keeps what is known for the next)."""
        if self._closed:
            return
        try:
            self.drive_idle(self._idle_slew_v_per_s)
        finally:
            self._release_task()
            self._session.close()
            self._lock.release()
            self._closed = True

    # ---- helpers --------------------------------------------------------------------------
    def _new_task(self, channels: Sequence[str]) -> Any:
        physical = ",".join(f"{self._device}/{c}" for c in channels)
        with self._ni_errors("creating the task", channels):
            task = self._ni.Task(grpc_options=self._grpc_options)
        try:
            with self._ni_errors("adding the channels", channels):
                task.ao_channels.add_ao_voltage_chan(
                    physical, min_val=LIMITS.min_v, max_val=LIMITS.max_v
                )
        except BaseException:
            self._close_quietly(task)
            raise
        return task

    def _release_task(self) -> None:
        """Clear the task. What its channels hold stays as known: exact if its count was
        read, else the interval it may have output (kept in the level file)."""
        if self._task is None:
            return
        try:
            if self._setup is not None:
                self._confirm_held(self._setup)
        except LabrigError:
            pass  # the task goes anyway; what it held stays the interval on record
        finally:
            self._close_quietly(self._task)
            self._task, self._pending, self._history = None, [], _History()
            self._unraised = None

    def _close_quietly(self, task: Any) -> None:
        # A finished task keeps the card reserved until it is stopped (NI-DAQmx's task state
        # model), and nidaqmx forgets a task whose clear failed: stop it first, a lost call
        # retried, so that a failed clear leaves nothing reserved (every later task on the
        # card would fail to start with -50103). Nothing more can be done for a task the
        # server or the driver has lost.
        for delay_s in _RETRY_DELAYS_S:
            time.sleep(delay_s)
            with contextlib.suppress(self._ni.errors.Error):
                task.stop()
                break
        with contextlib.suppress(self._ni.errors.Error):
            task.close()

    def _configured(self) -> OutputSetup:
        self._check_open()
        if self._task is None or self._setup is None:
            raise DriverError(f"{self._where()}: configure the output first")
        return self._setup

    def _check_open(self) -> None:
        if self._closed:
            raise DriverError(f"{self._where()}: the output is closed")

    def _where(self, channels: Sequence[str] = ()) -> str:
        where = f"NI 6733 {self._device}"
        if channels:
            where += "/" + ",".join(channels)
        if self._grpc_target:
            where += f" (gRPC {self._grpc_target})"
        return where

    @contextmanager
    def _ni_errors(self, doing: str, channels: Sequence[str] = ()) -> Iterator[None]:
        """NI's exceptions as labrig's; a fault of the running task is remembered."""
        try:
            with self._session.errors(self._where(channels), doing):
                yield
        except DeviceFault:
            self._fault_reported = True
            raise


class _History:
    """What was written since start: enough to tell the value the DAC holds when it stops."""

    def __init__(self, regenerated: bool = False) -> None:
        self.regenerated = regenerated
        self.running = False  # started, and its count not yet read off a stopped task
        self.position_unknown = False  # a write failed without saying how much it wrote
        self.before: dict[str, HeldLevel] = {}  # what the channels held when it started
        self._range_v: tuple[np.ndarray, np.ndarray] | None = None
        self.written = 0  # samples per channel
        self.keep_samples = 0  # a stream keeps the newest blocks covering this many; 0: all
        self._blocks: list[tuple[int, np.ndarray]] = []  # (index of first sample, block)

    def add(self, block: np.ndarray) -> None:
        if not block.shape[1]:
            return
        self._range_v = _union([r for r in (self._range_v, _range_v(block)) if r is not None])
        self._blocks.append((self.written, block))
        self.written += int(block.shape[1])
        # DAQmx holds at most a buffer of samples not yet generated, so the last one output
        # is never older than that: older blocks can go.
        while self.keep_samples and len(self._blocks) > 1:
            if self.written - self._blocks[1][0] <= self.keep_samples:
                break
            self._blocks.pop(0)

    def range_v(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(lowest, highest) written per channel; None before any write."""
        return self._range_v

    def last_output(self, generated: int) -> np.ndarray | None:
        """The last sample output per channel after ``generated`` samples, or None."""
        if generated <= 0 or not self._blocks:
            return None
        if self.regenerated:  # one period, repeated
            period = np.concatenate([b for _, b in self._blocks], axis=1)
            return period[:, (generated - 1) % period.shape[1]]
        index = generated - 1
        for first, block in self._blocks:
            if first <= index < first + block.shape[1]:
                return block[:, index - first]
        return None


def _range_v(block: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    if block is None or not block.shape[1]:
        return None
    return block.min(axis=1), block.max(axis=1)


def _union(ranges: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """The (lowest, highest) per channel over ``ranges`` (at least one)."""
    lows, highs = zip(*ranges, strict=True)
    return np.min(lows, axis=0), np.max(highs, axis=0)
