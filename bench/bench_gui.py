"""The GUI while a run streams: live-plot frame rate and the longest event-loop stall.

A single run on the simulated bench, paced to the wall clock (1 MS/s drive, 100 kS/s
sensor), in the real main window at 1280x800 on Qt's offscreen platform, with the time
plots showing a 1 s window (10^6 drive points in view once the first second has passed).
Figures, each the median of RUNS runs, measured over the streaming part (after the first
second, until the run ends):
- frames/s: repaints of the drive plot (paint events of its viewport) per second;
- frame cost: ms per frame of moving data into the traces and updating the plot items, and
  a forced whole frame of both time plots (clip, envelope, update, synchronous repaint)
  with 10^6 drive points in view, at the end;
- longest stall: the longest the GUI thread did not serve a 5 ms QTimer, minus 5 ms;
- points in view at the end, drive and rotor.
It prints figures and never asserts on them (targets: >= 30 frames/s, stall <= 50 ms).
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from PySide6.QtCore import QEvent, QEventLoop, QObject, QTimer
from PySide6.QtWidgets import QApplication

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from labrig.gui.live_plots import LivePlots  # noqa: E402
from labrig.gui.settings import GuiSettings  # noqa: E402
from labrig.gui.window import MainWindow  # noqa: E402

RUNS = 3
DRIVE_S = 6.0  # seconds of drive per run (500 Hz x 3000 cycles)
WARM_UP_S = 1.0  # the 1 s window fills first
TICK_MS = 5


class PaintMeter(QObject):
    """Counts the paint events a widget gets."""

    def __init__(self) -> None:
        super().__init__()
        self.count = 0

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:  # noqa: N802 (Qt's name)
        if event.type() == QEvent.Type.Paint:
            self.count += 1
        return False


def forced_frame_ms(live: LivePlots, frames: int = 20) -> float:
    """One whole frame of the time plots with the final view: clip and envelope the traces,
    update the items, repaint both plots synchronously; median over ``frames``."""
    times = []
    for _ in range(frames):
        t = time.perf_counter()
        live._dirty = True
        live.refresh()
        live.drive_plot.viewport().repaint()
        live.rotor_plot.viewport().repaint()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def one_run(app: QApplication, tmp: Path, k: int) -> dict[str, float]:
    settings = GuiSettings.in_file(tmp / f"bench-{k}.ini")
    window = MainWindow(settings, realtime=True, output_dir=tmp)
    window.resize(1280, 800)
    window.load_rig(None, connect=True)
    window.show()
    panel = window.sequence_panel
    panel.single.setChecked(True)
    panel.cycles.setText(str(int(DRIVE_S * 500)))
    window.live.window_choice.setCurrentIndex(2)  # 1 s
    window.recheck()

    meters = {}
    for name, plot in (("drive", window.live.drive_plot), ("rotor", window.live.rotor_plot)):
        meter = PaintMeter()
        plot.viewport().installEventFilter(meter)
        meters[name] = meter

    gaps: list[float] = []
    last = [time.perf_counter()]
    measuring = [False]

    def tick() -> None:
        now = time.perf_counter()
        if measuring[0]:
            gaps.append(now - last[0])
        last[0] = now

    ticker = QTimer()
    ticker.setInterval(TICK_MS)
    ticker.timeout.connect(tick)
    ticker.start()

    # A real event loop, as `labrig gui` runs: it sleeps in Qt between events (a loop
    # spinning on processEvents would hold the GIL and starve the engine's thread).
    loop = QEventLoop()
    marks: dict[str, float] = {}
    counts0: dict[str, int] = {}
    frames0 = [0, 0.0]

    def warm() -> None:
        counts0.update({n: m.count for n, m in meters.items()})
        frames0[:] = [window.live.stats.frames, window.live.stats.busy_s]
        marks["t0"] = time.perf_counter()
        measuring[0] = True

    def done(_: object) -> None:
        measuring[0] = False
        marks["t1"] = time.perf_counter()
        loop.quit()

    window.run_done.connect(done)
    assert window.start_run(), window.editor.verdict.text()
    QTimer.singleShot(round(WARM_UP_S * 1e3), warm)
    loop.exec()
    ticker.stop()
    elapsed = marks["t1"] - marks["t0"]
    frame_s0 = frames0[1]

    live = window.live
    x_min, x_max = live.drive_plot.getPlotItem().getViewBox().viewRange()[0]
    drive_x = live.drive_trace.view()[0]
    rotor_x = live.rotor_trace.view()[0]
    in_view = {
        "drive": int(((drive_x >= x_min) & (drive_x <= x_max)).sum()),
        "rotor": int(((rotor_x >= x_min) & (rotor_x <= x_max)).sum()),
    }
    paints = meters["drive"].count - counts0["drive"]
    frames = live.stats.frames - int(frames0[0])
    result = {
        "fps": paints / elapsed,
        "frames_per_s": frames / elapsed,
        "update_ms": 1e3 * (live.stats.busy_s - frame_s0) / max(frames, 1),
        "rotor_fps": (meters["rotor"].count - counts0["rotor"]) / elapsed,
        "frame_ms": forced_frame_ms(live),
        "stall_ms": 1e3 * (max(gaps) - TICK_MS / 1e3) if gaps else float("nan"),
        "p99_gap_ms": 1e3 * statistics.quantiles(gaps, n=100)[98] if len(gaps) > 100 else 0.0,
        "drive_in_view": in_view["drive"],
        "rotor_in_view": in_view["rotor"],
        "streamed_s": elapsed,
    }
    window.close()
    app.processEvents()
    return result


def main() -> None:
    app = QApplication.instance() or QApplication(sys.argv[:1])
    assert isinstance(app, QApplication)
    with tempfile.TemporaryDirectory() as tmp:
        runs = [one_run(app, Path(tmp), k) for k in range(RUNS)]
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    print(
        f"labrig gui while streaming: {platform.python_version()}, {platform.machine()}, "
        f"{os.cpu_count()} CPUs, Qt platform {app.platformName()}, median of {RUNS} runs"
    )
    print(
        f"  run: 1 MS/s drive + 100 kS/s sensor paced to the wall clock, "
        f"{med['streamed_s']:.1f} s measured after a {WARM_UP_S:g} s warm-up"
    )
    print(
        f"  in view at the end (1 s window): {med['drive_in_view']:,.0f} drive points, "
        f"{med['rotor_in_view']:,.0f} rotor points"
    )
    print(
        f"  live plot refresh: drive plot {med['fps']:.1f} frames/s painted, rotor plot "
        f"{med['rotor_fps']:.1f} (data updates {med['frames_per_s']:.1f}/s; target >= 30)"
    )
    print(
        f"  per frame: {med['update_ms']:.2f} ms moving data and updating items while "
        f"streaming; {med['frame_ms']:.1f} ms for a whole frame of both time plots "
        "(envelope + update + synchronous repaint) with the final view"
    )
    print(
        f"  longest event-loop stall: {med['stall_ms']:.1f} ms (target <= 50); "
        f"99th percentile gap between 5 ms ticks {med['p99_gap_ms']:.1f} ms"
    )
    for k, r in enumerate(runs, 1):
        print(
            f"    run {k}: {r['fps']:.1f} frames/s, stall {r['stall_ms']:.1f} ms, "
            f"{r['drive_in_view']:,} drive points in view"
        )


if __name__ == "__main__":
    main()
