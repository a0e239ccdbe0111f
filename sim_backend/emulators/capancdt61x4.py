"""A capaNCDT 61x4 on a pseudo-terminal: answers RS-485 data requests like the controller.

The driver opens ``port`` (the pty's slave path) with pyserial exactly as it opens COM3. POSIX
only (``os.openpty``); the driver itself does not need it.

Sample n (0, 1, …) is measured at n / ``rate_hz`` on the virtual timebase and carries counter
``first_counter + n`` (mod 65536). How far the sensor has measured when a request comes in:

- ``samples_per_poll=None``: as far as the wall clock says since the emulator started;
- ``samples_per_poll=k``: k samples further with each request received (deterministic).

A reply carries the samples measured since the last answered request, at most the newest 20,
and the counter of the newest one. Faults are by request number (0 = the first request
addressed to this sensor), or `damage_next` garbles or truncates the next reply (``labrig
emulate`` calls it at a bench time). A source that gives fewer values than asked has
stalled: the request goes unanswered; one with a lost value (NaN) drops that reply.

The 61x4 has no trigger input; `drive_started` is no wire but the bench telling its emulator
where the drive's t = 0 falls on the sensor's sample clock: the next sample measured is at
source time 0 (the emulator's choice of phase). A driver still sees a free-running sensor:
its own t = 0 is the first value after its start poll, before the drive starts.

Run ``python -m sim_backend.emulators.capancdt61x4`` to serve a 5 Hz sine until Ctrl-C.
"""

from __future__ import annotations

import contextlib
import os
import re
import select
import threading
import time
from dataclasses import dataclass

import numpy as np

from drivers.capancdt import telegram
from drivers.errors import ProtocolError
from sim_backend.emulators.capancdt import (
    ClosedOnExit,
    DisplacementSource,
    SineSource,
    raw_counts,
)

_POLL_S = 0.02  # how often the serving loop looks at the stop flag
# where a data request can be (SD DA SA FC FCS ED): its checksum is checked on a match, so
# garbage costs one regex scan, not a decode at every start byte
_REQUEST_SHAPE = re.compile(
    b"\\x%02x..\\x%02x.\\x%02x" % (telegram.SD_FIXED, telegram.FC_REQUEST_DATA, telegram.ED),
    re.DOTALL,
)


@dataclass(frozen=True)
class PollFaults:
    """Faults by request number."""

    lost_requests: frozenset[int] = frozenset()  # never heard: no reply, nothing reset
    garble_replies: frozenset[int] = frozenset()  # one data byte inverted: checksum fails
    truncate_replies: frozenset[int] = frozenset()  # the last 3 bytes never sent
    stall_after_requests: int | None = None  # then no more replies
    disconnect_after_requests: int | None = None  # then the pty is closed


