"""The emulated NI-DAQmx behind the gRPC front: cards, tasks and their states. No gRPC here.

Timing: a started task generates (AO) or acquires (AI) at its rate on the cards' clock
(`ni_timing`: virtual by default, moving only while a client waits on a card; or the wall
clock), or on the clock of a sink that has its own (the SimBench). The output buffer has its
size: a write waits for room and fails after its timeout with the count it wrote; a finite
task takes its samples' duration; a non-regenerating task that runs dry underflows; the DAC
holds the last sample it generated, whatever stops the task (`NiSystem.dac_v`).

Signals between tasks: starting a task raises its ``/DevN/ao/StartTrigger`` (or
``ai/StartTrigger``) and any terminal it was exported to; RTSI lines are one bus shared by all
cards (as the RTSI cable makes them), PFI lines are local to a card, and an external edge on
one is `NiSystem.fire_trigger`.

Digital lines are static (on demand): a DO write drives the `DioLines` at once, a DI read
asks them; a line keeps its level after its task is cleared, as DAQmx leaves it.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drivers import ni_products
from sim_backend.emulators import ni_status as st
from sim_backend.emulators.ni_sink import AiSource, AoSink, DioLines
from sim_backend.emulators.ni_status import DaqmxStatus
from sim_backend.emulators.ni_timing import (
    FINITE_TRACE_SAMPLES,
    RECENT_SAMPLES,
    AoStream,
    Clock,
    DacRecord,
    VirtualClock,
)


@dataclass(frozen=True)
class CardSpec:
    """What one emulated card is. Ranges are symmetric: ±range_v."""

    product_type: str
    serial: int
    ao_channels: int
    ai_channels: int
    ao_max_rate_hz: float
    ai_max_rate_hz: float
    ao_fifo_samples: int  # on-board AO FIFO, shared by the channels of a task
    pfi_lines: int
    range_v: float = 10.0
    timebase_hz: float = 20e6  # sample clocks are this divided by a 24-bit integer
    dio_lines: int = 0  # static digital lines port0/line0 .. line(n-1)


# PCI-6733: 8 AO, 16 bit, ±10 V, 1 MS/s, 16,384-sample FIFO (drivers.ni_products, the one
# source of its limits), PFI0-9, RTSI0-7 (HARDWARE.md). Its 8 DIO lines are port0/line0..7.
_AO_6733 = ni_products.PCI_6733.ao
PCI_6733 = CardSpec(
    ni_products.PCI_6733.product_type,
    0x01A6733,
    ao_channels=len(_AO_6733.channels),
    ai_channels=0,
    ao_max_rate_hz=_AO_6733.max_rate_hz,
    ai_max_rate_hz=0.0,
    ao_fifo_samples=_AO_6733.buffer_samples,
    pfi_lines=10,
    range_v=_AO_6733.max_v,
    dio_lines=8,
)
# A second card for the sensor's analog output (M series, 16 AI at 1.25 MS/s; port0 only).
PCI_6251 = CardSpec("PCI-6251", 0x01A6251, 2, 16, 2.86e6, 1.25e6, 8_191, 16, dio_lines=8)

FINITE, CONTINUOUS = "finite", "continuous"
# DONE: a finite task that output or acquired every sample. NI-DAQmx keeps such a task in the
# Running state, its device reserved, until Stop Task ("Running to Committed State", NI-DAQmx
# Key Concepts: "despite the fact that no additional samples are acquired, the task is still in
# the Running state until this transition occurs"); only a finite read that started the task
# itself returns it to where it was ("Transitioning the State Backwards").
IDLE, ARMED, RUNNING, DONE = "idle", "armed", "running", "done"


@dataclass
class Channel:
    physical: str  # "Dev1/ao0", "Dev1/port0/line0"; also the virtual channel name
    device: str
    kind: str  # "ao" | "ai" | "do" | "di"
    min_v: float = 0.0  # analog channels only
    max_v: float = 0.0
    onboard_only: bool = False


@dataclass
class Task:
    name: str
    channels: list[Channel] = field(default_factory=list)
    rate_hz: float = 0.0  # 0: no sample clock (on-demand timing)
    sample_mode: str = FINITE
    samps_per_chan: int = 0
    regeneration: bool = True
    buffer_samples: int = 0  # 0: sized by DAQmx from samps_per_chan or the first write
    start_trigger: str = ""  # "": software start
    start_trigger_out: str = ""
    sample_clock_out: str = ""
    state: str = IDLE
    stream: AoStream | None = None  # AO: the buffer, from the first write
    rewind: bool = False  # the next write starts the buffer afresh
    t0_s: float = 0.0  # when it started, on the cards' clock
    generated: int = 0  # samples per channel output (AO) or read (AI) since start
    fault: DaqmxStatus | None = None
    read_started: bool = False  # started by a read (auto-start), not by Start Task

    @property
    def kind(self) -> str:
        return self.channels[0].kind if self.channels else ""

    @property
    def device(self) -> str:
        return self.channels[0].device if self.channels else ""

    @property
    def physical(self) -> tuple[str, ...]:
        return tuple(c.physical for c in self.channels)


_CHANNEL = re.compile(r"(ao|ai)(\d+)(?::(\d+))?", re.IGNORECASE)
_LINES = re.compile(r"port0/line(\d+)(?::(\d+))?", re.IGNORECASE)
DIGITAL = ("do", "di")
_ADVANCE_STEP = 65_536  # a waiting client moves a clocked sink this far at a time, at most
_TERMINAL = re.compile(r"/?([^/]+)/(pfi\d+|rtsi\d+|ao/starttrigger|ai/starttrigger)", re.I)


class NiSystem:
    """All emulated cards and tasks. Thread-safe: gRPC calls arrive on worker threads."""

    def __init__(
        self,
        cards: dict[str, CardSpec],
        sink: AoSink,
        source: AiSource,
        lines: DioLines,
        clock: Clock | None = None,
    ) -> None:
        self.cards = dict(cards)
        self.sink, self.source, self.lines = sink, source, lines
        self.clock: Clock = clock if clock is not None else VirtualClock()
        self.dac = DacRecord()  # what each DAC generated and holds, whatever a driver thinks
        self.tasks: dict[str, Task] = {}
        self._unnamed = 0
        self._lock = threading.Condition()

    # ---- tasks and channels -------------------------------------------------------------
    def create_task(self, name: str) -> str:
        with self._lock:
            if not name:
                name = f"_unnamedTask<{self._unnamed}>"
                self._unnamed += 1
            if name in self.tasks:
                raise DaqmxStatus(st.DUPLICATE_TASK, name)
            self.tasks[name] = Task(name)
            return name

    def task(self, name: str) -> Task:
        found = self.tasks.get(name)
        if found is None:
            raise DaqmxStatus(st.INVALID_TASK, name)
        return found

    def add_channels(self, name: str, kind: str, spec: str, min_v: float, max_v: float) -> None:
        with self._lock:
            task = self.task(name)
            self._idle_or_raise(task)
            new = [self._channel(task, kind, part, min_v, max_v) for part in _split(spec)]
            for channel in [c for group in new for c in group]:
                if task.channels and (channel.kind, channel.device) != (task.kind, task.device):
                    raise DaqmxStatus(
                        st.INVALID_PHYS_CHAN_TYPE, name, physical_channel=channel.physical
                    )
                task.channels.append(channel)

    def _channel(
        self, task: Task, kind: str, part: str, min_v: float, max_v: float
    ) -> list[Channel]:
        device, line, indices = _expand(part)
        card = self.card(device, task.name)
        count = card.ao_channels if kind == "ao" else card.ai_channels
        if not line.lower().startswith(kind) or indices is None or max(indices) >= count:
            raise DaqmxStatus(
                st.PHYSICAL_CHAN_DOES_NOT_EXIST,
                task.name,
                device=device,
                physical_channel_name=line,
                valid_physical_channels=f"{kind}0:{count - 1}" if count else "(none)",
            )
        if min_v >= max_v:
            raise DaqmxStatus(st.MIN_NOT_LESS_THAN_MAX, task.name, minimum=min_v, maximum=max_v)
        for prop, value in (
            (f"DAQmx_{kind.upper()}_Min", min_v),
            (f"DAQmx_{kind.upper()}_Max", max_v),
        ):
            if abs(value) > card.range_v:
                raise DaqmxStatus(
                    st.INVALID_ATTRIBUTE_VALUE,
                    task.name,
                    property=prop,
                    requested_value=f"{value:g}",
                    maximum_value=f"{card.range_v:g}",
                    minimum_value=f"{-card.range_v:g}",
                )
        return [Channel(f"{device}/{kind}{i}", device, kind, min_v, max_v) for i in indices]

    def card(self, device: str, task_name: str = "") -> CardSpec:
        """The card called ``device`` (names are case-insensitive), or DAQmx's -200220."""
        for name, card in self.cards.items():
            if name.lower() == device.lower():
                return card
        raise DaqmxStatus(st.INVALID_DEVICE_ID, task_name, device_specified=device)

    def add_lines(self, name: str, kind: str, spec: str, one_channel_per_line: bool) -> None:
        """DO or DI channels on static lines ("Dev1/port0/line0:1"), one per line."""
        with self._lock:
            task = self.task(name)
            self._idle_or_raise(task)
            new = [c for part in _split(spec) for c in self._line_channels(task, kind, part)]
            if not one_channel_per_line and len(new) > 1:
                raise DaqmxStatus(
                    st.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT,
                    name,
                    lines=spec,
                    emulator="one channel for several lines is not emulated; "
                    "use LineGrouping.CHAN_PER_LINE",
                )
            for channel in new:
                if task.channels and (channel.kind, channel.device) != (task.kind, task.device):
                    raise DaqmxStatus(
                        st.INVALID_PHYS_CHAN_TYPE, name, physical_channel=channel.physical
                    )
                task.channels.append(channel)

    def _line_channels(self, task: Task, kind: str, part: str) -> list[Channel]:
        device, _, line = part.strip().lstrip("/").partition("/")
        card = self.card(device, task.name)
        indices = _line_indices(line)
        if indices is None or max(indices) >= card.dio_lines:
            raise DaqmxStatus(
                st.PHYSICAL_CHAN_DOES_NOT_EXIST,
                task.name,
                device=device,
                physical_channel_name=line,
                valid_physical_channels=f"port0/line0:{card.dio_lines - 1}"
                if card.dio_lines
                else "(none)",
            )
        name = self._card_name(device)  # the card's own spelling: what DioLines are keyed by
        return [Channel(f"{name}/port0/line{i}", name, kind) for i in indices]

    def _card_name(self, device: str) -> str:
        return next(name for name in self.cards if name.lower() == device.lower())

    # ---- configuration ------------------------------------------------------------------
    def cfg_timing(
        self, name: str, rate_hz: float, mode: str, samps_per_chan: int, source: str
    ) -> None:
        with self._lock:
            task = self.task(name)
            self._idle_or_raise(task)
            if not task.channels:
                raise DaqmxStatus(st.CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK, name)
            if task.kind in DIGITAL:
                raise DaqmxStatus(
                    st.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT,
                    name,
                    emulator="hardware-timed digital I/O is not emulated (static lines only)",
                )
            card = self.card(task.device)
            max_rate_hz = card.ao_max_rate_hz if task.kind == "ao" else card.ai_max_rate_hz
            min_rate_hz = card.timebase_hz / 2**24
            if not min_rate_hz <= rate_hz <= max_rate_hz:
                raise DaqmxStatus(
                    st.INVALID_ATTRIBUTE_VALUE,
                    name,
                    property="DAQmx_SampClk_Rate",
                    requested_value=f"{rate_hz:g}",
                    maximum_value=f"{max_rate_hz:g}",
                    minimum_value=f"{min_rate_hz:g}",
                )
            if mode not in (FINITE, CONTINUOUS):
                raise DaqmxStatus(
                    st.INVALID_ATTRIBUTE_VALUE, name, property="DAQmx_SampQuant_SampMode"
                )
            if source and source.lower() != "onboardclock":
                self.check_terminal(source, name, destination=False)
            # The clock is a divided-down timebase: the card outputs the nearest such rate.
            task.rate_hz = card.timebase_hz / round(card.timebase_hz / rate_hz)
            task.sample_mode, task.samps_per_chan = mode, samps_per_chan

    def set_regeneration(self, name: str, allow: bool) -> None:
        with self._lock:
            task = self.task(name)
            self._idle_or_raise(task)
            task.regeneration, task.rewind = allow, True

    def set_buffer_samples(self, name: str, samples: int) -> None:
        with self._lock:
            task = self.task(name)
            self._idle_or_raise(task)
            task.buffer_samples, task.rewind = samples, True  # a new buffer: data written go

    def set_onboard_only(self, name: str, channel: str, value: bool) -> None:
        with self._lock:
            for chan in self.channels(name, channel):
                chan.onboard_only = value

    def channels(self, name: str, channel: str) -> list[Channel]:
        """The task's channels named by ``channel`` ("" for all of them)."""
        task = self.task(name)
        if not channel:
            return list(task.channels)
        wanted = []
        for part in _split(channel):
            device, line, indices = _expand(part)
            kind = line.rstrip("0123456789:")
            names = [f"{device}/{kind}{i}" for i in indices] if indices else [f"{device}/{line}"]
            lines = _line_indices(line)
            if lines:  # "port0/line0:1": a DIO channel is named by its lines
                names = [f"{device}/port0/line{i}" for i in lines]
            wanted += [n.lower() for n in names]
        found = [c for c in task.channels if c.physical.lower() in wanted]
        if len(found) != len(wanted):
            raise DaqmxStatus(st.PHYSICAL_CHAN_DOES_NOT_EXIST, name, channel_name=channel)
        return found

    def set_start_trigger(self, name: str, source: str) -> None:
        with self._lock:
            task = self.task(name)
            self._idle_or_raise(task)
            if source:
                self.check_terminal(source, name, destination=False)
                product = self._product(task)
                if product and ni_products.terminal_name(source).startswith(("PFI", "RTSI")):
                    self._check_route(task, source, product.start_trigger_sources)
            task.start_trigger = source

    def export_signal(self, name: str, signal: str, terminal: str) -> None:
        """Route ``signal`` ("start_trigger" | "sample_clock") of the task to ``terminal``."""
        with self._lock:
            task = self.task(name)
            self._idle_or_raise(task)
            if terminal:
                self.check_terminal(terminal, name, destination=True, device=task.device)
                product = self._product(task)
                if product:
                    route = {"start_trigger": ni_products.START_TRIGGER}.get(
                        signal, ni_products.SAMPLE_CLOCK
                    )
                    self._check_route(task, terminal, product.exports[route])
            if signal == "start_trigger":
                task.start_trigger_out = terminal
            else:
                task.sample_clock_out = terminal

    def _product(self, task: Task) -> ni_products.NiProduct | None:
        """The NI product table of the task's card, for AO tasks (its routes)."""
        if task.kind != "ao":
            return None
        return ni_products.PRODUCTS.get(self.card(task.device).product_type)

    def _check_route(self, task: Task, terminal: str, allowed: tuple[str, ...]) -> None:
        """-89136 for a terminal the card has but cannot route this signal to or from."""
        if ni_products.terminal_name(terminal) not in allowed:
            raise DaqmxStatus(
                st.ROUTE_NOT_SUPPORTED_BY_HW_ROUTING,
                task.name,
                terminal=terminal,
                suggested_terminals=", ".join(allowed),
            )

    def check_terminal(self, terminal: str, task: str, destination: bool, device: str = "") -> None:
        match = _TERMINAL.fullmatch(terminal)
        ok = match is not None and match[1].lower() in (d.lower() for d in self.cards)
        if ok and match is not None:
            card, line = self.card(match[1]), match[2].lower()
            if line.startswith("pfi"):
                ok = int(line[3:]) < card.pfi_lines
            elif line.startswith("rtsi"):
                ok = int(line[4:]) < 8
            else:
                ok = not destination  # an internal signal is a source, never a route target
            if destination and device and match[1].lower() != device.lower():
                ok = False
        if not ok:
            code = (
                st.INVALID_ROUTING_DESTINATION_TERMINAL_NAME
                if destination
                else st.INVALID_ROUTING_SOURCE_TERMINAL_NAME
            )
            raise DaqmxStatus(code, task, terminal=terminal)

    # ---- running --------------------------------------------------------------------------
    def write(self, name: str, samples_v: np.ndarray, auto_start: bool, timeout_s: float) -> int:
        """Put (channels, n) volts into the task's buffer, waiting up to ``timeout_s`` for room
        (the card's time passes meanwhile); how many samples per channel went in.

        A write that cannot finish in time fails with -200292 and the count it did write, as
        DAQmxWriteAnalogF64 returns it (``DaqmxStatus.samps_per_chan_written``)."""
        with self._lock:
            task = self.task(name)
            if task.kind != "ao":
                raise DaqmxStatus(st.INVALID_PHYS_CHAN_TYPE, name)
            if task.rate_hz == 0.0:
                raise DaqmxStatus(
                    st.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT,
                    name,
                    emulator="software-timed (on-demand) output is not emulated",
                )
            self._sync()
            if task.fault is not None:
                raise task.fault
            self._check_values(task, samples_v)
            block = np.array(samples_v, dtype=np.float64)
            n = int(block.shape[1])
            if task.state == RUNNING and task.regeneration:
                self._replace_period(task, block)
                return n
            if task.stream is None or (task.rewind and task.state not in (ARMED, RUNNING)):
                buffer = self._buffer_samples(task, n)
                task.stream = AoStream(len(task.channels), task.regeneration, buffer)
                task.rewind = False
            stream, written, waited = task.stream, 0, False
            while True:
                chunk = min(stream.room, n - written)
                if chunk:
                    self._put(task, block[:, written : written + chunk])
                    written += chunk
                if auto_start and task.state == IDLE:  # a DONE task still runs: see DONE
                    self._start(task)
                if written == n:
                    return n
                if not waited:  # one wait, the whole timeout, for room for all the rest
                    waited = True
                    self._wait_for_room(task, stream, n - written, timeout_s)
                    if task.fault is not None:
                        raise task.fault
                    if task.stream is stream:
                        continue
                raise DaqmxStatus(
                    st.SAMPLES_CAN_NOT_YET_BE_WRITTEN,
                    name,
                    samps_per_chan_written=written,
                    samples_requested=n,
                    buffer_size=stream.buffer_samples,
                )

    def _wait_for_room(self, task: Task, stream: AoStream, samples: int, timeout_s: float) -> None:
        """Let the card generate until ``samples`` more fit in the buffer, or time out."""
        self._wait(
            task,
            lambda: stream.room >= samples or task.fault is not None,
            lambda: (
                stream.written + samples - stream.buffer_samples if task.state == RUNNING else None
            ),
            timeout_s,
        )

    def _check_values(self, task: Task, samples_v: np.ndarray) -> None:
        """-200561 for a sample outside a channel's min..max; NaN and ±inf are never inside."""
        for row, chan in zip(samples_v, task.channels, strict=True):
            bad = ~((row >= chan.min_v) & (row <= chan.max_v))
            if bad.any():
                raise DaqmxStatus(
                    st.INVALID_AO_DATA_WRITE,
                    task.name,
                    channel_name=chan.physical,
                    sample_index=int(np.argmax(bad)),
                    value=f"{row[np.argmax(bad)]:g}",
                    minimum_value=f"{chan.min_v:g}",
                    maximum_value=f"{chan.max_v:g}",
                )

    def _buffer_samples(self, task: Task, first_write: int) -> int:
        """The output buffer: as set (``output_buf_size``), else DAQmx's: the samples per
        channel of a finite task; for a continuous one, the larger of the timing's samples
        per channel and the first write."""
        if task.buffer_samples:
            return task.buffer_samples
        if task.sample_mode == FINITE:
            return task.samps_per_chan
        return max(task.samps_per_chan, first_write)

    def _put(self, task: Task, chunk: np.ndarray) -> None:
        assert task.stream is not None
        task.stream.add(chunk)
        if task.state == RUNNING and self._clocked(task):
            self.sink.write(task.name, task.physical, task.rate_hz, chunk)

    def _replace_period(self, task: Task, block: np.ndarray) -> None:
        """A write to a running regenerating task: the card repeats the new data from now."""
        assert task.stream is not None
        self._sync()
        task.stream.replace_period(block)
        if task.sample_mode == CONTINUOUS:
            self.sink.write(task.name, task.physical, task.rate_hz, block)

    def start(self, name: str) -> None:
        with self._lock:
            self._sync()
            self._start(self.task(name))

    def _start(self, task: Task) -> None:
        if task.state in (ARMED, RUNNING, DONE):  # DONE is still running: see DONE
            raise DaqmxStatus(st.CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING, task.name)
        if not task.channels:
            raise DaqmxStatus(st.CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK, task.name)
        if task.kind in DIGITAL:  # static lines: nothing to clock or buffer
            task.state = RUNNING
            return
        for other in self.tasks.values():
            same = (other.kind, other.device) == (task.kind, task.device)
            if other is not task and same and other.state in (ARMED, RUNNING, DONE):
                raise DaqmxStatus(
                    st.PAL_RESOURCE_RESERVED,
                    task.name,
                    device=task.device,
                    reserved_by_task=other.name,
                )
        if task.sample_mode == FINITE and task.samps_per_chan < 2:
            raise DaqmxStatus(
                st.OUTPUT_BUF_SIZE_TOO_SMALL_TO_START_GEN, task.name, samples_per_channel=2
            )
        if task.kind == "ao":
            self._check_ao_buffer(task)
        task.generated, task.fault, task.read_started = 0, None, False
        if task.start_trigger:
            task.state = ARMED
        else:
            self._fire(task)

    def _check_ao_buffer(self, task: Task) -> None:
        if task.rate_hz == 0.0:
            raise DaqmxStatus(st.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT, task.name)
        stream = None if task.rewind and not task.regeneration else task.stream
        if stream is None or stream.queued == 0:
            raise DaqmxStatus(st.OUTPUT_BUFFER_EMPTY, task.name)
        fifo = self.card(task.device).ao_fifo_samples
        queued = stream.queued * len(task.channels)
        if any(c.onboard_only for c in task.channels) and queued > fifo:
            raise DaqmxStatus(
                st.ONBOARD_MEM_TOO_SMALL,
                task.name,
                requested_samples=queued,
                onboard_memory_samples=fifo,
            )

    def _fire(self, task: Task) -> None:
        task.state, task.t0_s = RUNNING, self.clock.now_s()
        if task.kind == "ao":
            assert task.stream is not None
            task.stream.restart()
            repeat = task.sample_mode == CONTINUOUS and task.regeneration
            self.sink.start(task.name, task.physical, task.rate_hz, repeat)
            if self._clocked(task):  # it generates them on its own clock
                data = task.stream.all_samples()
                if task.regeneration and task.sample_mode == FINITE:
                    data = data[:, np.arange(task.samps_per_chan) % data.shape[1]]
                self.sink.write(task.name, task.physical, task.rate_hz, data)
            elif repeat:  # the sink repeats it (see AoSink.start)
                self.sink.write(task.name, task.physical, task.rate_hz, task.stream.all_samples())
        self._raise_signal(f"/{task.device}/{task.kind}/StartTrigger")
        if task.start_trigger_out:
            self._raise_signal(task.start_trigger_out)
        self._lock.notify_all()

    def _clocked(self, task: Task) -> bool:
        """An AO task whose sink generates on its own clock (a SimBench)."""
        return task.kind == "ao" and hasattr(self.sink, "generated")

    def _sync(self) -> None:
        """Bring every running AO task up to the present on its clock."""
        for task in list(self.tasks.values()):
            if task.kind == "ao" and task.state == RUNNING:
                self._run(task)

    def _run(self, task: Task) -> None:
        """Generate what the task's clock has output since the last look: the DAC record,
        a clockless sink's samples; a finite task's end, a starved task's underflow."""
        stream = task.stream
        assert stream is not None
        finite = task.sample_mode == FINITE
        if self._clocked(task):
            target = int(self.sink.generated(task.name))  # type: ignore[attr-defined]
        else:
            target = int(np.floor((self.clock.now_s() - task.t0_s) * task.rate_hz + 1e-6))
        if finite:
            target = min(target, task.samps_per_chan)
        n = max(0, target - stream.generated)
        available = stream.available()
        starved = available is not None and n > available
        repeating = task.regeneration and task.sample_mode == CONTINUOUS
        to_sink = not self._clocked(task) and not repeating  # else the sink has them already
        keep = None if to_sink else FINITE_TRACE_SAMPLES if finite else RECENT_SAMPLES
        samples = stream.take(min(n, available) if available is not None else n, keep)
        task.generated = stream.generated
        self.dac.generated(task.physical, samples, finite)
        if samples.shape[1] and to_sink:
            self.sink.write(task.name, task.physical, task.rate_hz, samples)
        ran_dry = getattr(self.sink, "underflowed", None)
        if finite and stream.generated >= task.samps_per_chan:
            self._end(task, DONE)
        elif starved or (ran_dry is not None and ran_dry(task.name)):
            self._underflow(task)

    def _end(self, task: Task, state: str) -> None:
        if task.state == RUNNING and task.kind == "ao":
            self.sink.stop(task.name)
        task.state, task.rewind = state, True
        self._lock.notify_all()

    def _wait(
        self,
        task: Task,
        done: Callable[[], bool],
        count: Callable[[], int | None],
        timeout_s: float,
    ) -> bool:
        """Let the card's time pass until ``done()``, or for ``timeout_s`` (< 0: no limit);
        False if it timed out. ``count()`` is how many samples per channel the task must
        have generated (or acquired) since its start for ``done()`` to come true: that is
        how far a virtual clock jumps; None if no time can bring it (a task not started)."""
        rate_hz = max(task.rate_hz, 1.0)
        forever = timeout_s < 0
        wall_end_s = time.monotonic() + (0.0 if forever else timeout_s)
        card_end_s = self.clock.now_s() + (np.inf if forever else timeout_s)
        budget = np.inf if forever else round(timeout_s * rate_hz)  # a clocked sink's samples
        stepped_from: int | None = None  # task.generated before the last step of the sink
        while True:
            self._sync()
            if done():
                return True
            needed = count()
            if self._clocked(task):
                advance = getattr(self.sink, "advance", None)
                if advance is None:  # its clock moves with another client's calls
                    if not forever and time.monotonic() >= wall_end_s:
                        return False
                    self._lock.wait(0.01)
                    continue
                behind: float
                if needed is not None:
                    behind = needed - task.generated
                elif task.state == RUNNING and not forever:
                    behind = budget  # nothing to wait for: the timeout's time passes
                else:
                    return False  # no time can end this wait
                if behind <= 0 or budget <= 0:
                    return False
                if stepped_from == task.generated:  # a sink that stalled: its time passes
                    behind = budget  # in big steps, not a few samples at a time (CPU-bound)
                step = int(min(behind, budget, _ADVANCE_STEP))
                stepped_from = task.generated
                advance(task.name, step)  # the sink's clock runs on: the card's time
                budget -= step
                continue
            now_s = self.clock.now_s()
            if now_s >= card_end_s:
                return False
            if needed is None:
                if forever and not self.clock.realtime:
                    return False  # no virtual time can end this wait
                self.clock.wait(self._lock, card_end_s)  # the rest of the timeout passes
                continue
            due_s = task.t0_s + needed / rate_hz
            if due_s <= now_s and not self.clock.realtime:
                return False  # its time has come and gone: no more time can bring it
            self.clock.wait(self._lock, min(card_end_s, due_s))

    def generated(self, task: Task) -> int:
        """Samples per channel the task has output since start (TotalSampPerChanGenerated).
        A task stopped by an underflow reports it here too (the client's next call)."""
        with self._lock:
            self._sync()
            if task.fault is not None:
                raise task.fault
            return task.generated

    def fire_trigger(self, terminal: str) -> int:
        """An external edge on ``terminal``: fire the tasks armed on it; how many fired."""
        with self._lock:
            self._sync()
            armed = [t for t in self.tasks.values() if t.state == ARMED]
            self._raise_signal(terminal)
            return sum(t.state != ARMED for t in armed)

    def _raise_signal(self, terminal: str) -> None:
        for other in self.tasks.values():
            if other.state == ARMED and _same_terminal(other.start_trigger, terminal):
                self._fire(other)

    def underflow(self, name: str) -> None:
        """The host did not keep a non-regenerating stream fed: the card stops, faulted."""
        with self._lock:
            self._sync()
            self._underflow(self.task(name))

    def _underflow(self, task: Task) -> None:
        """The card stops the task where it ran dry; the error comes with the next call.
        The code says where: -200016 from the on-board FIFO (UseOnlyOnBrdMem), -200290 from
        the host buffer (DAQmx's default data path)."""
        onboard = any(c.onboard_only for c in task.channels)
        self._end(task, IDLE)
        task.fault = DaqmxStatus(
            st.OUTPUT_FIFO_UNDERFLOW if onboard else st.GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES,
            task.name,
        )

    def wait_until_done(self, name: str, timeout_s: float) -> None:
        """Wait for a finite task to finish, the card's time passing meanwhile (-200560 at
        the timeout; a continuous task never finishes)."""
        with self._lock:
            task = self.task(name)
            if task.kind in DIGITAL:
                return  # a static line's write or read is complete when the call returns
            if task.kind == "ai":
                finished = self._wait(
                    task,
                    lambda: task.state == DONE or self._acquired(task) >= self._ai_end(task),
                    lambda: self._ai_end(task) if task.state == RUNNING else None,
                    timeout_s,
                )
            else:
                finished = self._wait(
                    task,
                    lambda: task.state not in (ARMED, RUNNING),
                    lambda: (
                        task.samps_per_chan
                        if task.state == RUNNING and task.sample_mode == FINITE
                        else None
                    ),
                    timeout_s,
                )
            if task.fault is not None:
                raise task.fault
            if not finished:
                raise DaqmxStatus(st.WAIT_UNTIL_DONE_DOES_NOT_INDICATE_DONE, name)

    def stop(self, name: str) -> None:
        """Stop the task (the DAC holds the last sample generated); a fault it met while
        running is reported (once) here."""
        with self._lock:
            task = self.task(name)
            self._sync()
            fault, task.fault = task.fault, None
            if task.state in (ARMED, RUNNING, DONE):
                self._end(task, IDLE)
            if fault is not None:
                raise fault

    def clear(self, name: str) -> None:
        """Clear the task; a running one is aborted where it is (the DAC holds that sample)."""
        with self._lock:
            task = self.task(name)
            self._sync()
            if task.state in (ARMED, RUNNING):
                self._end(task, IDLE)
            del self.tasks[name]

    def dac_v(self, channel: str) -> float:
        """The level DAC ``channel`` ("Dev1/ao0") holds: the last sample it generated."""
        with self._lock:
            self._sync()
            return self.dac.held_v(channel)

    def dac_recent_v(self, channel: str) -> np.ndarray:
        """The newest samples (up to `ni_timing.RECENT_SAMPLES`) the DAC generated, in order."""
        with self._lock:
            self._sync()
            return self.dac.recent_v(channel)

    def dac_finite_v(self, channel: str) -> np.ndarray:
        """What finite tasks (the ramps) generated on the channel, in order (the newest
        `ni_timing.FINITE_TRACE_SAMPLES`)."""
        with self._lock:
            self._sync()
            return self.dac.finite_v(channel)

    # ---- analog input -----------------------------------------------------------------------
    def _acquired(self, task: Task) -> int:
        """AI samples per channel the card has acquired since start, on the cards' clock."""
        if task.state != RUNNING:
            return task.generated
        count = int(np.floor((self.clock.now_s() - task.t0_s) * task.rate_hz + 1e-6))
        return min(count, self._ai_end(task))

    def _ai_end(self, task: Task) -> int:
        return task.samps_per_chan if task.sample_mode == FINITE else 2**62

    def _ai_buffer(self, task: Task) -> int:
        """The input buffer, samples per channel: a finite task's samples; for a continuous
        one DAQmx's default for the rate (NI: "How Is Buffer Size Determined"), or more if
        the timing asked for more."""
        if task.sample_mode == FINITE:
            return task.samps_per_chan
        rate = task.rate_hz
        default = 1_000 if rate <= 100 else 10_000 if rate <= 10_000 else 100_000
        if rate > 1e6:
            default = 1_000_000
        return max(default, task.samps_per_chan)

    def read(self, name: str, samps_per_chan: int, timeout_s: float) -> np.ndarray:
        """AI: the next samples per channel, (channels, n) volts, clipped to each range,
        once the card has acquired them (the card's time passes meanwhile)."""
        with self._lock:
            task = self.task(name)
            if task.kind != "ai":
                raise DaqmxStatus(st.INVALID_PHYS_CHAN_TYPE, name)
            self._sync()
            if task.state == IDLE:
                self._start(task)
                task.read_started = True
            if samps_per_chan < 0:  # DAQmx_Val_Auto
                if task.sample_mode == CONTINUOUS:
                    raise DaqmxStatus(
                        st.INVALID_ATTRIBUTE_VALUE,
                        name,
                        emulator="with virtual time, ask for a number of samples",
                    )
                samps_per_chan = task.samps_per_chan - task.generated
            if samps_per_chan > self._ai_buffer(task):
                # the card would overwrite the oldest before the read could end: DAQmx's
                # -200279, said at once (and no 2**31-sample array is ever made)
                raise DaqmxStatus(
                    st.SAMPLES_NO_LONGER_AVAILABLE,
                    name,
                    samples_requested=samps_per_chan,
                    buffer_size=self._ai_buffer(task),
                )
            unread = self._acquired(task) - task.generated
            if task.sample_mode == CONTINUOUS and unread > self._ai_buffer(task):
                # the card went on acquiring into a full buffer and overwrote what this
                # read would start with: -200279, and it stays so (DAQmx reads on from the
                # current read position, which is gone)
                raise DaqmxStatus(
                    st.SAMPLES_NO_LONGER_AVAILABLE,
                    name,
                    samples_unread=unread,
                    buffer_size=self._ai_buffer(task),
                )
            if task.sample_mode == FINITE:
                samps_per_chan = min(samps_per_chan, task.samps_per_chan - task.generated)
            end = task.generated + samps_per_chan
            acquired = self._wait(
                task,
                lambda: task.state == RUNNING and self._acquired(task) >= end,
                lambda: end if task.state == RUNNING else None,
                timeout_s,
            )
            if not acquired:
                raise DaqmxStatus(
                    st.SAMPLES_NOT_YET_AVAILABLE,
                    name,
                    samples_requested=samps_per_chan,
                    samples_available=max(0, self._acquired(task) - task.generated),
                )
            data = self.source.read(name, task.physical, task.rate_hz, samps_per_chan)
            task.generated += data.shape[1]
            if data.shape[1] < samps_per_chan:  # the input stopped: DAQmx waits, then fails
                self._wait(task, lambda: False, lambda: None, timeout_s)
                raise DaqmxStatus(
                    st.SAMPLES_NOT_YET_AVAILABLE,
                    name,
                    samples_requested=samps_per_chan,
                    samples_available=data.shape[1],
                )
            low = np.array([[c.min_v] for c in task.channels])
            high = np.array([[c.max_v] for c in task.channels])
            if task.sample_mode == FINITE and task.generated >= task.samps_per_chan:
                self._end(task, IDLE if task.read_started else DONE)
            return np.clip(np.asarray(data, dtype=np.float64), low, high)

    def write_lines(self, name: str, high: np.ndarray) -> None:
        """DO: drive each channel's line to ``high`` (channels, 1) at once."""
        with self._lock:
            task = self.task(name)
            if task.kind != "do":
                code = (
                    st.WRITE_CHAN_TYPE_MISMATCH
                    if task.kind == "ao"
                    else st.WRITE_NO_OUTPUT_CHANS_IN_TASK
                )
                raise DaqmxStatus(code, name, channels=", ".join(task.physical) or "(none)")
            if high.shape != (len(task.channels), 1):
                raise DaqmxStatus(
                    st.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT,
                    name,
                    number_of_samples_per_channel=high.shape[1],
                    emulator="static lines take one sample per channel",
                )
            for channel, level in zip(task.channels, high[:, 0], strict=True):
                self.lines.drive(channel.physical, bool(level))

    def read_lines(self, name: str, samps_per_chan: int) -> np.ndarray:
        """DI (or DO read-back): each channel's line level now, (channels, 1) bool."""
        with self._lock:
            task = self.task(name)
            if task.kind not in DIGITAL:
                code = (
                    st.READ_CHAN_TYPE_MISMATCH
                    if task.kind == "ai"
                    else st.READ_NO_INPUT_CHANS_IN_TASK
                )
                raise DaqmxStatus(code, name, channels=", ".join(task.physical) or "(none)")
            if samps_per_chan not in (-1, 1):  # -1: DAQmx_Val_Auto, one sample on demand
                raise DaqmxStatus(
                    st.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT,
                    name,
                    number_of_samples_per_channel=samps_per_chan,
                    emulator="static lines give one sample per channel",
                )
            return np.array([[self.lines.level(c.physical)] for c in task.channels], dtype=bool)

    def _idle_or_raise(self, task: Task) -> None:
        if task.state in (ARMED, RUNNING):
            raise DaqmxStatus(st.CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING, task.name)


