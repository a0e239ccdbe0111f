"""The results of the present run: one row per point, and the HDF5 file being written."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QAbstractItemView,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QMessageBox,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from labrig.cli.progress import describe
from labrig.engine import PointResult
from labrig.gui import table_tools
from labrig.gui.live_plots import value_label
from labrig.run_state import end_text

# Short headers, units in them, the longer word in each tooltip: at 1280×800 the table has
# ~400 px, and every column must show its text whole (wrapped, never elided)
COLUMNS = (
    "#",
    "point",
    "step\n(µrad)",
    "±\n(µrad)",
    "v\n(mrad/s)",  # on two lines: Qt would break "(mrad/" "s)"
    "mode",
    "cycles",
    "status",
)
TOOLTIPS = {
    "#": "the point's number in the sequence",
    "point": "the point's swept values: loads in g, preloads in N (the cell's tooltip: in SI)",
    "step\n(µrad)": "mean step of the point's cycles",
    "±\n(µrad)": "standard deviation of the steps",
    "v\n(mrad/s)": "velocity: mean step × drive frequency",
    "mode": "the point's motion mode: its cycles' most frequent, the slip at the end of the "
    "rise decided from the average of all its cycles (docs/physics.md)",
    "cycles": "cycles measured",
    "status": "how the point's run ended",
}
NUMBERS = (0, 2, 3, 4, 6)  # right-aligned, on one line


class ResultsPanel(QWidget):
    open_in_browser = Signal(object)  # Path

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.file_label = QLabel("No run yet.")
        self.file_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.file_label.setWordWrap(True)
        self.browse_button = QPushButton("Open in browser")
        self.browse_button.setEnabled(False)
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(list(COLUMNS))
        self.table.verticalHeader().hide()
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.verticalHeader().setDefaultSectionSize(22)
        for c, name in enumerate(COLUMNS):
            item = self.table.horizontalHeaderItem(c)
            if item is not None and name in TOOLTIPS:
                item.setToolTip(TOOLTIPS[name])
        self.copy_button = QPushButton("Copy")
        self.copy_button.setToolTip(
            "Copy the selected rows (all if none is), tab-separated, for a spreadsheet (Ctrl+C)"
        )
        self.csv_button = QPushButton("Export CSV…")
        self.csv_button.setToolTip("Save the table as CSV, the numbers as shown")
        top = QHBoxLayout()  # under the file's name: a long path must not widen the window
        top.addWidget(self.copy_button)
        top.addWidget(self.csv_button)
        top.addStretch(1)
        top.addWidget(self.browse_button)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addWidget(self.file_label)
        layout.addLayout(top)
        layout.addWidget(self.table, 1)
        self.path: Path | None = None
        self.browse_button.clicked.connect(lambda: self.open_in_browser.emit(self.path))
        self.copy_button.clicked.connect(self.copy)
        self.csv_button.clicked.connect(self.choose_csv)
        table_tools.watch(self.table, on_copy=self.copy)

    def start(self, path: Path) -> None:
        self.path = path
        self.table.setRowCount(0)
        self.file_label.setText(f"Recording to <b>{path}</b> (being written)")
        self.browse_button.setEnabled(True)

    def finish(self, status: str, points_done: int, points: int) -> None:
        self.file_label.setText(
            f"Recorded in <b>{self.path}</b>: {points_done} of {points} points, {status}"
        )

    def add(self, number: int, result: PointResult) -> None:
        s = result.summary
        cells = (
            str(number),
            swept_text(result),
            f"{s.mean_step_rad * 1e6:.2f}",
            f"{s.std_step_rad * 1e6:.2f}",
            f"{s.mean_velocity_rad_s * 1e3:.2f}",
            s.mode,
            str(s.count),
            end_text(result.status, result.reason),
        )
        row = self.table.rowCount()
        self.table.insertRow(row)
        for c, text in enumerate(cells):
            item = QTableWidgetItem(text)
            if c in NUMBERS:
                item.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
            item.setToolTip(describe(result) if c == 1 else text)
            self.table.setItem(row, c, item)
        table_tools.fit_columns(self.table)
        self.table.scrollToBottom()

    def rows(self) -> list[list[str]]:
        return table_tools.cells(self.table)

    def copy(self) -> None:
        rows = table_tools.copy(self.table)
        self._status(f"{rows} rows copied to the clipboard")

    def choose_csv(self) -> None:
        start = self.path.with_suffix(".csv") if self.path is not None else Path("results.csv")
        name, _ = QFileDialog.getSaveFileName(self, "Export CSV", str(start), "CSV (*.csv)")
        if not name:
            return
        path = Path(name) if Path(name).suffix else Path(name).with_suffix(".csv")
        try:
            rows = table_tools.write_csv(self.table, path)
        except OSError as exc:
            QMessageBox.warning(self, "Not exported", f"{path}: {exc.strerror or exc}")
            return
        self._status(f"{rows} rows exported: {path}")

    def _status(self, text: str) -> None:
        window = self.window()
        if isinstance(window, QMainWindow):
            window.statusBar().showMessage(text, 10_000)


def swept_text(result: PointResult) -> str:
    """The point's swept values, short: "1.5 g, n = 32" (the unit says which is the load),
    each on one line."""

    def short(name: str, value: float | str) -> str:
        if name == "load_kg" and not isinstance(value, str):
            return f"{value * 1e3:g} g"
        if name == "preload_n" and not isinstance(value, str):
            return f"{value:g} N"
        return value_label(name, value)

    swept = result.plan.point.swept
    # a line breaks between values only: "0.5 g," / "n = 16", never "n" / "= 16"
    values = (short(k, v).replace(" ", table_tools.NO_BREAK) for k, v in swept.items())
    return ", ".join(values) or "(no sweep)"
