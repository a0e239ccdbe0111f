"""Identified presets: the TOML file `labrig identify --out` writes and `[sim] preset` reads.

Its ``[sim.physics]`` table holds every parameter of `FrictionParams` under the rig config's
names (what a rig's own ``[sim.physics]`` overrides); ``[identify]`` holds the fit's provenance
(file, runs, measured and predicted steps, estimates, covariance), which nothing reads back.
"""

from __future__ import annotations

import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivers.errors import ConfigError
from labrig.config.validate import toml_string

if TYPE_CHECKING:
    from labrig.twin.identify import Identification

SUFFIX = ".toml"  # a preset named so is a file; any other name is one of PRESETS


def read_physics(path: str) -> dict[str, Any]:
    """The ``[sim.physics]`` table of preset file ``path``; a one-line `ConfigError` if the
    file cannot be read or has none."""
    from labrig.config import read_toml

    table = read_toml(Path(path)).get("sim")
    physics = table.get("physics") if isinstance(table, dict) else None
    if not isinstance(physics, dict) or not physics:
        raise ConfigError(
            f"preset {path}: no [sim.physics] table (labrig identify --out writes one)"
        )
    for key, value in physics.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"preset {path}: sim.physics.{key} = {value!r}: expected a number")
    return physics


def preset_toml(ident: Identification) -> str:
    """The preset file of ``ident``: parameters with what was identified and what held."""
    from labrig import __version__
    from labrig.twin.identify import IDENTIFIED_AS

    params = ident.params.to_dict()
    del params["load_kg"]  # a load is a run's, not the motor's
    estimates = {e.name: e for e in ident.estimates}
    lines = [
        f"# Identified by labrig identify {__version__} from {ident.file}, "
        f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC.",
        '# Use it as [sim] preset = "{this file}" or labrig simulate --preset {this file};',
        "# only [sim.physics] is read. Friction enters only as torques: static_friction and",
        "# kinetic_friction are the identified torques over contacts * preload_n * radius_m,",
        "# which are held at the rig's values (one of f, F, R cannot be told from the others).",
        "",
        "[sim.physics]",
    ]
    for key, value in params.items():
        how = IDENTIFIED_AS.get(key)
        if how in estimates:
            e = estimates[how]
            note = f"identified: {how} = {e.value:.6g} +- {e.sigma:.2g}"
        else:
            note = "not identified: held at the rig's value"
        lines.append(f"{key} = {value!r}  # {note}")
    names = list(ident.values)
    lines += [
        "",
        "[identify]",
        f"file = {toml_string(ident.file)}",
        f"runs = {list(ident.runs)}",
        f"identified = {_list(e.name for e in ident.estimates)}",
        f"not_identified = {_list(k for k in params if k not in IDENTIFIED_AS)}",
        f"evaluations = {ident.evaluations}",
        f"chi2_per_dof = {ident.chi2_per_dof!r}",
        f"measured_step_rad = {_floats(ident.measured_rad)}",
        f"predicted_step_rad = {_floats(ident.predicted_rad)}",
        f"sigma_step_rad = {_floats(ident.sigma_rad)}",
        f"residual_step_rad = {_floats(ident.residuals_rad)}",
        "",
        "[identify.estimates]",
        *(f"{e.name} = {{ value = {e.value!r}, sigma = {e.sigma!r} }}" for e in ident.estimates),
        "",
        "[identify.covariance]  # of the fitted parameters, in their units",
        f"names = {_list(names)}",
        "matrix = [" + ", ".join(_floats(row) for row in ident.covariance) + "]",
    ]
    return "\n".join(lines) + "\n"


def _list(items: Any) -> str:
    return "[" + ", ".join(toml_string(i) for i in items) + "]"


def _floats(values: Any) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"
