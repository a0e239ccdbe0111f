"""A table's text out (CSV to a file, tab-separated to the clipboard, as spreadsheets paste it)
and its columns fitted to the width it has.

Both work on whatever columns the table has: the results table's columns are declared once,
in the panel.
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Callable
from pathlib import Path

from PySide6.QtCore import QEvent, QObject, Qt
from PySide6.QtGui import QKeyEvent, QKeySequence
from PySide6.QtWidgets import QApplication, QHeaderView, QStyle, QTableWidget

MIN_COLUMN_PX = 36  # a squeezed column still shows a few characters
NO_BREAK = "\u00a0"  # a space a cell's text keeps on one line ("n = 16"); exported as a space
_BREAKS = re.compile(r"[ \t\n]+|(?<=-)")  # where Qt wraps a line: at spaces, after hyphens


def header(table: QTableWidget) -> list[str]:
    labels = []
    for c in range(table.columnCount()):
        item = table.horizontalHeaderItem(c)
        labels.append(" ".join(item.text().split()) if item is not None else str(c + 1))
    return labels


def cells(table: QTableWidget, rows: list[int] | None = None) -> list[list[str]]:
    """The text of each cell of ``rows`` (default every row), in the table's order, with
    plain spaces for `NO_BREAK` ones."""
    chosen = range(table.rowCount()) if rows is None else rows

    def text(r: int, c: int) -> str:
        item = table.item(r, c)
        return item.text().replace(NO_BREAK, " ") if item is not None else ""

    return [[text(r, c) for c in range(table.columnCount())] for r in chosen]


def delimited(table: QTableWidget, delimiter: str, rows: list[int] | None = None) -> str:
    out = io.StringIO()
    writer = csv.writer(out, delimiter=delimiter, lineterminator="\n")
    writer.writerow(header(table))
    writer.writerows(cells(table, rows))
    return out.getvalue()


def write_csv(table: QTableWidget, path: Path) -> int:
    """The header and every row as shown; written beside, then renamed (never half a file)."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        temporary.write_text(delimited(table, ","), encoding="utf-8", newline="")
        temporary.replace(path)
    finally:
        temporary.unlink(missing_ok=True)
    return table.rowCount()


def selected_rows(table: QTableWidget) -> list[int] | None:
    """The selected rows in order, or None (meaning all) when nothing is selected."""
    rows = sorted({index.row() for index in table.selectedIndexes()})
    return rows or None


def copy(table: QTableWidget) -> int:
    """The selected rows (all if none is) with the header, tab-separated, to the clipboard."""
    rows = selected_rows(table)
    QApplication.clipboard().setText(delimited(table, "\t", rows))
    return table.rowCount() if rows is None else len(rows)


class _Watch(QObject):
    """Ctrl+C on the table copies rows (the view alone copies one cell); a new viewport
    width, or the table shown, fits the columns again."""

    def __init__(self, table: QTableWidget, on_copy: Callable[[], None]) -> None:
        super().__init__(table)
        self.table, self.on_copy = table, on_copy
        table.installEventFilter(self)
        table.viewport().installEventFilter(self)

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:  # noqa: N802 (Qt's name)
        resized = event.type() == QEvent.Type.Resize and watched is self.table.viewport()
        # shown: a hidden tab's table was fitted to the width it had hidden
        if resized or (event.type() == QEvent.Type.Show and watched is self.table):
            fit_columns(self.table)
        elif (
            event.type() in (QEvent.Type.KeyPress, QEvent.Type.ShortcutOverride)
            and isinstance(event, QKeyEvent)
            and event.matches(QKeySequence.StandardKey.Copy)
        ):
            if event.type() == QEvent.Type.KeyPress:
                self.on_copy()
            event.accept()
            return True
        return False


def watch(table: QTableWidget, on_copy: Callable[[], None]) -> None:
    """Keep ``table``'s columns fitted to its width, and Ctrl+C calling ``on_copy``."""
    _Watch(table, on_copy)


def fit_columns(table: QTableWidget) -> None:
    """Every column as wide as its widest cell or header, unless together they exceed the
    viewport: then text wraps onto as few lines as the room allows (each column at least as
    wide as its cells need to take at most that many lines, rows growing to fit), and the
    room left widens the widest columns to one common width; not below their longest word
    while the room allows, past that a word is elided (the cell's tooltip has it whole).
    The user may still drag a column wider."""
    heading = table.horizontalHeader()
    heading.setSectionResizeMode(QHeaderView.ResizeMode.Interactive)
    heading.setStretchLastSection(False)
    heading.setDefaultAlignment(Qt.AlignmentFlag.AlignCenter | Qt.TextFlag.TextWordWrap)
    table.setWordWrap(True)
    columns = range(table.columnCount())
    least = heading.minimumSectionSize()  # Qt widens a narrower column to this
    wanted = [max(table.sizeHintForColumn(c), heading.sectionSizeHint(c), least) for c in columns]
    room = table.viewport().width()
    texts = column_texts(table)  # once: a long run's cycle table has 10^4 rows
    floors = [
        max(min(longest_word_px(table, c, texts[c]), w), least)
        for c, w in zip(columns, wanted, strict=True)
    ]
    lines = MAX_LINES + 1  # at most, a row: unknown
    if sum(floors) > room:  # even one word a line is too wide: the longest words give way
        floors = capped(floors, room)
    else:
        floors, lines = _fewest_lines(table, texts, floors, wanted, room)
    fitted = capped(wanted, room, floors)
    for c, width in zip(columns, fitted, strict=True):
        table.setColumnWidth(c, width)
    # rows of one line stay one line (a long cycle table: 10^4 rows take a second to size)
    if lines > 1 or table.property(_ROWS_WRAPPED):
        table.resizeRowsToContents()
    table.setProperty(_ROWS_WRAPPED, lines > 1)
    heading.resizeSections(QHeaderView.ResizeMode.Interactive)
    heading.setMinimumHeight(_header_height(table))


