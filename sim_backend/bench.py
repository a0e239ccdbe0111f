"""The simulated bench: one virtual clock through DAQ → amplifier → SPA → rotor → sensor.

`SimBench` owns the physics and the clock; the simulated devices (sim_backend.devices) are
thin views on it that implement the `drivers` interfaces. Time advances only when a device
asks for it — a sensor read (one block of `read_block_s`), waiting for a finite output to
finish, the ramp to 0 V — so a run takes as long as the CPU needs, or, with `realtime`,
is paced to the wall clock.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from drivers.errors import ConfigError, DeviceFault, LimitError
from drivers.guard import DriveLimits
from drivers.ni_products import PCI_6733
from drivers.types import AmplifierSpec, OutputLimits, OutputMode, OutputSetup, SampleStatus
from sim_backend.faults import NO_FAULTS, OVER_RANGE, FaultPlan
from sim_backend.filters import OnePoleLowPass, SlewLimiter
from sim_backend.physics import FrictionParams, Rotor, RotorState
from sim_backend.physics.spa import SpaResponse

_log = logging.getLogger(__name__)  # unconfigured, a warning still reaches stderr

REALTIME_SLACK_S = 0.1  # behind the wall clock by more than this, a paced bench re-anchors


@dataclass(frozen=True)
class SensorModel:
    """A capaNCDT as the bench sees it. ``analog``: its 0–10 V output read by a 16-bit ±10 V
    AI card; ``digital``: its 24-bit data stream."""

    output: Literal["analog", "digital"]
    rate_hz: float
    range_m: float
    radius_m: float  # where the sensing sheet sits on the rotor
    noise_m: float  # RMS, white, per sample
    bandwidth_hz: float

    @property
    def resolution_m(self) -> float:
        if self.output == "analog":  # 10 V span over the range, AI LSB = 20 V / 2^16
            return self.range_m / 10.0 * 20.0 / 2**16
        return self.range_m / 0xFFFFFF


class SimBench:
    def __init__(
        self,
        params: FrictionParams,
        amplifier: AmplifierSpec,
        sensor: SensorModel,
        *,
        rate_hz: float,
        drive_channel: str = "ao0",
        seed: int = 0,
        realtime: bool = False,
        read_block_s: float = 0.01,
        faults: FaultPlan = NO_FAULTS,
        drive_limits: DriveLimits | None = None,
    ) -> None:
        decimation = rate_hz / sensor.rate_hz
        if abs(decimation - round(decimation)) > 1e-9 or round(decimation) < 1:
            raise LimitError(
                f"simulated sensor: rate {sensor.rate_hz:g} Hz must divide the DAQ rate "
                f"{rate_hz:g} Hz (the bench has one clock)"
            )
        self.rate_hz = rate_hz
        self.amplifier_spec = amplifier
        self.sensor_model = sensor
        self.realtime = realtime
        self.read_block_ticks = max(1, round(read_block_s * rate_hz))
        self.tick = 0  # virtual time = tick / rate_hz
        self._wall_start_s = time.monotonic()
        self.rotor = Rotor(params, rate_hz)
        self.spa = SpaResponse(params, rate_hz)
        self.ao = _OutputState(PCI_6733.ao, drive_channel)  # the card's own limits
        self.amp = _AmplifierState(amplifier, rate_hz)
        self.sensor = _SensorState(sensor, round(decimation), rate_hz, seed, faults)
        self.faults = faults
        self._underflow_done = False
        self.drive_limits = drive_limits  # what the drive channel may ask (SPA, amplifier)
        self.spa_v = 0.0  # last voltage at the SPA, for monitors
        self.run_start: dict[str, float] = {}  # the state `start_run` saw, for the record
        self._rotor_state_file: Path | None = None  # see `keep_rotor_state`
        # what `_chain` reuses: the levels its loop carries (amplifier slew and low-pass,
        # sensor low-pass) and the sheet displacement it returns
        self._chain_levels = np.zeros(3)
        self._amp_levels, self._sensor_level = self._chain_levels[:2], self._chain_levels[2:]
        self._sheet_m = np.empty(0)
        _compile_kernels_once(self)

    @property
    def time_s(self) -> float:
        return self.tick / self.rate_hz

    def start_run(self, seed: int, run_number: int) -> dict[str, float]:
        """Give the next run its own noise, seeded by (seed, run number), and return the
        bench's state now — what `restore` needs to repeat the run exactly."""
        self.sensor.rng = np.random.default_rng([seed, run_number])
        self.run_start = {
            "run_number": run_number,
            "angle_rad": self.rotor.state.angle_rad,
            "sensor_offset_m": self.sensor.offset_m,
            "level_v": float(self.ao.hold_v[self.ao.drive_index]) if self.ao.setup else 0.0,
        }
        return self.run_start

    def restore(self, state: dict[str, float], seed: int) -> None:
        """Put a fresh bench at rest where a recorded run started (see `start_run`)."""
        level_v = float(state.get("level_v", 0.0))
        spa_v = float(
            np.clip(
                self.amplifier_spec.gain_v_per_v * level_v,
                self.amplifier_spec.output_min_v,
                self.amplifier_spec.output_max_v,
            )
        )
        params = self.rotor.params
        x_m = spa_v * params.stroke_m_per_v
        angle = float(state.get("angle_rad", 0.0))
        self.rotor = Rotor(params, self.rate_hz, RotorState(angle, 0.0, 0, x_m, x_m))
        self.spa = SpaResponse(params, self.rate_hz, spa_v)
        self.amp.slew.level = self.amp.low_pass.level = self.spa_v = spa_v
        self.ao.hold_v = np.full_like(self.ao.hold_v, level_v)
        self.sensor.low_pass.level = self.sensor_model.radius_m * angle
        self.sensor.offset_m = float(state.get("sensor_offset_m", self.sensor.offset_m))
        self.start_run(seed, int(state.get("run_number", 1)))

    def keep_rotor_state(self, path: Path) -> None:
        """Keep the rotor's angle in ``path`` between processes (`sim.rotor_state_file`), as a
        real rotor stays where it was left: start from the angle saved there (at rest, the SPA
        at 0 V), and save it at each release to 0 V (`rotor_at_rest`). No file: angle 0."""
        self._rotor_state_file = path
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return
        except OSError as exc:
            message = f"sim.rotor_state_file {path}: cannot read it: {exc.strerror}"
            raise ConfigError(message) from None
        try:
            angle_rad = float(json.loads(text)["angle_rad"])
            if not math.isfinite(angle_rad):
                raise ValueError
        except (ValueError, KeyError, TypeError):
            raise ConfigError(
                f"sim.rotor_state_file {path}: not a rotor state (expected JSON with a finite "
                '"angle_rad"); delete it to start the rotor at 0 rad'
            ) from None
        self.rotor = Rotor(self.rotor.params, self.rate_hz, RotorState(angle_rad))
        sheet_m = self.sensor_model.radius_m * angle_rad
        self.sensor.low_pass.level = sheet_m
        self.sensor.last_reading_m = self.sensor_model.range_m / 2 + sheet_m

    def rotor_at_rest(self) -> None:
        """The outputs are at 0 V: save the rotor's angle if `keep_rotor_state` was asked
        (written to a temporary file and renamed, so a reader never sees half of it). A save
        that fails is said, not raised: the release it follows did reach 0 V."""
        path = self._rotor_state_file
        if path is None:
            return
        state = {"angle_rad": self.rotor.state.angle_rad, "units": "rad"}
        temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            temporary.write_text(json.dumps(state), encoding="utf-8")
            temporary.replace(path)
        except OSError as exc:
            _log.warning("labrig: WARNING: sim.rotor_state_file %s: not saved: %s", path, exc)

    def set_physics(self, params: FrictionParams) -> None:
        """Change load, preload, ... between runs; the rotor keeps its angle and state."""
        self.rotor = Rotor(params, self.rate_hz, self.rotor.state)
        # the SPA rests at spa_v, its hysteresis and creep history kept
        self.spa = SpaResponse(params, self.rate_hz, self.spa_v, continues=self.spa)

    def advance(self, ticks: int) -> None:
        """Let ``ticks`` DAQ sample periods of virtual time pass through the whole chain."""
        self._inject_faults((self.tick + ticks) / self.rate_hz)
        daq_v = self.ao.take(ticks)
        self.sensor.observe(self._chain(daq_v[self.ao.drive_index]), self.tick)
        self.tick += ticks
        if self.realtime:
            ahead_s = self._wall_start_s + self.time_s - time.monotonic()
            if ahead_s > 0:
                time.sleep(ahead_s)
            elif ahead_s < -REALTIME_SLACK_S:
                # the bench sat idle (nobody asked for time): resume the pace from now
                # instead of racing to catch up
                self._wall_start_s = time.monotonic() - self.time_s

    def _chain(self, daq_v: np.ndarray) -> np.ndarray:
        """DAQ volts on the drive channel through amplifier, SPA, rotor and the sensor's
        bandwidth, in one compiled loop (`kernels.bench_chain`: the same numbers as
        `_AmplifierState.output`, `SpaResponse`, `Rotor.advance` and
        `_SensorState.front_end` in turn); returns the sensing sheet's displacement [m], in
        a buffer the next call overwrites."""
        amp, spec, sensor = self.amp, self.amp.spec, self.sensor
        levels = self._chain_levels
        levels[0], levels[1], levels[2] = amp.slew.level, amp.low_pass.level, sensor.low_pass.level
        rotor_state = self.rotor.loop_state()
        ticks = daq_v.shape[0]
        if self._sheet_m.size < ticks:
            self._sheet_m = np.empty(ticks)
        sheet_m = self._sheet_m[:ticks]
        limited, bad = _kernels.bench_chain(
            np.ascontiguousarray(daq_v, dtype=np.float64),
            (
                spec.gain_v_per_v,
                spec.output_min_v,
                spec.output_max_v,
                amp.enabled and not amp.fault,
                amp.slew.max_step,
                amp.low_pass.alpha,
            ),
            self._amp_levels,
            self.spa.kernel_args,
            self.spa.resonance_state,
            self.rotor.kernel_args,
            rotor_state,
            (self.sensor_model.radius_m, sensor.low_pass.alpha),
            self._sensor_level,
            sheet_m,
        )
        if bad >= 0:  # the DAQ's checks let no non-finite volts through
            raise DeviceFault(f"simulated bench: SPA displacement not finite at sample {bad}")
        amp.slew.level, amp.low_pass.level, sensor.low_pass.level = levels.tolist()
        amp.slew.limited_samples += limited
        self.rotor.take_state(rotor_state)
        if daq_v.size:
            self.spa_v = amp.low_pass.level
        return sheet_m

    def _inject_faults(self, until_s: float) -> None:
        """Start the DAQ and amplifier faults due before ``until_s`` (to within one advance)."""
        f = self.faults
        due = f.daq_underflow_at_s is not None and until_s > f.daq_underflow_at_s
        if due and not self._underflow_done and self.ao.running:
            self.ao.queue.clear()  # what was queued never reaches the card: it runs dry
            self._underflow_done = True
        at_s = f.amplifier_overcurrent_at_s
        if at_s is not None and until_s > at_s and self.amp.fault is None:
            self.amp.fault = "over-current shutdown: output current over the peak limit"


