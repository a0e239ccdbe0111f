"""A run's analysed cycles as a table, one row per cycle, one column per `CYCLE_COLUMNS`
entry: a per-cycle column declared there appears here with no change to this module."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QAbstractItemView, QTableWidget, QTableWidgetItem, QWidget

from labrig.analysis.steps import CYCLE_COLUMNS, Column, CycleResult
from labrig.gui import table_tools

MAX_ROWS = 10_000  # a long run's cycles beyond this are in the file (export --data steps)
_SHOWN = {"rad": ("µrad", 1e6)}  # a step is ~100 µrad: shown so, as everywhere in the GUI


def heading(column: Column) -> str:
    """``step_rad`` → "step (µrad)"; a column without units keeps its name."""
    if not column.units:
        return column.name
    unit, _ = _SHOWN.get(column.units, (column.units, 1.0))
    return f"{column.name.removesuffix('_' + column.units)} ({unit})"


def cell(column: Column, value: Any) -> str:
    if column.dtype.kind == "f":
        _, scale = _SHOWN.get(column.units, ("", 1.0))
        return f"{float(value) * scale:.4g}"
    return str(value)


class CycleTable(QTableWidget):
    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(0, 0, parent)
        self.verticalHeader().hide()
        self.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        table_tools.watch(self, on_copy=self.copy)  # columns fitted, Ctrl+C copies rows
        self.show_cycles(())

    def copy(self) -> None:
        table_tools.copy(self)

    def show_cycles(self, cycles: Sequence[CycleResult]) -> None:
        columns = list(CYCLE_COLUMNS)  # as declared now, derived columns included
        self.clear()
        self.setColumnCount(len(columns))
        self.setHorizontalHeaderLabels([heading(c) for c in columns])
        for i, column in enumerate(columns):
            item = self.horizontalHeaderItem(i)
            if item is not None:
                item.setToolTip(f"{column.long_name} ({column.units or 'no unit'})")
        shown = cycles[:MAX_ROWS]
        self.setRowCount(len(shown))
        right = Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter
        for r, cycle in enumerate(shown):
            for c, column in enumerate(columns):
                item = QTableWidgetItem(cell(column, column.of(cycle)))
                if column.dtype.kind in "fi":
                    item.setTextAlignment(right)
                item.setToolTip(item.text())
                self.setItem(r, c, item)
        table_tools.fit_columns(self)  # every column in view, headers wrapped
