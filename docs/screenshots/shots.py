"""What the screenshot scripts (take.py, take_move.py) share: an offscreen main window at
1280×800 with its own settings and output folder, unpaced, on a connected rig; a pause for
Qt to paint; the PNG saved here once it has.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from PySide6.QtCore import QEventLoop, QTimer  # noqa: E402

from labrig.gui.app import application, save_screenshot  # noqa: E402
from labrig.gui.settings import GuiSettings  # noqa: E402
from labrig.gui.window import DEFAULT_SIZE, MainWindow  # noqa: E402

OUT = ROOT / "docs" / "screenshots"


def open_window(rig: Path | None) -> MainWindow:
    """The main window on ``rig`` (None: the default rig), connected, not yet shown."""
    application()
    folder = Path(tempfile.mkdtemp(prefix="labrig-shots-"))
    window = MainWindow(
        GuiSettings.in_file(folder / "gui.ini"), realtime=False, output_dir=folder / "out"
    )
    window.resize(*DEFAULT_SIZE)
    window.load_rig(rig, connect=True)
    return window


def settle(ms: int = 300) -> None:
    """Let Qt lay out and paint for ``ms``."""
    loop = QEventLoop()
    QTimer.singleShot(ms, loop.quit)
    loop.exec()


def save(window: MainWindow, name: str) -> None:
    """``window`` as painted once Qt has settled, in docs/screenshots/``name``."""
    settle()
    save_screenshot(window, OUT / name)
