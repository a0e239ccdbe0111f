"""A main window on the simulated bench, unpaced, with settings and recordings in tmp."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from pytestqt.qtbot import QtBot

from labrig.gui.settings import GuiSettings
from labrig.gui.window import MainWindow

ROOT = Path(__file__).resolve().parents[3]
SEQUENCES = ROOT / "configs" / "sequences"
RUN_TIMEOUT_MS = 60_000


def close_window(window: MainWindow) -> None:
    worker = window.worker
    if worker is not None:  # a test that failed mid-run: stop the engine before closing
        worker.control.abort("test teardown")
        worker.join(20.0)
        window.worker = None
    window.close()


@pytest.fixture
def settings_path(tmp_path: Path) -> Path:
    return tmp_path / "labrig-gui.ini"


@pytest.fixture
def make_window(
    qtbot: QtBot, tmp_path: Path, settings_path: Path
) -> Iterator[Callable[..., MainWindow]]:
    made: list[MainWindow] = []

    def make(rig: Path | None = None, *, connect: bool = True, load: bool = True) -> MainWindow:
        window = MainWindow(
            GuiSettings.in_file(settings_path), realtime=False, output_dir=tmp_path / "out"
        )
        # Not qtbot.addWidget: pytest-qt would close it before this fixture's teardown
        # stops a run a failed test left going, and closing mid-run asks in a dialog.
        window.confirm_close_during_run = lambda: True  # type: ignore[method-assign]
        if load:
            window.load_rig(rig, connect=connect)
        window.show()
        window.recheck()
        made.append(window)
        return window

    yield make
    for window in made:
        close_window(window)


@pytest.fixture
def window(make_window: Callable[..., MainWindow]) -> MainWindow:
    return make_window()


def type_into(qtbot: QtBot, field: object, text: str) -> None:
    """Replace a line edit's text the way a user does: select all, type."""
    from PySide6.QtCore import Qt
    from PySide6.QtWidgets import QLineEdit

    assert isinstance(field, QLineEdit)
    field.selectAll()
    qtbot.keyClick(field, Qt.Key.Key_Delete)
    qtbot.keyClicks(field, text)


def wait_idle(qtbot: QtBot, window: MainWindow) -> None:
    qtbot.waitUntil(lambda: not window.running, timeout=RUN_TIMEOUT_MS)
