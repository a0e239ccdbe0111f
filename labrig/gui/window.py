"""The main window: the panels in docks, and the glue between them, the rig and a run.

Left: the rig and the drive (with its preview and preflight verdict). Right: the sequence,
its controls, progress and log. Centre: live plots, the results table and the file browser.
The window owns the `RigSession`, checks the edited sequence with the rig's own preflight
(debounced) and enables Run only when it passes, and starts runs on a `RunWorker`.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtGui import QAction, QCloseEvent, QKeySequence
from PySide6.QtWidgets import (
    QDockWidget,
    QFileDialog,
    QMainWindow,
    QMessageBox,
    QTabWidget,
    QWidget,
)

from drivers.errors import ConfigError, LabrigError, one_line
from labrig.cli.progress import describe
from labrig.engine import PointResult
from labrig.gui import drive_check, plot_tools
from labrig.gui.bridge import LiveBatch, OperatorQuestion, PointStart, RunSignals
from labrig.gui.browser import Browser
from labrig.gui.engine_thread import RunOutcome, RunWorker
from labrig.gui.live_plots import LivePlots
from labrig.gui.move_panel import MovePanel
from labrig.gui.operator_prompt import OperatorPrompt
from labrig.gui.results import ResultsPanel
from labrig.gui.rig_panel import Output, RigPanel
from labrig.gui.rig_session import RigSession
from labrig.gui.run_log import RunLogFile
from labrig.gui.sequence_draft import Draft, compile_draft, draft_from_text, load_draft, to_toml
from labrig.gui.sequence_panel import SequencePanel
from labrig.gui.settings import GuiSettings
from labrig.gui.waveform_editor import WaveformEditor
from labrig.output_name import output_path_for
from labrig.plan import PointPlan
from labrig.run_state import (
    AmplifierState,
    EndedBy,
    Notice,
    Paused,
    Resumed,
    RunEvent,
    RunStatus,
    SafeStateReached,
    end_text,
)
from labrig.safe_state import idle_state
from labrig.sequence import Sequence, load_sequence

RECHECK_DELAY_MS = 150  # typing pauses this long before the preflight runs again
INDICATOR_INTERVAL_S = 0.2  # output level and progress text: 5 updates/s are plenty
DEFAULT_SIZE = (1280, 800)


def _amplifier_text(enabled: bool) -> str:
    return "drive idle, amplifier enabled" if enabled else "amplifier disabled"


class MainWindow(QMainWindow):
    run_done = Signal(object)  # RunOutcome, after the window has shown it
    closed = Signal()  # the window accepted its close: rig released, settings saved

    def __init__(
        self,
        settings: GuiSettings,
        *,
        realtime: bool = True,
        output_dir: Path | None = None,
        operator: str = "",
    ) -> None:
        super().__init__()
        self.settings = settings
        self.session = RigSession(realtime=realtime)
        self.output_dir = output_dir or settings.path("output/dir") or Path("out")
        self.operator = operator
        self.worker: RunWorker | None = None
        self.sequence: Sequence | None = None  # the edited sequence, when it is valid
        self.plans: list[PointPlan] = []  # its points, planned as the engine plans them
        self.can_run = False
        self.why_not = ""  # the first reason Run is disabled, for the log
        self.opened: tuple[Path, Draft] | None = None  # the sequence file and its draft
        self._close_after_run = False
        self._closed = False
        self._connect_error = ""  # why the last connect failed, shown until the next try
        self._indicators_s = 0.0
        self._prompt: OperatorPrompt | None = None
        self._run_log: RunLogFile | None = None  # the log panel, also beside the recording
        self._progress = _Progress()
        self.setWindowTitle("labrig — rotary piezo bench")

        self.rig_panel = RigPanel()
        self.editor = WaveformEditor()
        self.sequence_panel = SequencePanel()
        self.live = LivePlots()
        self.results = ResultsPanel()
        self.browser = Browser()
        self.tabs = QTabWidget()
        self.tabs.addTab(self.live, "Live")
        self.tabs.addTab(self.results, "Results")
        self.tabs.addTab(self.browser, "Recorded files")
        self.move_panel = MovePanel(self.session, self.output_dir, operator)
        self.tabs.addTab(self.move_panel, "Move")
        self.setCentralWidget(self.tabs)
        self.rig_dock = self._dock("Rig", self.rig_panel, Qt.DockWidgetArea.LeftDockWidgetArea)
        self.drive_dock = self._dock(
            "Drive (volts at the SPA)", self.editor, Qt.DockWidgetArea.LeftDockWidgetArea
        )
        self.sequence_dock = self._dock(
            "Sequence", self.sequence_panel, Qt.DockWidgetArea.RightDockWidgetArea
        )
        self._menus()
        self._abort_key()
        plot_tools.equip_all(self)  # crosshair, readout, save and CSV on every plot

        self.signals = RunSignals(self)
        self.signals.batch.connect(self._batch)
        self.signals.point_started.connect(self._point_started)
        self.signals.point_finished.connect(self._point_finished)
        self.signals.run_event.connect(self._event)
        self.signals.question.connect(self._question)

        self.recheck_timer = QTimer(self, singleShot=True, interval=RECHECK_DELAY_MS)
        self.recheck_timer.timeout.connect(self.recheck)
        self.editor.changed.connect(self._edited)
        self.editor.preview_point_changed.connect(self._edited)
        self.sequence_panel.changed.connect(self._edited)
        self.rig_panel.open_requested.connect(self._choose_rig)
        self.rig_panel.default_requested.connect(lambda: self.load_rig(None, connect=True))
        self.rig_panel.connect_requested.connect(self._connect_clicked)
        self.sequence_panel.open_requested.connect(self._choose_sequence)
        self.sequence_panel.save_requested.connect(self._save_sequence)
        self.sequence_panel.run_requested.connect(self.start_run)
        self.sequence_panel.pause_requested.connect(self.pause)
        self.sequence_panel.resume_requested.connect(self.resume)
        self.sequence_panel.abort_requested.connect(self.abort)
        self.results.open_in_browser.connect(self.browse)
        self.move_panel.busy_changed.connect(self._move_busy)
        self.move_panel.safe_state.connect(self.rig_panel.show_safe_state)
        self.move_panel.logged.connect(self.log)
        self.device_timer = QTimer(self, interval=500)
        self.device_timer.timeout.connect(self._refresh_devices)
        self.device_timer.start()

        geometry, state = settings.layout()
        self.resize(*DEFAULT_SIZE)
        self.resizeDocks([self.rig_dock], [400], Qt.Orientation.Horizontal)
        self.resizeDocks([self.sequence_dock], [330], Qt.Orientation.Horizontal)
        self.resizeDocks([self.rig_dock, self.drive_dock], [190, 600], Qt.Orientation.Vertical)
        if geometry is not None:
            self.restoreGeometry(geometry)
        if state is not None:
            self.restoreState(state)
        self._restore_draft()
        self._show_rig()

    def _dock(self, title: str, widget: QWidget, area: Qt.DockWidgetArea) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(title.split()[0].lower() + "_dock")  # saveState needs names
        dock.setWidget(widget)
        dock.setFeatures(
            QDockWidget.DockWidgetFeature.DockWidgetMovable
            | QDockWidget.DockWidgetFeature.DockWidgetFloatable
        )
        self.addDockWidget(area, dock)
        return dock

    def _menus(self) -> None:
        menu = self.menuBar().addMenu("&File")
        for text, slot, keys in (
            ("Open rig config…", self._choose_rig, None),
            ("Open sequence…", self._choose_sequence, QKeySequence.StandardKey.Open),
            ("Save sequence as…", self._save_sequence, QKeySequence.StandardKey.SaveAs),
            ("Open recording…", self._choose_recording, None),
            ("Quit", self.close, QKeySequence.StandardKey.Quit),
        ):
            action = QAction(text, self)
            if keys is not None:
                action.setShortcut(keys)
            action.triggered.connect(slot)
            menu.addAction(action)

    def _abort_key(self) -> None:
        """Esc aborts a run (as the Abort button does), and the button says so."""
        action = QAction("Abort the run", self)
        action.setShortcut(QKeySequence(Qt.Key.Key_Escape))
        action.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
        action.triggered.connect(lambda: self.abort("aborted by the operator (Esc)"))
        self.menuBar().addMenu("&Run").addAction(action)
        key = action.shortcut().toString(QKeySequence.SequenceFormat.NativeText)
        self.sequence_panel.abort_button.setText(f"Abort ({key})")
        self.move_panel.stop_button.setText(f"Stop ({key})")

    # --- the rig --------------------------------------------------------------------------

    def load_rig(self, path: Path | None, *, connect: bool) -> bool:
        """Load a rig config (None: the built-in simulated bench); connect if asked."""
        try:
            self.session.load(path)
        except LabrigError as exc:
            self._connect_error = f"rig not loaded: {one_line(exc)}"  # on the banner too
            self.log(self._connect_error)
            self._show_rig()
            return False
        self._connect_error = ""
        self.settings.set_path("rig/last", path)
        self.log(f"rig: {self.session.name}")
        if connect:
            self.connect_rig()
        self._show_rig()
        self.recheck()  # a discrete action: the verdict at once, not after the typing delay
        return True

    def connect_rig(self) -> bool:
        try:
            self.session.connect()
        except LabrigError as exc:
            self._connect_error = f"connect failed: {one_line(exc)}"
            self.log(self._connect_error)
            self._show_rig()
            return False
        self._connect_error = ""
        self.log("connected: " + "; ".join(d.identity for d in self.session.devices(running=False)))
        self._show_rig()
        self.recheck()
        return True

    def _connect_clicked(self, connect: bool) -> None:
        if connect:
            if self.session.config is None:
                self.load_rig(None, connect=False)
            self.connect_rig()
        else:
            self.session.disconnect()
            self.log("disconnected: outputs ramped to 0 V, amplifier disabled")
            self._show_rig()
            self._edited()

    def _show_rig(self) -> None:
        running = self.running
        self.rig_panel.show_rig(
            self.session.name, self.session.connected, self.session.devices(running=running)
        )
        if not running:
            self._show_idle_output()
        self.move_panel.refresh()

    def _show_idle_output(self) -> None:
        if not self.session.connected:
            self.rig_panel.show_output(Output.DISCONNECTED, self._connect_error)
            return
        if self.rig_panel.output_state is Output.FAULT:
            return  # stays until the next run or a reconnect
        rig = self.session.rig
        assert rig is not None
        held, fault = idle_state(rig)  # what the driver says the DAQ holds
        if not held.at_zero:
            self.rig_panel.show_safe_state(held)
        elif fault:
            self.rig_panel.show_output(Output.FAULT, f"amplifier: {fault}")
        else:
            enabled = held.amplifier is AmplifierState.ENABLED
            self.rig_panel.show_output(Output.SAFE, _amplifier_text(enabled))

    def _refresh_devices(self) -> None:
        if not self.running:
            self.rig_panel.show_devices(self.session.devices(running=False))
            self._show_idle_output()

    def _choose_rig(self) -> None:
        start = str(self.session.config_path or Path("configs"))
        name, _ = QFileDialog.getOpenFileName(self, "Open rig config", start, "TOML (*.toml)")
        if name:
            self.load_rig(Path(name), connect=True)

    # --- the sequence being edited --------------------------------------------------------

    def draft(self) -> Draft | None:
        """What the editor and the sequence panel hold; None while a field is invalid."""
        drive = self.editor.drive()
        panel = self.sequence_panel
        if drive is None or panel.errors():
            return None
        cycles, settle_s = panel.cycles.value_si(), panel.settle.value_si()
        assert cycles is not None and settle_s is not None
        return Draft(
            drive=drive,
            cycles=int(cycles),
            settle_s=settle_s,
            physics=panel.fixed_physics(),
            sweep=panel.sweep.isChecked(),
            sweep_mode=str(panel.sweep_mode.currentData()),
            axes=panel.axes(),
        )

    def set_draft(self, draft: Draft) -> None:
        self.editor.set_drive(draft.drive)
        self.sequence_panel.set_values(
            cycles=draft.cycles,
            settle_s=draft.settle_s,
            physics=draft.physics,
            sweep=draft.sweep,
            mode=draft.sweep_mode,
            axes=draft.axes,
        )
        self._edited()

    def _edited(self) -> None:
        self.recheck_timer.start()
        self._show_file()

    def _unmodified_file(self) -> Path | None:
        if self.opened is None:
            return None
        path, draft = self.opened
        return path if self.draft() == draft else None

    def _show_file(self) -> None:
        if self.opened is None:
            self.sequence_panel.set_file("built here (not saved)")
        else:
            modified = self._unmodified_file() is None
            self.sequence_panel.set_file(f"{self.opened[0]}{' (modified)' if modified else ''}")

    def _compile(self) -> Sequence:
        """The sequence to run: the opened file itself if unchanged (its text is recorded)."""
        path = self._unmodified_file()
        if path is not None:
            return load_sequence(path)
        draft = self.draft()
        if draft is None:
            raise ConfigError("; ".join(self.editor.errors() + self.sequence_panel.errors()))
        return compile_draft(draft)

    def recheck(self) -> None:
        """Validate the edited sequence and preflight every point; Run follows the verdict."""
        self.recheck_timer.stop()
        if self._closed:
            return
        errors = self.editor.errors() + self.sequence_panel.errors()
        config, limits = self.session.config, self.session.limits
        self.sequence, self.plans, points = None, [], 1
        refusals: list[drive_check.Refusal] = []
        if not errors:
            try:
                self.sequence = self._compile()
            except LabrigError as exc:
                errors.append(one_line(exc))
        not_ready = ""
        if config is None:
            not_ready = "no rig loaded: open a rig config or click Simulated bench"
        elif not self.session.connected:
            not_ready = "the rig is not connected: click Connect"
        labels: list[str] = []
        if self.sequence is not None and config is not None:
            seq_points = self.sequence.points()
            points = len(seq_points)
            labels = [drive_check.describe_swept(p) for p in seq_points] if points > 1 else []
            try:
                self.plans, refusals = drive_check.plan_sequence(config, self.sequence, limits)
            except LabrigError as exc:
                errors.append(one_line(exc))
        self.editor.set_preview_points(labels)
        self._show_preview(config, limits)
        self.editor.show_verdict(
            errors=errors,
            refusals=refusals,
            points=points,
            not_ready=not_ready,
            checked=config is not None,
        )
        self.can_run = not errors and not refusals and not not_ready and self.sequence is not None
        self.why_not = (
            (errors or [str(r) for r in refusals] or [not_ready])[0] if not self.can_run else ""
        )
        self.sequence_panel.points_label.setText(self._plan_text())
        self._show_controls()

    def _show_preview(self, config: object, limits: object) -> None:
        from labrig.config import RigConfig

        choice = self.editor.preview_choice.currentIndex()
        drive = self.editor.drive()
        if drive is None or not isinstance(config, RigConfig):
            self.editor.show_preview(None, 20.0, 0.2)
            return
        try:
            if 0 < choice <= len(self.plans):  # a sweep's point, as planned by recheck
                plan = self.plans[choice - 1]
            else:
                plan = drive_check.plan_drive(config, drive, self.session.limits)
            preview = drive_check.preview(config, plan)
        except LabrigError:
            preview = None  # the verdict says why
        self.editor.show_preview(
            preview, config.amplifier.gain_v_per_v, config.amplifier.peak_current_a
        )

    def _plan_text(self) -> str:
        if self.sequence is None:
            return ""
        points = len(self.sequence.points())
        return (
            f"{points} point{'s' * (points > 1)} × {self.sequence.run.cycles} cycles: "
            f"about {self.sequence.duration_s():.3g} s of drive"
        )

    def _choose_sequence(self) -> None:
        start = str(self.opened[0].parent if self.opened else Path("configs/sequences"))
        name, _ = QFileDialog.getOpenFileName(self, "Open sequence", start, "TOML (*.toml)")
        if name:
            self.open_sequence(Path(name))

    def open_sequence(self, path: Path) -> bool:
        try:
            draft, sequence = load_draft(path)
        except LabrigError as exc:
            self.log(f"sequence not opened: {one_line(exc)}")
            return False
        self.opened = (path, draft)
        self.set_draft(draft)
        self.settings.set_path("sequence/last", path)
        self.log(f"sequence: {path} ({len(sequence.points())} points)")
        names_rig = sequence.rig_path
        if names_rig is not None and names_rig.resolve() != (
            self.session.config_path.resolve() if self.session.config_path else None
        ):
            self.log(
                f"note: the sequence names the rig {os.path.normpath(names_rig)}; runs use "
                f"the rig loaded here, {self.session.name} (Open… in the rig panel to change)"
            )
        self._show_file()
        return True

    def _save_sequence(self) -> None:
        draft = self.draft()
        if draft is None:
            self.log("not saved: fix the input first")
            return
        start = str(self.opened[0] if self.opened else Path("configs/sequences/new.toml"))
        name, _ = QFileDialog.getSaveFileName(self, "Save sequence", start, "TOML (*.toml)")
        if name:
            self.save_sequence(Path(name), draft)

    def save_sequence(self, path: Path, draft: Draft) -> None:
        text = to_toml(draft, rig_path=self.session.config_path, relative_to=path.parent)
        try:
            path.write_text(text, encoding="utf-8")
            load_sequence(path)  # what was written must read back
        except (OSError, LabrigError) as exc:
            self.log(f"not saved: {one_line(exc)}")
            return
        self.opened = (path, draft)
        self.settings.set_path("sequence/last", path)
        self.log(f"saved {path}")
        self._show_file()

    # --- running --------------------------------------------------------------------------

    @property
    def running(self) -> bool:
        return self.worker is not None or self.move_panel.busy

    def _show_controls(self) -> None:
        paused = self.worker is not None and self.worker.control.paused
        self.sequence_panel.set_running(self.running, paused=paused, can_run=self.can_run)
        self.editor.set_editable(not self.running)
        self.rig_panel.set_busy(self.running)
        self.move_panel.set_locked(self.worker is not None)

    def start_run(self) -> bool:
        """Start the edited sequence on the connected rig; False (and why, in the log) if not."""
        if self.running:
            return False
        self.recheck()
        if not self.can_run or self.sequence is None:
            self.log(f"not started: {self.why_not}")
            return False
        rig = self.session.rig
        assert rig is not None
        path = output_path_for(self.output_dir, self.opened[0] if self.opened else None)
        sequence = self.sequence  # and its plans, as recheck made them: planned once a run
        try:
            worker = RunWorker(rig, sequence, self.plans, path, self.signals, self.operator)
        except LabrigError as exc:  # the engine's own preflight, or the file
            self.log(f"not started: {one_line(exc)}")
            return False
        self.worker = worker
        worker.finished.connect(self._finished)
        self._progress = _Progress(total=worker.total, cycles=sequence.run.cycles)
        self.live.start_sequence([name for name, _ in sequence.axes])
        self.results.start(path)
        self.settings.set_path("recording/last", path)
        self._open_run_log(path)
        self.log(f"run started: {worker.total} points, recording to {path}")
        self.rig_panel.show_output(Output.DRIVING, "starting")
        worker.start()
        self._show_controls()
        self._show_rig()
        return True

    def pause(self) -> None:
        if self.worker is not None:
            self.worker.control.pause()
            self._progress.pause()
            self.log("pausing at the end of this cycle")
            self._show_controls()
            self._show_progress()

    def resume(self) -> None:
        if self.worker is not None:
            self.worker.control.resume()
            self._progress.resume()
            self._show_progress()
            self.log("resumed")
            self.rig_panel.show_output(Output.DRIVING, "resumed")
            self._show_controls()

    def abort(
        self, reason: str = "aborted by the operator", by: EndedBy = EndedBy.OPERATOR
    ) -> None:
        self.move_panel.stop(reason, by)
        if self.worker is not None:
            self.worker.control.abort(reason, by)
            self.log("aborting: ramping to 0 V")
            if self._prompt is not None:
                self._prompt.close()

    def _batch(self, batch: LiveBatch) -> None:
        self.live.add_batch(batch)
        self._progress.cycles_done += len(batch.cycles)
        now_s = time.monotonic()
        if now_s - self._indicators_s < INDICATOR_INTERVAL_S:
            return  # the plots take every batch; the text indicators a few times a second
        self._indicators_s = now_s
        if batch.drive and self.worker is not None and not self.worker.control.paused:
            level_v = float(batch.drive[-1].daq_v[-1]) * self._gain()
            p = self._progress
            self.rig_panel.show_output(
                Output.DRIVING, f"point {p.point} of {p.total}, {level_v:.0f} V at the SPA"
            )
        self._show_progress()

    def _gain(self) -> float:
        config = self.session.config
        return config.amplifier.gain_v_per_v if config is not None else 1.0

    def _point_started(self, start: PointStart) -> None:
        self.live.point_started(start)
        self._progress.start_point(start.number)
        swept = drive_check.describe_swept(start.plan.point) or "single run"
        confirmed = "".join(f"; {k} confirmed {v:g}" for k, v in start.confirmed.items())
        self.log(f"point {start.number} of {start.total}: {swept}{confirmed}")
        self._show_progress()

    def _point_finished(self, result: PointResult) -> None:
        number = self._progress.point
        self.results.add(number, result)
        self.live.point_finished(result, number)
        self._progress.finish_point()
        s = result.summary
        self.log(
            f"point {number} of {self._progress.total} {describe(result)}: "
            f"{s.mean_step_rad * 1e6:.1f} µrad, {s.mode}, {end_text(result.status, result.reason)}"
        )
        self._show_progress()

    def _event(self, event: RunEvent) -> None:
        if isinstance(event, Paused):
            text = f"point {event.number} paused between cycles"
            self.rig_panel.show_output(Output.PAUSED, "holding between cycles")
        elif isinstance(event, Resumed):
            text = f"point {event.number} resumed"
            self.rig_panel.show_output(Output.DRIVING, "resumed")
        elif isinstance(event, SafeStateReached):
            text = str(event.state)
            self.rig_panel.show_safe_state(event.state)
        else:
            assert isinstance(event, Notice)
            text = ("warning: " if event.warning else "") + event.text
        self.log(text)
        self.statusBar().showMessage(text, 10_000)

    def _show_progress(self) -> None:
        p = self._progress
        if p.total:
            self.sequence_panel.show_progress(p.fraction, p.text())

    def _question(self, question: OperatorQuestion) -> None:
        self._prompt = OperatorPrompt(question, self)
        self._prompt.finished.connect(lambda _: setattr(self, "_prompt", None))
        self.log(f"waiting for the operator to set {question.name} = {question.value:g}")
        self._prompt.open()

    def _finished(self, outcome: RunOutcome) -> None:
        self.live.refresh()
        worker, self.worker = self.worker, None
        if worker is not None:
            worker.join(5.0)
        if self._prompt is not None:
            self._prompt.close()
        if outcome.details:
            self.log(outcome.details.rstrip())
        done = len(outcome.results)
        self.log(f"{outcome}: {done} of {outcome.total} runs recorded in {outcome.path}")
        self._close_run_log()
        self.results.finish(str(outcome), done, outcome.total)
        self._progress.done()
        self.sequence_panel.show_progress(
            1.0 if outcome.status is RunStatus.COMPLETE else self._progress.fraction,
            f"{outcome.status} — {done} of {outcome.total} points",
        )
        safe = outcome.safe
        if safe is not None and not safe.at_zero:
            self.rig_panel.show_safe_state(safe)  # red: check the bench, above all else
        elif outcome.status is RunStatus.FAILED or safe is None:
            self.rig_panel.show_output(Output.FAULT, outcome.reason)
        else:
            self.rig_panel.show_safe_state(safe)
        self._show_controls()
        self._show_rig()
        self.recheck()
        if self.browser.path == outcome.path:
            self.browser.open_file(outcome.path)  # now closed: every run is there
        self.run_done.emit(outcome)
        if self._close_after_run:
            self.close()

    def _move_busy(self, busy: bool) -> None:
        if busy:
            self.rig_panel.show_output(Output.DRIVING, "moving (the Move tab)")
        self._show_controls()
        self._show_rig()
        if not busy and self._close_after_run:
            self.close()

    # --- files ----------------------------------------------------------------------------

    def browse(self, path: Path | None) -> None:
        if path is not None and self.browser.open_file(path):
            self.tabs.setCurrentWidget(self.browser)

    def _choose_recording(self) -> None:
        start = str(self.settings.path("recording/last") or self.output_dir)
        name, _ = QFileDialog.getOpenFileName(self, "Open recording", start, "HDF5 (*.h5 *.hdf5)")
        if name:
            self.browse(Path(name))

    def log(self, text: str) -> None:
        self.sequence_panel.log(text)
        if self._run_log is not None and not self._run_log.write(text):
            failed, self._run_log = self._run_log, None
            self.sequence_panel.log(f"log {failed.path}: not written further ({failed.error})")

    def _open_run_log(self, recording: Path) -> None:
        file = self.opened[0] if self.opened else "built in the GUI"
        header = f"labrig gui: rig {self.session.name}; sequence {file}"
        try:
            self._run_log = RunLogFile.beside(recording, header)
        except OSError as exc:
            self.log(f"log beside the recording not written: {exc.strerror or exc}")

    def _close_run_log(self) -> None:
        run_log, self._run_log = self._run_log, None
        if run_log is not None:
            run_log.close()
            said = f"not complete ({run_log.error})" if run_log.error else "saved"
            self.log(f"log {said}: {run_log.path}")

    # --- session ends ---------------------------------------------------------------------

    def confirm_close_during_run(self) -> bool:
        """Ask before closing mid-run (tests replace this)."""
        answer = QMessageBox.question(
            self,
            "A run is in progress",
            "Abort the run and close? The outputs ramp to 0 V and the record is kept, "
            "marked aborted.",
            QMessageBox.StandardButton.Abort | QMessageBox.StandardButton.Cancel,
            QMessageBox.StandardButton.Cancel,
        )
        return answer == QMessageBox.StandardButton.Abort

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802 (Qt's name)
        if self.running:
            if self._close_after_run or self.confirm_close_during_run():
                self._close_after_run = True
                # closes when the engine has reached 0 V (see _finished)
                self.abort("the window was closed", by=EndedBy.GUI_CLOSE)
            event.ignore()
            return
        self._save_settings()
        self._closed = True
        self.recheck_timer.stop()
        self.live.timer.stop()
        self.device_timer.stop()
        self.browser.close_file()
        self.session.disconnect()
        event.accept()
        self.closed.emit()

    def _save_settings(self) -> None:
        self.settings.set_layout(self.saveGeometry(), self.saveState())
        self.settings.set_path("output/dir", self.output_dir)
        draft = self.draft()
        if draft is not None:
            self.settings.store.setValue("sequence/draft", to_toml(draft))
        self.settings.store.setValue("sequence/opened", str(self.opened[0]) if self.opened else "")
        self.settings.sync()

    def _restore_draft(self) -> None:
        text = str(self.settings.store.value("sequence/draft", "") or "")
        if not text:
            self.recheck()
            return
        try:
            draft, _ = draft_from_text(text, Path("restored.toml"))
        except LabrigError:
            return  # an unreadable memory is forgotten, not an error
        self.set_draft(draft)
        opened = str(self.settings.store.value("sequence/opened", "") or "")
        if opened and Path(opened).is_file():
            try:
                file_draft, _ = load_draft(Path(opened))
                self.opened = (Path(opened), file_draft)
            except LabrigError:
                pass
        self._show_file()


class _Progress:
    """Point k of N, cycles within it, and an ETA from the pace so far (pauses excluded)."""

    def __init__(self, total: int = 0, cycles: int = 1) -> None:
        self.total, self.cycles = total, max(cycles, 1)
        self.point = 0
        self.points_done = 0
        self.cycles_done = 0  # in the present point
        self.started_s = time.monotonic()
        self.paused_s = 0.0
        self._pause_start_s: float | None = None

    def start_point(self, number: int) -> None:
        self.point, self.cycles_done = number, 0

    def finish_point(self) -> None:
        self.points_done += 1
        self.cycles_done = 0

    def pause(self) -> None:
        self._pause_start_s = self._pause_start_s or time.monotonic()

    def resume(self) -> None:
        if self._pause_start_s is not None:
            self.paused_s += time.monotonic() - self._pause_start_s
            self._pause_start_s = None

    def done(self) -> None:
        self.resume()

    @property
    def fraction(self) -> float:
        if not self.total:
            return 0.0
        within = min(self.cycles_done / self.cycles, 1.0)
        return min((self.points_done + within) / self.total, 1.0)

    def text(self) -> str:
        f = self.fraction
        point = max(self.point, 1)
        head = f"point {point} of {self.total} · {100 * f:.0f} %"
        if self._pause_start_s is not None:
            return head + " · paused"
        elapsed = time.monotonic() - self.started_s - self.paused_s
        if f <= 0.0:
            return head
        eta = elapsed * (1.0 - f) / f
        return head + f" · ETA {eta:.0f} s"
