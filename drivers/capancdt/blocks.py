"""Turn one channel's decoded counts, by sample index, into `SampleBlock`s in metres."""

from __future__ import annotations

import numpy as np

from drivers.types import SampleBlock, SampleStatus


class BlockAssembler:
    """Collects samples by index and hands them out as SampleBlocks on the run's timebase.

    Sample i was taken at i * ``dt_s`` (index 0 = t 0). An index skipped between two adds is
    MISSING; an index added twice keeps its first value. A raw value at or beyond
    ``out_of_range_raw`` (low, high) is flagged OUT_OF_RANGE. ``offset_m`` is subtracted from
    every value added after it is set (the software zero).
    """

    def __init__(
        self,
        dt_s: float,
        range_m: float,
        full_scale_raw: int,
        out_of_range_raw: tuple[int, int],
        offset_m: float = 0.0,
    ) -> None:
        self.dt_s = dt_s
        self.offset_m = offset_m
        self._m_per_count = range_m / full_scale_raw
        self._low_raw, self._high_raw = out_of_range_raw
        self._first_index = 0  # of the samples held
        self._next_index = 0  # the index the next sample added gets
        self._values: list[np.ndarray] = []
        self._status: list[np.ndarray] = []
        self._raw: list[np.ndarray] = []
        self.last_valid_m: float | None = None  # newest in-range value, before the offset

    @property
    def next_index(self) -> int:
        return self._next_index

    @property
    def pending(self) -> int:
        """Samples held, not yet handed out."""
        return self._next_index - self._first_index

    def metres(self, raw: np.ndarray) -> np.ndarray:
        """Counts → metres, before any offset."""
        return np.asarray(raw, dtype=np.float64) * self._m_per_count

    def in_range(self, raw: np.ndarray) -> np.ndarray:
        return (raw > self._low_raw) & (raw < self._high_raw)

    def add_values(self, first_index: int, raw: np.ndarray) -> None:
        raw = np.asarray(raw, dtype=np.int32)[max(0, self._next_index - first_index) :]
        first_index = max(first_index, self._next_index)
        if first_index > self._next_index:
            self.add_missing(self._next_index, first_index - self._next_index)
        if raw.size == 0:
            return
        metres = self.metres(raw)
        ok = self.in_range(raw)
        if ok.any():
            self.last_valid_m = float(metres[ok][-1])
        status = np.where(ok, SampleStatus.VALID, SampleStatus.OUT_OF_RANGE).astype(np.uint8)
        self._append(metres - self.offset_m, status, raw)

    def add_missing(self, first_index: int, count: int) -> None:
        count = first_index + count - self._next_index  # what is not held yet, gap included
        if count > 0:
            self._append(
                np.full(count, np.nan),
                np.full(count, SampleStatus.MISSING, dtype=np.uint8),
                np.zeros(count, dtype=np.int32),
            )

    def zero(self) -> bool:
        """Make the newest in-range value read 0 m from now on; False if there is none yet."""
        if self.last_valid_m is None:
            return False
        self.offset_m = self.last_valid_m
        return True

    def pop(self) -> SampleBlock:
        """Everything held, as one block (possibly empty), and forget it."""

        def joined(parts: list[np.ndarray], dtype: type) -> np.ndarray:
            return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)

        block = SampleBlock(
            t0_s=self._first_index * self.dt_s,
            dt_s=self.dt_s,
            first_index=self._first_index,
            displacement_m=joined(self._values, np.float64),
            status=joined(self._status, np.uint8),
            raw=joined(self._raw, np.int32),
        )
        self._values, self._status, self._raw = [], [], []
        self._first_index = self._next_index
        return block

    def _append(self, metres: np.ndarray, status: np.ndarray, raw: np.ndarray) -> None:
        self._values.append(metres)
        self._status.append(status)
        self._raw.append(raw)
        self._next_index += int(metres.size)
