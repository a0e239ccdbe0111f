"""What the positioner learned, kept between commands: `labrig move` then `labrig move` again
starts from the steps, stroke and release drag the first learned, as a person at the bench
would remember them.

The file sits beside the simulated rotor's state, ``<sim.rotor_state_file>.positioner.json``
(the two describe one bench: deleting the rotor's state forgets both), and holds one
`Knowledge` per *condition*: the drive (shape and parameters, the base number chosen for the
load) and the bench's physics (load, preload, ...). A move under another load starts from
the physics again; coming back to a load starts from what was learned there. A real bench
has no rotor state file: it keeps its knowledge in ``motor.positioner_state_file`` (which
any rig may set; it wins over the simulated default), and without it nothing between
commands.

Written to a temporary file and renamed (a reader never sees half of it); a file that does
not read as such is refused in one line before any output.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from drivers.errors import ConfigError
from labrig.config import RigConfig
from labrig.positioning.learning import DragLearner, EdgeLearner, Knowledge

SUFFIX = ".positioner.json"
VERSION = 1
KEEP_RELEASES = 64  # per sign of edge, the latest: the drag's line is fitted to these


def path_of(config: RigConfig) -> Path | None:
    """Where ``config``'s rig keeps what its positioner learned (``motor.positioner_state_file``,
    else beside the simulated rotor's state); None: nowhere."""
    if config.motor.positioner_state_file:
        return Path(config.motor.positioner_state_file).expanduser()
    state = config.sim.rotor_state_file if config.uses_sim else None
    return Path(state + SUFFIX) if state else None


def condition(drive: str, physics: dict[str, Any]) -> str:
    """The key a `Knowledge` is kept under: what the learned step depends on."""
    return json.dumps({"drive": drive, "physics": physics}, sort_keys=True)


def load(path: Path, key: str) -> Knowledge:
    """The knowledge kept in ``path`` for ``key`` (an empty one if none is)."""
    entry = _read(path).get(key)
    if entry is None:
        return Knowledge()
    try:
        steps = {int(d): float(v) for d, v in entry["step_rad"].items()}
        stroke = entry["stroke_rad_per_v"]
        seen, recentred = (
            {int(sign): [(float(v), float(s)) for v, s in pairs] for sign, pairs in d.items()}
            for d in (entry["drag"], entry.get("recentre", {"-1": [], "1": []}))
        )  # a file from before the re-centres were learned has none
        if set(steps) - {1, -1} or set(seen) != {1, -1} or set(recentred) != {1, -1}:
            raise ValueError
        edges = [*seen.values(), *recentred.values()]
        values = [*steps.values(), *(x for p in edges for pair in p for x in pair)]
        if stroke is not None:
            values.append(float(stroke))
        if not all(math.isfinite(v) for v in values):
            raise ValueError
    except (KeyError, TypeError, ValueError, AttributeError):
        raise _not_ours(path) from None
    return Knowledge(
        step_rad=steps,
        stroke_rad_per_v=None if stroke is None else float(stroke),
        drag=DragLearner(seen),
        recentre=EdgeLearner(recentred),
    )


def save(path: Path, key: str, knowledge: Knowledge) -> None:
    """Keep ``knowledge`` under ``key`` in ``path`` (the other conditions kept as they
    are); `OSError` when it cannot be written."""
    try:
        kept = _read(path)
    except ConfigError:
        kept = {}  # a file that is not ours: replaced (it was refused before the move)
    kept[key] = {
        "step_rad": {str(d): v for d, v in knowledge.step_rad.items()},
        "stroke_rad_per_v": knowledge.stroke_rad_per_v,
        "drag": {str(s): p[-KEEP_RELEASES:] for s, p in knowledge.drag.seen.items()},
        "recentre": {str(s): p for s, p in knowledge.recentre.seen.items()},
    }
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(
        json.dumps({"version": VERSION, "conditions": kept}, indent=1), encoding="utf-8"
    )
    temporary.replace(path)


def check(path: Path) -> None:
    """`ConfigError` in one line when ``path`` exists and is not such a file."""
    _read(path)


def _read(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return {}
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read it: {exc.strerror}") from None
    try:
        data = json.loads(text)
        if data.get("version") != VERSION or not isinstance(data.get("conditions"), dict):
            raise ValueError
    except (ValueError, AttributeError):
        raise _not_ours(path) from None
    conditions: dict[str, Any] = data["conditions"]
    return conditions


def _not_ours(path: Path) -> ConfigError:
    return ConfigError(
        f"{path}: not what a positioner learned (expected labrig's JSON, version {VERSION}); "
        "delete it to start the moves from the physics"
    )
