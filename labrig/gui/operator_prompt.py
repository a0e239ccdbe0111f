"""The dialog that asks the operator to set a mechanical parameter (load, preload).

Opened with `open()`, not `exec()`: the GUI keeps running (plots, Abort) while the engine's
thread waits for the answer.
"""

from __future__ import annotations

from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QLabel,
    QVBoxLayout,
    QWidget,
)

from labrig.gui.bridge import OperatorQuestion
from labrig.gui.fields import Bounds, NumberField

# Shown in the unit a bench user sets it in; returned in SI.
UNITS = {"load_kg": ("load", "g", 1e3), "preload_n": ("preload", "N", 1.0)}  # per SI


class OperatorPrompt(QDialog):
    def __init__(self, question: OperatorQuestion, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.question = question
        what, unit, per_si = UNITS.get(question.name, (question.name, "SI", 1.0))
        self.setWindowTitle(f"Set the {what}")
        self.value = NumberField(what, unit, Bounds(0, None, low_inclusive=True), per_si=per_si)
        self.value.set_value_si(question.value)
        text = QLabel(
            f"Set the <b>{what}</b> on the bench to <b>{question.value * per_si:g} {unit}</b>, "
            f"then confirm. If you set a different value, enter it here ({unit}); it is "
            "recorded as confirmed. Cancel stops the run (outputs ramp to 0 V)."
        )
        text.setWordWrap(True)
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        self.buttons.button(QDialogButtonBox.StandardButton.Ok).setText("Confirm")
        self.buttons.button(QDialogButtonBox.StandardButton.Cancel).setText("Cancel run")
        self.error = QLabel()
        self.error.setStyleSheet("color: #d62728")
        layout = QVBoxLayout(self)
        layout.addWidget(text)
        layout.addWidget(self.value)
        layout.addWidget(self.error)
        layout.addWidget(self.buttons)
        self.buttons.accepted.connect(self._confirm)
        self.buttons.rejected.connect(self.reject)
        self.rejected.connect(lambda: self.question.answer(None))
        self.value.edited.connect(lambda: self.error.setText(self.value.error))

    def _confirm(self) -> None:
        value = self.value.value_si()
        if value is None:
            self.error.setText(self.value.error)
            return
        self.question.answer(value)
        self.accept()
