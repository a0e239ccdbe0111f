"""capaNCDT 6200 measurement stream (TCP data port, default 10001): packets, pure.

A packet is a 32-byte little-endian header and M frames of one int32 per active channel::

    offset size  field
     0     4     preamble b"MEAS"
     4     4     order number (u32)
     8     4     serial number (u32)
    12     8     channel bit field (u64): two bits per channel, 01 = present, channel 1 lowest
    20     4     status (u32, not used by the controller)
    24     2+2   frame count M and bytes per frame, in the order `HeaderOrder` says
    28     4     measuring value counter of the first frame (u32)
    32     M*4N  frames, lowest channel first; values are 24 bit: µm = raw / 0xFFFFFF * range

The manual lists "frame number M / bytes per frame" (``count-size``); two public parsers read
them the other way round (``size-count``). Which one the unit sends, and whether the counter
counts frames or single channel values, are options: confirm on the unit.

`StreamDecoder` takes bytes as TCP delivers them (split anywhere) and yields `Frames` and
`Gap` runs indexed from the first packet of the connection. It never returns a value it
cannot vouch for:

- a packet is accepted only when the next packet's preamble follows right after it (or, at a
  quiet moment, `flush`, when nothing follows), and when no preamble lies inside it: this
  rejects truncated packets, inserted bytes and headers with a wrong length;
- a counter that does not continue the previous packet is believed only when the following
  packet continues it; then the frames between are a `Gap` (lost, never invented), else the
  odd packet was garbled and is dropped (its frames become part of the next gap).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Literal

import numpy as np

from drivers.errors import ProtocolError

HeaderOrder = Literal["count-size", "size-count"]
CounterUnit = Literal["frame", "value"]  # what one step of the counter is: confirm on the unit

PREAMBLE = b"MEAS"
HEADER_BYTES = 32
FULL_SCALE_RAW = 0xFFFFFF  # raw value of 100 % of the measuring range
COUNTER_MODULUS = 1 << 32
MAX_PAYLOAD_BYTES = 1 << 16  # sanity bound on one packet; a real one fits a TCP segment
DEFAULT_MAX_GAP_FRAMES = 1_000_000  # a longer confirmed jump means the timebase is lost
_SWAPPED_EVIDENCE = 3  # headers that decode only with the other order before we say so

_HEADER = struct.Struct("<4sIIQIHHI")
assert _HEADER.size == HEADER_BYTES


@dataclass(frozen=True)
class PacketHeader:
    order_number: int
    serial_number: int
    channel_mask: int
    status: int
    frame_count: int
    bytes_per_frame: int
    counter: int  # of the first frame

    @property
    def channels(self) -> tuple[int, ...]:
        """Channel numbers (1-based) present in each frame, in frame order."""
        return channels_from_mask(self.channel_mask)

    @property
    def payload_bytes(self) -> int:
        return self.frame_count * self.bytes_per_frame


@dataclass(frozen=True, eq=False)
class Frames:
    """Consecutive frames that arrived: raw[i, j] is sample first_index + i of channels[j]."""

    first_index: int
    channels: tuple[int, ...]
    raw: np.ndarray  # (frames, channels) int32

    def __len__(self) -> int:
        return int(self.raw.shape[0])


@dataclass(frozen=True)
class Gap:
    """Frames the counter says were sent but never arrived intact."""

    first_index: int
    count: int

    def __len__(self) -> int:
        return self.count


def channels_from_mask(mask: int) -> tuple[int, ...]:
    """Decode the 64-bit channel field; ProtocolError for a pair other than 00 or 01."""
    channels = []
    for slot in range(32):
        pair = (mask >> (2 * slot)) & 0b11
        if pair == 0b01:
            channels.append(slot + 1)
        elif pair:
            raise ProtocolError(
                f"channel field {mask:#018x}: bits {pair:02b} for channel {slot + 1} "
                "(allowed: 00 absent, 01 present)"
            )
    return tuple(channels)


def mask_from_channels(channels: tuple[int, ...]) -> int:
    mask = 0
    for channel in channels:
        if not 1 <= channel <= 32:
            raise ValueError(f"channel {channel} is outside 1..32")
        mask |= 0b01 << (2 * (channel - 1))
    return mask


def decode_header(
    data: bytes | bytearray, header_order: HeaderOrder = "count-size"
) -> PacketHeader:
    """Decode and check the first 32 bytes of ``data``; ProtocolError if they are no header."""
    if len(data) < HEADER_BYTES:
        raise ProtocolError(f"a packet header needs {HEADER_BYTES} bytes, got {len(data)}")
    preamble, order, serial, mask, status, first, second, counter = _HEADER.unpack_from(data)
    if preamble != PREAMBLE:
        raise ProtocolError(f"packet preamble {preamble!r}, expected {PREAMBLE!r}")
    count, size = (first, second) if header_order == "count-size" else (second, first)
    channels = channels_from_mask(mask)
    if not channels:
        raise ProtocolError("packet header names no channel")
    if size != 4 * len(channels):
        raise ProtocolError(
            f"packet header: {size} bytes per frame for {len(channels)} channel(s), "
            f"expected {4 * len(channels)}"
        )
    if not 1 <= count * size <= MAX_PAYLOAD_BYTES:
        raise ProtocolError(f"packet header: {count} frames is not a plausible packet")
    return PacketHeader(order, serial, mask, status, count, size, counter)


def encode_packet(
    counter: int,
    raw: np.ndarray,
    channels: tuple[int, ...] = (1,),
    *,
    order_number: int = 0,
    serial_number: int = 0,
    header_order: HeaderOrder = "count-size",
) -> bytes:
    """One packet of frames ``raw`` (frames, channels) — what the controller sends."""
    frames = np.asarray(raw, dtype="<i4").reshape(-1, len(channels))
    count, size = frames.shape[0], 4 * len(channels)
    first, second = (count, size) if header_order == "count-size" else (size, count)
    header = _HEADER.pack(
        PREAMBLE,
        order_number,
        serial_number,
        mask_from_channels(channels),
        0,
        first,
        second,
        counter % COUNTER_MODULUS,
    )
    return header + frames.tobytes()


@dataclass(frozen=True, eq=False)
class _Packet:
    header: PacketHeader
    raw: np.ndarray  # (frames, channels) int32


class StreamDecoder:
    """Incremental decoder of one data connection; see the module docstring for its rules.

    Index 0 is the first frame of the first packet whose counter is confirmed; its counter is
    ``base_counter``. ``counter_unit="value"`` means the counter advances by the number of
    channels per frame.
    """

    def __init__(
        self,
        header_order: HeaderOrder = "count-size",
        counter_unit: CounterUnit = "frame",
        max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES,
    ) -> None:
        self._order: HeaderOrder = header_order
        self._counter_unit: CounterUnit = counter_unit
        self._max_gap_frames = max_gap_frames
        self._buffer = bytearray()
        self._pos = 0  # start of the undecoded bytes in _buffer
        self._suspect: _Packet | None = None  # waiting for the next packet to confirm it
        self._expected_counter: int | None = None
        self._next_index = 0
        self._swapped_headers = 0
        self.base_counter: int | None = None
        self.header: PacketHeader | None = None  # of the last packet accepted
        self.accepted_packets = 0
        self.rejected_packets = 0  # well-formed headers whose packet could not be trusted
        self.skipped_bytes = 0  # bytes that belonged to no accepted packet

    def feed(self, chunk: bytes) -> list[Frames | Gap]:
        """Add bytes received; return the runs they complete, in index order."""
        self._buffer += chunk
        return self._decode(at_end=False)

    def flush(self) -> list[Frames | Gap]:
        """The stream is quiet: accept a complete packet at the end without a successor."""
        return self._decode(at_end=True)

    def _decode(self, at_end: bool) -> list[Frames | Gap]:
        runs: list[Frames | Gap] = []
        while (packet := self._next_packet(at_end)) is not None:
            runs += self._sequence(packet)
        del self._buffer[: self._pos]
        self._pos = 0
        return runs

    def _skip(self, count: int) -> None:
        self._pos += count
        self.skipped_bytes += count

    def _next_packet(self, at_end: bool) -> _Packet | None:
        buf = self._buffer
        while True:
            start = buf.find(PREAMBLE, self._pos)
            if start < 0:
                self._skip(len(buf) - self._pos - _partial_preamble(buf, self._pos))
                return None
            self._skip(start - self._pos)
            if len(buf) - start < HEADER_BYTES:
                return None
            try:
                header = decode_header(buf[start : start + HEADER_BYTES], self._order)
            except ProtocolError:
                self._note_bad_header(buf[start : start + HEADER_BYTES])
                self._skip(1)
                continue
            payload_start = start + HEADER_BYTES
            end = payload_start + header.payload_bytes
            # Another preamble inside the claimed payload: this packet was cut short.
            if buf.find(PREAMBLE, payload_start, min(end, len(buf))) >= 0:
                self._reject()
                continue
            if len(buf) < end:
                return None
            after = bytes(buf[end : end + len(PREAMBLE)])
            if not PREAMBLE.startswith(after):
                self._reject()
                continue
            if len(after) < len(PREAMBLE) and not at_end:
                return None  # wait for the next preamble to confirm where this packet ends
            raw = np.frombuffer(bytes(buf[payload_start:end]), dtype="<i4")
            self._pos = end
            return _Packet(header, raw.reshape(header.frame_count, -1).astype(np.int32))

    def _reject(self) -> None:
        self.rejected_packets += 1
        self._skip(1)

    def _note_bad_header(self, data: bytes | bytearray) -> None:
        other: HeaderOrder = "size-count" if self._order == "count-size" else "count-size"
        try:
            decode_header(data, other)
        except ProtocolError:
            return
        self._swapped_headers += 1
        if self._swapped_headers >= _SWAPPED_EVIDENCE and self.accepted_packets == 0:
            raise ProtocolError(
                f"packet headers decode only with header_order = {other!r} "
                f"(configured {self._order!r}): set header_order = {other!r}"
            )

    def _step(self, packet: _Packet) -> int:
        return packet.raw.shape[1] if self._counter_unit == "value" else 1

    def _after(self, packet: _Packet) -> int:
        """The counter the packet after this one should carry."""
        return (packet.header.counter + packet.raw.shape[0] * self._step(packet)) % COUNTER_MODULUS

    def _sequence(self, packet: _Packet) -> list[Frames | Gap]:
        if packet.header.counter == self._expected_counter:
            if self._suspect is not None:
                self.rejected_packets += 1  # an odd counter between two that agree: garbled
                self._suspect = None
            return [self._emit(packet)]
        suspect, self._suspect = self._suspect, packet
        if suspect is None:
            return []
        if self._after(suspect) != packet.header.counter:
            self.rejected_packets += 1  # not confirmed; the new packet waits in its place
            return []
        self._suspect = None
        runs: list[Frames | Gap] = []
        if self._expected_counter is None:
            self.base_counter = suspect.header.counter
        else:
            runs.append(self._gap_before(suspect))
        runs.append(self._emit(suspect))
        runs.append(self._emit(packet))
        return runs

    def _gap_before(self, packet: _Packet) -> Gap:
        assert self._expected_counter is not None
        jump = (packet.header.counter - self._expected_counter) % COUNTER_MODULUS
        step = self._step(packet)
        if jump >= COUNTER_MODULUS // 2:
            raise ProtocolError(
                f"measuring value counter went back from {self._expected_counter} to "
                f"{packet.header.counter}: the controller restarted its stream"
            )
        if jump % step or jump // step > self._max_gap_frames:
            raise ProtocolError(
                f"measuring value counter jumped from {self._expected_counter} to "
                f"{packet.header.counter}: more than {self._max_gap_frames} frames lost"
            )
        gap = Gap(self._next_index, jump // step)
        self._next_index += gap.count
        return gap

    def _emit(self, packet: _Packet) -> Frames:
        frames = Frames(self._next_index, packet.header.channels, packet.raw)
        self._next_index += len(frames)
        self._expected_counter = self._after(packet)
        self.header = packet.header
        self.accepted_packets += 1
        return frames


def _partial_preamble(buf: bytearray, pos: int) -> int:
    """Length of the longest tail of buf[pos:] that could begin a preamble."""
    for keep in range(min(len(PREAMBLE) - 1, len(buf) - pos), 0, -1):
        if PREAMBLE.startswith(buf[len(buf) - keep :]):
            return keep
    return 0
