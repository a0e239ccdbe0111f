"""`labrig study --plot X Y RESULT`: a heat map of a result over two axes, as a PNG.

The done rows of the study file are binned on X and Y: on the design's own values where an
axis has few (a grid), else on `BINS` equal bins; a cell is the mean of the result over its
rows (so over every other axis of the design: the title says so). Rendered with pyqtgraph
offscreen, as `labrig.gui.figures` renders the paper's figures.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.errors import ConfigError
from labrig.twin.points import RESULT_NAMES

BINS = 100
MAX_GRID_VALUES = 400  # an axis with at most this many distinct values is binned on them
IMAGE_PX = (760, 560)


@dataclass(frozen=True, eq=False)
class HeatMap:
    x_name: str
    y_name: str
    result: str
    x_edges: np.ndarray
    y_edges: np.ndarray
    cells: np.ndarray  # (x bins, y bins), NaN where no row fell
    units: tuple[str, str, str]
    others: tuple[str, ...]  # the axes averaged over


def heat_map(path: Path, x: str, y: str, result: str) -> HeatMap:
    from labrig.twin.study_file import DONE, STATUS, read_results

    with read_results(path) as data:
        axes = [n.removesuffix("_indices") for n in data.attrs if n.endswith("_indices")]
        for name, role in ((x, "X"), (y, "Y")):
            if name not in axes:
                raise ConfigError(
                    f"--plot: {role} {name!r} is not an axis of {path}; axes: {', '.join(axes)}"
                )
        if result not in RESULT_NAMES:
            raise ConfigError(
                f"--plot: result {result!r} unknown; results: {', '.join(RESULT_NAMES)}"
            )
        done = data[DONE][()] == 1
        ok = data[STATUS][()][done] == 0
        xs, ys, zs = (data[n][()][done] for n in (x, y, result))
        units = tuple(str(data[n].attrs.get("units", "")) for n in (x, y, result))
    if not ok.any():
        raise ConfigError(f"{path}: no point done with a result yet: nothing to plot")
    # the cells span every point done, a refused one too: what the model refuses shows empty
    x_edges, y_edges = _edges(xs), _edges(ys)
    xs, ys, zs = xs[ok], ys[ok], zs[ok]
    ix = np.clip(np.searchsorted(x_edges, xs, side="right") - 1, 0, x_edges.size - 2)
    iy = np.clip(np.searchsorted(y_edges, ys, side="right") - 1, 0, y_edges.size - 2)
    shape = (x_edges.size - 1, y_edges.size - 1)
    sums, counts = np.zeros(shape), np.zeros(shape)
    np.add.at(sums, (ix, iy), zs)
    np.add.at(counts, (ix, iy), 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cells = sums / counts
    others = tuple(a for a in axes if a not in (x, y))
    return HeatMap(x, y, result, x_edges, y_edges, cells, (units[0], units[1], units[2]), others)


def _edges(values: np.ndarray) -> np.ndarray:
    """Bin edges: midway between the distinct values of a grid axis (values repeat), else
    equal bins, `BINS` or fewer (about √rows: a sparse sample gets cells it fills)."""
    distinct = np.unique(values)
    if distinct.size == 1:
        return np.array([distinct[0] - 0.5, distinct[0] + 0.5])
    if distinct.size <= min(MAX_GRID_VALUES, values.size // 2):
        mid = (distinct[1:] + distinct[:-1]) / 2
        return np.concatenate([[2 * distinct[0] - mid[0]], mid, [2 * distinct[-1] - mid[-1]]])
    bins = min(BINS, max(1, math.isqrt(values.size)))
    return np.linspace(distinct[0], distinct[-1], bins + 1)


def render_png(m: HeatMap, out: Path) -> None:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")  # files only: no screen needed
    import pyqtgraph as pg
    from pyqtgraph.exporters import ImageExporter

    pg.setConfigOptions(background="w", foreground="k", antialias=True)
    app = pg.mkQApp()
    layout = pg.GraphicsLayoutWidget(size=IMAGE_PX)
    (x_unit, x_scale), (y_unit, y_scale), (z_unit, z_scale) = (_shown(u) for u in m.units)
    title = f"{m.result} ({z_unit})" + (f", mean over {', '.join(m.others)}" if m.others else "")
    plot = layout.addPlot(row=0, col=0, title=title)
    plot.setLabel("bottom", _label(m.x_name, x_unit))
    plot.setLabel("left", _label(m.y_name, y_unit))
    cells = m.cells * z_scale
    finite = cells[np.isfinite(cells)]
    levels = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    cmap = pg.colormap.get("viridis")
    # a mesh on the bin edges: the cells of a log grid are drawn at their own widths; a
    # cell no point fell in (NaN) is not drawn
    xx, yy = np.meshgrid(m.x_edges * x_scale, m.y_edges * y_scale, indexing="ij")
    mesh = pg.PColorMeshItem(xx, yy, cells, colorMap=cmap, levels=levels, antialiasing=False)
    plot.addItem(mesh)
    bar = pg.ColorBarItem(
        values=levels, colorMap=cmap, label=_label(m.result, z_unit), interactive=False
    )
    bar.setImageItem(mesh, insert_in=plot)
    layout.show()
    app.processEvents()
    exporter = ImageExporter(layout.scene())
    exporter.parameters()["width"] = IMAGE_PX[0]
    exporter.export(str(out))
    layout.close()


# The file is SI; the figure shows the units the paper's figures use (and pyqtgraph then
# adds no "x0.001" of its own to an axis)
SHOWN = {"rad": ("µrad", 1e6), "rad/s": ("mrad/s", 1e3), "kg": ("g", 1e3), "s": ("ms", 1e3)}


def _shown(units: str) -> tuple[str, float]:
    return SHOWN.get(units, (units, 1.0))


def _label(name: str, units: str) -> str:
    return f"{name} ({units})" if units else name
