"""A rolling (x, y) trace of bounded length for live plots; pure numpy, no Qt.

Appends are amortised O(1): the arrays are twice the capacity and the newest `capacity`
points are moved to the front only when the end is reached, so a view is always one
contiguous slice (what pyqtgraph's clip-to-view and downsampling want).
"""

from __future__ import annotations

import numpy as np


class RollingTrace:
    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity={capacity}: must be >= 1")
        self.capacity = capacity
        self._x = np.empty(2 * capacity)
        self._y = np.empty(2 * capacity)
        self._start = 0
        self._end = 0

    def __len__(self) -> int:
        return self._end - self._start

    def clear(self) -> None:
        self._start = self._end = 0

    def extend(self, x: np.ndarray, y: np.ndarray) -> None:
        k = len(x)
        if k >= self.capacity:  # the chunk alone fills the trace
            self._x[: self.capacity] = x[-self.capacity :]
            self._y[: self.capacity] = y[-self.capacity :]
            self._start, self._end = 0, self.capacity
            return
        if self._end + k > self._x.size:
            keep = min(len(self), self.capacity - k)
            src = slice(self._end - keep, self._end)
            self._x[:keep] = self._x[src]
            self._y[:keep] = self._y[src]
            self._start, self._end = 0, keep
        self._x[self._end : self._end + k] = x
        self._y[self._end : self._end + k] = y
        self._end += k
        self._start = max(self._start, self._end - self.capacity)

    def view(self) -> tuple[np.ndarray, np.ndarray]:
        """The newest <= capacity points, oldest first (views: valid until the next extend)."""
        return self._x[self._start : self._end], self._y[self._start : self._end]

    @property
    def last_x(self) -> float | None:
        return float(self._x[self._end - 1]) if len(self) else None
