"""The move panel (issue 16) in the main window, on the simulated paper bench (configs/sim.toml,
sensor noise on), unpaced: a move from the panel reaches the target within tolerance, shows
the phases it went through (typed `MovePhase`s from the positioner) and the final error, and
is recorded as `labrig move` records it; Stop (Esc) mid-move ends at the safe state, and says
where the rotor rests; a target beyond the soft limits is refused in one line with nothing
output; Where reads the angle with the amplifier never enabled.

Every wait is on a signal (generous timeouts), never on the clock: the Stop test holds the
engine's thread in the coarse phase until the GUI has asked for the abort, so the abort
comes mid-move whatever the machine's speed (on a rig whose watchdog that hold cannot trip).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt
from pytestqt.qtbot import QtBot

import labrig.gui.move_panel
import labrig.recording
from drivers.types import SampleBlock
from labrig.drive_source import StreamTime
from labrig.gui.move_panel import MoveDone, MovePanel, PhaseEntered, WhereDone
from labrig.gui.rig_panel import Output
from labrig.gui.window import MainWindow
from labrig.positioning.move import MovePhase
from labrig.run_state import EndedBy, RunStatus
from labrig.where import WHERE_SETTLE_S, WHERE_WINDOW_S, HoldAndRead
from sim_backend.devices.amplifier import SimAmplifier
from sim_backend.devices.daq import SimAnalogOutput

from .conftest import ROOT, RUN_TIMEOUT_MS, type_into
from .test_window import click

TOLERANCE_RAD = 1e-6  # the default


@pytest.fixture
def sim_rig(tmp_path: Path) -> Path:
    """configs/sim.toml with a watchdog a held engine thread (the Stop test) cannot trip."""
    rig = tmp_path / "rig.toml"
    text = (ROOT / "configs" / "sim.toml").read_text(encoding="utf-8")
    rig.write_text(text.replace("watchdog_s = 2.0", "watchdog_s = 60.0"), encoding="utf-8")
    assert "watchdog_s = 60.0" in rig.read_text(encoding="utf-8")
    return rig


@pytest.fixture
def panel(make_window: Callable[..., MainWindow], sim_rig: Path) -> Iterator[MovePanel]:
    window = make_window(sim_rig)
    window.tabs.setCurrentWidget(window.move_panel)
    yield window.move_panel
    window.move_panel.stop("test teardown")
    assert window.move_panel.join(60.0)


@pytest.fixture
def outputs(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """How often the simulated amplifier was enabled and the simulated AO started."""
    counts = {"enable": 0, "start": 0}
    enable, start = SimAmplifier.enable, SimAnalogOutput.start

    def counted_enable(self: SimAmplifier) -> None:
        counts["enable"] += 1
        enable(self)

    def counted_start(self: SimAnalogOutput) -> None:
        counts["start"] += 1
        start(self)

    monkeypatch.setattr(SimAmplifier, "enable", counted_enable)
    monkeypatch.setattr(SimAnalogOutput, "start", counted_start)
    return counts


def window_of(panel: MovePanel) -> MainWindow:
    window = panel.window()
    assert isinstance(window, MainWindow)
    return window


def finished(qtbot: QtBot, panel: MovePanel, start: Callable[[], object]) -> MoveDone | WhereDone:
    with qtbot.waitSignal(panel.done, timeout=RUN_TIMEOUT_MS) as blocker:
        start()
    done = blocker.args[0]
    assert isinstance(done, MoveDone | WhereDone)
    return done


def in_order(seen: list[MovePhase], wanted: list[MovePhase]) -> bool:
    remaining = iter(seen)
    return all(phase in remaining for phase in wanted)


def test_a_move_from_the_panel_reaches_the_target_and_shows_its_phases_and_error(
    qtbot: QtBot, panel: MovePanel
) -> None:
    type_into(qtbot, panel.target, "2")  # mrad: ten steps of ~0.2 mrad, then the SPA's stroke
    done = finished(qtbot, panel, lambda: click(qtbot, panel.go_button))
    assert isinstance(done, MoveDone)
    assert done.error == "" and done.failure is None
    shown = done.shown
    assert shown is not None and shown["end_state"] == "complete"
    assert shown["target_rad"] == 2e-3
    assert abs(shown["final_error_rad"]) <= TOLERANCE_RAD  # parked, the sensor's mean
    assert shown["steps"] > 0
    # the phases, as the positioner entered them, in order; the table holds the record's
    seen = panel.phases_seen
    assert seen[0] is MovePhase.LOCATE and seen[-1] is MovePhase.DONE
    assert in_order(seen, [MovePhase.COARSE, MovePhase.FINE, MovePhase.HOLD, MovePhase.PARK])
    table = panel.phase_table
    headers = [table.horizontalHeaderItem(c) for c in range(table.columnCount())]
    rows = [item.text() if item is not None else "" for item in headers]
    assert rows == [p["name"] for p in shown["phases"]]
    assert [p.value for p in seen[:-1]] == rows
    # the final error as the panel says it, and where it is recorded
    text = panel.result.text()
    assert f"final error {shown['final_error_rad'] * 1e6:+.3f} ±" in text
    assert shown["file"] in text and shown["run"] == "session_0001/run_0001"
    assert panel.phase_label.text() == "complete"
    assert panel.spa_label.text() == "SPA 0.0 V"  # parked: the SPA released to 0 V
    # the live error plot: target − angle, from the whole distance at the start to within
    # the tolerance at the end (1 ms means: ~1.2 µrad of noise each)
    t, error_urad = panel.error_curve.getData()
    assert len(t) > 100 and bool(np.all(np.diff(t) > 0))
    assert error_urad[0] == pytest.approx(2000.0, abs=20.0)  # at rest at 0 rad, target 2 mrad
    tail = error_urad[t > shown["final_window_s"][0]]
    assert abs(tail.mean()) <= 2 * TOLERANCE_RAD * 1e6
    # recorded as labrig move records it
    with labrig.recording.open(Path(shown["file"])) as recording:
        (run,) = recording.runs
        assert (run.kind, run.status) == ("move", "complete")
        assert run.move is not None and run.move.value_rad == shown["final_angle_rad"]
    assert window_of(panel).rig_panel.output_state is Output.SAFE
    # Where then sees the same rotor, at rest where it parked
    where = finished(qtbot, panel, lambda: click(qtbot, panel.where_button))
    assert isinstance(where, WhereDone) and where.reading is not None
    r = where.reading
    sigma = math.hypot(r.uncertainty_rad, shown["error_uncertainty_rad"])
    assert r.angle_rad == pytest.approx(shown["final_angle_rad"], abs=5 * sigma)
    assert f"{r.angle_rad * 1e3:.6f} mrad" in panel.where_label.text()


def test_stop_mid_move_ends_at_the_safe_state_and_says_where_the_rotor_rests(
    qtbot: QtBot, panel: MovePanel, outputs: dict[str, int]
) -> None:
    window = window_of(panel)
    asked = threading.Event()

    def hold_in_coarse(entered: PhaseEntered) -> None:  # on the engine's thread
        if entered.phase is MovePhase.COARSE:
            asked.wait(RUN_TIMEOUT_MS / 1000)

    panel.signals.phase.connect(hold_in_coarse, Qt.ConnectionType.DirectConnection)
    type_into(qtbot, panel.target, "20")  # 100 steps: far from over when it is held
    assert panel.stop_button.text() == "Stop (Esc)"
    with qtbot.waitSignal(panel.done, timeout=RUN_TIMEOUT_MS) as blocker:
        click(qtbot, panel.go_button)
        qtbot.waitUntil(lambda: panel.phase_label.text() == "coarse", timeout=RUN_TIMEOUT_MS)
        assert window.running and not window.sequence_panel.run_button.isEnabled()
        qtbot.keyClick(window, Qt.Key.Key_Escape)  # the window's abort: the move's too
        asked.set()
    done = blocker.args[0]
    assert isinstance(done, MoveDone) and done.end is not None and done.shown is not None
    assert (done.end.status, done.end.ended_by) == (RunStatus.ABORTED, EndedBy.OPERATOR)
    assert done.end.safe.at_zero
    assert panel.phases_seen[-1] is MovePhase.COARSE  # nothing after the abort
    assert panel.phase_label.text().startswith("aborted")
    assert window.rig_panel.output_state is Output.SAFE
    assert outputs["enable"] == 1, "the read of where it rests energised the amplifier again"
    rest = done.shown["rest"]
    assert rest is not None and rest["run"] == "session_0002/run_0001"
    assert -1e-3 < rest["angle_rad"] < 20e-3  # somewhere on the way, not at the target
    assert f"{rest['angle_rad'] * 1e3:.6f} mrad" in panel.result.text()
    with labrig.recording.open(Path(done.shown["file"])) as recording:
        run = recording.run(1)
        assert (run.kind, run.status, run.ended_by) == ("move", "aborted", "operator")
    assert not window.running and panel.go_button.isEnabled()


@pytest.mark.parametrize(("mode", "value_mrad"), [("to", "1000000"), ("by", "-1e7")])
def test_a_target_beyond_the_soft_limits_is_refused_with_one_line_and_no_output(
    qtbot: QtBot, panel: MovePanel, outputs: dict[str, int], mode: str, value_mrad: str
) -> None:
    (panel.to_mode if mode == "to" else panel.by_mode).setChecked(True)
    type_into(qtbot, panel.target, value_mrad)
    click(qtbot, panel.go_button)
    text = panel.message.text()
    assert "soft limits" in text and "\n" not in text
    assert not panel.busy and outputs == {"enable": 0, "start": 0}
    window = window_of(panel)
    assert not list(window.output_dir.glob("*.h5"))  # nothing recorded either
    assert window.rig_panel.output_state is Output.SAFE
    assert panel.go_button.isEnabled()  # ready for a target that is allowed


def test_a_memory_that_is_not_labrigs_is_refused_with_one_line_and_no_output(
    qtbot: QtBot, make_window: Callable[..., MainWindow], tmp_path: Path, outputs: dict[str, int]
) -> None:
    """As labrig move refuses it: a positioner memory file next to the rotor's that does not
    read is said before the move, not a failure after the amplifier was enabled."""
    rig = tmp_path / "rig.toml"
    text = (ROOT / "configs" / "sim.toml").read_text(encoding="utf-8")
    state = f'[sim]\nrotor_state_file = "{(tmp_path / "rotor.json").as_posix()}"'
    rig.write_text(text.replace("[sim]", state, 1), encoding="utf-8")
    (tmp_path / "rotor.json.positioner.json").write_text("{not json", encoding="utf-8")
    window = make_window(rig)
    window.tabs.setCurrentWidget(window.move_panel)
    panel = window.move_panel
    type_into(qtbot, panel.target, "1")
    click(qtbot, panel.go_button)
    text = panel.message.text()
    assert "not what a positioner learned" in text and "\n" not in text
    assert not panel.busy and outputs == {"enable": 0, "start": 0}
    assert not list(window.output_dir.glob("*.h5"))
    assert window.rig_panel.output_state is Output.SAFE


def test_where_shows_the_angle_without_energising(
    qtbot: QtBot, panel: MovePanel, outputs: dict[str, int]
) -> None:
    done = finished(qtbot, panel, lambda: click(qtbot, panel.where_button))
    assert isinstance(done, WhereDone) and done.error == "" and done.reading is not None
    r = done.reading
    assert abs(r.angle_rad) < 5e-6  # the simulated rotor starts at 0 rad
    assert 0 < r.uncertainty_rad < 0.5e-6  # 50 ms of 11.6 µrad samples: ~0.16 µrad
    assert r.samples >= 4000
    assert f"{r.angle_rad * 1e3:.6f} mrad ± {r.uncertainty_rad * 1e6:.3f} µrad" in (
        panel.where_label.text()
    )
    assert outputs["enable"] == 0  # a read at 0 V: the amplifier stays disabled
    assert done.end is not None and done.end.safe.at_zero


def test_a_relative_move_goes_by_the_distance_from_where_the_rotor_was(
    qtbot: QtBot, panel: MovePanel
) -> None:
    before = finished(qtbot, panel, lambda: click(qtbot, panel.where_button))
    assert isinstance(before, WhereDone) and before.reading is not None
    panel.by_mode.setChecked(True)
    type_into(qtbot, panel.target, "-0.3")  # mrad: backward, within the SPA's stroke or so
    done = finished(qtbot, panel, lambda: click(qtbot, panel.go_button))
    assert isinstance(done, MoveDone) and done.shown is not None and done.failure is None
    shown = done.shown
    # the target is where the locate phase found the rotor, less 0.3 mrad
    assert shown["target_rad"] == pytest.approx(before.reading.angle_rad - 0.3e-3, abs=2e-6)
    assert abs(shown["final_error_rad"]) <= TOLERANCE_RAD
    _, error_urad = panel.error_curve.getData()
    assert error_urad[0] == pytest.approx(-300.0, abs=5.0)  # target − angle, at the start


def test_a_drive_the_preflight_refuses_is_said_in_one_line_with_no_output(
    qtbot: QtBot, make_window: Callable[..., MainWindow], tmp_path: Path, outputs: dict[str, int]
) -> None:
    # the move's stick-slip cycle is the default drive (100 V at the SPA): a rig whose SPAs
    # take 60 V at most refuses it in the engine's preflight, before any output
    rig = tmp_path / "low-spa.toml"
    text = (ROOT / "configs" / "sim.toml").read_text(encoding="utf-8")
    rig.write_text(text.replace("max_v = 150.0", "max_v = 60.0"), encoding="utf-8")
    window = make_window(rig)
    panel = window.move_panel
    type_into(qtbot, panel.target, "1")
    done = finished(qtbot, panel, lambda: click(qtbot, panel.go_button))
    assert isinstance(done, MoveDone) and done.shown is None and done.details == ""
    assert "preflight refused" in done.error and "spa.max_v" in done.error
    assert panel.message.text() == done.error and "\n" not in done.error
    assert outputs == {"enable": 0, "start": 0}
    assert not list(window.output_dir.glob("*.h5"))
    assert window.rig_panel.output_state is Output.SAFE and not window.running


def test_closing_the_window_mid_move_stops_it_at_the_safe_state_first(
    qtbot: QtBot, panel: MovePanel
) -> None:
    window = window_of(panel)
    asked = threading.Event()

    def hold_in_coarse(entered: PhaseEntered) -> None:  # on the engine's thread
        if entered.phase is MovePhase.COARSE:
            asked.wait(RUN_TIMEOUT_MS / 1000)

    panel.signals.phase.connect(hold_in_coarse, Qt.ConnectionType.DirectConnection)
    type_into(qtbot, panel.target, "20")
    with (
        qtbot.waitSignal(window.closed, timeout=RUN_TIMEOUT_MS),
        qtbot.waitSignal(panel.done, timeout=RUN_TIMEOUT_MS) as blocker,
    ):
        click(qtbot, panel.go_button)
        qtbot.waitUntil(lambda: panel.phase_label.text() == "coarse", timeout=RUN_TIMEOUT_MS)
        window.close()  # the fixture confirms; the window waits for the safe state
        assert window.isVisible() and panel.busy
        asked.set()
    done = blocker.args[0]
    assert isinstance(done, MoveDone) and done.end is not None
    assert (done.end.status, done.end.ended_by) == (RunStatus.ABORTED, EndedBy.GUI_CLOSE)
    assert done.end.safe.at_zero
    assert not window.session.connected  # the rig released once the move had stopped


def test_a_move_whose_result_cannot_be_built_still_ends_and_the_window_closes(
    qtbot: QtBot, panel: MovePanel, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bug in building the move's result (labrig move's JSON, its outcome: no real state
    makes them raise today, so the builder is made to) must not kill the engine's thread
    silently: the panel gets its end anyway, goes idle, and a window closed mid-move closes
    once the safe state is reached, releasing the rig."""

    def broken(*args: object) -> MoveDone:
        raise RuntimeError("cannot build the result")

    monkeypatch.setattr(labrig.gui.move_panel, "_move_done", broken)
    window = window_of(panel)
    asked = threading.Event()

    def hold_in_coarse(entered: PhaseEntered) -> None:  # on the engine's thread
        if entered.phase is MovePhase.COARSE:
            asked.wait(RUN_TIMEOUT_MS / 1000)

    panel.signals.phase.connect(hold_in_coarse, Qt.ConnectionType.DirectConnection)
    type_into(qtbot, panel.target, "20")
    with (
        qtbot.waitSignal(window.closed, timeout=RUN_TIMEOUT_MS),
        qtbot.waitSignal(panel.done, timeout=RUN_TIMEOUT_MS) as blocker,
    ):
        click(qtbot, panel.go_button)
        qtbot.waitUntil(lambda: panel.phase_label.text() == "coarse", timeout=RUN_TIMEOUT_MS)
        window.close()  # waits for the move's end, which must come
        asked.set()
    done = blocker.args[0]
    assert isinstance(done, MoveDone) and done.shown is None
    assert done.error == "cannot build the result" and "RuntimeError" in done.details
    assert done.end is not None and done.end.ended_by is EndedBy.GUI_CLOSE
    assert done.end.safe.at_zero
    assert not panel.busy and not window.running
    assert not window.session.connected  # the rig released


