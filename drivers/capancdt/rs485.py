"""capaNCDT 61x4 on RS-485 (pyserial, 230400 baud 8E1), polled.

Every poll returns the values measured since the previous one (at most the newest 20) and the
16-bit counter of the newest. The counter says which values are new and how many were lost:
a jump beyond the values delivered becomes MISSING samples. Nothing sets the sensor over this
protocol, so the sample rate is the one the controller runs at, as configured here.

Timebase: index 0 is the first value measured after ``start``; sample i was taken at
``i / rate_hz`` after it, by the sensor's clock (the counter), never the PC's. So t = 0 lies
within one sample period after the ``start`` poll. Poll at least every 20 sample periods
(``read`` polls on each call) or values are lost.

pyserial is imported when the port is opened; ``port`` is "COM3", "/dev/ttyUSB0" or any
pyserial URL.
"""

from __future__ import annotations

import contextlib
import time
from typing import Any

from drivers.capancdt import telegram
from drivers.capancdt.blocks import BlockAssembler
from drivers.errors import DriverError, DriverUnavailable, LimitError
from drivers.interfaces import DisplacementSensor
from drivers.types import DeviceInfo, SampleBlock, SensorLimits, SensorSettings

BAUD_RATE = 230_400
OUT_OF_RANGE_RAW = (0, telegram.FULL_SCALE_RAW)  # at or beyond these: outside the range
# One poll of 20 values is ~99 bytes of 11 bits: 4.7 ms on the wire, a ceiling of 4.2 kSa/s.
# Half of it leaves room for the bus turnaround and the PC (confirm the controller's rate).
MAX_RATE_HZ = 2000.0
_IDLE_POLL_S = 0.002  # between polls that brought nothing new
# A read waits at most this long; set once at open, since pyserial reconfigures the port on
# every change of its timeout (and a Linux pty then refuses the even parity).
_READ_SLICE_S = 0.005
# pyserial lets termios.error (not an OSError) through from a POSIX port that vanished.
_PORT_ERRORS: tuple[type[Exception], ...] = (OSError,)
with contextlib.suppress(ImportError):
    import termios

    _PORT_ERRORS = (OSError, termios.error)


