"""The screenshots of docs/gui.md that need more than `labrig gui --autorun --screenshot`:
paper-fig10.toml on the simulated bench (unpaced) at 1280×800, offscreen, the crosshair over
the sweep plot, then the results table, then the file browser on the recording with the
cycle table of the 0 g, n = 16 run.

    .venv/bin/python docs/screenshots/take.py
"""

from __future__ import annotations

import sys

from PySide6.QtCore import QEventLoop, QPointF
from PySide6.QtTest import QTest
from shots import ROOT, open_window, save, settle


def main() -> int:
    window = open_window(None)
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
    save(window, "paper-fig10.png")

    window.tabs.setCurrentWidget(window.results)
    window.results.table.scrollToTop()
    save(window, "results.png")

    path = window.results.path
    assert path is not None
    window.browser.open_file(path)
    window.tabs.setCurrentWidget(window.browser)
    run = window.browser.runs.topLevelItem(11)  # run 12: 0 g, n = 16, just past n*
    window.browser.runs.setCurrentItem(run)
    window.browser.runs.scrollToItem(run)
    save(window, "browser.png")
    window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
