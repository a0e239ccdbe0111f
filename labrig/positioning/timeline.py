"""The positioner's record of what it wrote, and what the sensor has shown of it since.

The rotor's state between two slips is one number, its *origin*: the angle it would have
with the SPA at 0 V, ``θ − k·V`` while it sticks to the SPA. Every slip — a stick-slip
cycle, a fast edge — opens a new `Segment` with a predicted shift of the origin. The sensor's
samples are sorted into the segments they were taken in (on the drive's timebase, behind
the sensor's own lag), so the controller always knows the last origin measured and what
was written after it but not yet measured (the write-ahead's latency): its prediction of
the origin at the write front is the one measured plus the shifts of the pending slips.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

KEEP_SAMPLES = 20_000  # per segment, the latest (a hold's origin is read over ≤ 50 ms)
FIRST_SAMPLES = 500  # per segment, the earliest too (a release's drag is read right after)


@dataclass
class Segment:
    """The rotor between two slips."""

    slip_start: int  # written sample where the slip that opened it began
    valid_from: int  # from here the rotor is at rest or in stick (the slip and a guard past)
    cause: str  # "start", "cycle", "edge" (a fast edge outside park) or "release" (in park)
    direction: int = 0  # a cycle's direction
    edge_from_v: float = 0.0
    edge_to_v: float = 0.0
    count: int = 0  # valid samples measured
    closed: bool = False  # a sample past its end was measured
    learned: bool = False  # its rest fed the step learner / its edge the drag learner
    _t: list[np.ndarray] = field(default_factory=list)
    _v: list[np.ndarray] = field(default_factory=list)
    _theta: list[np.ndarray] = field(default_factory=list)
    first: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (t, V, θ), earliest

    def add(self, t_s: np.ndarray, volts: np.ndarray, angle_rad: np.ndarray) -> None:
        if not t_s.size:
            return
        self._t.append(t_s)
        self._v.append(volts)
        self._theta.append(angle_rad)
        self.count += t_s.size
        if self.first is None or self.first[0].size < FIRST_SAMPLES:
            t, v, th = self.samples()
            self.first = (t[:FIRST_SAMPLES], v[:FIRST_SAMPLES], th[:FIRST_SAMPLES])
        kept = sum(a.size for a in self._t)
        if kept > 2 * KEEP_SAMPLES:
            t, v, th = self.samples()
            self._t, self._v, self._theta = (
                [t[-KEEP_SAMPLES:]],
                [v[-KEEP_SAMPLES:]],
                [th[-KEEP_SAMPLES:]],
            )

    def samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, V, θ) of the kept samples, oldest first."""
        if not self._t:
            empty = np.zeros(0)
            return empty, empty, empty
        if len(self._t) > 1:
            self._t = [np.concatenate(self._t)]
            self._v = [np.concatenate(self._v)]
            self._theta = [np.concatenate(self._theta)]
        return self._t[0], self._v[0], self._theta[0]

    def latest(self, window_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, V, θ) of the samples within ``window_s`` of the newest."""
        t, v, th = self.samples()
        if not t.size:
            return t, v, th
        keep = t >= t[-1] - window_s
        return t[keep], v[keep], th[keep]

    def origin_rad(
        self,
        stroke_rad_per_v: float,
        window_s: float,
        since_s: float = np.inf,
        *,
        history_s: float = 0.0,
        near_v: float = 0.0,
    ) -> tuple[float, float]:
        """(the origin over the newest ``window_s``, every sample from ``since_s``, and the
        samples of the newest ``history_s`` taken within ``near_v`` of the newest sample's
        volts; its standard error), rad."""
        t, v, th = self.samples()
        if not t.size:
            return math.nan, 0.0
        keep = (t >= t[-1] - window_s) | (t >= since_s)
        if history_s > 0.0:
            keep |= (t >= t[-1] - history_s) & (np.abs(v - v[-1]) <= near_v)
        v, th = v[keep], th[keep]
        origin = th - stroke_rad_per_v * v
        spread = float(np.std(origin, ddof=1)) / np.sqrt(origin.size) if origin.size > 1 else 0.0
        return float(np.mean(origin)), spread


class Written:
    """What was written, piece by piece, to look up the SPA volts at any written sample."""

    def __init__(self, first_v: float) -> None:
        self._starts: list[int] = [0]
        self._pieces: list[np.ndarray] = [np.array([first_v])]
        self._const: list[bool] = [True]
        self.count = 0  # samples written (the engine's ramp into first_v counts as first_v)
        self.front_v = first_v

    def skip_to(self, count: int) -> None:
        """The engine wrote ``count`` samples before the source's first (its ramp)."""
        self.count = count

    def add(self, spa_v: np.ndarray) -> None:
        constant = bool(spa_v.size and spa_v[0] == spa_v[-1] and np.all(spa_v == spa_v[0]))
        self._starts.append(self.count)
        self._pieces.append(spa_v[:1].copy() if constant else spa_v.copy())
        self._const.append(constant)
        self.count += spa_v.size
        self.front_v = float(spa_v[-1])

    def volts_at(self, index: np.ndarray) -> np.ndarray:
        where = np.searchsorted(np.asarray(self._starts), index, side="right") - 1
        out = np.empty(index.size)
        for k in np.unique(where):
            sel = where == k
            piece = self._pieces[k]
            if self._const[k]:
                out[sel] = piece[0]
            else:
                out[sel] = piece[np.clip(index[sel] - self._starts[k], 0, piece.size - 1)]
        return out

    def forget_before(self, index: int) -> None:
        """Pieces that end before ``index`` are measured: drop them (a long move's memory)."""
        keep = max(0, int(np.searchsorted(np.asarray(self._starts), index, side="right")) - 1)
        if keep > 1:
            del self._starts[:keep], self._pieces[:keep], self._const[:keep]
