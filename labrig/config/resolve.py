"""Checks that span several keys of a rig config, and writing a resolved config as TOML."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from drivers.errors import ConfigError
from labrig.config.schema import RigConfig

# Keys a real sensor backend cannot do without.
_SENSOR_NEEDS = {
    "capancdt6200": ("host",),
    "capancdt61x4": ("serial_port",),
    "ni-ai": ("ai_channel", "scale_m_per_v"),
}


def check_rig(config: RigConfig, file: str) -> None:
    """Raise `ConfigError` for values that are valid alone but not together."""
    amp, spa = config.amplifier, config.spa
    for section, low, high in (
        ("amplifier", "input_min_v", "input_max_v"),
        ("amplifier", "output_min_v", "output_max_v"),
        ("spa", "min_v", "max_v"),
    ):
        table = getattr(config, section)
        if getattr(table, low) >= getattr(table, high):
            raise ConfigError(
                f"{file}: {section}.{low} = {getattr(table, low):g} must be below "
                f"{section}.{high} = {getattr(table, high):g}"
            )
    if spa.max_v <= amp.output_min_v or spa.min_v >= amp.output_max_v:
        raise ConfigError(
            f"{file}: spa range [{spa.min_v:g}, {spa.max_v:g}] V does not overlap the amplifier "
            f"output [{amp.output_min_v:g}, {amp.output_max_v:g}] V"
        )
    for key in _SENSOR_NEEDS.get(config.sensor.backend, ()):
        if getattr(config.sensor, key) is None:
            raise ConfigError(
                f"{file}: sensor.{key} is missing; sensor.backend = "
                f"{config.sensor.backend!r} needs it"
            )
    if config.uses_sim:
        _check_physics(config, file)


def _check_physics(config: RigConfig, file: str) -> None:
    """The preset exists, the overrides name real parameters, and together they are physical."""
    from sim_backend.physics.params import PRESETS, FrictionParams

    sim = config.sim
    if sim.preset not in PRESETS:
        raise ConfigError(
            f"{file}: sim.preset = {sim.preset!r}; allowed: {', '.join(sorted(PRESETS))}"
        )
    names = [f.name for f in dataclasses.fields(FrictionParams)]
    for key in sim.physics:
        if key not in names:
            raise ConfigError(
                f"{file}: unknown key sim.physics.{key!r}; allowed: {', '.join(names)}"
            )
    try:
        PRESETS[sim.preset].with_values(**sim.physics)
    except ConfigError as exc:
        raise ConfigError(f"{file}: sim.physics: {exc}") from None


def to_toml(config: RigConfig) -> str:
    """The config with every default filled in, as TOML that `load_rig` reads back equal."""
    lines = [f"name = {_value(config.name)}"]
    for f in dataclasses.fields(config):
        section = getattr(config, f.name)
        if not dataclasses.is_dataclass(section):
            continue
        lines += ["", f"[{f.name}]"]
        tables: list[str] = []
        for item in dataclasses.fields(section):
            value = getattr(section, item.name)
            if isinstance(value, dict):
                tables += ["", f"[{f.name}.{item.name}]"]
                tables += [f"{k} = {_value(v)}" for k, v in value.items()]
            elif value is None:
                lines.append(f"# {item.name} is unset")
            else:
                lines.append(f"{item.name} = {_value(value)}")
        lines += tables
    return "\n".join(lines) + "\n"


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return repr(value)
