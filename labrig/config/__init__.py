"""Rig configs: load and validate a TOML file into a `RigConfig`, and write one back."""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path
from typing import Any

from drivers.errors import ConfigError
from labrig.config.resolve import check_rig, inline_preset_file, to_toml
from labrig.config.schema import (
    AmplifierConfig,
    DaqConfig,
    RigConfig,
    SensorConfig,
    SimConfig,
    SpaConfig,
)
from labrig.config.validate import build, dotted_key
from labrig.examples import resolve as resolve_example

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_NESTING",
    "AmplifierConfig",
    "DaqConfig",
    "RigConfig",
    "SensorConfig",
    "SimConfig",
    "SpaConfig",
    "files_read",
    "load_rig",
    "parse_toml",
    "read_text",
    "read_toml",
    "rig_from_text",
    "to_toml",
]


# A rig or a sequence is a few kB; past a megabyte it is no config (and /dev/zero would
# otherwise be read until memory runs out).
MAX_FILE_BYTES = 1_000_000
# Levels of tables and lists, the document itself the first: rigs and sequences use 3
# (sweep.n = {start, ...}); tomllib recurses per level and fails deep down in Python.
MAX_NESTING = 8
_KINDS = ((stat.S_ISDIR, "directory"), (stat.S_ISFIFO, "fifo"), (stat.S_ISSOCK, "socket"))
_FILES_READ: dict[str, None] = {}  # an ordered set of the config files this process opened


def files_read() -> tuple[str, ...]:
    """Every config file this process has opened (absolute paths, first first), for a crash
    log."""
    return tuple(_FILES_READ)


def read_text(path: Path) -> str:
    """The UTF-8 text of a config file; `ConfigError` unless it is a regular file of at most
    `MAX_FILE_BYTES` (a FIFO, a device or a directory is refused before reading)."""
    try:  # O_NONBLOCK: opening a FIFO no one writes to must not wait for a writer
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    _FILES_READ[str(Path(path).resolve())] = None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = next((name for test, name in _KINDS if test(info.st_mode)), "device")
            raise ConfigError(f"{path}: is a {kind}, not a file")
        data = b""  # read until the end, or one byte past the bound
        while len(data) <= MAX_FILE_BYTES and (chunk := os.read(fd, MAX_FILE_BYTES + 1)):
            data += chunk
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    if len(data) > MAX_FILE_BYTES:
        size = max(info.st_size, len(data))
        raise ConfigError(f"{path}: is {size:,} bytes; allowed: at most {MAX_FILE_BYTES:,}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


_NO_NUL = "no name or string may hold one"


def parse_toml(text: str, where: str) -> dict[str, Any]:
    """TOML text as a table; malformed, nested past `MAX_NESTING` or holding a NUL anywhere
    (HDF5 cannot store it) is a one-line `ConfigError` naming ``where``."""
    too_deep = f"{where}: nested more than {MAX_NESTING} levels deep (tables and lists)"
    try:
        table = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer of over 4300 digits
        raise ConfigError(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:  # only far past MAX_NESTING
        raise ConfigError(too_deep) from None
    tables: list[tuple[tuple[str, ...], Any, int]] = [((), table, 1)]
    while tables:  # not recursive: the depth is what is being checked
        path, container, level = tables.pop()
        items = container.items() if isinstance(container, dict) else enumerate(container)
        for key, value in items:
            key_path = (*path, key) if isinstance(key, str) else path  # list items: the list
            name = dotted_key(*key_path)
            if isinstance(key, str) and "\0" in key:
                raise ConfigError(f"{where}: {name} holds a NUL character (U+0000); {_NO_NUL}")
            if isinstance(value, str) and "\0" in value:
                raise ConfigError(
                    f"{where}: {name} = {value!r} holds a NUL character (U+0000); {_NO_NUL}"
                )
            if isinstance(value, dict | list):
                if level + 1 > MAX_NESTING:
                    raise ConfigError(f"{too_deep}, at {name}")
                tables.append((key_path, value, level + 1))
    return table


def read_toml(path: Path) -> dict[str, object]:
    """Parse a TOML file; unreadable, oversized or malformed files are a one-line
    `ConfigError`."""
    return parse_toml(read_text(path), str(path))


def rig_from_text(text: str, where: str) -> RigConfig:
    """A rig config from TOML text (e.g. the one a recording holds); ``where`` names it."""
    config = build(RigConfig, parse_toml(text, where), where)
    check_rig(config, where)
    return config


def load_rig(path: Path | None = None) -> RigConfig:
    """The rig config in ``path``, validated; the simulated paper bench when None."""
    if path is None:
        config = RigConfig()
        check_rig(config, "(default rig)")
        return config
    path = resolve_example(path, "rig")  # a bare name ("bench-emulated"): a bundled rig
    config = build(RigConfig, read_toml(path), str(path))
    try:
        config = inline_preset_file(config, path.parent)
    except ConfigError as exc:
        raise ConfigError(f"{path}: sim.preset: {exc}") from None
    check_rig(config, str(path))
    return config
