"""Plot conventions shared by every GUI plot: white background, units in every axis label,
fast curves for long traces, and a second axis that shows the same data in another unit.

Units go in the label text: pyqtgraph's own unit handling would rescale "µrad" to "kµrad".
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyqtgraph as pg

# Tableau's ten colours: distinct in print and for the common colour-vision deficiencies.
PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)

pg.setConfigOptions(background="w", foreground="k", antialias=False)


class ScaledAxis(pg.AxisItem):
    """An axis showing ``factor`` × the view's values, with round ticks in its own unit
    (e.g. the DAQ volts beside SPA volts, the rotor angle beside its displacement)."""

    def __init__(self, orientation: str, factor: float, **kwargs: Any) -> None:
        super().__init__(orientation, **kwargs)
        self.factor = factor

    def set_factor(self, factor: float) -> None:
        self.factor = factor
        self.picture = None  # redraw the ticks
        self.update()

    def tickValues(self, minVal: float, maxVal: float, size: float) -> Any:  # noqa: N802
        lo, hi = sorted((minVal * self.factor, maxVal * self.factor))
        levels = super().tickValues(lo, hi, size)
        return [
            (spacing / self.factor, [v / self.factor for v in values]) for spacing, values in levels
        ]

    def tickStrings(self, values: list[float], scale: float, spacing: float) -> list[str]:  # noqa: N802
        return super().tickStrings([v * self.factor for v in values], scale, spacing * self.factor)


def new_plot(
    title: str, x_label: str, y_label: str, *, right: ScaledAxis | None = None, **kwargs: Any
) -> pg.PlotWidget:
    axis_items = {"right": right} if right is not None else {}
    widget = pg.PlotWidget(axisItems=axis_items, **kwargs)
    item = widget.getPlotItem()
    item.setTitle(title, size="10pt")
    item.setLabel("bottom", x_label)
    item.setLabel("left", y_label)
    item.showGrid(x=True, y=True, alpha=0.2)
    for name in ("left", "bottom", "right"):
        item.getAxis(name).enableAutoSIPrefix(False)  # no "(x0.001)": units are in the label
    if right is not None:
        item.showAxis("right")
    item.getViewBox().setMouseMode(pg.ViewBox.RectMode)  # drag a box to zoom, right-click back
    widget.setMinimumHeight(110)
    return widget


def fast_curve(
    plot: pg.PlotWidget, colour: str, name: str | None = None, *, all_finite: bool = False
) -> pg.PlotDataItem:
    """A curve for 10^6 points: peak downsampling to the pixels, clipped to the view.

    ``all_finite`` skips the NaN scan (the drive); sensor data keep it, a NaN is a gap.
    """
    curve = plot.plot(pen=pg.mkPen(colour, width=1), name=name, connect="finite")
    curve.setDownsampling(auto=True, method="peak")
    curve.setClipToView(True)
    curve.setSkipFiniteCheck(all_finite)
    curve.setDynamicRangeLimit(None)  # its check scans every point of every frame
    curve.curve.setSegmentedLineMode("on")  # see envelope_curve
    return curve


def envelope_curve(plot: pg.PlotWidget, colour: str) -> pg.PlotDataItem:
    """A curve for data already reduced to (max, min) pairs per pixel column.

    Drawn as separate line segments: Qt's 1-px path rendering leaves holes in such
    back-and-forth paths (flat stretches of a noisy trace vanished in screenshots).
    """
    curve = plot.plot(pen=pg.mkPen(colour, width=1), connect="finite")
    curve.setDynamicRangeLimit(None)
    curve.curve.setSegmentedLineMode("on")
    return curve


def finite(values: np.ndarray) -> np.ndarray:
    return values[np.isfinite(values)]
