"""Points of the twin evaluated in batches: physics and drive values in, the steady step out.

`evaluate` is the unit of work a study sends to a Dask worker and the objective `tune`
maximises: the bare physics of `labrig.simulation` (no devices, no noise; its fused loop,
`simulate_cycles`, which keeps no trajectory), one point at a time inside one call, so a
batch of thousands costs one task.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.errors import ConfigError, one_line
from labrig.analysis.steps import MODES
from labrig.waveforms import WAVEFORMS
from labrig.waveforms import parameters as waveform_parameters


@dataclass(frozen=True)
class Result:
    name: str
    units: str
    long_name: str


RESULTS = (
    Result("mean_step_rad", "rad", "steady step: mean of the cycles after the first"),
    Result("std_step_rad", "rad", "spread of the steady steps"),
    Result("mean_velocity_rad_s", "rad/s", "steady step × frequency"),
    Result("mean_overshoot_rad", "rad", "mean overshoot of the steady cycles"),
    Result("mean_loss_rad", "rad", "mean step loss of the steady cycles"),
)
RESULT_NAMES = tuple(r.name for r in RESULTS)
MODE, STATUS = "mode", "status"  # int8 columns: index into MODES (-1 none); `STATUSES`
STATUSES = ("ok", "physics refused", "drive refused")
STATUS_OK, STATUS_PHYSICS, STATUS_DRIVE = range(3)


def physics_names() -> tuple[str, ...]:
    from sim_backend.physics import FrictionParams

    return tuple(f.name for f in dataclasses.fields(FrictionParams))


def drive_names() -> tuple[str, ...]:
    return tuple(p.name for p in waveform_parameters() if not p.is_word)


def units_of(name: str) -> str:
    """The unit of a parameter, from its name's suffix (the program's naming convention)."""
    suffixes = {"_kg_m2": "kg*m^2", "_m_s2": "m/s^2", "_hz": "Hz", "_kg": "kg", "_m": "m"}
    suffixes |= {"_n": "N", "_v": "V", "_s": "s", "_per_decade": "1/decade"}
    return next((u for s, u in suffixes.items() if name.endswith(s)), "")


@dataclass(frozen=True)
class Setting:
    """What every point of a study shares: the preset, the waveform, the values held fixed,
    and how long and how finely each point is simulated."""

    preset: str = "paper"
    waveform: str = "power"
    fixed: tuple[tuple[str, float], ...] = ()  # physics and drive values held
    cycles: int = 20
    rate_hz: float = 1e6

    def check(self, where: str) -> None:
        if self.waveform not in WAVEFORMS:
            raise ConfigError(
                f"{where}: waveform {self.waveform!r} is unknown; allowed: {', '.join(WAVEFORMS)}"
            )
        if self.cycles < 2:
            raise ConfigError(f"{where}: cycles = {self.cycles}: at least 2 (the first is dropped)")
        known = {*physics_names(), *drive_names()}
        for name, _ in self.fixed:
            if name not in known:
                raise ConfigError(f"{where}: {name!r} is neither a physics nor a drive parameter")


def evaluate(setting: Setting, names: tuple[str, ...], values: np.ndarray) -> dict[str, Any]:
    """Each row of ``values`` (one column per name of ``names``) simulated: the `RESULTS`
    columns, `MODE` and `STATUS`, one entry per row. A point whose physics or drive is
    refused (a load the preload cannot hold, a rise longer than the period) is NaN with its
    status, never an error: a design may well reach past what the model describes."""
    rows = values.shape[0]
    out: dict[str, Any] = {r: np.full(rows, np.nan) for r in RESULT_NAMES}
    out[MODE] = np.full(rows, -1, dtype=np.int8)
    out[STATUS] = np.zeros(rows, dtype=np.int8)
    for i in range(rows):
        status, _, frequency_hz, cycles = _simulated(setting, names, values[i])
        out[STATUS][i] = status
        if status != STATUS_OK:
            continue
        steady = cycles[1:]  # the first starts from rest
        steps = np.array([c.step_rad for c in steady])
        out["mean_step_rad"][i] = steps.mean()
        out["std_step_rad"][i] = steps.std()
        out["mean_velocity_rad_s"][i] = steps.mean() * frequency_hz
        out["mean_overshoot_rad"][i] = np.mean([c.overshoot_rad for c in steady])
        out["mean_loss_rad"][i] = np.mean([c.loss_rad for c in steady])
        modes = [c.mode for c in steady if c.mode in MODES]
        if modes:
            out[MODE][i] = MODES.index(max(MODES, key=modes.count))
    return out


def refusal(setting: Setting, names: tuple[str, ...], values: np.ndarray) -> str | None:
    """Why the point ``values`` is refused (its status and the model's line), None if not."""
    status, reason, _, _ = _simulated(setting, names, values)
    return None if status == STATUS_OK else f"{STATUSES[status]}: {reason}"


def _simulated(
    setting: Setting, names: tuple[str, ...], values: np.ndarray
) -> tuple[int, str, float, list[Any]]:
    """One point: (status, why it is refused, drive frequency in Hz, its cycles)."""
    from labrig.config.resolve import physics_params
    from labrig.sequence import DriveSpec
    from labrig.simulation import simulate_cycles

    point = dict(setting.fixed) | dict(zip(names, (float(v) for v in values), strict=True))
    physics_keys = set(physics_names())
    try:
        params = physics_params(
            setting.preset, {k: v for k, v in point.items() if k in physics_keys}
        )
    except ConfigError as exc:
        return STATUS_PHYSICS, one_line(exc), math.nan, []
    try:
        drive_keys = set(drive_names())
        given = {k: v for k, v in point.items() if k in drive_keys}
        drive = DriveSpec(setting.waveform, **given).build()
        cycles = list(simulate_cycles(params, drive, setting.rate_hz, setting.cycles))
    except ConfigError as exc:
        return STATUS_DRIVE, one_line(exc), math.nan, []
    return STATUS_OK, "", drive.frequency_hz, cycles
