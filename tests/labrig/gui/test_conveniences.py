"""What PyMoDAQ / ScopeFoundry / PyMeasure users expect of a bench GUI (issue 15, item 6):
a crosshair with a readout on every plot, Save plot… and Export CSV… on plots and the results
table (and copy), Esc aborts, legends that never cover data, a results table that fits at
1280×800, the log panel saved beside the recording, settings paths absolute and a rig that
is gone said so. Offscreen, on the simulated bench, unpaced."""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyqtgraph as pg
import pytest
from PySide6.QtCore import QPoint, QPointF, QRectF, Qt
from PySide6.QtGui import QImage
from PySide6.QtWidgets import QApplication, QFileDialog, QMessageBox, QStyle, QTableWidget
from pytestqt.qtbot import QtBot

import labrig.recording
from labrig.gui import plot_tools, table_tools
from labrig.gui import results as results_module
from labrig.gui.app import GuiOptions, _start_rig
from labrig.gui.figures import laid_out
from labrig.gui.live_plots import STEP_POINTS_SHOWN
from labrig.gui.rig_panel import Output
from labrig.gui.window import DEFAULT_SIZE, MainWindow
from labrig.reproduce import Curve, Figure, Panel
from tests.labrig.gui.conftest import RUN_TIMEOUT_MS, wait_idle
from tests.labrig.paper_sequences import power_sweep

SWEEP = power_sweep(4, [0.0, 1.0e-3], [4, 10, 16])


@pytest.fixture(autouse=True)
def no_modal_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    """A failed save says so in a modal box, which would wait for a click forever here."""

    def fail(parent: object, title: str, text: str, *_: object) -> None:
        pytest.fail(f"{title}: {text}")

    monkeypatch.setattr(QMessageBox, "warning", staticmethod(fail))


def run_sweep(qtbot: QtBot, window: MainWindow, tmp_path: Path) -> None:
    """Fig. 10 in small: two loads × three n, four cycles each."""
    path = tmp_path / "fig10-small.toml"
    path.write_text(SWEEP, encoding="utf-8")
    run_sweep_file(qtbot, window, path)


def run_sweep_file(qtbot: QtBot, window: MainWindow, path: Path) -> None:
    assert window.open_sequence(path)
    with qtbot.waitSignal(window.run_done, timeout=RUN_TIMEOUT_MS) as done:
        assert window.start_run()
    assert done.args[0].status == "complete"
    window.live.refresh()
    window.live.draw_steps()


def answer_save_dialog(monkeypatch: pytest.MonkeyPatch, path: Path, chosen: str = "") -> None:
    monkeypatch.setattr(
        QFileDialog, "getSaveFileName", staticmethod(lambda *a, **k: (str(path), chosen))
    )


def at_1280x800(window: MainWindow) -> None:
    window.resize(*DEFAULT_SIZE)
    QApplication.processEvents()


# --- crosshair and readout -----------------------------------------------------------------


def move_to(qtbot: QtBot, widget: pg.PlotWidget, x: float, y: float) -> None:
    view = widget.getPlotItem().getViewBox()
    pixel = widget.mapFromScene(view.mapViewToScene(QPointF(x, y)))
    qtbot.mouseMove(widget.viewport(), pixel)
    qtbot.waitUntil(lambda: plot_tools.equip(widget).readout != "", timeout=5_000)


