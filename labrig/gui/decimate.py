"""Clip a long time-ordered trace to a view and reduce it to its envelope per pixel column.

pyqtgraph can do both itself, but it redoes them for every data update and again for every
range change (twice a frame while the plot scrolls), and scans all points for bounds each
time; for 10^6 points that is ~15 ms a frame. Here it is one binary search and one min/max
pass over the visible points, once per frame. Pure numpy, no Qt.
"""

from __future__ import annotations

import numpy as np


def envelope(
    x: np.ndarray, y: np.ndarray, x0: float, x1: float, columns: int
) -> tuple[np.ndarray, np.ndarray]:
    """The points of (x, y) within [x0, x1] (plus one either side, so lines reach the
    edges), reduced to (max, min) pairs in ``columns`` bins when there are more than
    2 × ``columns`` of them. NaN samples are skipped within a bin; a bin of NaN stays NaN.
    The first and last points of the whole trace follow, set apart by NaN, so the data
    bounds ("View All") still span the whole trace without lines drawn to them.
    """
    if x.size == 0:
        return x, y
    i0 = max(int(np.searchsorted(x, x0, "left")) - 1, 0)
    i1 = min(int(np.searchsorted(x, x1, "right")) + 1, x.size)
    xs, ys = x[i0:i1], y[i0:i1]
    columns = max(int(columns), 1)
    if xs.size > 2 * columns:
        per_bin = xs.size // columns
        whole = (xs.size // per_bin) * per_bin
        bins = ys[:whole].reshape(-1, per_bin)
        peaks = np.empty((bins.shape[0], 2))
        peaks[:, 0] = np.fmax.reduce(bins, axis=1)
        peaks[:, 1] = np.fmin.reduce(bins, axis=1)
        centres = xs[per_bin // 2 : whole : per_bin]
        xs = np.concatenate([np.repeat(centres, 2), xs[whole:]])
        ys = np.concatenate([peaks.reshape(-1), ys[whole:]])
    nan = np.array([np.nan])
    ends_x = (x[:1], nan, xs, nan, x[-1:])
    ends_y = (y[:1], nan, ys, nan, y[-1:])
    return np.concatenate(ends_x), np.concatenate(ends_y)