class CapaNCDT61x4(DisplacementSensor):
    """A capaNCDT 61x4 controller at RS-485 ``address`` on ``port``, as a `DisplacementSensor`.

    ``range_m`` is the probe's measuring range. A poll is retried when its reply does not come
    within ``reply_timeout_s`` or fails its checksum; `DriverError` once no valid reply has
    come for ``stall_timeout_s``.
    """

    def __init__(
        self,
        port: str,
        *,
        range_m: float,
        address: int = telegram.SENSOR_ADDRESS,
        master_address: int = telegram.MASTER_ADDRESS,
        model: str = "capaNCDT 61x4",
        reply_timeout_s: float = 0.1,
        stall_timeout_s: float = 1.0,
    ) -> None:
        self._name = f"capaNCDT 61x4 at {port} address {address}"
        self._range_m, self._address, self._master = range_m, address, master_address
        self._reply_timeout_s, self._stall_timeout_s = reply_timeout_s, stall_timeout_s
        self._request = telegram.encode_request(address, master_address)
        self._info = DeviceInfo("displacement-sensor", "capancdt61x4", model, address=port)
        self._serial = _open(port, self._name)
        self._settings: SensorSettings | None = None
        self._offset_m = 0.0
        self._assembler: BlockAssembler | None = None
        self._streaming = False
        self._newest = 0  # unwrapped counter of the newest value seen
        self._index0_counter = 0  # unwrapped counter of sample index 0
        self._last_reply_s = time.monotonic()
        self._framer = telegram.ReplyFramer(address, master_address)
        try:
            self._poll_until_answered()  # fail now if nobody answers at this address
        except BaseException:
            self.close()
            raise

    @property
    def info(self) -> DeviceInfo:
        return self._info

    @property
    def limits(self) -> SensorLimits:
        return SensorLimits(
            range_m=self._range_m,
            resolution_m=self._range_m / telegram.FULL_SCALE_RAW,
            max_rate_hz=MAX_RATE_HZ,
        )

    def configure(self, settings: SensorSettings) -> SensorSettings:
        """Record the controller's sample rate (it cannot be set over this protocol)."""
        if self._streaming:
            raise DriverError(f"{self._name}: configure while streaming; call stop() first")
        if not 0 < settings.rate_hz <= MAX_RATE_HZ:
            raise LimitError(
                f"{self._name}: rate {settings.rate_hz:g} Hz is outside (0, {MAX_RATE_HZ:g}] Hz"
            )
        if settings.range_m > self._range_m * (1 + 1e-9):
            raise LimitError(
                f"{self._name}: range {settings.range_m:g} m exceeds "
                f"the probe's {self._range_m:g} m"
            )
        if settings.averaging != 1:
            raise LimitError(
                f"{self._name}: averaging is set on the controller, not over RS-485; allowed: 1"
            )
        self._settings = SensorSettings(settings.rate_hz, self._range_m, 1)
        return self._settings

    def zero(self) -> None:
        """Take the newest in-range value as 0 m."""
        deadline = time.monotonic() + self._stall_timeout_s
        while time.monotonic() < deadline:
            if self._streaming:
                assert self._assembler is not None
                self._poll_into_stream()
                if self._assembler.zero():
                    self._offset_m = self._assembler.offset_m
                    return
            else:
                reply = self._poll()
                if reply is not None:
                    probe = self._new_assembler()
                    probe.add_values(0, reply.raw)
                    if probe.zero():
                        self._offset_m = probe.offset_m
                        return
            time.sleep(_IDLE_POLL_S)
        raise DriverError(
            f"{self._name}: no in-range value to zero on within {self._stall_timeout_s:g} s"
        )

    def start(self) -> None:
        """Poll once: values up to now are old; index 0 is the next value measured."""
        if self._streaming:
            raise DriverError(f"{self._name}: already streaming")
        if self._settings is None:
            raise DriverError(f"{self._name}: start before configure")
        reply = self._poll_until_answered()
        self._newest = reply.newest_counter
        self._index0_counter = self._newest + 1
        self._assembler = self._new_assembler()
        self._streaming = True

    def read(self, timeout_s: float) -> SampleBlock:
        assembler = self._assembler
        if assembler is None:
            raise DriverError(f"{self._name}: read before start")
        deadline = time.monotonic() + timeout_s
        while self._streaming:
            self._poll_into_stream()
            if assembler.pending:
                break
            quiet_s = time.monotonic() - self._last_reply_s
            if quiet_s > self._stall_timeout_s:
                raise DriverError(
                    f"{self._name}: no valid reply for {quiet_s:.2f} s "
                    f"(stall timeout {self._stall_timeout_s:g} s)"
                )
            if time.monotonic() >= deadline:
                break
            time.sleep(min(_IDLE_POLL_S, max(0.0, deadline - time.monotonic())))
        return assembler.pop()

    def stop(self) -> None:
        """One last poll for the values measured up to now, then stop polling."""
        if self._streaming:
            try:
                self._poll_into_stream()
            finally:
                self._streaming = False

    def close(self) -> None:
        self._streaming = False
        port, self._serial = self._serial, None
        if port is not None:
            port.close()

    def _new_assembler(self) -> BlockAssembler:
        dt_s = 1 / self._settings.rate_hz if self._settings else 1.0
        return BlockAssembler(
            dt_s, self._range_m, telegram.FULL_SCALE_RAW, OUT_OF_RANGE_RAW, self._offset_m
        )

    def _poll_into_stream(self) -> None:
        """Poll; put the new values (and MISSING for lost ones) into the assembler."""
        assert self._assembler is not None and self._settings is not None
        previous_s = self._last_reply_s
        reply = self._poll()
        if reply is None:
            return
        newest = reply.newest_counter
        step = (newest - self._newest) % telegram.COUNTER_MODULUS
        # The counter wraps every 65536 values: the time since the last reply says how often.
        expected = (self._last_reply_s - previous_s) * self._settings.rate_hz
        step += telegram.COUNTER_MODULUS * max(
            0, round((expected - step) / telegram.COUNTER_MODULUS)
        )
        fresh = reply.raw[reply.raw.size - min(reply.raw.size, step) :]
        first_index = self._newest + step - fresh.size + 1 - self._index0_counter
        self._assembler.add_missing(self._newest + 1 - self._index0_counter, step - fresh.size)
        self._assembler.add_values(first_index, fresh)
        self._newest += step

    def _poll_until_answered(self) -> telegram.PollReply:
        deadline = time.monotonic() + self._stall_timeout_s
        while time.monotonic() < deadline:
            reply = self._poll()
            if reply is not None:
                return reply
        raise DriverError(f"{self._name}: no valid reply within {self._stall_timeout_s:g} s")

    def _poll(self) -> telegram.PollReply | None:
        """A reply to a request; None if no intact one came in time.

        Any intact reply will do, even a late one to an earlier request: its counter says
        which values are new. So bytes already received are looked at first, and a reply
        still arriving is let finish before the next request goes on the half-duplex bus.
        """
        port = self._serial
        if port is None:
            raise DriverError(f"{self._name}: closed")
        try:
            reply = self._receive(port, deadline=0.0)
            if reply is None and self._framer.pending:
                reply = self._receive(port, time.monotonic() + self._reply_timeout_s)
            if reply is None:
                port.write(self._request)
                reply = self._receive(port, time.monotonic() + self._reply_timeout_s)
        except _PORT_ERRORS as e:  # pyserial's SerialException is an OSError
            raise DriverError(f"{self._name}: {type(e).__name__}: {e}") from None
        if reply is not None:
            self._last_reply_s = time.monotonic()
        return reply

    def _receive(self, port: Any, deadline: float) -> telegram.PollReply | None:
        """The next intact reply from bytes here or arriving by ``deadline``."""
        rejected = self._framer.rejected
        while True:
            reply = self._framer.next_reply()
            if reply is not None:
                return reply
            damaged = self._framer.rejected > rejected and not self._framer.pending
            waiting = port.in_waiting
            if damaged or (not waiting and time.monotonic() >= deadline):
                return None
            self._framer.feed(port.read(max(1, waiting)))


def _open(port: str, name: str) -> Any:
    try:
        import serial
    except ImportError:
        raise DriverUnavailable("pyserial is not installed: pip install pyserial") from None
    try:
        return serial.serial_for_url(
            port,
            baudrate=BAUD_RATE,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_EVEN,
            stopbits=serial.STOPBITS_ONE,
            timeout=_READ_SLICE_S,
        )
    except (serial.SerialException, ValueError, OSError) as e:
        raise DriverError(f"{name}: cannot open: {e}") from None
