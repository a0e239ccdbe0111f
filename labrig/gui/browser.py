"""Browse a recorded file and replot its runs, read-only, also while it is being recorded.

Files are opened through `labrig.recording.open` (SWMR: a file being written is read as it
stands, and grows on every read); runs started after the file was opened appear on Reload.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSplitter,
    QTreeWidget,
    QTreeWidgetItem,
    QVBoxLayout,
    QWidget,
)

import labrig.recording
from drivers.errors import LabrigError
from labrig.gui.cycle_table import CycleTable
from labrig.gui.plot_style import PALETTE, ScaledAxis, fast_curve, new_plot
from labrig.gui.plot_tools import equip
from labrig.recording import FileState, Recording, Run, Session

STREAM = "displacement"


def varying_parameters(runs: tuple[Run, ...]) -> set[str]:
    """Parameters whose values differ between the runs: what tells them apart."""
    params = [r.parameters for r in runs]
    keys = {k for p in params for k in p}
    return {k for k in keys if len({repr(p.get(k)) for p in params}) > 1}


def _describe(parameters: dict[str, Any], keys: set[str]) -> str:
    def text(v: Any) -> str:
        return f"{v:g}" if isinstance(v, float) else str(v)

    shown = sorted(keys) or ["waveform", "n"]
    return ", ".join(f"{k}={text(parameters[k])}" for k in shown if k in parameters)


def session_summary(session: Session) -> str:
    """One line of rich text: how the session ended, how many runs ran, its safe state (red
    unless 0 V was confirmed)."""
    record = session.record
    if record is None:
        return f"{session.name}: started {session.start_time} (no session record before 2.0)"
    ended = record.status + (f": {record.reason}" if record.reason else "")
    by = f", ended by {record.ended_by}" if record.ended_by else ""
    safe = record.safe_state
    if safe.at_zero is None:
        level, colour = "safe state not recorded (running, or its writer was killed)", "#d62728"
    else:
        levels = ", ".join(
            f"{c} {lo:g} V" if lo == hi else f"{c} {lo:g}…{hi:g} V"
            for c, (lo, hi) in safe.levels_v.items()
        )
        zero = "outputs at 0 V" if safe.at_zero else "outputs NOT at 0 V"
        level = f"{zero} ({levels}), amplifier {safe.amplifier}"
        colour = "#2ca02c" if safe.at_zero else "#d62728"
    return (
        f"<b>{session.name}</b>: {html.escape(ended)}{by} — {record.runs_done} of "
        f"{record.planned} planned runs ran; <span style='color:{colour}'>{level}</span>"
    )


class Browser(QWidget):
    opened = Signal(object)  # Path

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.open_button = QPushButton("Open…")
        self.reload_button = QPushButton("Reload")
        self.reload_button.setToolTip("Read the file again: runs started since appear")
        self.reload_button.setEnabled(False)
        self.file_label = QLabel("No file open. Recordings are opened read-only.")
        self.file_label.setWordWrap(True)
        self.sessions_label = QLabel("")  # how each session went (format 2.0)
        self.sessions_label.setWordWrap(True)
        self.runs = QTreeWidget()
        self.runs.setHeaderLabels(["run", "parameters", "end state", "mean step (µrad)"])
        self.runs.setRootIsDecorated(False)
        self.runs.setColumnWidth(0, 45)
        self.runs.setColumnWidth(1, 230)
        self.runs.setColumnWidth(2, 90)

        self.daq_axis = ScaledAxis("right", 1.0 / 20.0)
        self.daq_axis.setLabel("at the DAQ (V)")
        self.drive_plot = new_plot(
            "drive", "time in the run (s)", "at the SPA (V)", right=self.daq_axis
        )
        self.angle_axis = ScaledAxis("right", 1e-3 / 3e-3)
        self.angle_axis.setLabel("rotor angle (mrad)")
        self.rotor_plot = new_plot(
            "rotor", "time in the run (s)", "displacement (µm)", right=self.angle_axis
        )
        self.rotor_plot.setXLink(self.drive_plot)
        self.step_plot = new_plot("step of each cycle", "cycle", "step (µrad)")
        self.drive_curve = fast_curve(self.drive_plot, PALETTE[0], all_finite=True)
        self.rotor_curve = fast_curve(self.rotor_plot, PALETTE[3])
        self.step_curve = self.step_plot.plot(
            pen=PALETTE[2], symbol="o", symbolSize=5, symbolBrush=PALETTE[2], symbolPen=None
        )
        for plot in (self.drive_plot, self.rotor_plot, self.step_plot):
            equip(plot)

        # The run list above the plots: the time plots want the whole width.
        split = QSplitter(Qt.Orientation.Vertical)
        split.addWidget(self.runs)
        for plot in (self.drive_plot, self.rotor_plot, self.step_plot):
            split.addWidget(plot)
        self.cycle_table = CycleTable()  # the run's cycles, a column per CYCLE_COLUMNS entry
        split.addWidget(self.cycle_table)
        split.setSizes([110, 160, 170, 130, 190])  # the table: a few cycles' rows in view
        top = QHBoxLayout()
        top.addWidget(self.open_button)
        top.addWidget(self.reload_button)
        top.addWidget(self.file_label, 1)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addLayout(top)
        layout.addWidget(self.sessions_label)
        layout.addWidget(split, 1)

        self.recording: Recording | None = None
        self.path: Path | None = None
        self.reload_button.clicked.connect(lambda: self.open_file(self.path))
        self.runs.currentItemChanged.connect(self._selected)

    def open_file(self, path: Path | None) -> bool:
        """Open ``path`` read-only and list its runs; False (and a message) if it cannot."""
        if path is None:
            return False
        selected = self.runs.currentItem()
        keep = selected.data(0, Qt.ItemDataRole.UserRole) if selected is not None else None
        self.close_file()
        try:
            recording = labrig.recording.open(path)
        except LabrigError as exc:
            self.file_label.setText(f"<span style='color:#d62728'>{exc}</span>")
            return False
        self.recording, self.path = recording, Path(path)
        self.reload_button.setEnabled(True)
        state = {
            FileState.WRITING: "being recorded (or its writer stopped): Reload for new runs",
            FileState.CLOSED: "closed",
            FileState.RECOVERED: "recovered: its writer died while laying out a run",
        }[recording.state]
        self.file_label.setText(f"<b>{path}</b> — {len(recording.runs)} runs, {state}")
        self.sessions_label.setText("<br>".join(session_summary(s) for s in recording.sessions))
        try:
            self._list_runs(recording, keep)
        except LabrigError as exc:
            self.file_label.setText(f"<span style='color:#d62728'>{exc}</span>")
        self.opened.emit(self.path)
        return True

    def _list_runs(self, recording: Recording, keep: int | None) -> None:
        self.runs.clear()
        keys = varying_parameters(recording.runs)
        for run in recording.runs:
            steps = run.steps
            mean = f"{steps.mean_step_rad * 1e6:.2f}" if steps and steps.cycles else "—"
            item = QTreeWidgetItem(
                [str(run.number), _describe(run.parameters, keys), run.end_state, mean]
            )
            item.setData(0, Qt.ItemDataRole.UserRole, run.number)
            self.runs.addTopLevelItem(item)
        if recording.runs:
            number = keep if keep and keep <= len(recording.runs) else 1
            current = self.runs.topLevelItem(number - 1)
            if current is not None:
                self.runs.setCurrentItem(current)

    def close_file(self) -> None:
        self.runs.clear()
        self.sessions_label.setText("")
        for curve in (self.drive_curve, self.rotor_curve, self.step_curve):
            curve.setData([], [])
        if self.recording is not None:
            self.recording.close()
            self.recording = None

    def _selected(self, item: QTreeWidgetItem | None, *_: object) -> None:
        if item is None or self.recording is None:
            return
        run = self.recording.run(int(item.data(0, Qt.ItemDataRole.UserRole)))
        try:
            self.plot_run(run)
        except LabrigError as exc:
            self.file_label.setText(f"<span style='color:#d62728'>{exc}</span>")

    def plot_run(self, run: Run) -> None:
        drive = run.drive
        if drive is not None and drive.channels:
            self.daq_axis.set_factor(1.0 / drive.gain_v_per_v)
            self.drive_curve.setData(drive.time_s(), drive.spa_v(drive.channels[0]))
        stream = run.streams.get(STREAM)
        if stream is not None:
            radius_m = float(run.rig_config.get("sensor", {}).get("radius_m", 3e-3))
            self.angle_axis.set_factor(1e-3 / radius_m)
            self.rotor_curve.setData(stream.time_s, stream.displacement_m * 1e6)
        steps = run.steps
        if steps is not None and steps.cycles:
            self.step_curve.setData(np.arange(1, len(steps.cycles) + 1), steps.steps_rad * 1e6)
        else:
            self.step_curve.setData([], [])
        self.cycle_table.show_cycles(steps.cycles if steps is not None else ())
        self.drive_plot.getPlotItem().setTitle(
            f"run {run.number} ({run.end_state}): drive", size="10pt"
        )
        self.drive_plot.autoRange()
        self.rotor_plot.getPlotItem().getViewBox().enableAutoRange(y=True)
