"""The simulated capaNCDT: the `DisplacementSensor` interface on the SimBench clock."""

from __future__ import annotations

import numpy as np

from drivers.errors import DriverError, LimitError
from drivers.interfaces import DisplacementSensor
from drivers.types import DeviceInfo, SampleBlock, SensorLimits, SensorSettings
from sim_backend.bench import SimBench

NAME = "simulated capaNCDT"


class SimSensor(DisplacementSensor):
    """Each `read` lets one block of virtual time pass on the bench, then returns its samples."""

    def __init__(self, bench: SimBench, model_name: str, sync_on_ao: bool = True) -> None:
        self._bench, self._model_name, self._sync_on_ao = bench, model_name, sync_on_ao

    @property
    def info(self) -> DeviceInfo:
        return DeviceInfo("displacement-sensor", "sim", f"{self._model_name} (simulated)")

    @property
    def limits(self) -> SensorLimits:
        m = self._bench.sensor_model
        return SensorLimits(m.range_m, m.resolution_m, max_rate_hz=m.rate_hz)

    def configure(self, settings: SensorSettings) -> SensorSettings:
        m = self._bench.sensor_model
        if settings.rate_hz != m.rate_hz or settings.range_m != m.range_m:
            raise LimitError(
                f"{NAME}: configured for {m.rate_hz:g} Hz and {m.range_m:g} m range "
                f"(sensor.rate_hz, sensor.range_m); asked {settings.rate_hz:g} Hz, "
                f"{settings.range_m:g} m"
            )
        if settings.averaging != 1:
            raise LimitError(f"{NAME}: averaging {settings.averaging}; the simulation does 1")
        return settings

    def zero(self) -> None:
        state = self._bench.sensor
        state.offset_m = state.last_reading_m

    def start(self) -> None:
        self._bench.sensor.arm(self._sync_on_ao, self._bench.tick)
        if not self._sync_on_ao:
            self._bench.sensor.trigger(self._bench.tick)

    def read(self, timeout_s: float) -> SampleBlock:
        state = self._bench.sensor
        if not state.armed:
            raise DriverError(f"{NAME}: read before start")
        if not state.blocks:
            self._bench.advance(self._bench.read_block_ticks)
        return self._collect()

    def _collect(self) -> SampleBlock:
        bench = self._bench
        state = bench.sensor
        dt_s = state.decimation / bench.rate_hz
        parts = state.blocks
        state.blocks = []
        if len(parts) == 1:  # as a read usually finds them: one block, nothing to join
            first, displacement, status, raw = parts[0]
        else:
            first = parts[0][0] if parts else state.next_index
            displacement = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0)
            status = np.concatenate([p[2] for p in parts]) if parts else np.zeros(0, np.uint8)
            raw = np.concatenate([p[3] for p in parts]) if parts else np.zeros(0, np.int32)
        # sample k is taken at the end of tick k·decimation after the trigger
        return SampleBlock(first * dt_s + 1 / bench.rate_hz, dt_s, first, displacement, status, raw)

    def stop(self) -> None:
        self._bench.sensor.armed = False

    def close(self) -> None:
        self.stop()
