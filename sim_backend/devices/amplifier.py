"""The simulated PiezoDrive MX200: the `Amplifier` interface on the SimBench."""

from __future__ import annotations

from drivers.interfaces import Amplifier
from drivers.types import AmplifierSpec, DeviceInfo
from sim_backend.bench import SimBench, require_no_fault


class SimAmplifier(Amplifier):
    def __init__(self, bench: SimBench) -> None:
        self._bench = bench

    @property
    def info(self) -> DeviceInfo:
        return DeviceInfo("amplifier", "sim", "PiezoDrive MX200 (simulated)")

    @property
    def spec(self) -> AmplifierSpec:
        return self._bench.amp.spec

    def enable(self) -> None:
        require_no_fault(self._bench.amp.fault, "simulated MX200")
        self._bench.amp.enabled = True
        self._bench.amp.enables += 1

    def disable(self) -> None:
        self._bench.amp.enabled = False

    @property
    def enabled(self) -> bool:
        return self._bench.amp.enabled

    @property
    def fault(self) -> str | None:
        return self._bench.amp.fault

    def close(self) -> None:
        self.disable()
