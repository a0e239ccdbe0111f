"""`labrig gui` from the command line: the unattended run and its screenshot, bad input."""

from __future__ import annotations

from pathlib import Path

import pytest
from PySide6.QtGui import QImage
from pytestqt.qtbot import QtBot

import labrig.recording
from labrig.cli import gui_cmd
from tests.labrig.gui.conftest import SEQUENCES


def gui(tmp_path: Path, *args: str) -> int:
    common = ["--fast", "--settings", str(tmp_path / "gui.ini"), "--out-dir", str(tmp_path)]
    return gui_cmd.main([*args, *common])


def test_autorun_records_saves_a_screenshot_and_quits(qtbot: QtBot, tmp_path: Path) -> None:
    shot = tmp_path / "demo.png"
    code = gui(
        tmp_path,
        *("--sequence", str(SEQUENCES / "demo.toml"), "--autorun"),
        *("--screenshot", str(shot), "--quit-when-done"),
    )
    assert code == 0
    image = QImage(str(shot))
    assert (image.width(), image.height()) == (1280, 800)
    (recorded,) = tmp_path.glob("demo-*.h5")
    with labrig.recording.open(recorded) as recording:
        assert [r.end_state for r in recording.runs] == ["complete"] * 3


def test_autorun_of_a_refused_sequence_exits_2_with_a_screenshot(
    qtbot: QtBot, tmp_path: Path
) -> None:
    sequence = tmp_path / "fast-return.toml"
    sequence.write_text("[drive]\nreturn_s = 1e-6\n[run]\ncycles = 2\n", encoding="utf-8")
    shot = tmp_path / "refused.png"
    code = gui(
        tmp_path,
        *("--sequence", str(sequence), "--autorun", "--screenshot", str(shot)),
        "--quit-when-done",
    )
    assert code == 2 and shot.exists()
    assert not list(tmp_path.glob("*.h5"))  # nothing was output, nothing recorded


def test_bad_arguments_are_one_line_before_any_window(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert gui(tmp_path, "--sequence", str(tmp_path / "missing.toml")) == 2
    assert "missing.toml: no such file" in capsys.readouterr().err
    assert gui(tmp_path, "--quit-when-done") == 2
    assert "--quit-when-done needs --autorun" in capsys.readouterr().err
