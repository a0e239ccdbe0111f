"""Live plots of a run: the drive and the rotor against time, the step of every cycle, and
the sweep's result as it grows (mean step against the innermost swept parameter, one curve
per value of the others: the paper's Fig. 10 when the sweep is load × n).

Data arrive in batches (`bridge.LiveBatch`) and wait until the next frame; a frame timer
moves them into rolling traces and redraws. Each frame draws only the visible part of a
trace, reduced to its envelope per pixel column (`decimate.envelope`), so 10^6 points in
view stay fluid. The time plots follow the newest
data until the user zooms or pans (drag a box to zoom, right-click for "View All"), and
follow again when "follow" is ticked.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QTimer
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from labrig.engine import PointResult
from labrig.gui.bridge import LiveBatch, PointStart
from labrig.gui.decimate import envelope
from labrig.gui.plot_style import PALETTE, ScaledAxis, envelope_curve, new_plot
from labrig.gui.plot_tools import equip, legend_below
from labrig.gui.rolling import RollingTrace

# 40 frames/s asked (each frame redraws only if something changed): above the 30 wanted,
# with room for a frame to take longer than usual without frames running back to back.
FRAME_INTERVAL_MS = 25
STEPS_INTERVAL_S = 0.2  # the step plot gains ~10 points a frame: 5 redraws/s show it grow
DRIVE_POINTS = 2_000_000  # 2 s at 1 MS/s
SENSOR_POINTS = 2_000_000  # 20 s at 100 kS/s
WINDOWS_S = (0.01, 0.1, 1.0, 10.0)
MAX_STEP_SYMBOLS = 400
# The step plot shows the cycles of the newest points only, each named in its legend: more
# legend rows would squeeze the plot, and colours repeat past the palette (every point's mean
# stays in the sweep plot)
STEP_POINTS_SHOWN = 3
STEP_TITLE = "step of each cycle"
STEP_TITLE_LAST = "steps, last {} points"  # short: the plot is half the tab's width
TIME_LABEL = "time since the run started (s)"


def _y_range(values: np.ndarray) -> tuple[float, float]:
    finite = values[np.isfinite(values)]
    if not finite.size:
        return (-1.0, 1.0)
    lo, hi = float(finite.min()), float(finite.max())
    pad = 0.1 * (hi - lo) or max(abs(hi), 1.0) * 0.1  # room for the end ticks' labels
    return lo - pad, hi + pad


def value_label(name: str, value: float | str) -> str:
    """A swept value as a bench user reads it: loads in g, preloads in N."""
    if isinstance(value, str):
        return f"{name} {value}"
    if name == "load_kg":
        return f"load {value * 1e3:g} g"
    if name == "preload_n":
        return f"preload {value:g} N"
    return f"{name} = {value:g}"


@dataclass
class FrameStats:
    frames: int = 0
    busy_s: float = 0.0  # time spent moving data and updating items in frames


class LivePlots(QWidget):
    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.window_choice = QComboBox()
        for w in WINDOWS_S:
            self.window_choice.addItem(f"{w * 1e3:g} ms" if w < 1 else f"{w:g} s", w)
        self.window_choice.setCurrentIndex(WINDOWS_S.index(1.0))
        self.window_choice.setToolTip("How much of the newest data the time plots show")
        self.follow = QCheckBox("follow")
        self.follow.setChecked(True)
        self.follow.setToolTip("Scroll with the newest data; zooming or panning stops it")
        self.clear_button = QPushButton("Clear")
        self.points_label = QLabel("")
        header = QHBoxLayout()
        header.addWidget(QLabel("Time window"))
        header.addWidget(self.window_choice)
        header.addWidget(self.follow)
        header.addWidget(self.clear_button)
        header.addStretch(1)
        header.addWidget(self.points_label)

        self.daq_axis = ScaledAxis("right", 1.0 / 20.0)
        self.daq_axis.setLabel("at the DAQ (V)")
        self.drive_plot = new_plot(
            "drive, as commanded", TIME_LABEL, "at the SPA (V)", right=self.daq_axis
        )
        self.angle_axis = ScaledAxis("right", 1e-3 / 3e-3)
        self.angle_axis.setLabel("rotor angle (mrad)")
        self.rotor_plot = new_plot(
            "rotor, as measured", TIME_LABEL, "displacement (µm)", right=self.angle_axis
        )
        self.rotor_plot.setXLink(self.drive_plot)
        self.step_plot = new_plot(STEP_TITLE, "cycle of the run", "step (µrad)")
        self.sweep_plot = new_plot("mean step of each point", "point", "mean step (µrad)")
        self.step_legend = legend_below(self.step_plot.getPlotItem())
        self.sweep_legend = legend_below(self.sweep_plot.getPlotItem())
        for plot in (self.drive_plot, self.rotor_plot):
            plot.getPlotItem().getViewBox().disableAutoRange()  # the frame sets the ranges
        self.drive_curve = envelope_curve(self.drive_plot, PALETTE[0])
        self.rotor_curve = envelope_curve(self.rotor_plot, PALETTE[3])

        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addLayout(header)
        grid = QGridLayout()
        grid.addWidget(self.drive_plot, 0, 0, 1, 2)
        grid.addWidget(self.rotor_plot, 1, 0, 1, 2)
        grid.addWidget(self.step_plot, 2, 0)
        grid.addWidget(self.sweep_plot, 2, 1)
        grid.setRowStretch(0, 2)
        grid.setRowStretch(1, 3)
        grid.setRowStretch(2, 3)
        layout.addLayout(grid, 1)

        self.drive_trace = RollingTrace(DRIVE_POINTS)
        self.rotor_trace = RollingTrace(SENSOR_POINTS)
        # A CSV of a time plot holds the trace at full rate, not the envelope drawn.
        equip(self.drive_plot, lambda: [("drive", *self.drive_trace.view())])
        equip(self.rotor_plot, lambda: [("rotor", *self.rotor_trace.view())])
        equip(self.step_plot)
        equip(self.sweep_plot)
        self.stats = FrameStats()
        self._pending: list[LiveBatch] = []
        self._gain_v_per_v = 20.0
        self._radius_m = 3e-3
        self._step_curves: dict[int, pg.PlotDataItem] = {}
        self._point_names: dict[int, str] = {}  # the step plot's legend: "3: n = 16"
        self._steps: dict[int, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
        self._cycles_seen = 0
        self._sweep_x = ""  # the swept parameter on the x axis of the sweep plot
        self._sweep_curves: dict[str, pg.PlotDataItem] = {}
        self._sweep_points: dict[str, list[tuple[float, float]]] = defaultdict(list)
        self._dirty = False
        self._scrolling = False  # True while the frame itself moves the view
        self._dirty_steps: set[int] = set()
        self._steps_drawn_s = 0.0

        self.timer = QTimer(self)
        self.timer.setInterval(FRAME_INTERVAL_MS)
        self.timer.timeout.connect(self.refresh)
        self.timer.start()
        self.clear_button.clicked.connect(self.clear)
        self.follow.toggled.connect(self._follow_toggled)
        self.window_choice.currentIndexChanged.connect(lambda: self._follow_toggled(True))
        for plot in (self.drive_plot, self.rotor_plot):
            view = plot.getPlotItem().getViewBox()
            view.sigRangeChangedManually.connect(self._manual)
            view.sigXRangeChanged.connect(self._range_changed)

    # --- a run starts, data come in -----------------------------------------------------

    def start_sequence(self, swept_names: list[str]) -> None:
        """A new run of a sequence: clear, and choose the sweep plot's axes."""
        self.clear()
        self._point_names.clear()
        self.step_plot.getPlotItem().setTitle(STEP_TITLE, size="10pt")
        self._sweep_x = swept_names[-1] if swept_names else ""
        self.sweep_plot.getPlotItem().setLabel("bottom", self._sweep_x or "point")
        title = f"mean step vs {self._sweep_x}" if self._sweep_x else "mean step of each point"
        self.sweep_plot.getPlotItem().setTitle(title, size="10pt")

    def point_started(self, start: PointStart) -> None:
        self._gain_v_per_v, self._radius_m = start.gain_v_per_v, start.sensor_radius_m
        self.daq_axis.set_factor(1.0 / start.gain_v_per_v)
        self.angle_axis.set_factor(1e-3 / start.sensor_radius_m)
        self.points_label.setText(f"point {start.number} of {start.total}")
        swept = ", ".join(value_label(k, v) for k, v in start.plan.point.swept.items())
        self._point_names[start.number] = f"{start.number}: {swept}" if swept else "run"

    def add_batch(self, batch: LiveBatch) -> None:
        self._pending.append(batch)

    def point_finished(self, result: PointResult, number: int) -> None:
        self.refresh()
        self.draw_steps()  # every cycle of the point shown when its mean is
        swept = result.plan.point.swept
        x_value = swept.get(self._sweep_x, number) if self._sweep_x else number
        x = float(x_value) if isinstance(x_value, int | float) else float(number)
        group = ", ".join(value_label(k, v) for k, v in swept.items() if k != self._sweep_x)
        mean = result.summary.mean_step_rad
        if math.isfinite(mean):
            self._sweep_points[group].append((x, mean * 1e6))
            self._draw_sweep(group)

    # --- frames ---------------------------------------------------------------------------

    def refresh(self) -> None:
        started = time.perf_counter()
        if self._pending:
            self._ingest()
        if self._dirty:
            self._draw()
            self._dirty = False
            self.stats.frames += 1
            self.stats.busy_s += time.perf_counter() - started

    def _ingest(self) -> None:
        batches, self._pending = self._pending, []
        drive = [c for b in batches for c in b.drive]
        if drive:
            x = np.concatenate([c.t0_s + c.dt_s * np.arange(c.daq_v.size) for c in drive])
            y = np.concatenate([c.daq_v for c in drive]) * self._gain_v_per_v
            self.drive_trace.extend(x, y)
        sensor = [c for b in batches for c in b.sensor]
        if sensor:
            x = np.concatenate([c.t0_s + c.dt_s * np.arange(c.displacement_m.size) for c in sensor])
            y = np.concatenate([c.displacement_m for c in sensor]) * 1e6
            self.rotor_trace.extend(x, y)
        for b in batches:
            for point, _, cycle in b.cycles:
                xs, ys = self._steps[point]
                self._cycles_seen += 1
                xs.append(self._cycles_seen)
                ys.append(cycle.step_rad * 1e6)
                self._step_curve(point)
                self._dirty_steps.add(point)
        self._dirty = True

    def _draw(self) -> None:
        """The time plots: following, the frame sets x and y itself, once, before drawing
        (a y auto-range would run during the paint and ask for a second paint)."""
        span = self._follow_range() if self.follow.isChecked() else None
        self._scrolling = True
        try:
            # x is set on the drive plot only; the rotor plot follows through the x link.
            for plot, curve, trace in (
                (self.drive_plot, self.drive_curve, self.drive_trace),
                (self.rotor_plot, self.rotor_curve, self.rotor_trace),
            ):
                view = plot.getPlotItem().getViewBox()
                if span is not None and plot is self.drive_plot:
                    view.setXRange(*span, padding=0)
                x0, x1 = view.viewRange()[0]
                xs, ys = envelope(*trace.view(), x0, x1, int(view.width()) or 1000)
                curve.setData(xs, ys)
                if span is not None:
                    view.setYRange(*_y_range(ys[2:-2]), padding=0)
            for plot in (self.drive_plot, self.rotor_plot):
                # pyqtgraph would apply the new range while painting, and the items it
                # touches then would ask for a second paint: apply it now.
                plot.getPlotItem().getViewBox().updateMatrix()
        finally:
            self._scrolling = False
        now_s = time.monotonic()
        if self._dirty_steps and now_s - self._steps_drawn_s >= STEPS_INTERVAL_S:
            self._steps_drawn_s = now_s
            self.draw_steps()

    def draw_steps(self) -> None:
        for point in self._dirty_steps:
            xs, ys = self._steps[point]
            curve = self._step_curves[point]
            if len(xs) > MAX_STEP_SYMBOLS:  # thousands of symbols cost more than they tell
                curve.setSymbol(None)
            curve.setData(xs, ys)
        self._dirty_steps.clear()

    def _follow_range(self) -> tuple[float, float] | None:
        """The newest `window` of data: up to the last sensor sample (the drive is queued
        ahead of it)."""
        newest = self.rotor_trace.last_x
        if newest is None:
            newest = self.drive_trace.last_x
        if newest is None:
            return None
        window_s = float(self.window_choice.currentData())
        return max(0.0, newest - window_s), max(newest, 1e-6)

    def _range_changed(self, *_: object) -> None:
        if not self._scrolling:
            self._dirty = True  # zoomed or panned: redraw the envelope for the new range

    def _step_curve(self, point: int) -> None:
        if point not in self._step_curves:
            for old in sorted(self._step_curves)[: len(self._step_curves) - STEP_POINTS_SHOWN + 1]:
                self.step_plot.removeItem(self._step_curves.pop(old))  # and from its legend
                self._dirty_steps.discard(old)
                title = STEP_TITLE_LAST.format(STEP_POINTS_SHOWN)
                self.step_plot.getPlotItem().setTitle(title, size="10pt")
            colour = PALETTE[(point - 1) % len(PALETTE)]
            self._step_curves[point] = self.step_plot.plot(
                pen=pg.mkPen(colour, width=1),
                symbol="o",
                symbolSize=4,
                symbolPen=None,
                symbolBrush=colour,
                name=self._point_names.get(point, str(point)),
            )

    def _draw_sweep(self, group: str) -> None:
        if group not in self._sweep_curves:
            colour = PALETTE[len(self._sweep_curves) % len(PALETTE)]
            self._sweep_curves[group] = self.sweep_plot.plot(
                pen=pg.mkPen(colour, width=1.5),
                symbol="o",
                symbolSize=6,
                symbolBrush=colour,
                name=group or None,
            )
        xs, ys = zip(*sorted(self._sweep_points[group]), strict=True)
        self._sweep_curves[group].setData(list(xs), list(ys))

    # --- user ---------------------------------------------------------------------------

    def _manual(self, *_: object) -> None:
        self.follow.setChecked(False)

    def _follow_toggled(self, on: bool) -> None:
        if on:
            self.follow.setChecked(True)
            self._dirty = True  # the next frame scrolls to the newest data

    def clear(self) -> None:
        self._pending.clear()
        self.drive_trace.clear()
        self.rotor_trace.clear()
        for curve in self._step_curves.values():
            self.step_plot.removeItem(curve)
        for curve in self._sweep_curves.values():
            self.sweep_plot.removeItem(curve)
        self.sweep_legend.clear()
        self.step_legend.clear()
        self._step_curves.clear()
        self._steps.clear()
        self._dirty_steps.clear()
        self._sweep_curves.clear()
        self._sweep_points.clear()
        self._cycles_seen = 0
        self.points_label.setText("")
        self._dirty = True

    # --- what is plotted, for tests and benchmarks ----------------------------------------

    def step_values_urad(self) -> list[float]:
        return [y for point in sorted(self._steps) for y in self._steps[point][1]]

    def sweep_values(self) -> dict[str, list[tuple[float, float]]]:
        return {g: sorted(p) for g, p in self._sweep_points.items()}
