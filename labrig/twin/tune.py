"""`labrig tune`: the drive that maximises an objective on the twin, within every preflight
limit of the rig.

A candidate drive is planned as a run would plan it (`labrig.plan.plan_point`: the rig's
preflight, DAQ, amplifier, SPA and sensor checks, against the PCI-6733's own limits as
`labrig check` does); a refused one is out, whatever its step. An accepted one is simulated
on the twin (`labrig.twin.points.evaluate`: the rig's physics preset with its sim.physics
and the load, the bare physics of `labrig simulate`).

The search is derivative-free because the step is a staircase in the drive (slip onset falls
on the sample grid): a Latin hypercube over the free parameters' box, then a pattern search
(compass steps, halved when none improves) from the best two. At the optimum every free
parameter is moved a little either way: a move that the physics would reward but the
preflight refuses names the limit that binds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from labrig.twin.design import Axis, Design
from labrig.twin.points import STATUS_OK, Setting, evaluate

if TYPE_CHECKING:
    from labrig.config import RigConfig
    from labrig.plan import PointPlan
    from labrig.rig import Check
# The search box per waveform: (name, low, high, log). Rise share is the rise's part of the
# period (a power drive's rise_s = share / frequency); wide enough that the preflight, not
# the box, bounds a real rig.
SPACE: dict[str, tuple[tuple[str, float, float, bool], ...]] = {
    "power": (
        ("amplitude_v", 10.0, 400.0, False),
        ("frequency_hz", 20.0, 20e3, True),
        ("n", 1.0, 32.0, False),
        ("rise_share", 0.05, 0.95, False),
    ),
    "sawtooth": (
        ("amplitude_v", 10.0, 400.0, False),
        ("frequency_hz", 20.0, 20e3, True),
        ("rise_share", 0.5, 0.995, False),
    ),
}
FIRST_SAMPLES_PER_DIM, FIRST_SAMPLES_MIN = 24, 32  # the Latin hypercube's size
SMALLEST_STEP = 1 / 1024  # of a parameter's box: the pattern search stops below it
PROBE_STEP = 1 / 200  # of the box: how far the binding-limit probe moves each parameter
SEED = 20180918  # the search is deterministic: the same rig and load find the same drive


@dataclass(frozen=True)
class Candidate:
    waveform: str
    values: dict[str, float]  # every parameter of SPACE[waveform], rise share included
    objective: float  # -inf when refused or not simulated
    step_rad: float
    refused: tuple[Check, ...] = ()
    mode: int = -1

    @property
    def drive(self) -> dict[str, float]:
        """The drive's own parameters (rise share turned into rise_s or rise_fraction)."""
        values = dict(self.values)
        share = values.pop("rise_share")
        if self.waveform == "power":
            values["rise_s"] = share / values["frequency_hz"]
        else:
            values["rise_fraction"] = share
        return values


@dataclass(frozen=True)
class Tuned:
    objective: str
    load_kg: float
    best: Candidate
    runner_up: Candidate | None
    binding: tuple[str, ...]  # what stops the optimum from going further
    free: tuple[str, ...]
    evaluations: int
    elapsed_s: float


