"""A study file (STUDY.toml): the design, what is held fixed, and how each point is simulated.

```toml
[study]
design = "grid"          # grid | random | lhs
points = 100000          # random and lhs only (a grid's is the product of its axes)
seed = 1                 # random and lhs
cycles = 20              # per point; the first (from rest) is not in the step
rate_hz = 1e6
preset = "paper"         # the physics preset (or an identified preset file)
batch = 500              # points per worker task (default: about a second's work)

[fixed]                  # any physics or drive parameter, SI, and the waveform
waveform = "power"
amplitude_v = 100.0

[axes]                   # any physics or drive parameter, SI
n = { start = 1, stop = 32, num = 1000 }      # grid: num values (log = true: geometric)
load_kg = { values = [0.0, 0.5e-3, 1e-3] }    # grid: explicit values
# random / lhs: name = { low = 1, high = 32 }  (log = true: log-uniform)
```
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivers.errors import ConfigError
from labrig.config import parse_toml, read_text
from labrig.config.validate import did_you_mean
from labrig.examples import resolve as resolve_example
from labrig.twin.design import MAX_POINTS, METHODS, Axis, Design
from labrig.twin.points import Setting, drive_names, physics_names

STUDY_KEYS = ("design", "points", "seed", "cycles", "rate_hz", "preset", "batch")
DEFAULT_BATCH = 200  # ~0.2-1 s of a worker's time at 20 cycles and 1 MS/s
# the simulation's sample rate: 10x the PCI-6733's 1 MS/s AO (a twin may model a faster DAQ);
# 0 or a typo (1e12) would make every point "drive refused" or take forever
MAX_RATE_HZ = 10e6
# cycles per point (a study's and labrig tune's per candidate): 100 000 is 200 s of drive at
# 500 Hz per point, past which a typo (1e9) is a command that never ends
MAX_CYCLES = 100_000


@dataclass(frozen=True)
class Study:
    path: Path
    text: str  # as written: the file records it, and a resume must find the same
    design: Design
    setting: Setting
    batch: int


def load_study(path: Path) -> Study:
    path = resolve_example(path, "study")  # a bare name ("fig10-dense"): the bundled study
    text = read_text(path)
    where = str(path)
    table = parse_toml(text, where)
    unknown = sorted(set(table) - {"study", "fixed", "axes"})
    if unknown:
        raise ConfigError(f"{where}: unknown table [{unknown[0]}]; allowed: study, fixed, axes")
    study = _table(table, "study", where)
    for key in study:
        if key not in STUDY_KEYS:
            raise ConfigError(
                f"{where}: study.{key} is unknown; {did_you_mean(key, STUDY_KEYS)}"
                f"allowed: {', '.join(STUDY_KEYS)}"
            )
    method = study.get("design", "grid")
    if method not in METHODS:
        raise ConfigError(f"{where}: study.design = {method!r}; allowed: {', '.join(METHODS)}")
    fixed = dict(_table(table, "fixed", where))
    waveform = fixed.pop("waveform", "power")
    axes = tuple(
        _axis(where, name, spec, method) for name, spec in _table(table, "axes", where).items()
    )
    if not axes:
        raise ConfigError(f"{where}: [axes] is empty: a study varies at least one parameter")
    known = (*physics_names(), *drive_names())
    for name in (*fixed, *(a.name for a in axes)):
        if name not in known:
            raise ConfigError(
                f"{where}: {name!r} is neither a physics nor a drive parameter; "
                f"{did_you_mean(name, known, repr)}allowed: {', '.join(known)}"
            )
    both = sorted(set(fixed) & {a.name for a in axes})
    if both:
        raise ConfigError(f"{where}: {both[0]!r} is both fixed and an axis")
    if method == "grid":
        if "points" in study:
            raise ConfigError(f"{where}: study.points: a grid has as many as its axes make")
        size = math.prod(a.grid().size for a in axes)
    else:
        size = _integer(where, "study.points", study.get("points"), 1, MAX_POINTS)
    if size > MAX_POINTS:
        raise ConfigError(f"{where}: the design has {size:,} points; allowed: {MAX_POINTS:,}")
    setting = Setting(
        preset=str(study.get("preset", "paper")),
        waveform=str(waveform),
        fixed=tuple((k, _number(where, f"fixed.{k}", v)) for k, v in fixed.items()),
        cycles=_integer(where, "study.cycles", study.get("cycles", 20), 2, MAX_CYCLES),
        rate_hz=_rate(where, study.get("rate_hz", 1e6)),
    )
    setting.check(where)
    seed = _integer(where, "study.seed", study.get("seed", 0), 0, 2**63 - 1)
    batch = _integer(where, "study.batch", study.get("batch", DEFAULT_BATCH), 1, 1_000_000)
    return Study(path, text, Design(method, axes, size, seed), setting, batch)


def _table(table: dict[str, Any], name: str, where: str) -> dict[str, Any]:
    value = table.get(name, {})
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: {name} must be a table [{name}]")
    return value


def _axis(where: str, name: str, spec: Any, method: str) -> Axis:
    key = f"axes.{name}"
    if not isinstance(spec, dict):
        raise ConfigError(
            f"{where}: {key} must be a table, e.g. {{ start = 1, stop = 32, num = 32 }}"
        )
    log = spec.get("log", False)
    if not isinstance(log, bool):
        raise ConfigError(f"{where}: {key}.log must be true or false")
    if method == "grid":
        if "values" in spec:
            values = spec["values"]
            if not isinstance(values, list) or not values:
                raise ConfigError(f"{where}: {key}.values must be a non-empty list of numbers")
            numbers = tuple(_number(where, f"{key}.values", v) for v in values)
            return Axis(name, min(numbers), max(numbers), values=numbers)
        allowed = {"start", "stop", "num", "log"}
        low = _number(where, f"{key}.start", spec.get("start"))
        high = _number(where, f"{key}.stop", spec.get("stop"))
        num = _integer(where, f"{key}.num", spec.get("num"), 1, MAX_POINTS)
    else:
        allowed = {"low", "high", "log"}
        low = _number(where, f"{key}.low", spec.get("low"))
        high = _number(where, f"{key}.high", spec.get("high"))
        num = 0
        if not low < high:
            raise ConfigError(f"{where}: {key}: low = {low:g} must be below high = {high:g}")
    stray = sorted(set(spec) - allowed)
    if stray:
        raise ConfigError(
            f"{where}: {key}.{stray[0]} is unknown; allowed: {', '.join(sorted(allowed))}"
        )
    if log and not (low > 0 and high > 0):
        raise ConfigError(f"{where}: {key}: a log axis needs a positive range")
    return Axis(name, low, high, num=num, log=log)


def _number(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}: {key} = {value!r}: expected a finite number")
    return float(value)


def _rate(where: str, value: Any) -> float:
    rate_hz = _number(where, "study.rate_hz", value)
    if not 0 < rate_hz <= MAX_RATE_HZ:
        raise ConfigError(
            f"{where}: study.rate_hz = {rate_hz:g}: expected a sample rate above 0 and at most "
            f"{MAX_RATE_HZ:g} Hz (the PCI-6733 runs at 1e6)"
        )
    return rate_hz


def _integer(where: str, key: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(f"{where}: {key} = {value!r}: expected an integer {low}..{high:,}")
    return value
