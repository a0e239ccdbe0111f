"""The Move tab's screenshot of docs/positioning.md: a move to 2 mrad on the simulated bench
(configs/sim.toml, unpaced) at 1280×800, offscreen, then Where.

    .venv/bin/python docs/screenshots/take_move.py
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from PySide6.QtCore import QEventLoop
from shots import ROOT, open_window, save

if TYPE_CHECKING:
    from labrig.gui.window import MainWindow


def wait_done(window: MainWindow, start: object) -> None:
    loop = QEventLoop()
    window.move_panel.done.connect(lambda _: loop.quit())
    assert callable(start) and start()
    loop.exec()


def main() -> int:
    window = open_window(ROOT / "configs" / "sim.toml")
    window.show()
    panel = window.move_panel
    window.tabs.setCurrentWidget(panel)
    panel.target.setText("2")  # mrad
    wait_done(window, panel.go)
    wait_done(window, panel.where)
    save(window, "move.png")
    window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
