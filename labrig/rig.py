"""A rig: the three devices a config names, built sim or real, and the safety preflight.

Nothing is output before `preflight` has passed: it checks the drive against the DAQ range
and resolution, the amplifier's ranges, slew and currents into the SPA capacitance, and the
SPA voltage limits, and refuses with the number, the limit and the parameter to change.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TypeVar

import numpy as np

from drivers.amplifier_model import predict, staircase_step_v
from drivers.errors import LabrigError, LimitError, one_line
from drivers.guard import DriveLimits, GuardedOutput, SpaLimits
from drivers.interfaces import Amplifier, AnalogOutput, Device, DisplacementSensor
from drivers.ni_products import PCI_6733
from drivers.types import AmplifierSpec, SensorSettings
from labrig.config import RigConfig
from labrig.config.backends import AMPLIFIERS, DAQS, SENSORS
from labrig.config.resolve import physics_params
from labrig.run_state import SafeState
from labrig.safe_state import make_safe

if TYPE_CHECKING:
    from sim_backend.bench import SimBench
    from sim_backend.physics import FrictionParams

MIN_DRIVE_CODES = 100  # fewer DAQ codes over the amplitude and the waveform is a staircase


class Simulated(Protocol):
    """What only a simulated bench can do, as the engine and the recorder see it: each run
    its own repeatable noise, physics set per point, and a clock that may be virtual. A
    real rig has none (`Rig.simulated` is None); nothing else tells the two apart."""

    realtime: bool  # False: the bench's clock runs as fast as it is read
    run_start: dict[str, float]  # the state `start_run` saw, for the record

    def start_run(self, seed: int, run_number: int) -> dict[str, float]: ...
    def set_physics(self, params: FrictionParams) -> None: ...


@dataclass
class Rig:
    config: RigConfig
    output: AnalogOutput
    amplifier: Amplifier
    sensor: DisplacementSensor
    bench: SimBench | None = None  # when any device is simulated

    @property
    def simulated(self) -> Simulated | None:
        return self.bench

    @property
    def safe_slew_v_per_s(self) -> float:
        """The release's max slew at the DAQ, V/s (`AnalogOutput.drive_idle`'s argument):
        `ramp_slew_v_per_s` at the output's release rate."""
        return self.ramp_slew_v_per_s(self.output.release_rate_hz)

    def ramp_slew_v_per_s(self, rate_hz: float) -> float:
        """The fastest ramp at the DAQ, V/s, sampled at ``rate_hz``: as fast as the
        amplifier's current allows a staircase through its bandwidth
        (`drivers.amplifier_model.staircase_step_v`), and no step larger than
        ``safety.release_max_step_v`` (the drive's own return edge)."""
        spec = self.amplifier.spec
        current_step_v = staircase_step_v(spec, rate_hz, spec.peak_current_a)
        step_v = min(self.config.safety.release_max_step_v, current_step_v / spec.gain_v_per_v)
        return step_v * rate_hz

    def close(self) -> list[str]:
        """Make the bench safe (`labrig.safe_state.make_safe`), then release every device,
        whatever fails on the way.

        Returns what failed, one line each, for the caller to report — the safe state itself
        when its outputs are not confirmed at 0 V: a device that cannot be reached must not
        stop the others from being made safe.
        """
        safe, problems = self.shut_down()
        return [*problems, *([] if safe.at_zero else [str(safe)])]

    def shut_down(self) -> tuple[SafeState, list[str]]:
        """`close`, returning the safe state it confirmed and what failed (its problems
        included), for a caller whose last line and exit code say the safe state."""
        safe = make_safe(self)
        return safe, [
            *safe.problems,
            *_close_all(
                ("output", self.output), ("sensor", self.sensor), ("amplifier", self.amplifier)
            ),
        ]


def _close_all(*devices: tuple[str, Device]) -> list[str]:
    """Close every (kind, device), whatever one of them raises; what failed, one line each."""
    problems = []
    for kind, device in devices:
        try:
            device.close()
        except (LabrigError, OSError) as exc:
            problems.append(f"closing the {kind}: {one_line(exc)}")
    return problems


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


def drive_limits(config: RigConfig) -> DriveLimits:
    return DriveLimits(amplifier_spec(config), SpaLimits(config.spa.min_v, config.spa.max_v))


def guarded(output: AnalogOutput, config: RigConfig) -> GuardedOutput:
    """``output`` behind the SPA/amplifier guard of drivers.guard."""
    return GuardedOutput(output, drive_limits(config), config.daq.drive_channels)


def build_rig(config: RigConfig) -> Rig:
    """Connect to (or simulate) every device of ``config``, each built by its role's backend
    (`labrig.config.backends`); on failure, release what was made."""
    benches: list[SimBench] = []

    def bench() -> SimBench:  # the simulated bench, made for the first device that runs on it
        if not benches:
            benches.append(sim_bench(config))
        return benches[0]

    made: list[tuple[str, Device]] = []
    try:
        daq, amp, sen = config.daq, config.amplifier, config.sensor
        made_output = DAQS[daq.backend].build(config, daq.own, bench)
        output = guarded(_remember(made, "output", made_output), config)
        amplifier = _remember(
            made, "amplifier", AMPLIFIERS[amp.backend].build(config, amp.own, bench)
        )
        sensor = _remember(made, "sensor", SENSORS[sen.backend].build(config, sen.own, bench))
        sensor.configure(SensorSettings(sen.rate_hz, sen.range_m, sen.averaging))
    except BaseException as exc:  # nothing was output yet: close all, say what failed too
        for problem in _close_all(*reversed(made)):
            exc.add_note(problem)
        raise
    return Rig(config, output, amplifier, sensor, benches[0] if benches else None)


