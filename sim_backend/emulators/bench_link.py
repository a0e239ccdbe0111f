"""The simulated bench as the hardware behind the emulators.

`BenchLink` is the AO sink and AI source of the NI gRPC emulator and the displacement source
of the capaNCDT emulators, all over one `SimBench`: the samples the emulated DAC outputs
drive the physics, and the emulated sensors measure the rotor it moves. The bench's clock
advances only as a sensor asks for data, exactly as with the in-process devices, so an
emulated run reports the same physics. Calls come from server threads: one lock serialises
them.
"""

from __future__ import annotations

import threading

import numpy as np

from drivers.types import OutputMode, OutputSetup
from sim_backend.bench import SimBench
from sim_backend.devices import SimAnalogOutput, SimSensor

ANALOG_FULL_SCALE_V = 10.0  # the capaNCDT's analog output spans 0..10 V over its range


class BenchLink:
    def __init__(self, bench: SimBench) -> None:
        self.bench = bench
        self._ao = SimAnalogOutput(bench)
        self._sensor = SimSensor(bench, "capaNCDT", sync_on_ao=True)
        self._lock = threading.Lock()
        self._pending: list[np.ndarray] = []  # sensor readings [m, absolute] not yet taken
        self._history: list[np.ndarray] = []  # every reading so far, for displacement_m
        self._sensing = False
        self._started = False

    # --- the NI gRPC emulator's AoSink -----------------------------------------------------

    def start(self, task: str, channels: tuple[str, ...], rate_hz: float, repeat: bool) -> None:
        with self._lock:
            names = tuple(c.split("/")[-1] for c in channels)
            self._ao.configure(OutputSetup(names, rate_hz, OutputMode.CONTINUOUS,
                                           regeneration=repeat))  # fmt: skip
            self._arm_sensor()
            self._started = False

    def write(
        self, task: str, channels: tuple[str, ...], rate_hz: float, samples_v: np.ndarray
    ) -> None:
        with self._lock:
            self._ao.write(samples_v)
            if not self._started:  # the emulator hands samples over at start: go
                self._ao.start()
                self._started = True

    def stop(self, task: str) -> None:
        with self._lock:
            self._ao.stop()

    def generated(self, task: str) -> int:
        with self._lock:
            return self._ao.samples_generated

    # --- the NI gRPC emulator's AiSource (the capaNCDT analog output on an AI card) ---------

    def read(self, task: str, channels: tuple[str, ...], rate_hz: float, n: int) -> np.ndarray:
        with self._lock:
            readings = self._take(n)
        volts = readings / self.bench.sensor_model.range_m * ANALOG_FULL_SCALE_V
        return np.repeat(volts[None, :], len(channels), axis=0)

    # --- the capaNCDT emulators' DisplacementSource -----------------------------------------
    # Their streams are free-running (t from the emulator's own start), so their times are
    # not yet aligned with the drive's start trigger; rigs do not build capaNCDT backends yet.

    def displacement_m(self, t_s: np.ndarray) -> np.ndarray:
        """The sensor's reading at each of ``t_s``: the bench's own samples, nearest in time."""
        with self._lock:
            self._arm_sensor()
            dt_s = self.bench.sensor.decimation / self.bench.rate_hz
            wanted = int(np.ceil(float(np.max(t_s, initial=0.0)) / dt_s)) + 1
            have = sum(p.size for p in self._history)
            if wanted > have:
                self._history.append(self._take(wanted - have))
            samples = np.concatenate(self._history)
            picks = np.clip(np.round(np.asarray(t_s) / dt_s).astype(int), 0, samples.size - 1)
            return samples[picks]

    # --- the bench's sensor, as absolute readings in metres ---------------------------------

    def _arm_sensor(self) -> None:
        if not self._sensing:
            self._sensor.start()
            self._sensing, self._history = True, []

    def _take(self, n: int) -> np.ndarray:
        self._arm_sensor()
        if self.bench.sensor.start_tick < 0:
            # no drive has started yet: the sensor sees the rotor at rest, and waiting for
            # samples here would hold the lock the drive's start needs
            return np.full(n, self.bench.sensor.last_reading_m)
        while sum(p.size for p in self._pending) < n:
            block = self._sensor.read(timeout_s=1.0)
            self._pending.append(block.displacement_m + self.bench.sensor.offset_m)
        joined = np.concatenate(self._pending)
        self._pending = [joined[n:]]
        return joined[:n]