class CapaNCDT61x4Emulator(ClosedOnExit):
    """Serves on a fresh pty; ``port`` is the path to open (e.g. /dev/pts/5)."""

    def __init__(
        self,
        source: DisplacementSource,
        *,
        rate_hz: float = 1000.0,
        range_m: float = 200e-6,
        address: int = telegram.SENSOR_ADDRESS,
        first_counter: int = 0,
        samples_per_poll: int | None = None,
        faults: PollFaults | None = None,
    ) -> None:
        import tty  # POSIX only, like os.openpty

        self.source, self.rate_hz, self.range_m, self.address = source, rate_hz, range_m, address
        self.samples_per_poll = samples_per_poll
        self.faults = faults or PollFaults()
        self.requests = 0  # requests addressed to this sensor so far
        self._damage: str | None = None  # "garbled" | "truncated": the next reply sent
        self._first_counter = first_counter
        self._measured = 0  # samples measured so far
        self._answered = 0  # samples measured up to the last answered request
        self._origin = 0  # the sample at source time 0
        self._started_s = time.monotonic()
        self._clock = threading.Lock()  # _measured and _origin: the drive starts on another thread
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: a byte pipe like a serial line
        self.port = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop answering and close the pty: an open driver sees its port vanish."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._close_master()
        if self._slave >= 0:
            os.close(self._slave)
            self._slave = -1

    def damage_next(self, how: str) -> None:
        """Garble (``how`` = "garbled": its checksum fails) or truncate ("truncated") the
        next reply."""
        self._damage = how

    def drive_started(self) -> None:
        """The drive starts now: the next sample measured is at source time 0."""
        with self._clock:
            if self.samples_per_poll is None:
                self._measure()
                self._started_s = time.monotonic() - self._measured / self.rate_hz  # in phase
            self._origin = self._measured

    def _close_master(self) -> None:
        if self._master >= 0:
            os.close(self._master)
            self._master = -1  # never close a number the OS may have handed out again

    def _serve(self) -> None:
        pending = b""
        while not self._stop.is_set():
            readable, _, _ = select.select([self._master], [], [], _POLL_S)
            if not readable:
                continue
            try:
                pending += os.read(self._master, 4096)
            except OSError:
                return
            pending = self._answer_requests(pending)
            if self._stop.is_set():  # a fault closed the line
                return

    def _answer_requests(self, pending: bytes) -> bytes:
        """Answer every complete request in ``pending``; return what may still begin one
        (fewer than `telegram.REQUEST_BYTES` bytes). Linear in ``pending``."""
        position = 0
        while (shape := _REQUEST_SHAPE.search(pending, position)) is not None:
            try:
                sensor, master = telegram.decode_request(shape.group())
            except ProtocolError:  # a bad checksum: a request may begin inside it
                position = shape.start() + 1
                continue
            position = shape.end()
            if sensor == self.address:
                self._answer(master)
            if self._stop.is_set():  # a fault closed the line
                return b""
        tail = pending[max(position, len(pending) - telegram.REQUEST_BYTES + 1) :]
        start = tail.find(telegram.SD_FIXED)
        return tail[start:] if start >= 0 else b""

    def _answer(self, master: int) -> None:
        number, faults = self.requests, self.faults
        self.requests += 1
        with self._clock:
            self._measure()
            measured, origin = self._measured, self._origin
        if number == faults.disconnect_after_requests:
            self._stop.set()
            self._close_master()
            return
        stalled = faults.stall_after_requests is not None and number >= faults.stall_after_requests
        if number in faults.lost_requests or stalled:
            return
        count = min(telegram.MAX_VALUES, measured - self._answered)
        samples = np.arange(measured - count, measured)
        displacement_m = self.source.displacement_m((samples - origin) / self.rate_hz)
        if displacement_m.size < count:  # the source stalled: no reply
            return
        if np.isnan(displacement_m).any():  # it lost samples: this reply never comes
            self._answered = measured
            return
        raw = raw_counts(displacement_m, self.range_m, telegram.FULL_SCALE_RAW)
        counter = self._first_counter + measured - 1  # of the newest value
        reply = bytearray(telegram.encode_reply(counter, raw, self.address, master))
        self._answered = measured
        damage, self._damage = self._damage, None
        if number in faults.garble_replies or damage == "garbled":
            reply[7] ^= 0xFF  # the counter's low byte
        if number in faults.truncate_replies or damage == "truncated":
            del reply[-3:]
        os.write(self._master, reply)

    def _measure(self) -> None:
        if self.samples_per_poll is not None:
            self._measured += self.samples_per_poll
        else:
            now = int((time.monotonic() - self._started_s) * self.rate_hz)
            self._measured = max(self._measured, now)


def main() -> None:
    """Serve a 5 Hz sine over the middle of a 200 µm range until Ctrl-C."""
    with CapaNCDT61x4Emulator(SineSource(100e-6, 50e-6, 5.0)) as emulator:
        print(f"capaNCDT 61x4 emulator on {emulator.port}", flush=True)
        with contextlib.suppress(KeyboardInterrupt):
            threading.Event().wait()


if __name__ == "__main__":
    main()
