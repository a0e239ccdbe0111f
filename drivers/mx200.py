"""The PiezoDrive MX200 amplifier: analog only, known by its configuration.

No datasheet was at hand (HARDWARE.md): the MX200 is treated as a voltage amplifier with a BNC
input and no digital interface, so this driver holds its configured gain, ranges, current
limits and load, which preflight and the guard use. ``enable``/``disable`` record the
operator's intent; the engine holds the DAQ at 0 V when disabled. Wiring the MX200's shutdown
input or fault output to DIO lines is not supported yet: a config that names them is refused
(see labrig.rig), rather than silently ignored.
"""

from __future__ import annotations

from drivers.errors import DeviceFault
from drivers.interfaces import Amplifier
from drivers.types import AmplifierSpec, DeviceInfo


class MX200(Amplifier):
    def __init__(self, spec: AmplifierSpec) -> None:
        self._spec = spec
        self._enabled = False
        self._fault: str | None = None

    @property
    def info(self) -> DeviceInfo:
        return DeviceInfo("amplifier", "mx200", "PiezoDrive MX200 (as configured)")

    @property
    def spec(self) -> AmplifierSpec:
        return self._spec

    def enable(self) -> None:
        if self._fault:
            raise DeviceFault(f"MX200: {self._fault}")
        self._enabled = True

    def disable(self) -> None:
        self._enabled = False

    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def fault(self) -> str | None:
        return self._fault

    def close(self) -> None:
        self.disable()
