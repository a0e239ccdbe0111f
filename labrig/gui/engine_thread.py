"""One run of a sequence off the GUI thread: the same Engine and recorder as `labrig run`.

Everything that can refuse (the engine's preflight of the plans the window's check made,
the recorder refusing an existing file) happens in the constructor, on the GUI thread,
before any volt is output; only `Engine.run` runs on the worker thread. `finished` is
emitted from that thread, so it reaches the GUI as a queued signal after the last batch of
data.
"""

from __future__ import annotations

import threading
import traceback
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import QObject, Signal

from drivers.errors import LabrigError, one_line
from labrig.engine import Engine, PointResult, RunControl
from labrig.gui.bridge import GuiListener, OperatorAsker, RunSignals
from labrig.plan import PointPlan
from labrig.rig import Rig
from labrig.run_record import RecordingListener
from labrig.run_state import RunStatus, SafeState, SessionEnd, end_text
from labrig.sequence import Sequence


@dataclass(frozen=True)
class RunOutcome:
    results: list[PointResult]
    total: int  # points planned
    end: SessionEnd | None  # None only if the engine never got to run
    path: Path
    error: str = ""  # an unexpected exception, one line (its traceback goes to the log)
    details: str = ""

    @property
    def status(self) -> RunStatus:
        if self.error:
            return RunStatus.FAILED
        return self.end.status if self.end is not None else RunStatus.FAILED

    @property
    def reason(self) -> str:
        return self.error or (self.end.reason if self.end is not None else "")

    @property
    def safe(self) -> SafeState | None:
        return self.end.safe if self.end is not None else None

    def __str__(self) -> str:
        return end_text(self.status, self.reason)


class RunWorker(QObject):
    finished = Signal(object)  # RunOutcome

    def __init__(
        self,
        rig: Rig,
        sequence: Sequence,
        plans: list[PointPlan],
        path: Path,
        signals: RunSignals,
        operator: str = "",
    ) -> None:
        """``plans``: every point of ``sequence`` planned on ``rig`` (`drive_check.plan_sequence`
        with its output's limits), run as they are."""
        super().__init__()
        self.path = path
        self.control = RunControl()
        self.listener = GuiListener(signals)
        self.engine = Engine(  # preflights every plan; LimitError before any output
            rig,
            sequence,
            listeners=[self.listener],
            control=self.control,
            ask_operator=OperatorAsker(signals, self.control),
            plans=plans,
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
        error = details = ""
        try:
            self.engine.run()  # leaves the bench safe on every way out
        except Exception as exc:  # a bug or an unforeseen device error: report, never hang
            error = one_line(exc) or type(exc).__name__
            if not isinstance(exc, LabrigError):  # a refusal at the start needs no traceback
                details = traceback.format_exc()
        finally:
            try:
                self.recording.close()
            except Exception as exc:
                error = error or f"closing {self.path}: {one_line(exc)}"
        engine = self.engine
        outcome = RunOutcome(engine.results, self.total, engine.end, self.path, error, details)
        self.finished.emit(outcome)