def log_of(window: MainWindow) -> str:
    return window.sequence_panel.log_view.toPlainText()


def hold_in_coarse_then_in_the_read(
    panel: MovePanel, monkeypatch: pytest.MonkeyPatch
) -> tuple[threading.Event, threading.Event, threading.Event]:
    """Hold the engine's thread when the move enters coarse until the first event is set,
    then at the rest read's first sensor block (it sets the second) until the third is set:
    the GUI's actions land where a test means them whatever the machine's speed."""
    asked, resting, released = threading.Event(), threading.Event(), threading.Event()

    def hold_in_coarse(entered: PhaseEntered) -> None:  # on the engine's thread
        if entered.phase is MovePhase.COARSE:
            asked.wait(RUN_TIMEOUT_MS / 1000)

    measured = HoldAndRead.measured

    def hold_in_the_read(self: HoldAndRead, block: SampleBlock, stream: StreamTime) -> None:
        if not resting.is_set():  # on the engine's thread: the read's first block
            resting.set()
            released.wait(RUN_TIMEOUT_MS / 1000)
        measured(self, block, stream)

    monkeypatch.setattr(HoldAndRead, "measured", hold_in_the_read)
    panel.signals.phase.connect(hold_in_coarse, Qt.ConnectionType.DirectConnection)
    return asked, resting, released