def _split(spec: str) -> list[str]:
    """ "Dev1/ao0:1, Dev1/ao3" → ["Dev1/ao0:1", "Dev1/ao3"]."""
    return [part for part in (s.strip() for s in spec.split(",")) if part]


def _expand(part: str) -> tuple[str, str, list[int] | None]:
    """ "Dev1/ao0:2" → ("Dev1", "ao0:2", [0, 1, 2]); indices None if the line does not parse."""
    device, _, line = part.strip().lstrip("/").partition("/")
    match = _CHANNEL.fullmatch(line)
    if match is None:
        return device, line, None
    return device, line, _span(match[2], match[3])


def _line_indices(line: str) -> list[int] | None:
    """ "port0/line0:2" → [0, 1, 2]; None if it is not a port0 line."""
    match = _LINES.fullmatch(line)
    return None if match is None else _span(match[1], match[2])


def _span(first: str, last: str | None) -> list[int]:
    """ "0", "2" → [0, 1, 2]; a range may count down; no last: just the first."""
    a = int(first)
    b = int(last) if last is not None else a
    step = 1 if b >= a else -1
    return list(range(a, b + step, step))


def _same_terminal(a: str, b: str) -> bool:
    """Same line? Names are case-insensitive; RTSI lines are one bus across all cards."""
    a, b = a.strip("/").lower(), b.strip("/").lower()
    if "/rtsi" in a and "/rtsi" in b:
        return a.rsplit("/", 1)[1] == b.rsplit("/", 1)[1]
    return a == b