def test_the_crosshair_reads_x_and_y_in_the_axes_units_and_the_title_comes_back(
    qtbot: QtBot, window: MainWindow, tmp_path: Path
) -> None:
    run_sweep(qtbot, window, tmp_path)
    plot = window.live.drive_plot
    tools = plot_tools.equip(plot)
    view = plot.getPlotItem().getViewBox()
    (x0, x1), (y0, y1) = view.viewRange()
    x, y = x0 + 0.3 * (x1 - x0), y0 + 0.6 * (y1 - y0)
    move_to(qtbot, plot, x, y)
    assert tools.v_line.isVisible() and tools.h_line.isVisible()
    # within a pixel or two of where the mouse is, in the units of the axes
    pixel_s, pixel_v = (x1 - x0) / view.width(), (y1 - y0) / view.height()
    assert tools.v_line.value() == pytest.approx(x, abs=3 * pixel_s)
    assert tools.h_line.value() == pytest.approx(y, abs=3 * pixel_v)
    shown = tools.readout
    assert plot.getPlotItem().titleLabel.text == shown
    x_text, y_text = shown.removeprefix("x = ").split(", y = ")
    assert x_text.endswith(" s") and float(x_text[:-2]) == pytest.approx(x, abs=3 * pixel_s)
    spa, daq = y_text.split(" (")
    assert spa.endswith(" V") and float(spa[:-2]) == pytest.approx(y, abs=3 * pixel_v)
    gain = window.session.config.amplifier.gain_v_per_v  # type: ignore[union-attr]
    assert daq.endswith(" V)") and float(daq[:-3]) == pytest.approx(y / gain, abs=pixel_v)

    # every plot of the window has one, the editor's preview and the browser's too
    plots = window.findChildren(pg.PlotWidget)
    assert len(plots) >= 9
    assert all(isinstance(getattr(p, "_labrig_tools", None), plot_tools.PlotTools) for p in plots)

    # off the data: no crosshair, the title again
    qtbot.mouseMove(plot.viewport(), QPoint(2, 2))
    qtbot.waitUntil(lambda: tools.readout == "", timeout=5_000)
    assert not tools.v_line.isVisible()
    assert plot.getPlotItem().titleLabel.text == "drive, as commanded"


def test_the_readout_resolves_a_pixel() -> None:
    assert plot_tools.decimals_for(0.25, 500) == 4  # 0.5 ms per pixel: 0.1234 s
    assert plot_tools.decimals_for(200.0, 200) == 0  # 1 µrad per pixel
    assert plot_tools.axis_unit("displacement (µm)") == "µm"
    assert plot_tools.axis_unit("n") == "" and plot_tools.axis_name("step (µrad)") == "step"


# --- Save plot… and Export CSV… -------------------------------------------------------------