class _OutputState:
    """The NI-6733 model: quantised samples, a queue, finite/continuous/regeneration, hold."""

    def __init__(self, limits: OutputLimits, drive_channel: str) -> None:
        self.limits = limits
        self.drive_channel = drive_channel
        self.setup: OutputSetup | None = None
        self.hold_v = np.zeros(1)
        self.queue: deque[np.ndarray] = deque()
        self.regen_buffer: np.ndarray | None = None
        self.regen_pos = 0
        self.running = False
        self.generated = 0
        self.to_generate = 0  # finite tasks: samples still to output
        self.fault: str | None = None

    @property
    def drive_index(self) -> int:
        assert self.setup is not None
        return self.setup.channels.index(self.drive_channel)

    def quantise(self, block: np.ndarray) -> np.ndarray:
        lsb = self.limits.lsb_v
        codes = np.clip(
            np.round((block - self.limits.min_v) / lsb), 0, 2**self.limits.resolution_bits - 1
        )
        return codes * lsb + self.limits.min_v

    def queued(self) -> int:
        return sum(b.shape[1] for b in self.queue)

    def take(self, ticks: int) -> np.ndarray:
        """The volts on every channel for the next ``ticks`` sample periods (read only: a
        written block that covers them is handed over as it is)."""
        queue = self.queue
        if self.running and self.regen_buffer is None and queue and queue[0].shape[1] >= ticks > 0:
            # what the loop below does when the queue's head covers the ticks, without a list
            head = queue[0]
            chunk = head[:, :ticks]
            if ticks < head.shape[1]:
                queue[0] = head[:, ticks:]
            else:
                queue.popleft()
            self._took(chunk)
            return chunk
        chunks = []
        filled = 0
        while self.running and filled < ticks:
            if self.regen_buffer is not None:
                chunk = np.roll(self.regen_buffer, -self.regen_pos, axis=1)[:, : ticks - filled]
                self.regen_pos = (self.regen_pos + chunk.shape[1]) % self.regen_buffer.shape[1]
            elif self.queue:
                head = self.queue.popleft()
                chunk = head[:, : ticks - filled]
                if chunk.shape[1] < head.shape[1]:
                    self.queue.appendleft(head[:, chunk.shape[1] :])
            else:
                self._run_dry()
                break
            chunks.append(chunk)
            filled += chunk.shape[1]
            self._took(chunk)
        if filled == ticks and len(chunks) == 1:
            return chunks[0]
        out = np.empty((self.hold_v.size, ticks))
        at = 0
        for chunk in chunks:
            out[:, at : at + chunk.shape[1]] = chunk
            at += chunk.shape[1]
        out[:, filled:] = self.hold_v[:, None]  # then the card holds its last value
        return out

    def _took(self, chunk: np.ndarray) -> None:
        """``chunk`` was generated: count it, hold its last volts, end a finite task."""
        self.generated += chunk.shape[1]
        self.hold_v = chunk[:, -1].copy()
        if self.setup and self.setup.mode is OutputMode.FINITE:
            self.to_generate -= chunk.shape[1]
            if self.to_generate <= 0:
                self.running = False

    def _run_dry(self) -> None:
        self.running = False
        if self.setup and self.setup.mode is OutputMode.CONTINUOUS:
            self.fault = "AO underflow: the continuous task ran out of samples (not fed in time)"


