"""The simulated MX200's enable and fault lines, as digital lines of the NI gRPC emulator.

`BenchDio` is the emulator's `DioLines` over a `SimBench`. The line wired to the amplifier's
enable input switches the bench amplifier on and off (off, the amplifier model outputs 0 V
whatever its input); the line wired to its fault output reads the bench amplifier's fault
(an over-current shutdown, say). Polarities are the rig config's (``amplifier.*_active_high``).
Any other line is unwired: it reads what it was last driven to, else high.

Before anything drives it, a line floats high (the card's pull-up, assumed: confirm on the
unit), so with an active-low enable the amplifier starts disabled until the driver enables it.
"""

from __future__ import annotations

from sim_backend.bench import SimBench

FLOATING_HIGH = True  # an undriven line reads high


class BenchDio:
    def __init__(
        self,
        bench: SimBench,
        *,
        enable_line: str | None = None,
        fault_line: str | None = None,
        enable_active_high: bool = False,
        fault_active_high: bool = False,
    ) -> None:
        self.bench = bench
        self._enable = _key(enable_line) if enable_line else None
        self._fault = _key(fault_line) if fault_line else None
        self._enable_active_high = enable_active_high
        self._fault_active_high = fault_active_high
        self.driven: dict[str, bool] = {}  # line (lower case) → level last driven
        if self._enable:
            self.bench.amp.enabled = enable_active_high == FLOATING_HIGH

    def drive(self, line: str, high: bool) -> None:
        self.driven[_key(line)] = high
        if _key(line) == self._enable:
            self.bench.amp.enabled = high == self._enable_active_high
            self.bench.amp.enables += self.bench.amp.enabled

    def level(self, line: str) -> bool:
        if _key(line) == self._fault:
            return bool(self.bench.amp.fault) == self._fault_active_high
        return self.driven.get(_key(line), FLOATING_HIGH)


def _key(line: str) -> str:
    """ "/Dev1/port0/line0" and "dev1/port0/line0" are one line."""
    return line.strip().strip("/").lower()
