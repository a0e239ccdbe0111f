"""Checks that span several keys of a rig config, and writing a resolved config as TOML."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivers.errors import ConfigError
from drivers.ni_products import PCI_6733, START_TRIGGER, check_export, check_start_trigger_source
from labrig.config.backends import SENSORS
from labrig.config.schema import RigConfig
from labrig.config.validate import did_you_mean, toml_string

if TYPE_CHECKING:
    from sim_backend.physics.params import FrictionParams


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
    _check_backends(config, file)
    _check_drive_channels(config, file)
    _check_routes(config, file)
    _check_wire_faults(config, file)
    if config.uses_sim:
        _check_physics(config, file)


def _check_drive_channels(config: RigConfig, file: str) -> None:
    """At least one AO channel, each once, each a real one of the card: both DAQ backends are
    a PCI-6733 (the sim one simulates it). A name past them reached the driver or HDF5."""
    channels = config.daq.drive_channels
    where = f"{file}: daq.drive_channels = {list(channels)!r}"
    if not channels:
        raise ConfigError(f"{where}: expected at least one AO channel, e.g. ['ao0']")
    real = PCI_6733.ao.channels
    for i, name in enumerate(channels):
        if name not in real:
            raise ConfigError(
                f"{where}: {name!r} is no AO channel of the {PCI_6733.product_type}; "
                f"{did_you_mean(name, real, repr)}allowed: {', '.join(real)}"
            )
        if name in channels[:i]:
            raise ConfigError(f"{where}: {name!r} is listed twice; each channel drives once")


def _check_routes(config: RigConfig, file: str) -> None:
    """The AO task's trigger terminals are routes the PCI-6733 can make (a real card refuses
    the others at configure); one line naming the allowed terminals."""
    daq = config.daq
    if daq.export_start_trigger:
        where = f"{file}: daq.export_start_trigger"
        check_export(PCI_6733, START_TRIGGER, daq.export_start_trigger, where)
    if daq.start_trigger:
        check_start_trigger_source(PCI_6733, daq.start_trigger, f"{file}: daq.start_trigger")


def _check_backends(config: RigConfig, file: str) -> None:
    """Each role's backend has the own keys it needs and, a sensor, gives the timebase asked;
    then every backend's own check (`labrig.config.backends.Backend.check`)."""
    for role, table, registry in config.roles:
        chosen = registry[table.backend]
        for key in chosen.needs:
            if getattr(table.own, key) is None:
                raise ConfigError(
                    f"{file}: {role}.{key} is missing; {role}.backend = {chosen.name!r} needs it"
                )
    sensor, chosen = config.sensor, SENSORS[config.sensor.backend]
    if sensor.sync not in chosen.syncs:
        why = chosen.sync_note or f"sensor.backend = {chosen.name!r} cannot give it"
        raise ConfigError(
            f"{file}: sensor.sync = {sensor.sync!r}: {why}; set sensor.sync = "
            + " or ".join(map(repr, chosen.syncs))
        )
    for _, table, registry in config.roles:
        for entry in registry.entries():
            if entry.check is not None:
                entry.check(config, table.backends[entry.name], file)


def _check_wire_faults(config: RigConfig, file: str) -> None:
    """Faults of the wire are done by `labrig emulate`'s emulators (a backend's
    ``wire_faults``): refuse them where none is in the path (the in-process bench would
    silently ignore them)."""
    for role, table, registry in config.roles:
        for key in {key for entry in registry.entries() for key in entry.wire_faults}:
            if getattr(config.faults, key) is None or key in registry[table.backend].wire_faults:
                continue
            able = " or ".join(repr(e.name) for e in registry.entries() if key in e.wire_faults)
            raise ConfigError(
                f"{file}: faults.{key} needs `labrig emulate` and {role}.backend = {able} "
                f"(the emulator of its wire does it), not {table.backend!r}"
            )