class Twin:
    """The rig's preflight and twin, one candidate at a time (each remembered)."""

    def __init__(
        self, config: RigConfig, load_kg: float, objective: str, cycles: int, rate_hz: float
    ) -> None:
        self.config, self.load_kg, self.objective = config, load_kg, objective
        self.cycles, self.rate_hz = cycles, rate_hz
        self.seen: dict[tuple[str, tuple[float, ...]], Candidate] = {}

    def __call__(
        self, waveform: str, values: dict[str, float], *, limits: bool = True
    ) -> Candidate:
        key = (waveform, tuple(values[n] for n, *_ in SPACE[waveform]))
        if key in self.seen and (limits or math.isfinite(self.seen[key].step_rad)):
            return self.seen[key]
        from drivers.errors import ConfigError

        blank = Candidate(waveform, dict(values), -math.inf, math.nan)
        try:
            refused = tuple(self._plan(blank).refused)
        except ConfigError:  # no such drive (a rise past the period): no candidate
            self.seen[key] = blank
            return blank
        candidate = Candidate(waveform, dict(values), -math.inf, math.nan, refused)
        if not refused or not limits:
            candidate = self._simulated(candidate)
        self.seen[key] = candidate
        return candidate

    def _plan(self, candidate: Candidate) -> PointPlan:
        from drivers.ni_products import PCI_6733
        from labrig.plan import plan_point
        from labrig.sequence import DriveSpec, Point, RunSpec

        spec = DriveSpec(candidate.waveform, **candidate.drive)
        point = Point(0, {}, spec, {"load_kg": self.load_kg})
        run = RunSpec(cycles=self.cycles)
        return plan_point(self.config, PCI_6733.ao, run, point, simulated=self.config.uses_sim)

    def _simulated(self, c: Candidate) -> Candidate:
        sim = self.config.sim
        fixed = (*sim.physics.items(), ("load_kg", self.load_kg))
        setting = Setting(sim.preset, c.waveform, tuple(fixed), self.cycles, self.rate_hz)
        names = tuple(c.drive)
        out = evaluate(setting, names, np.array([[c.drive[n] for n in names]]))
        if out["status"][0] != STATUS_OK:
            return c
        step = float(out["mean_step_rad"][0])
        value = -math.inf if c.refused else self.value(c, step)
        return Candidate(c.waveform, c.values, value, step, c.refused, int(out["mode"][0]))

    def value(self, c: Candidate, step_rad: float) -> float:
        """The objective of ``c`` with its steady step ``step_rad``, limits aside."""
        if self.objective == "velocity":
            return step_rad * c.values["frequency_hz"]
        if self.objective == "step-per-charge":  # a cycle draws C·V0 into the SPAs
            return step_rad / (self.config.spa.capacitance_f * c.values["amplitude_v"])
        return step_rad


def tune(
    config: RigConfig,
    load_kg: float,
    objective: str = "step",
    held: dict[str, float] | None = None,
    waveforms: tuple[str, ...] = ("power", "sawtooth"),
    cycles: int = 20,
    on_progress: Callable[[int], None] = lambda n: None,
) -> Tuned:
    """The best drive on the twin of ``config`` at ``load_kg`` for ``objective``, with the
    parameters in ``held`` (names of `SPACE`, rise_share included) held."""
    from labrig.config.resolve import physics_params

    started = time.monotonic()
    held = held or {}
    # a load the preload cannot hold is the model's refusal, said as such (not "no drive")
    physics_params(config.sim.preset, {**config.sim.physics, "load_kg": load_kg})
    twin = Twin(config, load_kg, objective, cycles, config.daq.rate_hz)
    found: list[Candidate] = []
    free_names: set[str] = set()
    for waveform in waveforms:
        space = [s for s in SPACE[waveform] if s[0] not in held]
        free_names |= {s[0] for s in space}
        fixed = {name: held[name] for name, *_ in SPACE[waveform] if name in held}
        search = _Search(twin, waveform, space, fixed)
        found += search.run()
        on_progress(len(twin.seen))
    ranked = sorted(
        (c for c in {id(c): c for c in twin.seen.values()}.values() if math.isfinite(c.objective)),
        key=lambda c: -c.objective,
    )
    if not ranked:
        from drivers.errors import LimitError

        raise LimitError(
            "no drive within the search range passes the rig's preflight with the values held"
        )
    best = ranked[0]
    runner_up = next((c for c in ranked[1:] if _distinct(c, best)), None)
    binding = _binding(twin, best, [s for s in SPACE[best.waveform] if s[0] not in held])
    return Tuned(
        objective,
        load_kg,
        best,
        runner_up,
        binding,
        tuple(sorted(free_names)),
        len(twin.seen),
        time.monotonic() - started,
    )