def test_save_plot_writes_png_and_svg_of_the_plot(
    qtbot: QtBot, window: MainWindow, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run_sweep(qtbot, window, tmp_path)
    plot = window.live.sweep_plot
    tools = plot_tools.equip(plot)
    # in the plot's corner button and at the top of its right-click menu
    assert tools.button.menu().actions() == [tools.save_action, tools.csv_action]
    menu = plot.getPlotItem().getViewBox().menu.actions()
    assert menu[:2] == [tools.save_action, tools.csv_action]

    answer_save_dialog(monkeypatch, tmp_path / "fig10", plot_tools.PNG_FILTER)  # no suffix
    tools.save_action.trigger()
    image = QImage(str(tmp_path / "fig10.png"))
    assert image.width() == int(plot.getPlotItem().width() * plot_tools.PNG_SCALE)
    assert "plot saved" in window.statusBar().currentMessage()

    answer_save_dialog(monkeypatch, tmp_path / "fig10.svg", plot_tools.SVG_FILTER)
    tools.save_action.trigger()
    svg = (tmp_path / "fig10.svg").read_text(encoding="utf-8")
    assert "<svg" in svg and "mean step (µrad)" in svg and "load 1 g" in svg


def test_a_time_plot_exports_every_sample_in_view_not_the_envelope_drawn(
    qtbot: QtBot, window: MainWindow, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run_sweep(qtbot, window, tmp_path)
    plot = window.live.drive_plot
    view = plot.getPlotItem().getViewBox()
    x0, x1 = 0.010, 0.012  # 2 ms of the first point: 2000 samples at 1 MS/s
    view.setXRange(x0, x1, padding=0)
    answer_save_dialog(monkeypatch, tmp_path / "drive.csv")
    plot_tools.equip(plot).csv_action.trigger()
    lines = (tmp_path / "drive.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0] == "time since the run started (s),at the SPA (V)"
    data = np.loadtxt(lines[1:], delimiter=",")
    x_all, y_all = window.live.drive_trace.view()
    inside = (x_all >= x0) & (x_all <= x1)
    assert 1990 <= data.shape[0] == int(inside.sum()) <= 2010
    np.testing.assert_array_equal(data[:, 0], x_all[inside])  # exact: floats written by repr
    np.testing.assert_array_equal(data[:, 1], y_all[inside])
    assert data.shape[0] > plot_tools.equip(plot).item.listDataItems()[0].xData.size
    assert data[:, 1].min() >= 0.0 and data[:, 1].max() <= 100.0  # the SPA volts of the drive


def test_the_step_plot_exports_each_point_as_a_series(
    qtbot: QtBot, window: MainWindow, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run_sweep(qtbot, window, tmp_path)
    window.live.step_plot.getPlotItem().getViewBox().autoRange()
    answer_save_dialog(monkeypatch, tmp_path / "steps.csv")
    plot_tools.equip(window.live.step_plot).csv_action.trigger()
    with (tmp_path / "steps.csv").open(encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["series", "cycle of the run", "step (µrad)"]
    # what is plotted: the newest points' cycles (4 each), each point a series
    shown = window.live.step_values_urad()[-4 * STEP_POINTS_SHOWN :]
    assert [float(r[2]) for r in rows[1:]] == pytest.approx(shown)
    assert rows[1][0] == "4: load 1 g, n = 4" and rows[-1][0] == "6: load 1 g, n = 16"


# --- the results table ----------------------------------------------------------------------


def test_the_results_table_exports_and_copies_its_numbers(
    qtbot: QtBot, window: MainWindow, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run_sweep(qtbot, window, tmp_path)
    results = window.results
    answer_save_dialog(monkeypatch, tmp_path / "results")
    qtbot.mouseClick(results.csv_button, Qt.MouseButton.LeftButton)
    with (tmp_path / "results.csv").open(encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0] == table_tools.header(results.table) and rows[0][2] == "step (µrad)"
    assert rows[1:] == results.rows() and len(rows) == 7
    with labrig.recording.open(results.path) as recording:  # type: ignore[arg-type]
        means = [r.steps.mean_step_rad * 1e6 for r in recording.runs]  # type: ignore[union-attr]
    assert [float(r[2]) for r in rows[1:]] == pytest.approx(means, abs=0.005)

    qtbot.mouseClick(results.copy_button, Qt.MouseButton.LeftButton)  # nothing selected: all
    pasted = list(csv.reader(io.StringIO(QApplication.clipboard().text()), delimiter="\t"))
    assert pasted == rows
    results.table.selectRow(2)
    results.table.setFocus()
    qtbot.keyClick(results.table, Qt.Key.Key_C, Qt.KeyboardModifier.ControlModifier)
    pasted = list(csv.reader(io.StringIO(QApplication.clipboard().text()), delimiter="\t"))
    assert pasted == [rows[0], rows[3]]


def test_the_results_table_fits_at_1280x800(
    qtbot: QtBot, window: MainWindow, tmp_path: Path
) -> None:
    at_1280x800(window)
    run_sweep(qtbot, window, tmp_path)
    window.tabs.setCurrentWidget(window.results)
    QApplication.processEvents()
    table = window.results.table
    widths = [table.columnWidth(c) for c in range(table.columnCount())]
    wanted = [
        max(table.sizeHintForColumn(c), table.horizontalHeader().sectionSizeHint(c))
        for c in range(table.columnCount())
    ]
    assert sum(widths) <= table.viewport().width()
    assert table.horizontalScrollBar().maximum() == 0  # nothing to scroll to: all in view
    assert sum(wanted) > table.viewport().width()  # it had to be fitted: the test can fail
    assert_no_text_elided(table)
    for c in results_module.NUMBERS:  # point, step, ±, velocity, cycles: on one line
        assert widths[c] >= table.sizeHintForColumn(c), c


def assert_no_text_elided(table: QTableWidget) -> None:
    """Every cell and header whole: each piece Qt cannot break (a word, or the part of one up
    to a hyphen) narrower than its column less the delegate's margins, and each row and the
    header tall enough for the text wrapped to that width (fontMetrics against the widths)."""
    metrics, header_metrics = table.fontMetrics(), table.horizontalHeader().fontMetrics()
    frame_px = table.style().pixelMetric(QStyle.PixelMetric.PM_FocusFrameHMargin)
    text_margins_px = 2 * (frame_px + 1)  # as Qt's item delegate lays out a cell's text
    header_margin_px = table.style().pixelMetric(QStyle.PixelMetric.PM_HeaderMargin)
    wrap = Qt.TextFlag.TextWordWrap
    for c, label in enumerate(table_tools.header(table)):
        room = table.columnWidth(c) - 2 * header_margin_px
        for word in table_tools.words(label):
            assert header_metrics.horizontalAdvance(word) <= room, (label, word)
        needed = header_metrics.boundingRect(0, 0, room, 10_000, wrap, label)
        assert needed.height() <= table.horizontalHeader().height(), label
    for r in range(table.rowCount()):
        for c in range(table.columnCount()):
            item = table.item(r, c)
            assert item is not None and item.toolTip()
            room = table.columnWidth(c) - text_margins_px
            for word in table_tools.words(item.text()):
                assert metrics.horizontalAdvance(word) <= room, (r, c, item.text(), word)
            needed = metrics.boundingRect(0, 0, room, 10_000, wrap, item.text())
            assert needed.height() <= table.rowHeight(r), (r, c, item.text())


def test_the_results_table_fits_the_longest_mode_and_a_second_sweeps_parameters(
    qtbot: QtBot, window: MainWindow, tmp_path: Path
) -> None:
    """The widest texts a run writes: "near n* (not resolved)", three swept values, a
    failed point's reason; at 1280×800 still nothing elided and nothing to scroll to."""
    at_1280x800(window)
    window.tabs.setCurrentWidget(window.results)
    results = window.results
    path = tmp_path / "wide.toml"
    path.write_text(
        "[drive]\nn = 16\n[run]\ncycles = 4\n[sweep]\nmode = 'grid'\n"
        "load_kg = [0.25e-3]\npreload_n = [0.07]\nn = [16]\n",
        encoding="utf-8",
    )
    run_sweep_file(qtbot, window, path)
    (row,) = results.rows()
    assert row[1] == "0.25 g, 0.07 N, n = 16"
    assert results.table.item(0, 1).toolTip() == "load_kg=0.00025, preload_n=0.07, n=16"
    table = results.table
    # the longest mode and status texts, as a run would write them
    table.item(0, 5).setText("near n* (not resolved)")
    table.item(0, 7).setText("failed: sensor: out of range since 0.52 s (check the target)")
    table_tools.fit_columns(table)
    QApplication.processEvents()
    assert table.horizontalScrollBar().maximum() == 0
    assert_no_text_elided(table)


def test_the_browsers_cycle_table_fits_at_1280x800(
    qtbot: QtBot, window: MainWindow, tmp_path: Path
) -> None:
    """The recorded run's cycles: every per-cycle column in view, no header or cell elided,
    and Ctrl+C copies the selected cycles."""
    at_1280x800(window)
    run_sweep(qtbot, window, tmp_path)
    browser = window.browser
    assert browser.open_file(window.results.path)
    window.tabs.setCurrentWidget(browser)
    browser.runs.setCurrentItem(browser.runs.topLevelItem(5))
    QApplication.processEvents()
    table = browser.cycle_table
    assert table.rowCount() == 4 and table.horizontalScrollBar().maximum() == 0
    assert_no_text_elided(table)
    table.selectRow(1)
    table.setFocus()
    qtbot.keyClick(table, Qt.Key.Key_C, Qt.KeyboardModifier.ControlModifier)
    pasted = list(csv.reader(io.StringIO(QApplication.clipboard().text()), delimiter="\t"))
    assert pasted[0][:3] == ["index", "start (s)", "step (µrad)"] and pasted[1][0] == "1"


def test_capping_cuts_only_the_widest_columns() -> None:
    assert table_tools.capped([40, 300, 60, 500], 600) == [40, 250, 60, 250]
    assert table_tools.capped([40, 60], 600) == [40, 60]


# --- Esc ------------------------------------------------------------------------------------


def test_esc_aborts_the_run_recorded_as_the_operators_abort(
    qtbot: QtBot, window: MainWindow
) -> None:
    panel = window.sequence_panel
    assert panel.abort_button.text() == "Abort (Esc)"
    panel.single.setChecked(True)
    panel.cycles.set_value_si(20_000)  # 40 s of drive: Esc comes long before its end
    window.recheck()
    with qtbot.waitSignal(window.signals.point_started, timeout=RUN_TIMEOUT_MS):
        assert window.start_run()
    with qtbot.waitSignal(window.run_done, timeout=RUN_TIMEOUT_MS) as done:
        qtbot.keyClick(window, Qt.Key.Key_Escape)
    assert done.args[0].status == "aborted"
    assert window.rig_panel.output_state is Output.SAFE
    with labrig.recording.open(window.results.path) as recording:  # type: ignore[arg-type]
        (run,) = recording.runs
        assert run.end_state == "aborted" and run.ended_by == "operator"
        (session,) = recording.sessions
        assert session.record is not None and session.record.ended_by == "operator"
        assert "Esc" in session.record.reason


def test_esc_when_idle_does_nothing(qtbot: QtBot, window: MainWindow) -> None:
    qtbot.keyClick(window, Qt.Key.Key_Escape)
    assert not window.running and window.rig_panel.output_state is Output.SAFE


# --- legends --------------------------------------------------------------------------------


def plotted_points_scene(item: pg.PlotItem) -> list[QPointF]:
    view = item.getViewBox()
    return [
        view.mapViewToScene(QPointF(float(x), float(y)))
        for curve in item.listDataItems()
        for x, y in zip(curve.xData, curve.yData, strict=True)
    ]


def assert_legend_clear_of_data(item: pg.PlotItem) -> None:
    legend = item.legend
    assert legend is not None and legend.items
    box: QRectF = legend.sceneBoundingRect()
    assert box.height() > 0 and box.width() > 0
    assert not box.intersects(item.getViewBox().sceneBoundingRect())
    assert not any(box.contains(p) for p in plotted_points_scene(item))


def test_the_live_legends_never_cover_data(
    qtbot: QtBot, window: MainWindow, tmp_path: Path
) -> None:
    at_1280x800(window)
    run_sweep(qtbot, window, tmp_path)
    QApplication.processEvents()
    sweep = window.live.sweep_plot.getPlotItem()
    assert_legend_clear_of_data(sweep)
    # one curve per load: Fig. 10
    assert [label.text for _, label in sweep.legend.items] == ["load 0 g", "load 1 g"]
    steps = window.live.step_plot.getPlotItem()
    assert_legend_clear_of_data(steps)
    # one colour per point, the newest points shown, every curve shown named in the legend
    names = [label.text for _, label in steps.legend.items]
    shown = [c.name() for c in steps.listDataItems()]
    assert names == shown == ["4: load 1 g, n = 4", "5: load 1 g, n = 10", "6: load 1 g, n = 16"]
    assert len(shown) == STEP_POINTS_SHOWN < 6
    assert steps.titleLabel.text == f"steps, last {STEP_POINTS_SHOWN} points"
    assert len(window.live.step_values_urad()) == 6 * 4  # every point's steps kept
    # the view holds the points shown, not the room of the ones taken out
    (x0, _), _ = steps.getViewBox().viewRange()
    assert x0 > 12 * 0.9  # cycles 13-24 are shown, of 24


def test_the_reproduced_figures_legends_are_under_the_axes() -> None:
    n = np.arange(1.0, 33.0)
    curves = tuple(Curve(f"{g} g", n, 200.0 - (n - 17 + 4 * g) ** 2 / 4) for g in (0, 0.5, 1, 1.5))
    figure = Figure(
        "fig10", "Step vs n", "base number n", "", "step", "µrad", (Panel("p", curves),)
    )
    layout = laid_out(figure)
    try:
        (item,) = [i for i in layout.ci.items if isinstance(i, pg.PlotItem)]
        assert_legend_clear_of_data(item)
        assert [label.text for _, label in item.legend.items] == ["0 g", "0.5 g", "1 g", "1.5 g"]
    finally:
        layout.close()


# --- the log panel, beside the recording ----------------------------------------------------


def test_the_log_panel_of_a_run_is_written_beside_its_recording(
    qtbot: QtBot, window: MainWindow, tmp_path: Path
) -> None:
    run_sweep(qtbot, window, tmp_path)
    recording = window.results.path
    assert recording is not None
    log = recording.with_suffix(".log")
    lines = log.read_text(encoding="utf-8").splitlines()
    said = [line.split(" ", 1)[1] for line in lines]  # without the date stamp
    assert said[0].startswith("labrig gui: rig simulated") and "fig10-small.toml" in said[0]
    assert said[1].startswith("run started: 6 points")
    assert said[-1].startswith("complete: 6 of 6 runs recorded in")
    panel = [
        line.split(" ", 1)[1] for line in window.sequence_panel.log_view.toPlainText().splitlines()
    ]
    start = panel.index(said[1])
    assert panel[start : start + len(said) - 1] == said[1:]  # what the operator saw, in order
    assert sum("point 6 of 6 load_kg=0.001, n=16" in s for s in said) == 1
    assert lines[0][:4].isdigit() and "T" in lines[0].split(" ", 1)[0]  # dated: 2026-…T…
    assert panel[start + len(said) - 1] == f"log saved: {log}"


# --- settings -------------------------------------------------------------------------------


def test_settings_keep_absolute_paths_and_a_rig_that_is_gone_is_said_not_replaced(
    qtbot: QtBot,
    make_window: Callable[..., MainWindow],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    bench = tmp_path / "bench"
    bench.mkdir()
    (bench / "rig.toml").write_text('name = "my bench"\n', encoding="utf-8")
    monkeypatch.chdir(bench)
    first = make_window(Path("rig.toml"))  # as `labrig gui --rig rig.toml` from that folder
    assert first.session.connected
    first.close()
    stored = first.settings.store.value("rig/last")
    assert stored == str(bench / "rig.toml")
    assert Path(str(first.settings.store.value("output/dir"))).is_absolute()

    (bench / "rig.toml").rename(bench / "moved.toml")
    second = make_window(load=False)
    _start_rig(second, GuiOptions())  # what `labrig gui` does at start-up
    assert second.session.config is None and not second.session.connected  # no simulated bench
    assert second.rig_panel.output_state is Output.DISCONNECTED
    banner = second.rig_panel.output_label.text()
    assert "rig.toml" in banner and "no such file" in banner
    log = second.sequence_panel.log_view.toPlainText()
    assert f"{bench / 'rig.toml'}: no such file" in log and "Simulated bench" in log
    assert not second.sequence_panel.run_button.isEnabled()
    wait_idle(qtbot, second)
