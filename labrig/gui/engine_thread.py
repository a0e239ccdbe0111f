"""One run of a sequence off the GUI thread: the same Engine and recorder as `labrig run`.

Everything that can refuse (the engine's planning and preflight, the recorder refusing an
existing file) happens in the constructor, on the GUI thread, before any volt is output;
only `Engine.run` runs on the worker thread. `finished` is emitted from that thread, so
it reaches the GUI as a queued signal after the last batch of data.
"""

from __future__ import annotations

import threading
import traceback
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import QObject, Signal

from labrig.engine import Engine, PointResult, RunControl, overall_status
from labrig.gui.bridge import GuiListener, OperatorAsker, RunSignals
from labrig.rig import Rig
from labrig.run_record import RecordingListener
from labrig.sequence import Sequence


@dataclass(frozen=True)
class RunOutcome:
    results: list[PointResult]
    total: int  # points planned
    status: str  # "complete", "aborted", "failed: <why>"
    path: Path
    error: str = ""  # an unexpected exception, one line (its traceback goes to the log)
    details: str = ""


class RunWorker(QObject):
    finished = Signal(object)  # RunOutcome

    def __init__(
        self, rig: Rig, sequence: Sequence, path: Path, signals: RunSignals, operator: str = ""
    ) -> None:
        super().__init__()
        self.path = path
        self.control = RunControl()
        self.listener = GuiListener(signals)
        self.engine = Engine(  # plans every point; LimitError/ConfigError before any output
            rig,
            sequence,
            listeners=[self.listener],
            control=self.control,
            ask_operator=OperatorAsker(signals, self.control),
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        self.recording = RecordingListener(path, sequence, operator=operator)
        self.engine.listeners.insert(0, self.recording)  # recorded before it is shown
        self._thread = threading.Thread(target=self._run, name="labrig-engine", daemon=True)

    @property
    def total(self) -> int:
        return len(self.engine.plans)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def start(self) -> None:
        self._thread.start()

    def join(self, timeout_s: float | None = None) -> bool:
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def _run(self) -> None:
        results: list[PointResult] = []
        error = details = ""
        try:
            results = self.engine.run()  # leaves 0 V on every way out
        except Exception as exc:  # a bug or an unforeseen device error: report, never hang
            error = " ".join(str(exc).split()) or type(exc).__name__
            details = traceback.format_exc()
        finally:
            try:
                self.recording.close()
            except Exception as exc:
                error = error or f"closing {self.path}: {' '.join(str(exc).split())}"
        status = f"failed: {error}" if error else overall_status(results, self.total)
        self.finished.emit(RunOutcome(results, self.total, status, self.path, error, details))
