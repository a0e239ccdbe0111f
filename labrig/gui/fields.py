"""A numeric input with its unit, its allowed range, and a message when the text is not.

Values are shown in a display unit (ms, µs) and returned in SI. The validator refuses
keystrokes that can never make a number and lets incomplete or out-of-range text stand, so
the field can say what is wrong (red border, message in `error`) instead of silently
refusing or clamping; the GUI disables Run while any field has an error.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from PySide6.QtCore import Signal
from PySide6.QtGui import QValidator
from PySide6.QtWidgets import QLineEdit, QWidget

from labrig.gui.sequence_draft import number_text

_NUMBER_CHARS = re.compile(r"^[\s0-9eE+\-.,]*$")
_BAD_STYLE = "QLineEdit { border: 2px solid #d62728; background: #fff0f0; }"


@dataclass(frozen=True)
class Bounds:
    """Allowed display values: low < v (or <=), v <= high; None leaves a side open."""

    low: float | None = None
    high: float | None = None
    low_inclusive: bool = False
    integer: bool = False

    def describe(self, unit: str) -> str:
        parts = []
        if self.low is not None:
            parts.append(f"{'≥' if self.low_inclusive else '>'} {number_text(self.low)} {unit}")
        if self.high is not None:
            parts.append(f"≤ {number_text(self.high)} {unit}")
        kind = "a whole number" if self.integer else "a number"
        return kind + (" " + " and ".join(parts) if parts else "")

    def contains(self, value: float) -> bool:
        if not math.isfinite(value) or (self.integer and value != int(value)):
            return False
        if self.low is not None and not (
            value >= self.low if self.low_inclusive else value > self.low
        ):
            return False
        return self.high is None or value <= self.high


def parse_number(text: str) -> float | None:
    """A number as a user types it; a decimal comma is accepted ("0,5")."""
    try:
        return float(text.strip().replace(",", "."))
    except ValueError:
        return None


class _Validator(QValidator):
    def validate(self, text: str, pos: int) -> object:
        if not _NUMBER_CHARS.match(text):
            return QValidator.State.Invalid
        return (
            QValidator.State.Acceptable
            if parse_number(text) is not None
            else (QValidator.State.Intermediate)
        )


class NumberField(QLineEdit):
    """``label`` names the quantity in messages; ``per_si`` display units per SI unit (1e3
    for ms). Converting by dividing by an exact power of ten keeps typed values exact:
    20 µs is 20 / 1e6 == 2e-05, where 20 * 1e-6 is not."""

    edited = Signal()  # the text changed (typed or set), valid or not

    def __init__(
        self,
        label: str,
        unit: str,
        bounds: Bounds,
        *,
        per_si: float = 1.0,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self.label, self.unit, self.bounds, self.per_si = label, unit, bounds, per_si
        self.setValidator(_Validator(self))
        self.setMinimumWidth(70)
        self.textChanged.connect(self._changed)
        self._error = ""

    @property
    def error(self) -> str:
        """Why the text is not an allowed value; "" when it is (or the field is disabled)."""
        return self._error if self.isEnabled() else ""

    def value_si(self) -> float | None:
        value = parse_number(self.text())
        if value is None or not self.bounds.contains(value):
            return None
        return value / self.per_si

    def set_value_si(self, value_si: float) -> None:
        self.setText(number_text(value_si * self.per_si))

    def setEnabled(self, enabled: bool) -> None:  # noqa: N802 (Qt's name)
        super().setEnabled(enabled)
        self._restyle()

    def _changed(self, text: str) -> None:
        value = parse_number(text)
        allowed = self.bounds.describe(self.unit)
        if not text.strip():
            self._error = f"{self.label}: empty; expected {allowed}"
        elif value is None:
            self._error = f"{self.label}: {text.strip()!r} is not a number; expected {allowed}"
        elif not self.bounds.contains(value):
            shown = f"{text.strip()} {self.unit}".strip()
            self._error = f"{self.label}: {shown} is out of range; allowed: {allowed}"
        else:
            self._error = ""
        self._restyle()
        self.edited.emit()

    def _restyle(self) -> None:
        bad = bool(self.error)
        self.setStyleSheet(_BAD_STYLE if bad else "")
        self.setToolTip(self.error or f"{self.label}, {self.bounds.describe(self.unit)}")
