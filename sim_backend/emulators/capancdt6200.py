"""A capaNCDT 6200 controller on two loopback TCP ports: ASCII commands and the data stream.

It speaks the protocol of `drivers.capancdt.ascii` and `drivers.capancdt.stream` to whatever
connects, the real driver included. The command port serves up to `COMMAND_CLIENTS` clients at
once (an idle Telnet session must not lock the driver out; one more is closed at once); the
data port streams to one client at a time (the next waits to be accepted). A command line is
kept up to `MAX_COMMAND_BYTES` from its ``$``: a longer one is dropped as it comes and answered
``$UNKNOWN COMMAND`` when it ends (bytes before the ``$`` are ignored as they come, as on the
controller). Commands: STI (sample time
rounded to a multiple of 256 µs, the emulator's choice), TRG, AVT, AVN (stored; the emulator
does not filter), CHS, MRA, GDP, SDP (stored, not rebound), VER; anything else is answered
``$UNKNOWN COMMAND``. Connecting the data port starts a stream, as on the controller; the
counter runs on across connections.

Trigger input: `trigger` is a rising edge on it (``labrig emulate`` wires it to the AO start
trigger). In mode 3 (``$TRG3``, gate rising edge) a stream sends nothing until an edge opens
the gate, and a further edge closes it; ``$TRG`` re-arms (gate closed). Modes 1 and 2 (one
value per edge, high level) are stored, not emulated: they stream as mode 0. Source times:
the frame after an edge of this stream is at t = 0 (the emulator starts its sample clock on
the edge, a real controller within one sample period of it); without one, the first frame of
the stream is.

The first channel in ``channels`` measures the source; any other reads 25 % of the range.
A source that gives fewer values than asked has stalled: the stream goes silent, as with
``StreamFaults.stall_after_packets``; a packet with a lost value (NaN) is not sent.
`damage_next` garbles or truncates the next packet (``labrig emulate`` calls it at a bench
time, from the rig's [faults]).
``realtime`` paces packets to the wall clock at the sample rate; otherwise they go out as
fast as the client reads. Either way the sample times are the counter's.

Run ``python -m sim_backend.emulators.capancdt6200`` to serve a 50 Hz sine until Ctrl-C.
"""

from __future__ import annotations

import contextlib
import itertools
import re
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from drivers.capancdt import ascii
from drivers.capancdt.stream import (
    COUNTER_MODULUS,
    FULL_SCALE_RAW,
    CounterUnit,
    HeaderOrder,
    encode_packet,
)
from sim_backend.emulators.capancdt import (
    ClosedOnExit,
    DisplacementSource,
    SineSource,
    raw_counts,
)

SLOTS = 4  # channel slots of a 6200 controller
SAMPLE_TIME_STEP_US = 256
MIN_SAMPLE_TIME_US, MAX_SAMPLE_TIME_US = 256, 400_000
PACKET_S = 0.005  # stream time per packet unless frames_per_packet says otherwise
_POLL_S = 0.05  # how often blocked loops look at the stop flag
COUNTER_BYTE = 29  # a byte of the frame counter: a packet garbled there is lost, never misread
TRUNCATED_BYTES = 3  # cut off the end of a truncated packet
_LINE_END = re.compile(rb"\r\n|\r|\n")
COMMAND_CLIENTS = 4  # the emulator's choice: the manual pages at hand state no limit
MAX_COMMAND_BYTES = 1024  # the emulator's choice, far above any command of the manual
_RECV_BYTES = 1 << 16


@dataclass(frozen=True)
class StreamFaults:
    """Faults of the data stream, by packet number (0 = first packet of each connection)."""

    drop_packets: frozenset[int] = frozenset()  # never sent (the counter moves on)
    garble_packets: Mapping[int, int] = field(default_factory=dict)  # byte offset to invert
    truncate_packets: Mapping[int, int] = field(default_factory=dict)  # bytes cut off the end
    stall_after_packets: int | None = None  # then silence, the connection left open
    disconnect_after_packets: int | None = None  # then the connection is closed


class _Rejected(Exception):
    def __init__(self, error: str) -> None:
        super().__init__(error)
        self.error = error