def test_a_stop_during_the_read_of_where_the_rotor_rests_ends_that_read_at_0_v(
    qtbot: QtBot, panel: MovePanel, outputs: dict[str, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first Stop ends the move, and the read of where the rotor rests follows it (it is
    what tells the user where the rotor is); a Stop during that read ends it at 0 V, before
    its window is read: the file records the read aborted by the operator, the log says the
    rest was not read. The engine's thread is held in the move's coarse phase, then at the
    read's first sensor block, until the GUI has asked: both Stops come where they are meant
    to whatever the machine's speed."""
    window = window_of(panel)
    asked, resting, asked_again = hold_in_coarse_then_in_the_read(panel, monkeypatch)
    type_into(qtbot, panel.target, "20")
    with qtbot.waitSignal(panel.done, timeout=RUN_TIMEOUT_MS) as blocker:
        click(qtbot, panel.go_button)
        qtbot.waitUntil(lambda: panel.phase_label.text() == "coarse", timeout=RUN_TIMEOUT_MS)
        qtbot.keyClick(window, Qt.Key.Key_Escape)  # the first: the move's
        asked.set()
        qtbot.waitUntil(resting.is_set, timeout=RUN_TIMEOUT_MS)
        assert panel.busy and panel.stop_button.isEnabled()
        click(qtbot, panel.stop_button)  # the second: the read's
        asked_again.set()
    done = blocker.args[0]
    assert isinstance(done, MoveDone) and done.end is not None and done.shown is not None
    assert (done.end.status, done.end.ended_by) == (RunStatus.ABORTED, EndedBy.OPERATOR)
    assert done.shown["rest"] is None  # not read: no angle is given for it
    assert done.shown["safe_state"]["at_zero"]
    assert window.rig_panel.output_state is Output.SAFE
    assert outputs["enable"] == 1  # the read never energised the amplifier
    log = log_of(window)
    assert "stopping the read of where the rotor rests (at 0 V)" in log
    assert "move: warning: where the rotor rests: not read: aborted by the operator (Stop)" in log
    with labrig.recording.open(Path(done.shown["file"])) as recording:
        move, rest = recording.run(1), recording.run(2)
        assert (move.status, move.ended_by) == ("aborted", "operator")
        assert (rest.status, rest.ended_by) == ("aborted", "operator")
        assert rest.end_reason == "aborted by the operator (Stop)"
        assert rest.move is not None and math.isnan(rest.move.value_rad)  # no angle
        assert rest.move.phases == ()  # no "rest" phase was read
        # ended before its window was read, not after it (5 ms settle, 50 ms window)
        assert rest.streams["displacement"].time_s[-1] < WHERE_SETTLE_S + WHERE_WINDOW_S
    assert not window.running and panel.go_button.isEnabled()


def test_a_read_of_where_the_rotor_rests_that_fails_is_said_in_the_log_not_on_stderr(
    qtbot: QtBot,
    make_window: Callable[..., MainWindow],
    sim_rig: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The sensor reads out of range from 0.1 s on (the sim sensor flags every sample, as for
    a rotor past its range): the move fails mid-coarse, and the read of where the rotor rests
    that follows has no valid sample. That is said in the window's log, as a warning, where
    the user looks, and not on the terminal's stderr."""
    text = sim_rig.read_text(encoding="utf-8")
    faults = "[faults]\nsensor_out_of_range_at_s = 0.1\nsensor_out_of_range_s = 100.0\n"
    sim_rig.write_text(text.replace("[faults]", faults, 1), encoding="utf-8")
    window = make_window(sim_rig)
    panel = window.move_panel
    type_into(qtbot, panel.target, "4")
    capsys.readouterr()
    done = finished(qtbot, panel, lambda: click(qtbot, panel.go_button))
    assert isinstance(done, MoveDone) and done.end is not None and done.shown is not None
    assert "left the sensor's range" in done.end.reason
    assert done.shown["rest"] is None and done.end.safe.at_zero
    (said,) = [line for line in log_of(window).splitlines() if "where the rotor rests" in line]
    assert "move: warning: where the rotor rests: not read: " in said
    assert "valid" in said  # why: mean_angle's word for it
    assert "where the rotor rests" not in capsys.readouterr().err


def test_what_a_move_could_not_keep_is_said_in_the_log_not_on_stderr(
    qtbot: QtBot,
    make_window: Callable[..., MainWindow],
    sim_rig: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """`motor.positioner_state_file` in a folder that does not exist: the move completes and
    what it learned cannot be kept; the warning is in the window's log, not on stderr."""
    kept = tmp_path / "no such folder" / "learned.json"
    with sim_rig.open("a", encoding="utf-8") as f:
        f.write(f'[motor]\npositioner_state_file = "{kept.as_posix()}"\n')
    window = make_window(sim_rig)
    panel = window.move_panel
    type_into(qtbot, panel.target, "1")
    capsys.readouterr()
    done = finished(qtbot, panel, lambda: click(qtbot, panel.go_button))
    assert isinstance(done, MoveDone) and done.failure is None and done.error == ""
    assert f"move: warning: {kept}: what the move learned was not kept: " in log_of(window)
    assert "not kept" not in capsys.readouterr().err
    assert not kept.exists()


def test_closing_the_window_during_the_read_of_where_the_rotor_rests_ends_it_and_closes(
    qtbot: QtBot, panel: MovePanel, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Esc stops the move; the window closed while the rest is read ends that read (it
    waited for the whole read before) and closes at the safe state. Held as above."""
    window = window_of(panel)
    asked, resting, closing = hold_in_coarse_then_in_the_read(panel, monkeypatch)
    type_into(qtbot, panel.target, "20")
    with (
        qtbot.waitSignal(window.closed, timeout=RUN_TIMEOUT_MS),
        qtbot.waitSignal(panel.done, timeout=RUN_TIMEOUT_MS) as blocker,
    ):
        click(qtbot, panel.go_button)
        qtbot.waitUntil(lambda: panel.phase_label.text() == "coarse", timeout=RUN_TIMEOUT_MS)
        qtbot.keyClick(window, Qt.Key.Key_Escape)
        asked.set()
        qtbot.waitUntil(resting.is_set, timeout=RUN_TIMEOUT_MS)
        window.close()  # the fixture confirms; the window waits for the safe state
        assert window.isVisible() and panel.busy
        closing.set()
    done = blocker.args[0]
    assert isinstance(done, MoveDone) and done.shown is not None and done.end is not None
    assert done.end.ended_by is EndedBy.OPERATOR  # the move: Esc
    assert done.shown["rest"] is None and done.shown["safe_state"]["at_zero"]
    with labrig.recording.open(Path(done.shown["file"])) as recording:
        rest = recording.run(2)
        assert (rest.status, rest.ended_by) == ("aborted", "gui-close")
    assert not window.session.connected  # the rig released once the read had stopped
