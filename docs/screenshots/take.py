"""The screenshots of docs/gui.md that need more than `labrig gui --autorun --screenshot`:
paper-fig10.toml on the simulated bench (unpaced) at 1280×800, offscreen, the crosshair over
the sweep plot, then the results table, then the file browser on the recording with the
cycle table of the 0 g, n = 16 run.

    .venv/bin/python docs/screenshots/take.py
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from PySide6.QtCore import QEventLoop, QPointF, QTimer  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from labrig.gui.app import application, save_screenshot  # noqa: E402
from labrig.gui.settings import GuiSettings  # noqa: E402
from labrig.gui.window import DEFAULT_SIZE, MainWindow  # noqa: E402

OUT = ROOT / "docs" / "screenshots"


def settle(ms: int = 300) -> None:
    loop = QEventLoop()
    QTimer.singleShot(ms, loop.quit)
    loop.exec()


def main() -> int:
    application()
    folder = Path(tempfile.mkdtemp(prefix="labrig-shots-"))
    window = MainWindow(
        GuiSettings.in_file(folder / "gui.ini"), realtime=False, output_dir=folder / "out"
    )
    window.resize(*DEFAULT_SIZE)
    window.load_rig(None, connect=True)
    window.open_sequence(ROOT / "configs" / "sequences" / "paper-fig10.toml")
    window.show()
    done = QEventLoop()
    window.run_done.connect(lambda _: done.quit())
    if not window.start_run():
        return 1
    done.exec()
    window.live.refresh()
    window.live.draw_steps()
    settle()

    plot = window.live.sweep_plot
    view = plot.getPlotItem().getViewBox()
    (x0, x1), (y0, y1) = view.viewRange()
    spot = view.mapViewToScene(QPointF(x0 + 0.45 * (x1 - x0), y0 + 0.8 * (y1 - y0)))
    QTest.mouseMove(plot.viewport(), plot.mapFromScene(spot))
    settle()
    save_screenshot(window, OUT / "paper-fig10.png")

    window.tabs.setCurrentWidget(window.results)
    window.results.table.scrollToTop()
    settle()
    save_screenshot(window, OUT / "results.png")

    path = window.results.path
    assert path is not None
    window.browser.open_file(path)
    window.tabs.setCurrentWidget(window.browser)
    run = window.browser.runs.topLevelItem(11)  # run 12: 0 g, n = 16, just past n*
    window.browser.runs.setCurrentItem(run)
    window.browser.runs.scrollToItem(run)
    settle()
    save_screenshot(window, OUT / "browser.png")
    window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
