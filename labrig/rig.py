"""A rig: the three devices a config names, built sim or real, and the safety preflight.

Nothing is output before `preflight` has passed: it checks the drive against the DAQ range
and resolution, the amplifier's ranges, slew and currents into the SPA capacitance, and the
SPA voltage limits, and refuses with the number, the limit and the parameter to change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivers.errors import ConfigError, LimitError
from drivers.guard import GuardedOutput, SpaLimits
from drivers.interfaces import Amplifier, AnalogOutput, DisplacementSensor
from drivers.types import AmplifierSpec
from labrig.config import RigConfig
from labrig.config.resolve import physics_params

MIN_DRIVE_CODES = 100  # fewer DAQ codes over the amplitude and the waveform is a staircase


@dataclass
class Rig:
    config: RigConfig
    output: AnalogOutput
    amplifier: Amplifier
    sensor: DisplacementSensor
    bench: object | None = None  # the SimBench when any device is simulated

    @property
    def safe_slew_v_per_s(self) -> float:
        """DAQ-side ramp rate to 0 V: half what the current limit allows at the SPA."""
        spec = self.amplifier.spec
        return 0.5 * spec.slew_limit_v_per_s / spec.gain_v_per_v

    def close(self) -> None:
        """Ramp to 0 V, disable the amplifier, release everything, whatever fails on the way."""
        try:
            self.output.drive_idle(self.safe_slew_v_per_s)
        finally:
            try:
                self.amplifier.disable()
            finally:
                self.output.close()
                self.sensor.close()
                self.amplifier.close()


def amplifier_spec(config: RigConfig) -> AmplifierSpec:
    a = config.amplifier
    return AmplifierSpec(
        gain_v_per_v=a.gain_v_per_v,
        input_min_v=a.input_min_v,
        input_max_v=a.input_max_v,
        output_min_v=a.output_min_v,
        output_max_v=a.output_max_v,
        peak_current_a=a.peak_current_a,
        rms_current_a=a.rms_current_a,
        load_capacitance_f=config.spa.capacitance_f,
        bandwidth_hz=a.bandwidth_hz,
    )


def guarded(output: AnalogOutput, config: RigConfig) -> GuardedOutput:
    """``output`` behind the SPA/amplifier guard of drivers.guard."""
    spa = SpaLimits(config.spa.min_v, config.spa.max_v)
    return GuardedOutput(output, amplifier_spec(config), spa, config.daq.drive_channels)


def build_rig(config: RigConfig) -> Rig:
    """Connect to (or simulate) every device of ``config``."""
    backends = (config.daq.backend, config.amplifier.backend, config.sensor.backend)
    if backends != ("sim", "sim", "sim"):
        raise ConfigError(
            f"rig {config.name!r}: backends {backends}: only fully simulated rigs can be built "
            "in this version (real drivers: see docs/bench-wiring.md when they land)"
        )
    from sim_backend.bench import SensorModel, SimBench
    from sim_backend.devices import SimAmplifier, SimAnalogOutput, SimSensor

    s = config.sensor
    model = SensorModel(
        output="digital" if "digital" in s.model.lower() else "analog",
        rate_hz=s.rate_hz,
        range_m=s.range_m,
        radius_m=s.radius_m,
        noise_m=s.noise_m,
        bandwidth_hz=s.bandwidth_hz,
    )
    bench = SimBench(
        physics_params(config.sim.preset, config.sim.physics),
        amplifier_spec(config),
        model,
        rate_hz=config.daq.rate_hz,
        drive_channel=config.daq.drive_channels[0],
        seed=config.sim.seed,
        realtime=config.sim.realtime,
    )
    return Rig(
        config,
        guarded(SimAnalogOutput(bench, config.daq.device), config),
        SimAmplifier(bench),
        SimSensor(bench, s.model, sync_on_ao=s.sync == "ao-start-trigger"),
        bench,
    )


@dataclass(frozen=True)
class Check:
    name: str
    value: float
    limit: float
    unit: str
    is_max: bool  # the limit is an upper bound (else a lower bound)
    advice: str  # which waveform parameter to change when violated

    @property
    def ok(self) -> bool:
        return self.value <= self.limit if self.is_max else self.value >= self.limit

    def __str__(self) -> str:
        bound = "<=" if self.is_max else ">="
        return (
            f"{self.name} {self.value:.4g} {self.unit} "
            f"({'ok' if self.ok else 'not allowed'}: must be {bound} {self.limit:.4g})"
        )


def preflight(
    config: RigConfig, spa_v: np.ndarray, rate_hz: float, max_rate_hz: float, lsb_v: float
) -> list[Check]:
    """Every limit the drive ``spa_v`` (volts at the SPA, one period or more) must respect."""
    from drivers.amplifier_model import predict

    spec = amplifier_spec(config)
    daq_v = spa_v / spec.gain_v_per_v
    current = predict(spec, daq_v, rate_hz)
    amp, spa = config.amplifier, config.spa
    codes = (float(daq_v.max()) - float(daq_v.min())) / lsb_v
    hi, lo = float(spa_v.max()), float(spa_v.min())
    return [
        Check("DAQ sample rate", rate_hz, max_rate_hz, "Hz", True, "daq.rate_hz"),
        Check(
            "DAQ output", float(daq_v.max()), min(10.0, amp.input_max_v), "V", True, "amplitude_v"
        ),
        Check(
            "DAQ output", float(daq_v.min()), max(-10.0, amp.input_min_v), "V", False, "amplitude_v"
        ),
        Check("DAQ codes over the drive", codes, MIN_DRIVE_CODES, "", False, "amplitude_v"),
        Check("amplifier output", hi, amp.output_max_v, "V", True, "amplitude_v"),
        Check("amplifier output", lo, amp.output_min_v, "V", False, "amplitude_v"),
        Check("SPA voltage", hi, spa.max_v, "V", True, "amplitude_v"),
        Check("SPA voltage", lo, spa.min_v, "V", False, "amplitude_v"),
        Check(
            "peak current at the steepest edge",
            current.peak_current_a,
            amp.peak_current_a,
            "A",
            True,
            "return_s (a slower return)",
        ),
        Check(
            "RMS current",
            current.rms_current_a,
            amp.rms_current_a,
            "A",
            True,
            "frequency_hz or amplitude_v",
        ),
    ]


def require_preflight(checks: list[Check]) -> None:
    """Raise `LimitError` naming the first violated limit and what to change."""
    for check in checks:
        if not check.ok:
            raise LimitError(f"preflight refused: {check}; change {check.advice}")