MAX_LINES = 4  # more lines than this a row: the longest word is the floor instead
_ROWS_WRAPPED = "labrig_rows_wrapped"  # the table's property: its rows were sized to wrap


def _fewest_lines(
    table: QTableWidget, texts: list[set[str]], floors: list[int], wanted: list[int], room: int
) -> tuple[list[int], int]:
    """The columns' widths for which every cell takes at most k lines, for the fewest k
    that fits ``room``, and k (``floors`` and `MAX_LINES` + 1 if none up to it does)."""
    metrics, padding = table.fontMetrics(), cell_padding_px(table)
    advance: dict[str, int] = {}

    def px(piece: str) -> int:
        if piece not in advance:
            advance[piece] = metrics.horizontalAdvance(piece)
        return advance[piece]

    # the texts that can wrap: one piece takes one line at any width
    wrapping = [[t for t in column if len(words(t)) > 1] for column in texts]

    def width_for(c: int, lines: int) -> int:
        low, high = floors[c], max(floors[c], wanted[c])  # high: one line each
        while low < high:
            mid = (low + high) // 2
            if all(lines_at(t, mid - padding, px) <= lines for t in wrapping[c]):
                high = mid
            else:
                low = mid + 1
        return low

    for lines in range(1, MAX_LINES + 1):
        widths = [width_for(c, lines) for c in range(table.columnCount())]
        if sum(widths) <= room:
            return widths, lines
    return floors, MAX_LINES + 1


def column_texts(table: QTableWidget) -> list[set[str]]:
    """Each column's distinct cell texts."""
    texts: list[set[str]] = [set() for _ in range(table.columnCount())]
    for r in range(table.rowCount()):
        for c, column in enumerate(texts):
            item = table.item(r, c)
            if item is not None:
                column.add(item.text())
    return texts


def lines_at(text: str, room_px: int, px: Callable[[str], int]) -> int:
    """How many lines ``text`` takes wrapped to ``room_px`` as Qt wraps a cell: greedily, at
    spaces (the space dropped at a break) and after hyphens; ``px`` gives a piece's width."""
    lines, width = 1, 0
    space = px(" ")
    for chunk in text.split(" "):
        for j, piece in enumerate(words(chunk) or [""]):
            gap = space if j == 0 and width else 0
            if width and width + gap + px(piece) > room_px:
                lines, width = lines + 1, px(piece)
            else:
                width += gap + px(piece)
    return lines


def words(text: str) -> list[str]:
    """The pieces a wrapped line never breaks (Qt's breaks: spaces, after a hyphen)."""
    return [w for w in _BREAKS.split(text) if w]


def cell_padding_px(table: QTableWidget) -> int:
    """A cell's width around its text: Qt's item delegate keeps (focus frame margin + 1)
    each side, and the grid line takes one."""
    margin = table.style().pixelMetric(QStyle.PixelMetric.PM_FocusFrameHMargin, None, table)
    return 2 * (margin + 1) + 1


def header_padding_px(table: QTableWidget) -> int:
    """A header section's width around its label: the header margin each side (the label's
    rect, `QStyle.SE_HeaderLabel`), and a pixel each side for the section's line."""
    heading = table.horizontalHeader()
    return 2 * heading.style().pixelMetric(QStyle.PixelMetric.PM_HeaderMargin, None, heading) + 2


MEASURED_WORDS = 64  # of a column's distinct words, the longest (in characters) measured


def longest_word_px(table: QTableWidget, column: int, texts: set[str] | None = None) -> int:
    """The column's narrowest width without eliding a word of its cells or its header.
    Only its `MEASURED_WORDS` longest words are measured: among ten thousand numbers the
    widest is one of the longest."""
    metrics, heading = table.fontMetrics(), table.horizontalHeader().fontMetrics()
    texts = column_texts(table)[column] if texts is None else texts
    pieces = sorted({w for t in texts for w in words(t)}, key=len)[-MEASURED_WORDS:]
    cell_px = max((metrics.horizontalAdvance(w) for w in pieces), default=0)
    header_px = max((heading.horizontalAdvance(w) for w in words(header(table)[column])), default=0)
    return max(cell_px + cell_padding_px(table), header_px + header_padding_px(table))


def _header_height(table: QTableWidget) -> int:
    """The header as tall as its most wrapped label (Qt sizes it for one line)."""
    metrics = table.horizontalHeader().fontMetrics()
    lines = 1
    for c, label in enumerate(header(table)):
        room = max(table.columnWidth(c) - header_padding_px(table), 1)
        rect = metrics.boundingRect(0, 0, room, 10_000, Qt.TextFlag.TextWordWrap, label)
        lines = max(lines, round(rect.height() / metrics.lineSpacing()))
    return lines * metrics.lineSpacing() + 2 * header_padding_px(table)


def capped(widths: list[int], room: int, floors: list[int] | None = None) -> list[int]:
    """``widths`` with the largest cut to the widest common cap for which the sum is at
    most ``room``; none below its floor (default MIN_COLUMN_PX), the narrow keep theirs."""
    floors = floors or [MIN_COLUMN_PX] * len(widths)

    def cut(cap: int) -> list[int]:
        return [max(min(w, cap), min(f, w)) for w, f in zip(widths, floors, strict=True)]

    if sum(widths) <= room:
        return widths
    cap = max(widths)
    while cap > 0 and sum(cut(cap)) > room:
        cap -= 1
    return cut(cap)