class CapaNCDT6200Emulator(ClosedOnExit):
    """Listens on ``host``; ports 0 mean any free port (see ``command_port``, ``data_port``)."""

    def __init__(
        self,
        source: DisplacementSource,
        *,
        host: str = "127.0.0.1",
        command_port: int = 0,
        data_port: int = 0,
        range_m: float = 2e-3,
        channels: tuple[int, ...] = (1,),
        sample_time_us: int = 1024,
        header_order: HeaderOrder = "count-size",
        counter_unit: CounterUnit = "frame",
        first_counter: int = 1000,
        frames_per_packet: int | None = None,
        realtime: bool = True,
        faults: StreamFaults | None = None,
        model: str = "DT6220",
        order_number: int = 4213028,
        serial_number: int = 1234,
    ) -> None:
        self.source, self.range_m, self.channels = source, range_m, channels
        self.sample_time_us = sample_time_us
        self.header_order: HeaderOrder = header_order
        self.counter_unit: CounterUnit = counter_unit
        self.frames_per_packet, self.realtime = frames_per_packet, realtime
        self.faults = faults or StreamFaults()  # read at each new data connection
        self.model, self.order_number, self.serial_number = model, order_number, serial_number
        self.trigger_mode, self.averaging_type, self.averaging_number = 0, 0, 2
        self.packets_sent = 0
        self._damage: str | None = None  # "garbled" | "truncated": the next packet sent
        self._next_counter = first_counter % COUNTER_MODULUS
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._edge = threading.Condition()  # guards the trigger state below
        self._edges = 0  # rising edges on the trigger input so far
        self._edge_s = 0.0  # monotonic time of the latest
        self._edges_at_stream_end = 0  # edges before the latest stream ended
        self._gate_open = False
        self._openings = 0  # times an edge opened the gate
        self._open: set[socket.socket] = set()
        self._settings = threading.Lock()  # one command at a time changes the settings
        self._talking: set[threading.Thread] = set()  # a thread per command client
        self._command_listener = self._listen(host, command_port)
        self._data_listener = self._listen(host, data_port)
        self.command_port = self._command_listener.getsockname()[1]
        self.data_port = self._data_listener.getsockname()[1]
        self._threads = [
            threading.Thread(target=self._serve_commands, daemon=True),
            threading.Thread(target=self._serve_data, daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def close(self) -> None:
        """Stop serving and drop every connection at once (as a controller losing power)."""
        self._stop.set()
        with self._lock:
            sockets = list(self._open)
        for sock in sockets:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()
        with self._lock:
            talking = list(self._talking)
        for thread in [*self._threads, *talking]:
            thread.join(timeout=2.0)

    def trigger(self) -> None:
        """A rising edge on the trigger input."""
        with self._edge:
            self._edges += 1
            self._edge_s = time.monotonic()
            if self.trigger_mode == ascii.GATE_RISING_EDGE:
                self._gate_open = not self._gate_open
                self._openings += self._gate_open
            self._edge.notify_all()

    def damage_next(self, how: str) -> None:
        """Garble (``how`` = "garbled") or truncate ("truncated") the next packet sent."""
        self._damage = how

    def _listen(self, host: str, port: int) -> socket.socket:
        listener = socket.create_server((host, port))
        listener.settimeout(_POLL_S)
        self._track(listener)
        return listener

    def _track(self, sock: socket.socket) -> None:
        with self._lock:
            self._open.add(sock)

    def _untrack(self, sock: socket.socket) -> None:
        with self._lock:
            self._open.discard(sock)
        sock.close()

    def _accept(self, listener: socket.socket) -> socket.socket | None:
        """The next connection (tracked), or None once closed."""
        while not self._stop.is_set():
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return None  # closed
            self._track(conn)
            return conn
        return None

    def _handle(self, conn: socket.socket, handle: Callable[[socket.socket], None]) -> None:
        try:
            handle(conn)
        except OSError:
            pass  # the client went away
        finally:
            self._untrack(conn)

    def _serve_data(self) -> None:
        while (conn := self._accept(self._data_listener)) is not None:
            self._handle(conn, self._stream)

    def _serve_commands(self) -> None:
        while (conn := self._accept(self._command_listener)) is not None:
            with self._lock:
                self._talking = {t for t in self._talking if t.is_alive()}
                full = len(self._talking) >= COMMAND_CLIENTS
                if not full:
                    thread = threading.Thread(target=self._handle, args=(conn, self._talk))
                    thread.daemon = True
                    self._talking.add(thread)
                    thread.start()
            if full:
                self._untrack(conn)

    # -- command port ------------------------------------------------------------------------

    def _talk(self, conn: socket.socket) -> None:
        conn.settimeout(_POLL_S)
        lines = CommandLines()
        while not self._stop.is_set():
            try:
                chunk = conn.recv(_RECV_BYTES)
            except TimeoutError:
                continue
            if not chunk:
                return
            for command in lines.feed(chunk):
                if command is None:  # over-long: nothing of it is kept to echo
                    conn.sendall(ascii.UNKNOWN_COMMAND.encode("ascii") + b"\r\n")
                else:
                    conn.sendall(self.answer(command.decode("ascii", "replace")))

    def answer(self, command: str) -> bytes:
        """The bytes the controller sends back for ``$command``: echo, payload, OK."""
        try:
            with self._settings:
                reply = "$" + command + self._payload(command) + "OK"
        except _Rejected as e:
            reply = "$" + command + e.error
        return reply.encode("ascii", "replace") + b"\r\n"

    def _payload(self, command: str) -> str:
        name, argument = command[:3], command[3:]
        if name == "STI":
            wanted = _integer(argument, 1, 10**9)
            step = max(1, round(wanted / SAMPLE_TIME_STEP_US)) * SAMPLE_TIME_STEP_US
            self.sample_time_us = min(MAX_SAMPLE_TIME_US, max(MIN_SAMPLE_TIME_US, step))
            return f",{self.sample_time_us}"
        if name in ("TRG", "AVT", "AVN"):
            attribute, low, high = {
                "TRG": ("trigger_mode", 0, 3),
                "AVT": ("averaging_type", 0, 4),
                "AVN": ("averaging_number", 2, 8),
            }[name]
            if argument == "?":
                return str(getattr(self, attribute))
            value = _integer(argument, low, high)
            with self._edge:
                setattr(self, attribute, value)
                if name == "TRG":
                    self._gate_open = False  # armed: waits for the next edge
            return ""
        if argument and name in ("CHS", "MRA", "GDP", "VER"):
            raise _Rejected(ascii.WRONG_PARAMETER)
        slots = range(1, SLOTS + 1)
        if name == "CHS":
            return ",".join("1" if slot in self.channels else "0" for slot in slots)
        if name == "MRA":
            range_um = f"{self.range_m * 1e6:g}"
            return ",".join(range_um if slot in self.channels else "0" for slot in slots)
        if name == "GDP":
            return str(self.data_port)
        if name == "SDP":
            _integer(argument, 1024, 65535)
            return ""
        if name == "VER":
            return f"{self.model};V1.0-emulator;{self.order_number}"
        raise _Rejected(ascii.UNKNOWN_COMMAND)

    # -- data port ---------------------------------------------------------------------------

    def _stream(self, conn: socket.socket) -> None:
        try:
            self._send_packets(conn)
        finally:
            with self._edge:
                self._edges_at_stream_end = self._edges

    def _send_packets(self, conn: socket.socket) -> None:
        faults, dt_s = self.faults, self.sample_time_us * 1e-6
        per_packet = self.frames_per_packet or max(1, round(PACKET_S / dt_s))
        step = len(self.channels) if self.counter_unit == "value" else 1
        # An edge since the last stream ended belongs to this one (it may beat the accept).
        edges_seen, opened_seen = self._edges_at_stream_end, -1
        frame, origin = 0, 0  # frames sent; the frame at source time 0
        paced_s, paced_frame = time.monotonic(), 0  # frame paced_frame is measured at paced_s
        for packet in itertools.count():
            if packet == faults.disconnect_after_packets:
                return
            if packet == faults.stall_after_packets:
                self._stop.wait()
                return
            with self._edge:
                while not self._stop.is_set():
                    gate = self.trigger_mode == ascii.GATE_RISING_EDGE
                    if gate and self._gate_open and self._openings != opened_seen:
                        opened_seen, origin = self._openings, frame  # output starts on the edge
                        paced_s, paced_frame = max(self._edge_s, paced_s), frame
                    elif not gate and self._edges != edges_seen:
                        edges_seen, origin = self._edges, frame  # the sample clock restarts
                        paced_s, paced_frame = max(self._edge_s, paced_s), frame
                    gated = gate and not self._gate_open
                    due_s = paced_s + (frame - paced_frame + per_packet) * dt_s
                    wait_s = due_s - time.monotonic() if self.realtime else 0.0
                    if not gated and wait_s <= 0:
                        break
                    self._edge.wait(_POLL_S if gated else min(wait_s, _POLL_S))
            if self._stop.is_set():
                return
            packed = self._packet((frame - origin) * dt_s, per_packet, dt_s)
            if packed is None:  # the source stalled: silence, the connection left open
                self._stop.wait()
                return
            data = bytearray(packed)
            frame += per_packet
            self._next_counter = (self._next_counter + per_packet * step) % COUNTER_MODULUS
            damage, self._damage = (self._damage, None) if data else (None, self._damage)
            garble_at = faults.garble_packets.get(packet)
            cut_bytes = faults.truncate_packets.get(packet)
            if damage == "garbled":
                garble_at = COUNTER_BYTE
            if damage == "truncated":
                cut_bytes = TRUNCATED_BYTES
            if garble_at is not None and data:
                data[garble_at] ^= 0xFF
            if cut_bytes is not None:
                del data[len(data) - cut_bytes :]
            if data and packet not in faults.drop_packets:
                conn.sendall(data)
            self.packets_sent += 1

    def _packet(self, t0_s: float, count: int, dt_s: float) -> bytes | None:
        """The packet of ``count`` frames from source time ``t0_s``; None if the source
        stalled before its last frame, empty (never sent) if it lost any of them."""
        t_s = t0_s + np.arange(count) * dt_s
        displacement_m = self.source.displacement_m(t_s)
        if displacement_m.size < count:
            return None
        if np.isnan(displacement_m).any():  # the source lost samples: the packet never comes
            return b""
        raw = np.full((count, len(self.channels)), FULL_SCALE_RAW // 4, dtype=np.int32)
        raw[:, 0] = raw_counts(displacement_m, self.range_m, FULL_SCALE_RAW)
        return encode_packet(
            self._next_counter,
            raw,
            self.channels,
            order_number=self.order_number,
            serial_number=self.serial_number,
            header_order=self.header_order,
        )


class CommandLines:
    """Command lines from bytes split anywhere, in time linear in the bytes and memory bounded
    by `MAX_COMMAND_BYTES`: bytes before a line's first ``$`` are dropped as they come (the
    controller ignores them), the rest is kept up to the bound."""

    def __init__(self) -> None:
        self._line = bytearray()  # from the $ of the line being received
        self._too_long = False

    @property
    def buffered(self) -> int:
        """Bytes held for the line being received."""
        return len(self._line)

    def feed(self, chunk: bytes) -> list[bytes | None]:
        """Each command (after its ``$``) a line end in ``chunk`` completes, in order; None
        for one longer than the bound. Lines without a ``$`` give nothing."""
        commands: list[bytes | None] = []
        start = 0
        for end in _LINE_END.finditer(chunk):
            self._take(chunk, start, end.start())
            if self._too_long:
                commands.append(None)
            elif self._line:
                commands.append(bytes(self._line[1:]))
            self._line.clear()
            self._too_long = False
            start = end.end()
        self._take(chunk, start, len(chunk))
        return commands

    def _take(self, chunk: bytes, start: int, end: int) -> None:
        if self._too_long:
            return
        if not self._line:  # still before the $
            dollar = chunk.find(b"$", start, end)
            if dollar < 0:
                return
            start = dollar
        if len(self._line) + end - start > MAX_COMMAND_BYTES:
            self._line.clear()
            self._too_long = True
        else:
            self._line += chunk[start:end]


def _integer(text: str, low: int, high: int) -> int:
    if not text.isascii() or not text.isdigit() or not low <= int(text) <= high:
        raise _Rejected(ascii.WRONG_PARAMETER)
    return int(text)


def main() -> None:
    """Serve a 50 Hz, ±0.5 mm sine about 1 mm until Ctrl-C."""
    with CapaNCDT6200Emulator(SineSource(1e-3, 0.5e-3, 50.0)) as emulator:
        print(
            f"capaNCDT 6200 emulator: command port {emulator.command_port}, "
            f"data port {emulator.data_port}",
            flush=True,
        )
        with contextlib.suppress(KeyboardInterrupt):
            threading.Event().wait()


if __name__ == "__main__":
    main()
