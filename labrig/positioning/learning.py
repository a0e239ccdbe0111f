"""What the positioner learns from the sensor as it goes, per rig (and load): the step of a
stick-slip cycle in each direction, the SPA's stroke in the rotor's angle, and the drag of
a fast edge (the rotor slides a little with the SPAs that slip under it).

`Knowledge` may be kept across moves on one rig (a bench script, a sequence of moves): the
second move starts from what the first learned instead of the drive's prediction.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

STEP_WINDOW_CYCLES = 32  # the step is the slope over this many latest cycles: it follows a
# bench whose step changes within ~a write-ahead of cycles, and averages the sensor noise
PRIOR_UNCERTAINTY = 0.35  # an analytic prediction of the step is good to this (PHYSICS.md:
# the paper's model misses the SPA resonance, the sampled slip onset ...)
SEEDED_UNCERTAINTY = 0.05  # a step learned in an earlier move (the load may have changed)
LEARNED_FLOOR = 0.004  # what the slope of a chain of cycles is never trusted better than


class StepLearner:
    """The step of one direction (signed, rad per cycle), learned as the slope of the rotor's
    rest angle against the cycle count over the latest `STEP_WINDOW_CYCLES` measured cycles
    of one chain (cycles with no other slip between them)."""

    def __init__(self, prior_rad: float, uncertainty: float = PRIOR_UNCERTAINTY) -> None:
        self.prior_rad, self.prior_uncertainty = prior_rad, uncertainty
        self._chain: deque[tuple[int, float]] = deque(maxlen=STEP_WINDOW_CYCLES + 1)
        self.step_rad, self.uncertainty = prior_rad, uncertainty
        self.learned = False

    def break_chain(self) -> None:
        """Something other than a cycle of this direction slipped the rotor."""
        self._chain.clear()

    def rest(self, cycle: int, angle_rad: float) -> None:
        """The rotor's rest angle after ``cycle`` cycles of this direction (the chain's
        count), measured once its segment is complete."""
        self._chain.append((cycle, angle_rad))
        if len(self._chain) < 2:
            return
        n, theta = (np.array(v, dtype=np.float64) for v in zip(*self._chain, strict=True))
        dn, dtheta = n - n.mean(), theta - theta.mean()
        slope = float(np.dot(dn, dtheta) / np.dot(dn, dn))  # least squares
        if len(n) > 2:
            scatter = math.sqrt(float(np.sum((dtheta - slope * dn) ** 2)) / (len(n) - 2))
            spread = scatter / math.sqrt(float(np.dot(dn, dn)))
        else:
            spread = abs(slope) * 0.05  # two rests: trust it loosely
        if slope * self.prior_rad <= 0:
            return  # a stalled or reversed chain says nothing about a step
        self.step_rad = float(slope)
        self.uncertainty = max(LEARNED_FLOOR, spread / abs(slope))
        self.learned = True

    def seed(self, step_rad: float) -> None:
        """Start from a step learned before (an earlier move on this rig)."""
        self.prior_rad = self.step_rad = step_rad
        self.prior_uncertainty = self.uncertainty = SEEDED_UNCERTAINTY
        self.learned = True


class StrokeLearner:
    """The SPA's stroke as the rotor follows it in stick, rad per volt at the SPA: the slope
    of angle against voltage within one stick segment that spanned enough volts, averaged
    over segments (hysteresis makes the local slope differ from the calibrated one)."""

    MIN_SPAN_V = 10.0

    def __init__(self, prior_rad_per_v: float) -> None:
        self.rad_per_v = prior_rad_per_v
        self._weight = 1.0  # the prior counts as one segment

    def segment(self, volts: np.ndarray, angle_rad: np.ndarray) -> None:
        if volts.size < 10 or float(np.ptp(volts)) < self.MIN_SPAN_V:
            return
        slope = float(np.polyfit(volts, angle_rad, 1)[0])
        if not 0.3 * self.rad_per_v < slope < 3.0 * self.rad_per_v:
            return  # a slip inside the window, not a stroke
        self._weight = min(self._weight + 1.0, 8.0)
        self.rad_per_v += (slope - self.rad_per_v) / self._weight


@dataclass
class DragLearner:
    """The rotor's shift across a release (a fast edge of the SPA to 0 V) against the edge's
    volts ΔV, one line a + c·|ΔV| per sign of the edge, fitted to every release seen (through
    zero while they span under 5 V). On the paper bench a falling edge drags the rotor back
    by −1.3 µrad from 10 V, −2.4 µrad from 30 V at 0 g (−3.4, −6.4 µrad at 1.5 g)."""

    seen: dict[int, list[tuple[float, float]]] = field(
        default_factory=lambda: {-1: [], 1: []}
    )  # sign -> [(|ΔV|, shift rad)]

    def line(self, sign: int) -> tuple[float, float]:
        """(a rad, c rad/V) for edges of ``sign``."""
        seen = self.seen[sign]
        if not seen:
            return 0.0, 0.0
        volts, shifts = (np.array(v) for v in zip(*seen, strict=True))
        if float(np.ptp(volts)) < 5.0:
            return 0.0, float(np.sum(volts * shifts) / np.sum(volts * volts))
        c, a = np.polyfit(volts, shifts, 1)
        return float(a), float(c)

    def rad_per_v(self, sign: int) -> float:
        return self.line(sign)[1]

    def predict_rad(self, delta_v: float) -> float:
        if abs(delta_v) < 0.01:
            return 0.0
        a, c = self.line(1 if delta_v > 0 else -1)
        return a + c * abs(delta_v)

    def edge(self, delta_v: float, shift_rad: float) -> None:
        if abs(delta_v) >= 0.1:
            self.seen[1 if delta_v > 0 else -1].append((abs(delta_v), shift_rad))


@dataclass
class EdgeLearner:
    """The origin's shift across a re-centring edge of the fine phase beyond −k·ΔV (its
    drag, and with hysteresis the SPA's own departure from k·V across the edge), per sign
    of the edge: the median shift per volt of the `NEAREST` edges seen whose |ΔV| is within
    a factor `SPAN` of the one asked, times its |ΔV| — local, since the drag is not a line in
    the volts (0 g: −0.13 µrad/V from 10 V, −0.08 from 30 V, −0.14 from 150 V), robust to an
    edge whose approach left the SPA on another branch, and no shift for a small edge (a
    line's intercept, given to every small re-centre, could miss the band the same way each
    time). None where too few were seen: the caller falls back to the releases' drag."""

    NEAREST, SPAN, AT_LEAST = 5, 2.0, 3
    seen: dict[int, list[tuple[float, float]]] = field(
        default_factory=lambda: {-1: [], 1: []}
    )  # sign -> [(|ΔV|, shift rad)], the latest `KEEP`
    KEEP = 64

    def predict_rad(self, delta_v: float) -> float | None:
        volts = abs(delta_v)
        near = [(v, s) for v, s in self.seen[1 if delta_v > 0 else -1]
                if volts / self.SPAN <= v <= volts * self.SPAN]  # fmt: skip
        if volts < 0.1 or len(near) < self.AT_LEAST:
            return None
        near.sort(key=lambda p: abs(math.log(p[0] / volts)))
        return float(np.median([s / v for v, s in near[: self.NEAREST]])) * volts

    def edge(self, delta_v: float, shift_rad: float) -> None:
        if abs(delta_v) >= 0.1 and math.isfinite(shift_rad):
            seen = self.seen[1 if delta_v > 0 else -1]
            seen.append((abs(delta_v), shift_rad))
            del seen[: -self.KEEP]


@dataclass
class Knowledge:
    """What a rig's positioner has learned, to be carried from move to move."""

    step_rad: dict[int, float] = field(default_factory=dict)  # by direction ±1
    stroke_rad_per_v: float | None = None
    drag: DragLearner = field(default_factory=DragLearner)  # the releases (to 0 V)
    recentre: EdgeLearner = field(default_factory=EdgeLearner)  # the fine phase's edges