class _AmplifierState:
    """The MX200 model: gain, output range, current-limited slew into the SPAs, bandwidth."""

    def __init__(self, spec: AmplifierSpec, rate_hz: float) -> None:
        self.spec = spec
        self.enabled = True
        self.enables = 0  # times the enable input was asserted: what energised the SPAs
        self.fault: str | None = None
        self.slew = SlewLimiter(spec.slew_limit_v_per_s, rate_hz)
        self.low_pass = OnePoleLowPass(spec.bandwidth_hz, rate_hz)

    def output(self, daq_v: np.ndarray) -> np.ndarray:
        target = np.clip(
            self.spec.gain_v_per_v * daq_v, self.spec.output_min_v, self.spec.output_max_v
        )
        if not self.enabled or self.fault:
            target = np.zeros_like(target)
        return self.low_pass(self.slew(target))


class _SensorState:
    """The capaNCDT model: sheet at radius r_s, bandwidth, sampling, noise, quantisation."""

    def __init__(
        self, model: SensorModel, decimation: int, rate_hz: float, seed: int, faults: FaultPlan
    ) -> None:
        self.model = model
        self.decimation = decimation
        self.rate_hz = rate_hz
        self.faults = faults
        self.rng = np.random.default_rng(seed)
        self.low_pass = OnePoleLowPass(model.bandwidth_hz, rate_hz)
        self.armed = False
        self.sync_on_ao = True
        self.start_tick = -1  # tick of sample 0; -1 while waiting for the trigger
        self.next_index = 0  # index of the next sample since the stream started
        # the target starts mid-range; the reading is absolute, as a capaNCDT's, until zero()
        self.offset_m = 0.0
        self.last_reading_m = model.range_m / 2
        self.blocks: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        self._noise = np.empty(0)  # the draws of a block, reused: only its readings are kept

    def arm(self, sync_on_ao: bool, now_tick: int) -> None:
        self.armed, self.sync_on_ao, self.next_index, self.blocks = True, sync_on_ao, 0, []
        self.start_tick = -1 if sync_on_ao else now_tick

    def trigger(self, tick: int) -> None:
        if self.armed and self.start_tick < 0:
            self.start_tick = tick

    def front_end(self, angle_rad: np.ndarray) -> np.ndarray:
        """The sensing sheet's displacement [m] through the sensor's bandwidth."""
        return self.low_pass(self.model.radius_m * angle_rad)

    def observe(self, sheet_m: np.ndarray, first_tick: int) -> None:
        """Sample, add noise to and quantise the sheet displacement (`front_end`'s) [m] of
        the ticks from ``first_tick``."""
        if not self.armed or self.start_tick < 0:
            if sheet_m.size:
                self.last_reading_m = self.model.range_m / 2 + float(sheet_m[-1])
            return
        # sample k is taken at the end of tick start_tick + k * decimation
        first_k = self.next_index
        ticks_end = first_tick + sheet_m.size
        last_k = (ticks_end - 1 - self.start_tick) // self.decimation
        if last_k < first_k:
            return
        f = self.faults
        first_pick = self.start_tick + first_k * self.decimation - first_tick
        count = last_k + 1 - first_k
        # the times of the samples only where a planned sensor fault needs them
        t_s = None
        if not (
            f.sensor_stall_at_s is None
            and f.sensor_out_of_range_at_s is None
            and f.sensor_dropout_at_s is None
        ):
            ticks = first_tick + first_pick + np.arange(count) * self.decimation
            t_s = (ticks + 1) / self.rate_hz
            count = f.stalled_from(t_s)
            t_s = t_s[:count]
            if not count:
                return
        beyond = _NOWHERE
        if t_s is not None:
            beyond = f.sensor_window(t_s, f.sensor_out_of_range_at_s, f.sensor_out_of_range_s)
        # the noise as rng.normal(0, noise_m, count) draws it: the same standard normals,
        # scaled in the loop, so a seeded run replays bit for bit
        if self._noise.size < count:
            self._noise = np.empty(count)
        noise = self.rng.standard_normal(out=self._noise[:count])
        raw, measured_m = np.empty(count, np.int32), np.empty(count)
        status = np.empty(count, np.uint8)
        m = self.model
        last_m = _kernels.sensor_block(
            sheet_m,
            first_pick,
            self.decimation,
            m.range_m / 2,
            m.noise_m,
            noise,
            beyond,
            OVER_RANGE * m.range_m,
            m.range_m,
            m.output == "analog",
            _OUT_OF_RANGE,
            _VALID,
            self.offset_m,
            raw,
            measured_m,
            status,
        )
        lost_last = False
        if t_s is not None:
            lost = f.sensor_window(t_s, f.sensor_dropout_at_s, f.sensor_dropout_s)
            status[lost] = SampleStatus.MISSING
            measured_m[lost], raw[lost] = np.nan, 0  # as the drivers report a lost frame
            lost_last = bool(lost[-1])
        if not lost_last:
            self.last_reading_m = last_m
        self.blocks.append((first_k, measured_m, status, raw))
        self.next_index = first_k + count