class _Search:
    def __init__(
        self,
        twin: Twin,
        waveform: str,
        space: list[tuple[str, float, float, bool]],
        fixed: dict[str, float],
    ) -> None:
        self.twin, self.waveform, self.fixed = twin, waveform, fixed
        self.axes = tuple(Axis(n, lo, hi, log=log) for n, lo, hi, log in space)

    def values(self, unit: np.ndarray) -> dict[str, float]:
        """The drive at ``unit`` in the box; its frequency one that makes a whole number of
        DAQ samples a period (the only ones a drive can have)."""
        scaled = {
            a.name: float(a.scaled(np.clip(u, 0.0, 1.0)))
            for a, u in zip(self.axes, unit, strict=True)
        }
        if "frequency_hz" in scaled:
            rate_hz = self.twin.rate_hz
            scaled["frequency_hz"] = rate_hz / round(rate_hz / scaled["frequency_hz"])
        return self.fixed | scaled

    def score(self, unit: np.ndarray) -> float:
        return self.twin(self.waveform, self.values(unit)).objective

    def run(self) -> list[Candidate]:
        if not self.axes:
            return [self.twin(self.waveform, self.fixed)]
        size = max(FIRST_SAMPLES_MIN, FIRST_SAMPLES_PER_DIM * len(self.axes))
        unit = _unit(len(self.axes), size)
        scores = np.array([self.score(u) for u in unit])
        starts = [unit[i] for i in np.argsort(-scores)[:2] if math.isfinite(scores[i])]
        return [self._pattern(u) for u in starts]

    def _pattern(self, unit: np.ndarray) -> Candidate:
        best, step = self.score(unit), 1 / 8
        while step >= SMALLEST_STEP:
            moved = False
            for k in range(unit.size):
                for sign in (1, -1):
                    trial = unit.copy()
                    trial[k] = np.clip(trial[k] + sign * step, 0.0, 1.0)
                    score = self.score(trial)
                    if score > best:
                        best, unit, moved = score, trial, True
                        break
            if not moved:
                step /= 2
        return self.twin(self.waveform, self.values(unit))


def _unit(dims: int, size: int) -> np.ndarray:
    """A Latin hypercube of ``size`` points in the unit box of ``dims`` dimensions."""
    axes = tuple(Axis(f"x{k}", 0.0, 1.0) for k in range(dims))
    return Design("lhs", axes, size, SEED).values(np.arange(size))


def _distinct(a: Candidate, b: Candidate) -> bool:
    """Another drive, not the optimum a hair away: another waveform, or a parameter off by
    more than 5 % of its search range."""
    if a.waveform != b.waveform:
        return True
    return any(
        abs(_unit_of(lo, hi, log, a.values[n]) - _unit_of(lo, hi, log, b.values[n])) > 0.05
        for n, lo, hi, log in SPACE[a.waveform]
    )


def _unit_of(low: float, high: float, log: bool, value: float) -> float:
    if log:
        return math.log(value / low) / math.log(high / low)
    return (value - low) / (high - low)


def _binding(
    twin: Twin, best: Candidate, space: list[tuple[str, float, float, bool]]
) -> tuple[str, ...]:
    """What the physics would go past the optimum for, and what stops it there: each free
    parameter moved by `PROBE_STEP` of its box either way; a move the twin rewards that the
    preflight refuses names its refused check; an optimum at the box's edge, the box."""
    binding: dict[str, None] = {}
    for name, low, high, log in space:
        at = _unit_of(low, high, log, best.values[name])
        for sign in (1, -1):
            moved = at + sign * PROBE_STEP
            if not 0.0 <= moved <= 1.0:
                edge = "upper" if sign > 0 else "lower"
                binding[f"the search range of {name} ({edge} end)"] = None
                continue
            value = low * (high / low) ** moved if log else low + (high - low) * moved
            probe = twin(best.waveform, best.values | {name: value}, limits=False)
            better = (
                math.isfinite(probe.step_rad) and twin.value(probe, probe.step_rad) > best.objective
            )
            if better and probe.refused:
                for check in probe.refused:
                    binding[f"{check} (moving {name} {'up' if sign > 0 else 'down'})"] = None
    return tuple(binding)
