"""The move panel (issue 16): take the rotor to an angle from the GUI, as `labrig move` does.

The same code path as the command: the arguments become a `MoveSpec` by `move_spec` (a
target beyond the soft limits is refused there, on the GUI thread, before anything is
built or output), the move runs and is recorded by `labrig.cli.move_cmd.Move` (a run of
kind "move", and where the rotor rests after a move that stopped short), its result is
`as_json`'s contract, and "Where" is `labrig where`'s read (`run_source` on `HoldAndRead`,
the amplifier kept disabled). Only `Move.session` and the where read run on a worker
thread; what the GUI shows of them comes as typed objects through queued signals: the
phase as `MovePhase` (never read from text), the error as numbers, the safe state as
`SafeState`.
"""

from __future__ import annotations

import argparse
import math
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtWidgets import (
    QAbstractItemView,
    QGridLayout,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QRadioButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from drivers.errors import LabrigError, one_line
from drivers.types import SampleBlock, SampleStatus
from labrig.engine import PointResult, RunControl, RunListener
from labrig.gui.bridge import BATCH_INTERVAL_S
from labrig.gui.fields import Bounds, NumberField
from labrig.gui.plot_style import PALETTE, fast_curve, new_plot
from labrig.gui.rig_session import RigSession
from labrig.positioning.controller import Positioner
from labrig.positioning.move import DEFAULT_HOLD_S, DEFAULT_TOLERANCE_RAD, MovePhase
from labrig.rig import Rig
from labrig.run_state import (
    EndedBy,
    Notice,
    RunEvent,
    RunStatus,
    SafeStateReached,
    SessionEnd,
)
from labrig.where import AngleReading, AngleReference

if TYPE_CHECKING:
    from labrig.cli.move_cmd import Move

ERROR_BIN_S = 1e-3  # the error is plotted as 1 ms means: 1.2 µrad of sensor noise, not 12
NEAR_TOLERANCES = 10  # the lower plot shows ± this many tolerances around the target
PHASE_COLOURS = {
    MovePhase.LOCATE: PALETTE[7],
    MovePhase.COARSE: PALETTE[1],
    MovePhase.FINE: PALETTE[0],
    MovePhase.HOLD: PALETTE[2],
    MovePhase.PARK: PALETTE[4],
    MovePhase.REAPPROACH: PALETTE[3],
    MovePhase.DONE: PALETTE[7],
}


# --- what crosses from the engine's thread (typed; no widget is touched there) ----------


@dataclass(frozen=True)
class PhaseEntered:
    phase: MovePhase
    at_s: float  # on the move's drive timebase


@dataclass(frozen=True, eq=False)
class ErrorChunk:
    time_s: np.ndarray  # the middle of each 1 ms bin, on the move's drive timebase
    error_rad: np.ndarray  # target − the bin's mean angle; NaN where no valid sample
    spa_v: float  # the level written last, at the SPA (the write front: ahead of the output)


@dataclass(frozen=True)
class MoveDone:
    """How a move ended; ``shown`` is `labrig move --json`'s object (None: no positioner
    was made, e.g. refused at the start)."""

    shown: dict[str, Any] | None
    end: SessionEnd | None
    failure: str | None  # why the target was not reached (`Move.failure`); None: reached
    error: str = ""  # a refusal at the start or a bug, one line
    details: str = ""  # a bug's traceback, for the log


@dataclass(frozen=True)
class WhereDone:
    reading: AngleReading | None
    end: SessionEnd | None
    error: str = ""
    details: str = ""


class MoveSignals(QObject):
    phase = Signal(object)  # PhaseEntered
    errors = Signal(object)  # ErrorChunk
    run_event = Signal(object)  # RunEvent (safe state reached, notices)
    resting = Signal()  # the move's session is over: where the rotor rests is being read
    finished = Signal(object)  # MoveDone | WhereDone


class MoveWatcher(RunListener):
    """On the engine's thread: the move's phases as they are entered, read from its
    positioner's typed state, and its error in 1 ms bins, batched as `GuiListener` does.
    Only the first session is the move (a second is the read of where it rests)."""

    def __init__(
        self, signals: MoveSignals, made: list[Positioner], reference: AngleReference
    ) -> None:
        self.signals, self.made, self.reference = signals, made, reference
        self.sessions = 0
        self.ends: list[SessionEnd] = []
        self._entered = 0  # phases already said
        self._t: list[np.ndarray] = []
        self._e: list[np.ndarray] = []
        self._last_emit_s = 0.0
        self._gain_v_per_v = 1.0
        self._spa_v = self._spa_said_v = 0.0

    def session_started(self, plans: Any, rig: Rig) -> None:
        self.sessions += 1
        self._gain_v_per_v = rig.config.amplifier.gain_v_per_v
        if self.sessions == 2:
            self.signals.resting.emit()

    def drive_written(self, samples_daq_v: np.ndarray) -> None:
        if self.sessions == 1 and samples_daq_v.size:
            self._spa_v = float(np.atleast_2d(samples_daq_v)[0, -1]) * self._gain_v_per_v

    def sensor_block(self, block: SampleBlock) -> None:
        positioner = self._positioner()
        if positioner is None:
            return
        self._phases(positioner)
        target = positioner.target_rad  # None until a relative move is located
        if target is not None and len(block):
            self._add_errors(block, target)
        if time.monotonic() - self._last_emit_s >= BATCH_INTERVAL_S:
            self._flush()

    def point_finished(self, result: PointResult) -> None:
        positioner = self._positioner()
        if positioner is not None:
            self._phases(positioner)
        self._flush()

    def event(self, event: RunEvent) -> None:
        self._flush()
        self.signals.run_event.emit(event)

    def session_finished(self, end: SessionEnd) -> None:
        self._flush()
        self.ends.append(end)

    def _positioner(self) -> Positioner | None:
        return self.made[-1] if self.made and self.sessions == 1 else None

    def _phases(self, positioner: Positioner) -> None:
        """Every phase entered since the last look: the closed spans (their names are
        `MovePhase` values) and the one under way."""
        spans = positioner.phases
        entered = [(MovePhase(s.name), s.start_s) for s in spans]
        current = positioner.phase
        if not (spans and spans[-1].name == current.value):  # not closed by `finished`
            entered.append((current, spans[-1].end_s if spans else 0.0))
        for phase, at_s in entered[self._entered :]:
            self._flush()
            self.signals.phase.emit(PhaseEntered(phase, at_s))
        self._entered = max(self._entered, len(entered))

    def _add_errors(self, block: SampleBlock, target_rad: float) -> None:
        n = max(1, round(ERROR_BIN_S / block.dt_s))
        valid = (block.status == SampleStatus.VALID) & np.isfinite(block.displacement_m)
        angle = self.reference.angle_rad(np.where(valid, block.displacement_m, 0.0))
        starts = np.arange(0, len(block), n)
        sums = np.add.reduceat(np.where(valid, angle, 0.0), starts)
        counts = np.add.reduceat(valid.astype(np.int64), starts)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
        sizes = np.diff(np.append(starts, len(block)))
        self._t.append(block.time_s[starts] + (sizes - 1) * block.dt_s / 2)
        self._e.append(target_rad - mean)

    def _flush(self) -> None:
        self._last_emit_s = time.monotonic()
        if self._t or self._spa_v != self._spa_said_v:
            t, e = (np.concatenate(a) if a else np.zeros(0) for a in (self._t, self._e))
            self._t, self._e, self._spa_said_v = [], [], self._spa_v
            self.signals.errors.emit(ErrorChunk(t, e, self._spa_v))


class _Worker:
    """One engine task (a move or a where read) on its own thread; ``control`` stops it."""

    def __init__(self, task: Callable[[], Any]) -> None:
        self.control = RunControl()
        self.resting = False  # a move's read of where the rotor rests is under way
        self._thread = threading.Thread(target=task, name="labrig-move", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def join(self, timeout_s: float | None = None) -> bool:
        self._thread.join(timeout_s)
        return not self._thread.is_alive()


_NO_END = "the engine's thread ended without a result (see the terminal)"


def _error_text(exc: Exception) -> tuple[str, str]:
    """One line, and a bug's traceback (a refusal needs none)."""
    text = one_line(exc) or type(exc).__name__
    return text, "" if isinstance(exc, LabrigError) else traceback.format_exc()


# --- the panel ---------------------------------------------------------------------------


class MovePanel(QWidget):
    busy_changed = Signal(bool)
    safe_state = Signal(object)  # SafeState: the engine reached it (the rig panel shows it)
    logged = Signal(str)  # a line for the window's log
    done = Signal(object)  # MoveDone | WhereDone, once shown

    def __init__(
        self,
        session: RigSession,
        output_dir: Path,
        operator: str = "",
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self.session, self.output_dir, self.operator = session, output_dir, operator
        self.worker: _Worker | None = None
        self.locked = False  # a sequence is running on the rig
        self.phases_seen: list[MovePhase] = []
        self.last: MoveDone | WhereDone | None = None
        self._t: list[np.ndarray] = []
        self._e: list[np.ndarray] = []
        self._shades: list[list[pg.LinearRegionItem]] = []  # per phase: one in each plot

        self.to_mode = QRadioButton("to (absolute)")
        self.by_mode = QRadioButton("by (relative)")
        self.to_mode.setChecked(True)
        self.target = NumberField("target", "mrad", Bounds(), per_si=1e3)
        self.target.set_value_si(0.0)
        self.tolerance = NumberField("tolerance", "µrad", Bounds(0.0), per_si=1e6)
        self.tolerance.set_value_si(DEFAULT_TOLERANCE_RAD)
        self.hold = NumberField("hold", "ms", Bounds(0.0, 1e6, True), per_si=1e3)
        self.hold.set_value_si(DEFAULT_HOLD_S)
        self.limits_label = QLabel("")
        self.limits_label.setWordWrap(True)
        self.go_button = QPushButton("Go")
        self.go_button.setToolTip("Move the rotor there (closed loop) and record the move")
        self.stop_button = QPushButton("Stop")
        self.stop_button.setToolTip("Abort: the outputs ramp to 0 V, the amplifier is disabled")
        self.where_button = QPushButton("Where")
        self.where_button.setToolTip(
            "Read the averaged angle now, the outputs held at 0 V (labrig where)"
        )
        self.message = QLabel("")
        self.message.setWordWrap(True)
        self.message.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.phase_label = QLabel("idle")
        self.phase_label.setStyleSheet("QLabel { font-size: 15pt; font-weight: bold; }")
        self.spa_label = QLabel("")
        self.spa_label.setToolTip(
            "The SPA level written last (the write front, a write-ahead ahead of the output)"
        )
        # one column per phase gone through (a move has 5 to 15): from, to
        self.phase_table = QTableWidget(2, 0)
        self.phase_table.setVerticalHeaderLabels(["from (ms)", "to (ms)"])
        self.phase_table.verticalHeader().setDefaultSectionSize(20)
        self.phase_table.horizontalHeader().setSectionResizeMode(
            QHeaderView.ResizeMode.ResizeToContents
        )
        self.phase_table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.phase_table.setFixedHeight(86)
        self.result = QLabel("No move yet.")
        self.result.setWordWrap(True)
        self.result.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.where_label = QLabel("")
        self.where_label.setWordWrap(True)
        self.where_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)

        self.error_plot = new_plot("Error of the move", "time (s)", "target − angle (µrad)")
        self.near_plot = new_plot(
            f"Near the target (± {NEAR_TOLERANCES} tolerances)", "time (s)", "target − angle (µrad)"
        )
        self.near_plot.setXLink(self.error_plot)
        self.error_curve = fast_curve(self.error_plot, PALETTE[0])
        self.near_curve = fast_curve(self.near_plot, PALETTE[0])
        dashed = pg.mkPen(PALETTE[3], width=1, style=Qt.PenStyle.DashLine)
        self.band = [pg.InfiniteLine(angle=0, pen=dashed) for _ in range(2)]
        for line in self.band:
            self.near_plot.addItem(line)
        self.error_plot.addItem(pg.InfiniteLine(angle=0, pen=pg.mkPen(PALETTE[7])))

        self._lay_out()
        self.signals = MoveSignals(self)
        self.signals.phase.connect(self._phase)
        self.signals.errors.connect(self._errors)
        self.signals.run_event.connect(self._event)
        self.signals.resting.connect(self._resting)
        self.signals.finished.connect(self._finished)
        self.go_button.clicked.connect(self.go)
        self.stop_button.clicked.connect(lambda: self.stop("aborted by the operator (Stop)"))
        self.where_button.clicked.connect(self.where)
        self.refresh()

    def _lay_out(self) -> None:
        fields = QGridLayout()
        fields.addWidget(QLabel("move"), 0, 0)
        fields.addWidget(self.to_mode, 0, 1)
        fields.addWidget(self.by_mode, 0, 2, 1, 2)
        for k, field in enumerate((self.target, self.tolerance, self.hold)):
            row, column = 1 + k // 2, 2 * (k % 2)
            fields.addWidget(QLabel(f"{field.label} ({field.unit})"), row, column)
            fields.addWidget(field, row, column + 1)
        fields.addWidget(self.limits_label, 2, 2, 1, 2)
        buttons = QHBoxLayout()
        for button in (self.go_button, self.stop_button, self.where_button):
            buttons.addWidget(button)
        heading = QHBoxLayout()
        heading.addWidget(self.phase_label)
        heading.addWidget(self.message, 1)
        heading.addWidget(self.spa_label)
        layout = QVBoxLayout(self)
        layout.addLayout(fields)
        layout.addLayout(buttons)
        layout.addLayout(heading)
        layout.addWidget(self.phase_table)
        layout.addWidget(self.error_plot, 1)
        layout.addWidget(self.near_plot, 1)
        layout.addWidget(self.result)
        layout.addWidget(self.where_label)

    # --- state ----------------------------------------------------------------------------

    @property
    def busy(self) -> bool:
        return self.worker is not None

    def set_locked(self, locked: bool) -> None:
        """A sequence runs on the rig (or not): no move may start meanwhile."""
        self.locked = locked
        self.refresh()

    def refresh(self) -> None:
        """The buttons as the rig (connected or not) and the panel allow."""
        idle = not self.busy and not self.locked
        connected = self.session.connected
        for widget in (self.to_mode, self.by_mode, self.target, self.tolerance, self.hold):
            widget.setEnabled(idle)
        self.go_button.setEnabled(idle and connected)
        self.where_button.setEnabled(idle and connected)
        self.stop_button.setEnabled(self.busy)
        config = self.session.config
        if config is not None:
            low, high = AngleReference.of(config).seen_rad
            self.limits_label.setText(
                f"soft limits {low * 1e3:.6g} … {high * 1e3:.6g} mrad (the sensor's range)"
            )

    def _refuse(self, text: str) -> bool:
        self.message.setStyleSheet("QLabel { color: #d62728; }")
        self.message.setText(text)
        self.logged.emit(f"move not started: {text}")
        return False

    def _say(self, text: str) -> None:
        self.message.setStyleSheet("")
        self.message.setText(text)

    def _ready(self) -> Rig | None:
        if self.busy or self.locked:
            self._refuse("a run or a move is in progress")
            return None
        rig = self.session.rig
        if rig is None:
            self._refuse("the rig is not connected: click Connect")
        return rig

    # --- go, stop, where ------------------------------------------------------------------

    def go(self) -> bool:
        """Start the move the fields ask for; False (and why, in one line) if refused, with
        nothing output."""
        from labrig.cli.move_cmd import Move, move_spec
        from labrig.output_name import default_output_path
        from labrig.positioning.on_rig import check_memory

        rig = self._ready()
        if rig is None:
            return False
        errors = [f.error for f in (self.target, self.tolerance, self.hold) if f.error]
        if errors:
            return self._refuse("; ".join(errors))
        value = self.target.value_si()
        assert value is not None
        by = self.by_mode.isChecked()
        args = argparse.Namespace(
            to=None if by else value,
            by=value if by else None,
            tolerance_rad=self.tolerance.value_si(),
            hold_s=self.hold.value_si(),
            min_rad=None,
            max_rad=None,
            velocity_rad_s=math.inf,
            timeout_s=None,
        )
        reference = AngleReference.of(rig.config)
        try:
            spec = move_spec(args, reference)  # beyond the soft limits: refused here
            # as labrig move does: a memory file that is not labrig's would fail the move
            # after the amplifier was enabled
            check_memory(rig.config)
        except LabrigError as exc:
            return self._refuse(one_line(exc))
        out = default_output_path(self.output_dir, "move")
        what = f"labrig move {'--by' if by else '--to'} {value!r} (from the GUI)"
        move = Move(what, self.session.config_path, spec, out, args.by, operator=self.operator)
        watcher = MoveWatcher(self.signals, move.made, reference)
        move.listeners.append(watcher)

        def task() -> None:
            error = details = ""
            done: MoveDone | None = None
            try:
                try:
                    move.session(rig, worker.control)
                except Exception as exc:  # a refusal at the start, or a bug: said, never hung
                    error, details = _error_text(exc)
                done = _move_done(move, watcher, error, details)
            except Exception as exc:  # a bug building the result: the move ended all the same
                bug, trace = _error_text(exc)
                done = MoveDone(None, _move_end(move, watcher), None, error or bug, details + trace)
            finally:  # on every path, or the panel stays busy and the window cannot close
                self.signals.finished.emit(
                    done or MoveDone(None, _move_end(move, watcher), None, error or _NO_END)
                )

        worker = _Worker(task)
        self._start_plots(spec.tolerance_rad)
        self._say(f"moving {'by' if by else 'to'} {value * 1e3:g} mrad, recording to {out}")
        self.logged.emit(f"move started: {what}, recording to {out}")
        self._begin(worker)
        return True

    def where(self) -> bool:
        """`labrig where`'s read: the outputs at 0 V, the amplifier not enabled."""
        from labrig.cli.where_cmd import run_source
        from labrig.where import HoldAndRead, command_sequence

        rig = self._ready()
        if rig is None:
            return False
        reference = AngleReference.of(rig.config)
        source = HoldAndRead(reference)
        sequence = command_sequence(self.session.config_path, "labrig where")
        watcher = MoveWatcher(self.signals, [], reference)

        def task() -> None:
            reading, end, error, details = None, None, "", ""
            try:
                engine = run_source(rig, worker.control, sequence, source, [watcher])
                end = engine.end
                if end is not None and end.status is RunStatus.COMPLETE:
                    reading = source.reading()
                else:
                    error = end.reason if end is not None else "the read did not run"
            except Exception as exc:
                error, details = _error_text(exc)
            finally:  # on every path, or the panel stays busy and the window cannot close
                end = end or (watcher.ends[-1] if watcher.ends else None)
                error = error or ("" if reading is not None else _NO_END)
                self.signals.finished.emit(WhereDone(reading, end, error, details))

        worker = _Worker(task)
        self.where_label.setText("reading where the rotor is…")
        self._begin(worker)
        return True

    def stop(self, reason: str = "aborted by the operator", by: EndedBy = EndedBy.OPERATOR) -> None:
        """Abort the move (or the read): the engine ramps to 0 V and disables the amplifier.
        The read of where the rotor rests after a move that stopped short follows the
        move's abort; a Stop during that read ends it (`Move._read_rest`)."""
        if self.worker is None:
            return
        self.worker.control.abort(reason, by)
        if self.worker.resting:
            self.logged.emit("stopping the read of where the rotor rests (at 0 V)")
            self._say("stopping: where the rotor rests is not read")
        else:
            self.logged.emit("stopping the move: ramping to 0 V")
            self._say("stopping: ramping to 0 V")

    def join(self, timeout_s: float | None = None) -> bool:
        return self.worker is None or self.worker.join(timeout_s)

    def _begin(self, worker: _Worker) -> None:
        self.worker = worker
        self.refresh()
        self.busy_changed.emit(True)
        worker.start()

    # --- what comes from the engine ---------------------------------------------------------

    def _resting(self) -> None:
        if self.worker is not None:
            self.worker.resting = True
            self._say("reading where the rotor rests after the release (Stop skips it)")

    def _start_plots(self, tolerance_rad: float) -> None:
        self._t, self._e = [], []
        self.spa_label.setText("")
        self.phases_seen = []
        for shades in self._shades:
            for plot, shade in zip((self.error_plot, self.near_plot), shades, strict=True):
                plot.removeItem(shade)
        self._shades = []
        self.error_curve.setData([], [])
        self.near_curve.setData([], [])
        tol_urad = tolerance_rad * 1e6
        for line, sign in zip(self.band, (1, -1), strict=True):
            line.setValue(sign * tol_urad)
        self.near_plot.setYRange(-NEAR_TOLERANCES * tol_urad, NEAR_TOLERANCES * tol_urad, 0)
        self.phase_table.setColumnCount(0)
        self.phase_label.setText("starting")
        self.result.setText("")

    def _phase(self, entered: PhaseEntered) -> None:
        phase = entered.phase
        self.phases_seen.append(phase)
        self.phase_label.setText(phase.value)
        self.phase_label.setStyleSheet(
            f"QLabel {{ font-size: 15pt; font-weight: bold; color: {PHASE_COLOURS[phase]}; }}"
        )
        self._shade_to(entered.at_s)
        if phase is MovePhase.DONE:
            return
        column = self.phase_table.columnCount()
        if column:
            self._cell(1, column - 1, entered.at_s)
        self._add_phase(phase.value, entered.at_s)
        newest = self.phase_table.item(0, column)
        if newest is not None:
            self.phase_table.scrollToItem(newest)
        colour = pg.mkColor(PHASE_COLOURS[phase])
        colour.setAlpha(40)
        shades = []
        for plot in (self.error_plot, self.near_plot):  # the phase's span, tinted
            shade = pg.LinearRegionItem(
                (entered.at_s, entered.at_s), movable=False, brush=colour, pen=pg.mkPen(None)
            )
            shade.setZValue(-10)
            plot.addItem(shade)
            shades.append(shade)
        self._shades.append(shades)

    def _shade_to(self, t_s: float) -> None:
        """The phase under way reaches ``t_s`` (a phase's start is on the write front's
        time: the sensor's samples may not have reached it yet)."""
        if self._shades:
            for shade in self._shades[-1]:
                start_s = shade.getRegion()[0]
                shade.setRegion((start_s, max(start_s, t_s)))

    def _add_phase(self, name: str, start_s: float) -> None:
        column = self.phase_table.columnCount()
        self.phase_table.insertColumn(column)
        header = QTableWidgetItem(name)
        header.setForeground(pg.mkColor(PHASE_COLOURS[MovePhase(name)]))
        self.phase_table.setHorizontalHeaderItem(column, header)
        self._cell(0, column, start_s)

    def _cell(self, row: int, column: int, at_s: float) -> None:
        self.phase_table.setItem(row, column, QTableWidgetItem(f"{at_s * 1e3:.1f}"))

    def _errors(self, chunk: ErrorChunk) -> None:
        self.spa_label.setText(f"SPA {chunk.spa_v:.1f} V")
        if not chunk.time_s.size:
            return
        self._t.append(chunk.time_s)
        self._e.append(chunk.error_rad * 1e6)
        t, e = np.concatenate(self._t), np.concatenate(self._e)
        self._t, self._e = [t], [e]
        self.error_curve.setData(t, e)
        self.near_curve.setData(t, e)
        if self.phases_seen and self.phases_seen[-1] is not MovePhase.DONE:
            self._shade_to(float(t[-1]))

    def _event(self, event: RunEvent) -> None:
        if isinstance(event, SafeStateReached):
            self.safe_state.emit(event.state)
            self.logged.emit(f"move: {event.state}")
        elif isinstance(event, Notice):
            self.logged.emit(f"move: {'warning: ' if event.warning else ''}{event.text}")

    def _finished(self, done: MoveDone | WhereDone) -> None:
        worker, self.worker = self.worker, None
        if worker is not None:
            worker.join(5.0)
        self.last = done
        if isinstance(done, MoveDone):
            self._show_move(done)
        else:
            self._show_where(done)
        safe = done.end.safe if done.end is not None else None
        if safe is not None:
            self.safe_state.emit(safe)
        self.refresh()
        self.busy_changed.emit(False)
        self.done.emit(done)

    def _show_move(self, done: MoveDone) -> None:
        shown = done.shown
        first = done.error
        if done.details:
            self.logged.emit(done.details.rstrip())
        lines: list[str] = []
        if shown is not None:
            self._fill_phases(shown["phases"])
            lines += _result_lines(shown)
        end = done.end
        state = str(end.status) if end is not None else "failed"
        why = first or done.failure or ""
        self.phase_label.setText(f"{state}{': ' + why if why else ''}")
        ok = not first and done.failure is None
        self.phase_label.setStyleSheet(
            "QLabel { font-size: 13pt; font-weight: bold; color: %s; }"
            % (PALETTE[2] if ok else PALETTE[3])
        )
        if end is not None:
            lines.append(str(end.safe))
        self.result.setText("\n".join(lines) or state)
        if first:
            self._refuse(first)
        else:
            self._say(why)
        self.logged.emit(f"move {state}{': ' + why if why else ''}")

    def _fill_phases(self, phases: list[dict[str, Any]]) -> None:
        """The phases as the record holds them (the live table had their starts)."""
        self.phase_table.setColumnCount(0)
        for column, p in enumerate(phases):
            self._add_phase(p["name"], p["start_s"])
            self._cell(1, column, p["end_s"])

    def _show_where(self, done: WhereDone) -> None:
        r = done.reading
        if done.details:
            self.logged.emit(done.details.rstrip())
        if r is None:
            self.where_label.setText(f"where: not read: {done.error}")
            self.logged.emit(f"where: not read: {done.error}")
            return
        text = (
            f"where: {r.angle_rad * 1e3:.6f} mrad ± {r.uncertainty_rad * 1e6:.3f} µrad "
            f"({r.samples} samples over {(r.to_s - r.from_s) * 1e3:g} ms)"
        )
        self.where_label.setText(text)
        self.logged.emit(text)


def _move_end(move: Move, watcher: MoveWatcher) -> SessionEnd | None:
    """How the move's session ended (None: it never started)."""
    end = move.engine.end if move.engine is not None else None
    return end or (watcher.ends[0] if watcher.ends else None)


def _move_done(move: Move, watcher: MoveWatcher, error: str, details: str) -> MoveDone:
    """`labrig move --json`'s object for the move (`as_json`), its end, why it fell short."""
    from labrig.cli.move_cmd import as_json

    end = _move_end(move, watcher)
    if end is None or not move.made:
        return MoveDone(None, end, None, error, details)
    ran = SimpleNamespace(end=end, safe=(watcher.ends or [end])[-1].safe)
    shown = as_json(move.out, move, move.made[-1].outcome(), ran)
    failure = move.failure() if move.engine is not None else None
    return MoveDone(shown, end, failure, error, details)


def _result_lines(shown: dict[str, Any]) -> list[str]:
    def urad(x: float) -> str:
        return f"{x * 1e6:+.3f}" if math.isfinite(x) else "—"

    parked = math.isfinite(shown["final_angle_rad"])
    lines = [
        f"target {shown['target_rad'] * 1e3:.6f} mrad"
        if math.isfinite(shown["target_rad"])
        else "target not set (stopped before it was located)",
        f"final error {urad(shown['final_error_rad'])} ± "
        f"{shown['error_uncertainty_rad'] * 1e6:.3f} µrad (angle − target, after parking; "
        f"tolerance {shown['tolerance_rad'] * 1e6:g} µrad)"
        if parked
        else "not parked",
        f"held error {urad(shown['held_error_rad'])} µrad, settled in "
        f"{shown['settle_s'] * 1e3:.1f} ms, {shown['steps']} steps"
        if math.isfinite(shown["settle_s"])
        else f"not settled, {shown['steps']} steps",
        f"{shown['end_state']}: recorded in {shown['file']} ({shown['run']})",
    ]
    rest = shown["rest"]
    if rest is not None:
        lines.append(
            f"rests at {rest['angle_rad'] * 1e3:.6f} mrad ± {rest['uncertainty_rad'] * 1e6:.3f} "
            f"µrad after the release ({rest['run']})"
        )
    return lines