_NOWHERE = np.zeros(0, np.bool_)  # no sample over range
_OUT_OF_RANGE, _VALID = int(SampleStatus.OUT_OF_RANGE), int(SampleStatus.VALID)
_kernels_compiled = False
_kernels: Any = None  # sim_backend.kernels, imported (numba with it) by the first bench


def _compile_kernels_once(bench: SimBench) -> None:
    """Run the numba kernels once in this process, on a throwaway twin of the first bench:
    they compile (or load their disk cache, ~1 s cold) while a rig is built, not during the
    first run, where the watchdog and the sensor-stall check count wall time."""
    global _kernels_compiled, _kernels
    if _kernels_compiled:
        return
    from sim_backend import kernels

    _kernels, _kernels_compiled = kernels, True
    twin = SimBench(
        bench.rotor.params,
        bench.amplifier_spec,
        bench.sensor_model,
        rate_hz=bench.rate_hz,
        drive_channel=bench.ao.drive_channel,
    )
    twin.ao.setup = OutputSetup((bench.ao.drive_channel,), bench.rate_hz, OutputMode.CONTINUOUS)
    twin.sensor.arm(sync_on_ao=False, now_tick=0)
    twin.advance(twin.read_block_ticks)


def require_no_fault(fault: str | None, device: str) -> None:
    if fault:
        raise DeviceFault(f"{device}: {fault}")