def _check_physics(config: RigConfig, file: str) -> None:
    """The preset exists, the overrides name real parameters, and together they are physical."""
    try:
        physics_params(config.sim.preset, config.sim.physics)
    except ConfigError as exc:
        raise ConfigError(f"{file}: sim.physics: {exc}") from None
    if config.sim.preset_physics and config.sim.preset_file is None:
        raise ConfigError(
            f"{file}: sim.preset_physics is a preset file's values, set when the rig is loaded: "
            'name the file as [sim] preset = "FILE.toml" instead'
        )


def inline_preset_file(config: RigConfig, rig_folder: Path) -> RigConfig:
    """A rig whose ``sim.preset`` names a preset file (relative to the rig file's folder):
    the file's parameters put into ``sim.physics`` under the rig's own overrides, the preset
    the base they apply to, the file's absolute path kept as ``sim.preset_file`` and its own
    values as ``sim.preset_physics``."""
    sim = config.sim
    if not sim.preset.endswith(".toml"):
        return config
    from labrig.twin.preset import read_physics

    path = (rig_folder / sim.preset).resolve()
    own = read_physics(str(path))
    inlined = dataclasses.replace(
        sim,
        preset="paper",
        preset_file=str(path),
        preset_physics=own,
        physics={**own, **sim.physics},
    )
    return dataclasses.replace(config, sim=inlined)


def physics_params(preset: str, overrides: Mapping[str, float]) -> FrictionParams:
    """The named physics preset with ``overrides`` applied, validated; `ConfigError` if not."""
    from sim_backend.physics.params import PRESETS, FrictionParams

    if preset.endswith(".toml"):  # a preset file, e.g. `labrig identify --out`'s
        from labrig.twin.preset import read_physics

        preset, overrides = "paper", {**read_physics(preset), **overrides}
    if preset not in PRESETS:
        raise ConfigError(
            f"preset {preset!r} is unknown; {did_you_mean(preset, PRESETS, repr)}"
            f"allowed: {', '.join(sorted(PRESETS))}"
        )
    fields = {f.name: f for f in dataclasses.fields(FrictionParams)}
    changes: dict[str, float | int] = {}
    for key, value in overrides.items():
        if key not in fields:
            raise ConfigError(
                f"unknown physics parameter {key!r}; {did_you_mean(key, fields, repr)}"
                f"allowed: {', '.join(fields)}"
            )
        is_count = fields[key].type in (int, "int")
        # a count stored in a recording must fit its 64-bit integer attribute
        if is_count and not (float(value).is_integer() and abs(value) < 2**63):
            raise ConfigError(f"{key} = {value!r}: expected a 64-bit integer")
        changes[key] = int(value) if is_count else float(value)
    return PRESETS[preset].with_values(**changes)


def to_toml(config: RigConfig) -> str:
    """The config with every default filled in, as TOML that `load_rig` reads back equal."""
    lines = [f"name = {_value(config.name)}"]
    for section, items in config_tree(config).items():
        if not isinstance(items, dict):
            continue
        lines += ["", f"[{section}]"]
        tables: list[str] = []
        for key, value in items.items():
            if isinstance(value, dict):
                tables += ["", f"[{section}.{key}]"]
                tables += [f"{k} = {_value(v)}" for k, v in value.items()]
            elif value is None:
                lines.append(f"# {key} is unset")
            else:
                lines.append(f"{key} = {_value(value)}")
        lines += tables
    return "\n".join(lines) + "\n"


def config_tree(config: RigConfig) -> dict[str, Any]:
    """The config as the tables its TOML holds (a recording's ``rig_config`` tree): a role's
    backends' own keys flat in its table, as a rig file has them."""
    tree: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        tree[f.name] = dict(_items(value)) if dataclasses.is_dataclass(value) else value
    return tree


def _items(section: Any) -> Iterator[tuple[str, Any]]:
    for item in dataclasses.fields(section):
        value = getattr(section, item.name)
        if item.metadata.get("backends"):
            for own in value.values():
                yield from _items(own)
        else:
            yield item.name, value


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return repr(value)
