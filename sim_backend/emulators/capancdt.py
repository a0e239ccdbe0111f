"""What the capaNCDT emulators measure: a displacement source on a virtual timebase.

An emulator asks its source for the target displacement at the times of the samples it is
about to send. Those times come from the emulator's sample counter (t = counter steps since
the stream began × the sample period), never from the wall clock, so a source sees the same
times however fast or slow the emulator is paced. The simulated bench (SimBench) plugs in
here by implementing `DisplacementSource`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Protocol, Self

import numpy as np


class DisplacementSource(Protocol):
    """Target displacement in metres (0 at the probe face, the range at its far end)."""

    def displacement_m(self, t_s: np.ndarray) -> np.ndarray:
        """Displacement at the virtual times ``t_s`` (s, increasing); same shape, metres —
        or only the first values if the sensor stalled (no later one will come)."""
        ...


@dataclass(frozen=True)
class SineSource:
    """``mean_m + amplitude_m * sin(2π frequency_hz t)``."""

    mean_m: float
    amplitude_m: float
    frequency_hz: float

    def displacement_m(self, t_s: np.ndarray) -> np.ndarray:
        return self.mean_m + self.amplitude_m * np.sin(2 * np.pi * self.frequency_hz * t_s)


def raw_counts(displacement_m: np.ndarray, range_m: float, full_scale_raw: int) -> np.ndarray:
    """Metres → the sensor's integer counts, saturating like the sensor at 0 and 0xFFFFFF."""
    counts = np.rint(np.asarray(displacement_m, dtype=np.float64) / range_m * full_scale_raw)
    return np.clip(np.nan_to_num(counts, nan=0.0), 0, 0xFFFFFF).astype(np.int32)


class ClosedOnExit(ABC):
    """An emulator serving on its own threads until `close`; ``with`` closes it."""

    @abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
