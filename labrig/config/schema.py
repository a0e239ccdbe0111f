"""The rig config: which device is which, and every number the bench depends on.

One frozen dataclass per TOML section. Defaults are the simulated paper bench, and
`configs/sim.toml` spells the same values out (a test keeps the two equal). Values marked
"confirm on the unit" in `configs/bench-ni6733.toml` are guesses from sibling devices.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Self, TypeVar

from drivers.ni_products import PCI_6733
from labrig.config.backends import AMPLIFIERS, DAQS, SENSORS, SYNCS, Registry
from labrig.config.validate import limits
from labrig.config.validate import option as _opt

# Every number has a finite range a real bench could use (and within which no arithmetic
# overflows: 1e308 Hz or a 7 TiB write-ahead reached internal errors). Device facts are in
# HARDWARE.md; the rest are generous bounds past any bench of this kind.
_HV_V = 1000.0  # ±1000 V: past any piezo amplifier's output and shear plate (MX200: 0…200 V)
_LV_V = 50.0  # ±50 V: past any amplifier's low-voltage input (±10 V here)
_AO = PCI_6733.ao  # both DAQ backends are a PCI-6733, the sim one a simulated one
_BENCH_TIME_S, _FAULT_S = 1e6, 3600.0  # [faults]: when (11 days: past any session), how long
_S = TypeVar("_S")


class _Role:
    """A device role's table: its common keys, ``backend`` and the own keys of every
    registered backend (`labrig.config.backends`), flat in one TOML table."""

    backend: str
    backends: dict[str, Any]  # backend name: its own keys (every registered backend's)

    @property
    def own(self) -> Any:
        """The own keys of the selected backend."""
        return self.backends[self.backend]

    def settings_of(self, cls: type[_S]) -> _S:
        """The own keys of the backend whose settings class is ``cls`` (selected or not:
        `labrig emulate` serves a capaNCDT 6200 on its ports beside any sensor)."""
        return next(s for s in self.backends.values() if type(s) is cls)

    def replace(self, **changes: Any) -> Self:
        """A copy with ``changes``, each to the common key or the backend's own key of that
        name (as `dataclasses.replace` on the flat table); an unknown key is a `TypeError`."""
        changes, backends = dict(changes), {}
        for name, own in self.backends.items():
            keys = [f.name for f in dataclasses.fields(own) if f.name in changes]
            backends[name] = dataclasses.replace(own, **{k: changes.pop(k) for k in keys})
        return dataclasses.replace(self, **changes, backends=backends)  # type: ignore[type-var]


@dataclass(frozen=True)
class DaqConfig(_Role):
    backend: str = _opt("sim", choices=DAQS)
    device: str = _opt("Dev1", doc="NI device name as in NI MAX")
    drive_channels: tuple[str, ...] = _opt(("ao0",), doc="AO channels feeding the amplifier")
    rate_hz: float = _opt(1_000_000.0, ge=1, le=_AO.max_rate_hz, doc="AO sample clock, Hz")
    grpc_target: str | None = _opt(None, doc="host:port of NI gRPC Device Server, or unset")
    start_trigger: str | None = _opt(None, doc="digital edge that starts the AO, e.g. /Dev1/PFI0")
    export_start_trigger: str | None = _opt(None, doc="terminal that gets the AO start trigger")
    write_ahead_s: float = _opt(
        0.05,
        gt=0,
        le=10,  # 10 M samples at 1 MS/s: waveforms.MAX_SAMPLES, the most built at once
        doc="drive queued ahead of the output, s: rides out host stalls this long",
    )
    backends: dict[str, Any] = field(default_factory=DAQS.defaults, metadata=limits(backends=DAQS))


@dataclass(frozen=True)
class AmplifierConfig(_Role):
    backend: str = _opt("sim", choices=AMPLIFIERS)
    gain_v_per_v: float = _opt(20.0, ge=0.1, le=1000, doc="V/V")
    input_min_v: float = _opt(-10.0, ge=-_LV_V, le=_LV_V, doc="V")
    input_max_v: float = _opt(10.0, ge=-_LV_V, le=_LV_V, doc="V")
    output_min_v: float = _opt(0.0, ge=-_HV_V, le=_HV_V, doc="V")
    output_max_v: float = _opt(200.0, ge=-_HV_V, le=_HV_V, doc="V")
    # 1 µA … 100 A: from no drive at all to past any piezo amplifier's peak
    peak_current_a: float = _opt(0.2, ge=1e-6, le=100, doc="A")
    rms_current_a: float = _opt(0.05, ge=1e-6, le=100, doc="A")
    bandwidth_hz: float = _opt(200_000.0, ge=1, le=1e7, doc="small-signal -3 dB, Hz")
    backends: dict[str, Any] = field(
        default_factory=AMPLIFIERS.defaults, metadata=limits(backends=AMPLIFIERS)
    )


@dataclass(frozen=True)
class SpaConfig:
    min_v: float = _opt(
        -20.0, ge=-_HV_V, le=_HV_V, doc="lowest voltage the shear actuators may see, V"
    )
    max_v: float = _opt(
        150.0, ge=-_HV_V, le=_HV_V, doc="highest voltage the shear actuators may see, V"
    )
    # 1 pF … 100 µF: a plate is 0.75–3 nF, stacks tens of nF (HARDWARE.md)
    capacitance_f: float = _opt(6e-9, ge=1e-12, le=1e-4, doc="all SPA plates in parallel, F")


@dataclass(frozen=True)
class SensorConfig(_Role):
    backend: str = _opt("sim", choices=SENSORS)
    model: str = _opt("capaNCDT 6200 + CS2, analog output")
    # capaNCDTs give 2.5 S/s … 7.8 kS/s, an AI card (PCI-6251) 1.25 MS/s
    rate_hz: float = _opt(100_000.0, ge=1, le=1e7, doc="samples per second")
    range_m: float = _opt(2e-3, ge=1e-6, le=0.1, doc="probe measuring range, m")
    radius_m: float = _opt(3e-3, ge=1e-5, le=1, doc="radius of the sensing sheet on the rotor, m")
    averaging: int = _opt(1, ge=1, le=1024, doc="readings averaged per sample")
    noise_m: float = _opt(30e-9, ge=0, le=1e-3, doc="simulated RMS noise, m")
    bandwidth_hz: float = _opt(20_000.0, ge=1, le=1e7, doc="simulated -3 dB bandwidth, Hz")
    # the angle's reference across commands: `labrig move` and `where` read the sensor's
    # absolute distance, never re-zeroed (the runs of a sequence zero it at their start)
    zero_m: float | None = _opt(
        None, ge=-1, le=1, doc="absolute reading where the rotor angle is 0, m; unset: mid-range"
    )
    sync: str = _opt("ao-start-trigger", choices=SYNCS)
    backends: dict[str, Any] = field(
        default_factory=SENSORS.defaults, metadata=limits(backends=SENSORS)
    )


@dataclass(frozen=True)
class MotorConfig:
    """What the analysis of a real rig needs to know of the motor (a simulated rig takes
    both from its physics preset)."""

    contact_radius_m: float = _opt(2e-3, ge=1e-5, le=1, doc="rotor radius where the SPAs grip, m")
    # shear plates give ~1 nm/V (the paper: 2.34 nm/V), stacks hundreds
    stroke_m_per_v: float = _opt(2.34e-9, ge=1e-12, le=1e-6, doc="SPA shear stroke per volt, m/V")
    # a real bench has no rotor state file to sit beside (labrig.positioning.memory)
    positioner_state_file: str | None = _opt(
        None,
        doc="keep what labrig move learns (steps, stroke, release drag) here between "
        "commands; unset: beside sim.rotor_state_file when simulated, else nowhere",
    )


@dataclass(frozen=True)
class SimConfig:
    preset: str = _opt("paper", doc="physics preset, or a preset file (labrig identify --out)")
    # A preset file is read once, when the rig is loaded: its parameters go into `physics`
    # (the rig's own overrides win) and its path here, so that a recording's copy of the rig
    # config reads back without the file (labrig.config.resolve.inline_preset_file).
    preset_file: str | None = _opt(None, doc="the preset file the physics came from")
    seed: int = _opt(1, ge=0, doc="seed of all simulated noise")
    realtime: bool = _opt(False, doc="pace the simulated bench to the wall clock")
    ask_operator: bool = _opt(False, doc="rehearse the bench: ask for load/preload changes")
    rotor_state_file: str | None = _opt(
        None, doc="keep the simulated rotor's angle here between commands; unset: 0 rad each"
    )
    physics: dict[str, float] = field(
        default_factory=dict, metadata=limits(doc="overrides of the preset's parameters")
    )
    # The preset file's own values (in `physics` too, under the rig's overrides), kept apart
    # so that identify holds what the operator gave, not a simulated bench's hidden truth.
    preset_physics: dict[str, float] = field(
        default_factory=dict, metadata=limits(doc="the preset file's values, set at load")
    )


@dataclass(frozen=True)
class SafetyConfig:
    """How long a run may go without progress before it is stopped and driven to 0 V, and how
    finely the release to 0 V steps."""

    # at most a minute: a watchdog that waits longer guards nothing
    watchdog_s: float = _opt(
        2.0, gt=0, le=60, doc="wall-clock seconds the engine may go without feeding the drive"
    )
    sensor_stall_s: float = _opt(
        0.5, gt=0, le=60, doc="seconds of drive (or of wall clock) without a sensor sample"
    )
    release_max_step_v: float = _opt(
        0.25,
        gt=0,
        le=_AO.max_v - _AO.min_v,  # the card's whole range in one sample
        doc="largest step of the release to 0 V, DAQ volts per sample (at 1 MS/s: "
        "0.25 V, the paper drive's own return edge)",
    )


@dataclass(frozen=True)
class FaultsConfig:
    """Faults injected into the simulated bench (in process or behind `labrig emulate`), each
    at a bench time in seconds from when the bench was built; unset means never."""

    # sim_backend.faults.FaultPlan's twin (same fields and defaults, a test checks): the bench
    # takes that one as sim_backend may not import labrig; this adds validation and docs.

    sensor_dropout_at_s: float | None = _opt(
        None, ge=0, le=_BENCH_TIME_S, doc="samples lost, flagged missing"
    )
    sensor_dropout_s: float = _opt(0.01, ge=0, le=_FAULT_S, doc="how long the dropout lasts, s")
    sensor_out_of_range_at_s: float | None = _opt(
        None, ge=0, le=_BENCH_TIME_S, doc="readings past the range"
    )
    sensor_out_of_range_s: float = _opt(0.01, ge=0, le=_FAULT_S, doc="how long they last, s")
    sensor_stall_at_s: float | None = _opt(
        None, ge=0, le=_BENCH_TIME_S, doc="no sensor sample after this"
    )
    daq_underflow_at_s: float | None = _opt(
        None, ge=0, le=_BENCH_TIME_S, doc="the AO queue is lost, runs dry"
    )
    amplifier_overcurrent_at_s: float | None = _opt(
        None, ge=0, le=_BENCH_TIME_S, doc="amplifier shuts down"
    )
    # on the wire only: `labrig emulate`'s emulators do these (see docs/capancdt.md)
    sensor_garbled_at_s: float | None = _opt(
        None, ge=0, le=_BENCH_TIME_S, doc="one capaNCDT frame garbled"
    )
    sensor_truncated_at_s: float | None = _opt(
        None, ge=0, le=_BENCH_TIME_S, doc="one capaNCDT frame cut short"
    )
    grpc_loss_at_s: float | None = _opt(
        None, ge=0, le=_BENCH_TIME_S, doc="the NI gRPC Device Server goes away"
    )
    # one RPC of the NI gRPC emulator fails at its n-th call (see docs/ni-grpc-emulator.md)
    rpc_fault: str | None = _opt(None, doc="RPC name as in nidaqmx_pb2, e.g. WriteAnalogF64")
    rpc_fault_call: int = _opt(1, ge=1, le=2**31 - 1, doc="the n-th call of that RPC fails")
    rpc_fault_kind: str = _opt(
        "unavailable", choices=("unavailable", "daqmx", "gone", "reply-lost")
    )
    rpc_fault_status: int = _opt(-201003, ge=-(2**31), le=-1, doc="DAQmx error code of kind daqmx")


@dataclass(frozen=True)
class RigConfig:
    name: str = _opt("simulated paper bench")
    daq: DaqConfig = field(default_factory=DaqConfig)
    amplifier: AmplifierConfig = field(default_factory=AmplifierConfig)
    spa: SpaConfig = field(default_factory=SpaConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    motor: MotorConfig = field(default_factory=MotorConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)

    @property
    def roles(self) -> tuple[tuple[str, _Role, Registry[Any]], ...]:
        """(role, its table, its registry) for each device."""
        return (("daq", self.daq, DAQS), ("amplifier", self.amplifier, AMPLIFIERS),
                ("sensor", self.sensor, SENSORS))  # fmt: skip

    @property
    def uses_sim(self) -> bool:
        """True if any device is simulated (and so the physics section matters)."""
        return any(registry[table.backend].simulated for _, table, registry in self.roles)


for _registry, _role in ((DAQS, DaqConfig), (AMPLIFIERS, AmplifierConfig), (SENSORS, SensorConfig)):
    _registry.bind(_role)
