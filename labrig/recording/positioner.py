"""A move's record (format 2.1): the ``instrument/positioner/`` NXpositioner of a run of
kind "move".

Laid out with the run (`lay_out`), every field a fixed-size dataset: what is known before
the move (target, tolerance, soft limits, velocity) is written then, what is known later
(the target of a relative move, the final angle, its error, the learned steps) is overwritten
in SWMR mode by a `PositionerWriter`; the phases are a table appended to as each ends.
Angles are the rotor angle on the sensor's scale, rad; times on the run timebase, s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass

import h5py
import numpy as np

from labrig.phases import PhaseSpan
from labrig.recording import layout
from labrig.recording.spec import MoveResult, MoveSetup

PHASE_BYTES = 16  # "coarse", "fine", "hold", "park", "re-approach"
# name: (units, long_name); NXpositioner's own names first, then labrig's
_FIELDS = {
    "target_value": ("rad", "commanded angle; NaN until a relative move starts"),
    "tolerance": ("rad", "largest allowed |value - target_value|"),
    "soft_limit_min": ("rad", "lowest angle the move may reach"),
    "soft_limit_max": ("rad", "highest angle the move may reach"),
    "velocity": ("rad/s", "highest velocity the move may take"),
    "value": ("rad", "final angle: mean of the sensor from value_from_s to value_to_s"),
    "value_uncertainty": ("rad", "uncertainty of value (the sensor's noise averaged)"),
    "value_from_s": ("s", "start of the window value is averaged over (run time)"),
    "value_to_s": ("s", "end of that window"),
    "final_error": ("rad", "value - target_value; NaN until the move ends"),
    "settle_time": ("s", "from the move's start until within tolerance to stay"),
    "learned_step_forward": ("rad", "step per forward cycle as learned in the move"),
    "learned_step_backward": ("rad", "step per backward cycle (negative) as learned"),
}


def lay_out(run: h5py.Group, move: MoveSetup) -> None:
    instrument = run.create_group(layout.INSTRUMENT)
    instrument.attrs["NX_class"] = "NXinstrument"
    group = run.create_group(layout.POSITIONER)
    group.attrs["NX_class"] = "NXpositioner"
    known = {
        "target_value": move.target_rad,
        "tolerance": move.tolerance_rad,
        "soft_limit_min": move.soft_limit_min_rad,
        "soft_limit_max": move.soft_limit_max_rad,
        "velocity": move.velocity_rad_s,
    }
    name = group.create_dataset("name", data=move.name.encode(), dtype=h5py.string_dtype())
    name.attrs["units"] = layout.NO_UNITS
    for key, (units, long_name) in _FIELDS.items():
        ds = group.create_dataset(key, data=known.get(key, math.nan), dtype=np.float64)
        ds.attrs["units"], ds.attrs["long_name"] = units, long_name
    steps = group.create_dataset("steps", data=-1, dtype=np.int64)
    steps.attrs["units"] = layout.NO_UNITS
    steps.attrs["long_name"] = "stick-slip cycles driven; -1 until the move ends"
    phases = group.create_group(layout.PHASES)
    phases.attrs["NX_class"] = "NXcollection"
    phases.attrs["description"] = "one row per phase of the move, in order, as each ends"
    text = h5py.string_dtype("utf-8", PHASE_BYTES)
    for key, dtype, units in (("name", text, ""), ("start_s", "f8", "s"), ("end_s", "f8", "s")):
        ds = phases.create_dataset(
            key, shape=(0,), maxshape=(None,), chunks=(64,), dtype=dtype, **layout.DEFLATE
        )
        ds.attrs["units"] = units


class PositionerWriter:
    """Writes a move's record into its laid-out ``positioner/`` (SWMR-safe: overwrites and
    appends only). ``io`` turns HDF5 failures into the recorder's one-line errors."""

    def __init__(self, group: h5py.Group, io: Callable[[], AbstractContextManager[None]]) -> None:
        self._group, self._io = group, io

    def started(self, target_rad: float) -> None:
        """The target, known as the move starts (a relative move's from where it is)."""
        with self._io():
            self._group["target_value"][()] = target_rad

    def phase(self, name: str, start_s: float, end_s: float) -> None:
        with self._io():
            table = self._group[layout.PHASES]
            n = table["name"].shape[0]
            for key, value in (("name", name.encode()[:PHASE_BYTES]), ("start_s", start_s),
                               ("end_s", end_s)):  # fmt: skip
                table[key].resize((n + 1,))
                table[key][n] = value

    def finished(self, result: MoveResult) -> None:
        g = self._group
        with self._io():
            for key, value in (
                ("value", result.value_rad),
                ("value_uncertainty", result.value_uncertainty_rad),
                ("value_from_s", result.value_from_s),
                ("value_to_s", result.value_to_s),
                ("final_error", result.value_rad - float(g["target_value"][()])),
                ("settle_time", result.settle_s),
                ("learned_step_forward", result.learned_step_forward_rad),
                ("learned_step_backward", result.learned_step_backward_rad),
            ):
                g[key][()] = value
            g["steps"][()] = result.steps


@dataclass(frozen=True)
class MoveRecord:
    """A move as its file holds it (NaN / -1 where not written yet)."""

    name: str
    target_rad: float
    tolerance_rad: float
    soft_limit_min_rad: float
    soft_limit_max_rad: float
    velocity_rad_s: float
    value_rad: float
    value_uncertainty_rad: float
    value_from_s: float
    value_to_s: float
    final_error_rad: float
    settle_s: float
    steps: int
    learned_step_forward_rad: float
    learned_step_backward_rad: float
    phases: tuple[PhaseSpan, ...]


def read(group: h5py.Group, refresh: bool) -> MoveRecord:
    """``refresh``: the file is being recorded (SWMR), read the latest values."""

    def value(key: str) -> float:
        ds = group[key]
        if refresh:
            ds.refresh()
        return float(ds[()])

    table = group[layout.PHASES]
    cols = {}
    for key in ("name", "start_s", "end_s"):
        if refresh:
            table[key].refresh()
        cols[key] = table[key][()]
    n = min(len(c) for c in cols.values())
    phases = tuple(
        PhaseSpan(_text(cols["name"][i]), float(cols["start_s"][i]), float(cols["end_s"][i]))
        for i in range(n)
    )
    return MoveRecord(
        name=_text(group["name"][()]),
        target_rad=value("target_value"),
        tolerance_rad=value("tolerance"),
        soft_limit_min_rad=value("soft_limit_min"),
        soft_limit_max_rad=value("soft_limit_max"),
        velocity_rad_s=value("velocity"),
        value_rad=value("value"),
        value_uncertainty_rad=value("value_uncertainty"),
        value_from_s=value("value_from_s"),
        value_to_s=value("value_to_s"),
        final_error_rad=value("final_error"),
        settle_s=value("settle_time"),
        steps=int(value("steps")),
        learned_step_forward_rad=value("learned_step_forward"),
        learned_step_backward_rad=value("learned_step_backward"),
        phases=phases,
    )


def _text(value: object) -> str:
    text = value.decode("utf-8", errors="replace") if isinstance(value, bytes) else str(value)
    return text.rstrip("\x00")
