"""capaNCDT 61x4 RS-485 telegrams (230400 baud, 8E1, half duplex), pure.

The master polls; the sensor answers with the values measured since the last poll::

    request  10 DA SA 4C FCS 16                  DA sensor (default 0x7E), SA master (0x01)
    reply    68 LE LE 68 DA SA 08 <data> FCS 16  DA master, SA sensor, LE = 3 + len(data)
    data     u16 counter, u8 count m (<= 20 newest values), filler byte, m x int32 LE

FCS is the sum of DA, SA, FC and data, modulo 256. A value of 0xF00000 is 100 % of the
measuring range. Taken here (confirm on the unit): the counter is that of the newest value in
the reply, and the values come oldest first.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from drivers.errors import ProtocolError

SD_FIXED = 0x10  # telegram without data
SD_VARIABLE = 0x68  # telegram with data
ED = 0x16
FC_REQUEST_DATA = 0x4C
FC_RESPONSE_DATA = 0x08
SENSOR_ADDRESS = 0x7E  # factory default, 126
MASTER_ADDRESS = 0x01
MAX_VALUES = 20  # the sensor keeps the newest 20 values between polls
FULL_SCALE_RAW = 0xF00000  # raw value of 100 % of the measuring range
COUNTER_MODULUS = 1 << 16
COUNTER_OF_NEWEST = True  # the counter belongs to the newest value (False: the oldest)
REQUEST_BYTES = 6
_PREFIX = struct.Struct("<HBB")  # counter, count m, filler
_MIN_LE = 3 + _PREFIX.size
_MAX_LE = _MIN_LE + 4 * MAX_VALUES


@dataclass(frozen=True, eq=False)
class PollReply:
    counter: int  # u16, see COUNTER_OF_NEWEST
    raw: np.ndarray  # int32 values, oldest first
    filler: int = 0

    @property
    def newest_counter(self) -> int:
        """Counter of the newest value in this reply (of the one before it when m = 0)."""
        if COUNTER_OF_NEWEST or self.raw.size == 0:
            return self.counter
        return (self.counter + self.raw.size - 1) % COUNTER_MODULUS


def checksum(data: bytes | bytearray) -> int:
    return sum(data) & 0xFF


def encode_request(sensor: int = SENSOR_ADDRESS, master: int = MASTER_ADDRESS) -> bytes:
    """``10 7E 01 4C CB 16`` for the default addresses."""
    body = bytes((sensor, master, FC_REQUEST_DATA))
    return bytes((SD_FIXED, *body, checksum(body), ED))


def decode_request(frame: bytes | bytearray) -> tuple[int, int]:
    """A data request → (sensor address, master address); ProtocolError otherwise."""
    if len(frame) != REQUEST_BYTES:
        raise ProtocolError(f"a request has {REQUEST_BYTES} bytes, got {len(frame)}")
    sd, sensor, master, fc, fcs, ed = frame
    if sd != SD_FIXED or ed != ED or fc != FC_REQUEST_DATA:
        raise ProtocolError(f"not a data request: {bytes(frame).hex(' ')}")
    if fcs != checksum(frame[1:4]):
        raise ProtocolError(f"request checksum {fcs:#04x}, expected {checksum(frame[1:4]):#04x}")
    return sensor, master


def encode_reply(
    counter: int,
    raw: np.ndarray,
    sensor: int = SENSOR_ADDRESS,
    master: int = MASTER_ADDRESS,
    filler: int = 0,
) -> bytes:
    """What the sensor answers to a poll; ``raw`` oldest first, at most 20 values."""
    values = np.asarray(raw, dtype="<i4").ravel()
    if values.size > MAX_VALUES:
        raise ValueError(f"a reply holds at most {MAX_VALUES} values, got {values.size}")
    data = _PREFIX.pack(counter % COUNTER_MODULUS, values.size, filler) + values.tobytes()
    body = bytes((master, sensor, FC_RESPONSE_DATA)) + data
    return (
        bytes((SD_VARIABLE, len(body), len(body), SD_VARIABLE)) + body + bytes((checksum(body), ED))
    )


def reply_length(head: bytes | bytearray) -> int:
    """Total bytes of the reply that starts with these 4 bytes; ProtocolError if none does."""
    if len(head) < 4:
        raise ProtocolError(f"a reply header needs 4 bytes, got {len(head)}")
    sd, length, length_again, sd_again = head[:4]
    if sd != SD_VARIABLE or sd_again != SD_VARIABLE or length != length_again:
        raise ProtocolError(f"not a reply header: {bytes(head[:4]).hex(' ')}")
    if not _MIN_LE <= length <= _MAX_LE or (length - _MIN_LE) % 4:
        raise ProtocolError(f"reply length {length} is not 7 + 4 m with m <= {MAX_VALUES}")
    return length + 6


def decode_reply(
    frame: bytes | bytearray, sensor: int = SENSOR_ADDRESS, master: int = MASTER_ADDRESS
) -> PollReply:
    """Check every byte of one reply telegram and return its contents."""
    total = reply_length(frame)
    if len(frame) != total:
        raise ProtocolError(f"reply of {len(frame)} bytes, its header says {total}")
    body, fcs, ed = frame[4:-2], frame[-2], frame[-1]
    if ed != ED:
        raise ProtocolError(f"reply end delimiter {ed:#04x}, expected {ED:#04x}")
    if fcs != checksum(body):
        raise ProtocolError(f"reply checksum {fcs:#04x}, expected {checksum(body):#04x}")
    if (body[0], body[1], body[2]) != (master, sensor, FC_RESPONSE_DATA):
        raise ProtocolError(
            f"reply addressed {body[1]:#04x} → {body[0]:#04x} with function {body[2]:#04x}, "
            f"expected {sensor:#04x} → {master:#04x} with {FC_RESPONSE_DATA:#04x}"
        )
    counter, count, filler = _PREFIX.unpack_from(body, 3)
    values = body[3 + _PREFIX.size :]
    if 4 * count != len(values):
        raise ProtocolError(f"reply announces {count} values but carries {len(values) // 4}")
    return PollReply(counter, np.frombuffer(bytes(values), dtype="<i4").astype(np.int32), filler)


class ReplyFramer:
    """Finds intact replies in received bytes, split anywhere.

    Noise, an echo of the request and damaged replies (truncated, failing the checksum) are
    skipped: scanning goes on one byte after the start of anything that did not decode, so a
    reply cut short does not take the one after it down too.
    """

    def __init__(self, sensor: int = SENSOR_ADDRESS, master: int = MASTER_ADDRESS) -> None:
        self._sensor, self._master = sensor, master
        self._buffer = bytearray()
        self.skipped_bytes = 0
        self.rejected = 0  # replies whose header was right but not the rest

    @property
    def pending(self) -> bool:
        """Bytes have come that may begin a reply."""
        return bool(self._buffer)

    def feed(self, chunk: bytes) -> None:
        self._buffer += chunk

    def next_reply(self) -> PollReply | None:
        """The next intact reply in the bytes fed so far, or None until more come."""
        while True:
            start = self._buffer.find(SD_VARIABLE)
            self._drop(len(self._buffer) if start < 0 else start)
            if len(self._buffer) < 4:
                return None
            try:
                total = reply_length(self._buffer)
            except ProtocolError:
                self._drop(1)
                continue
            if len(self._buffer) < total:
                return None
            try:
                reply = decode_reply(self._buffer[:total], self._sensor, self._master)
            except ProtocolError:
                self.rejected += 1
                self._drop(1)
                continue
            del self._buffer[:total]
            return reply

    def _drop(self, count: int) -> None:
        del self._buffer[:count]
        self.skipped_bytes += count