_D = TypeVar("_D", bound=Device)


def _remember(made: list[tuple[str, Device]], kind: str, device: _D) -> _D:
    made.append((kind, device))
    return device


def sim_bench(config: RigConfig, params: FrictionParams | None = None) -> SimBench:
    """The simulated bench a config describes (physics, amplifier, sensor model, seed);
    ``params`` replaces the config's physics (a replay uses the recorded ones); the bench
    keeps its rotor in `sim.rotor_state_file` between commands, unless it replays."""
    from sim_backend.bench import SensorModel, SimBench
    from sim_backend.faults import FaultPlan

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
        params or physics_params(config.sim.preset, config.sim.physics),
        amplifier_spec(config),
        model,
        rate_hz=config.daq.rate_hz,
        drive_channel=config.daq.drive_channels[0],
        seed=config.sim.seed,
        realtime=config.sim.realtime,
        faults=FaultPlan(**dataclasses.asdict(config.faults)),
        drive_limits=drive_limits(config),
    )
    if params is None and config.sim.rotor_state_file:  # one rotor across commands
        bench.keep_rotor_state(Path(config.sim.rotor_state_file))
    return bench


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
        unit = f" {self.unit}" if self.unit else ""
        verdict = "ok" if self.ok else "not allowed"
        limit = f"{bound} {self.limit:.4g}{unit}"
        return f"{self.name} {self.value:.4g}{unit} ({verdict}: must be {limit})"


def preflight(
    config: RigConfig,
    spa_v: np.ndarray,
    rate_hz: float,
    max_rate_hz: float,
    lsb_v: float,
    *,
    output_range_v: tuple[float, float] = (PCI_6733.ao.min_v, PCI_6733.ao.max_v),
) -> list[Check]:
    """Every limit the drive ``spa_v`` (volts at the SPA, one period or more) must respect;
    ``max_rate_hz``, ``lsb_v`` and ``output_range_v`` are the output's own `OutputLimits`.

    The currents are those its DAQ staircase draws through the amplifier's bandwidth.
    """
    spec = amplifier_spec(config)
    daq_v = spa_v / spec.gain_v_per_v
    current = predict(spec, daq_v, rate_hz)
    amp, spa = config.amplifier, config.spa
    daq_min_v, daq_max_v = output_range_v
    codes = (float(daq_v.max()) - float(daq_v.min())) / lsb_v
    return [
        Check("DAQ sample rate", rate_hz, max_rate_hz, "Hz", True, "daq.rate_hz"),
        *_volt_range(
            "DAQ output",
            daq_v,
            (max(daq_min_v, amp.input_min_v), min(daq_max_v, amp.input_max_v)),
            "drive.amplitude_v (the limit: amplifier.input_{}_v and the DAQ's range)",
        ),
        Check(
            "DAQ codes over the drive",
            codes,
            MIN_DRIVE_CODES,
            "",
            False,
            "drive.amplitude_v (larger) or amplifier.gain_v_per_v (smaller)",
        ),
        *_volt_range(
            "amplifier output", spa_v, (amp.output_min_v, amp.output_max_v), "drive.amplitude_v"
        ),
        *_volt_range(
            "SPA voltage", spa_v, (spa.min_v, spa.max_v), "drive.amplitude_v (limit: spa.{}_v)"
        ),
        Check(
            "peak current at the steepest edge",
            current.peak_current_a,
            amp.peak_current_a,
            "A",
            True,
            # the rig's keys with their values: a units slip there shows in the refusal
            "drive.return_s (a slower return; a saw-tooth: drive.rise_fraction) or "
            f"drive.amplitude_v; or check spa.capacitance_f = {spa.capacitance_f:g} F and "
            f"amplifier.peak_current_a = {amp.peak_current_a:g} A",
        ),
        Check(
            "RMS current",
            current.rms_current_a,
            amp.rms_current_a,
            "A",
            True,
            "drive.frequency_hz or drive.amplitude_v; or check spa.capacitance_f = "
            f"{spa.capacitance_f:g} F and amplifier.rms_current_a = {amp.rms_current_a:g} A",
        ),
    ]


def _volt_range(
    name: str, volts: np.ndarray, range_v: tuple[float, float], advice: str
) -> tuple[Check, Check]:
    """The highest of ``volts`` against the top of ``range_v``, then the lowest against its
    bottom; ``{}`` in ``advice`` reads "max", then "min"."""
    low_v, high_v = range_v
    return (
        Check(name, float(volts.max()), high_v, "V", True, advice.format("max")),
        Check(name, float(volts.min()), low_v, "V", False, advice.format("min")),
    )


def require_preflight(checks: list[Check]) -> None:
    """Raise `LimitError` naming the first violated limit and what to change."""
    for check in checks:
        if not check.ok:
            raise LimitError(f"preflight refused: {check}; change {check.advice}")
