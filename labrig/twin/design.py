"""The points of a design study: a grid, random, or Latin-hypercube design over named axes.

A point's values depend only on its index and the design (axes, size, seed), never on how
the points are batched: a study restarted with other batches, another worker count or
another cluster computes the same point under the same index. That index is the point's
identity in the study file (its row), which is what lets a killed study resume.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

METHODS = ("grid", "random", "lhs")
# Random numbers are drawn per block of this many indices from a generator seeded with
# (seed, block): any index's values are computed without drawing those of all before it.
RANDOM_BLOCK = 4096
# At most this many points: the file is laid out whole (every column allocated and filled,
# ~8 B an axis or result per point: ~1 GB at 4 axes), and a Latin hypercube holds a
# permutation per axis on the client (8 B an axis per point: 320 MB at 4 axes).
MAX_POINTS = 10_000_000


@dataclass(frozen=True)
class Axis:
    """One varied parameter: explicit ``values`` (a grid), or a range ``low``..``high``
    (``num`` values for a grid; uniform, or log-uniform if ``log``, for random and LHS)."""

    name: str
    low: float
    high: float
    num: int = 0  # grid values over low..high; 0 for explicit values or a sampled design
    log: bool = False
    values: tuple[float, ...] = ()  # explicit grid values

    def grid(self) -> np.ndarray:
        if self.values:
            return np.asarray(self.values, dtype=float)
        if self.log:
            return np.geomspace(self.low, self.high, self.num)
        return np.linspace(self.low, self.high, self.num)

    def scaled(self, unit: np.ndarray) -> np.ndarray:
        """``unit`` in [0, 1) mapped onto the axis' range."""
        if self.log:
            return self.low * (self.high / self.low) ** unit
        return self.low + (self.high - self.low) * unit


@dataclass(frozen=True)
class Design:
    method: str  # one of METHODS
    axes: tuple[Axis, ...]
    size: int  # points; a grid's is the product of its axes' lengths
    seed: int = 0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    def values(self, indices: np.ndarray) -> np.ndarray:
        """The points ``indices`` (0 ≤ i < size), one row each, one column per axis."""
        indices = np.asarray(indices, dtype=np.int64)
        if self.method == "grid":
            grids = [a.grid() for a in self.axes]
            # the first axis outermost, as a sequence's [sweep] grid
            position = np.unravel_index(indices, tuple(g.size for g in grids))
            return np.column_stack([g[p] for g, p in zip(grids, position, strict=True)])
        unit = _uniform(self.seed, indices, len(self.axes))
        if self.method == "lhs":  # stratum of the point per axis, jittered within it
            strata = _strata(self.seed, self.size, len(self.axes))
            unit = (strata[:, indices].T + unit) / self.size
        return np.column_stack([a.scaled(unit[:, k]) for k, a in enumerate(self.axes)])


def _uniform(seed: int, indices: np.ndarray, dims: int) -> np.ndarray:
    out = np.empty((indices.size, dims))
    blocks = indices // RANDOM_BLOCK
    for block in np.unique(blocks):
        draws = np.random.default_rng([seed, int(block)]).random((RANDOM_BLOCK, dims))
        here = blocks == block
        out[here] = draws[indices[here] % RANDOM_BLOCK]
    return out


@functools.lru_cache(maxsize=2)
def _strata(seed: int, size: int, dims: int) -> np.ndarray:
    """Per axis, a permutation of the ``size`` strata (one per point): the Latin hypercube."""
    order = np.empty((dims, size), dtype=np.int64)
    for k in range(dims):
        # a stream apart from the jitter's blocks (their keys have two words, these three)
        order[k] = np.random.default_rng([seed, k, 0x1A7]).permutation(size)
    return order
