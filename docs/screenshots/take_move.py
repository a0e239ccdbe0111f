"""The Move tab's screenshot of docs/positioning.md: a move to 2 mrad on the simulated bench
(configs/sim.toml, unpaced) at 1280×800, offscreen, then Where.

    .venv/bin/python docs/screenshots/take_move.py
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


def wait_done(window: MainWindow, start: object) -> None:
    loop = QEventLoop()
    window.move_panel.done.connect(lambda _: loop.quit())
    assert callable(start) and start()
    loop.exec()


def main() -> int:
    application()
    folder = Path(tempfile.mkdtemp(prefix="labrig-shots-"))
    window = MainWindow(
        GuiSettings.in_file(folder / "gui.ini"), realtime=False, output_dir=folder / "out"
    )
    window.resize(*DEFAULT_SIZE)
    window.load_rig(ROOT / "configs" / "sim.toml", connect=True)
    window.show()
    panel = window.move_panel
    window.tabs.setCurrentWidget(panel)
    panel.target.setText("2")  # mrad
    wait_done(window, panel.go)
    wait_done(window, panel.where)
    loop = QEventLoop()
    QTimer.singleShot(300, loop.quit)
    loop.exec()
    save_screenshot(window, OUT / "move.png")
    window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
