"""The `emulating` helper's waits: a verdict on `labrig emulate` must not be the machine's
speed, so a slow start or a slow Ctrl-C is waited for (EMULATOR_TIMEOUT_S), and an emulator
that never serves fails with what it said instead of hanging the suite. A stand-in child
process takes the emulator's place (its stdout contract: lines, then "Ctrl-C stops.")."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from tests.labrig import emulation

SLOW_S = 12.0  # past the 10 s the helper used to allow


def stand_in(monkeypatch: pytest.MonkeyPatch, script: str) -> None:
    monkeypatch.setattr(emulation, "emulator_argv", lambda rig: [sys.executable, "-c", script])


def test_an_emulator_slow_to_stop_on_ctrl_c_is_waited_for(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stand_in(
        monkeypatch,
        "import signal, sys, time\n"
        f"signal.signal(signal.SIGINT, lambda *_: (time.sleep({SLOW_S!r}), sys.exit(0)))\n"
        "print('Ctrl-C stops.', flush=True)\n"
        "while True: time.sleep(0.1)\n",
    )
    with emulation.emulating(tmp_path / "rig.toml") as proc:
        assert proc.poll() is None
    assert proc.returncode == 0


def test_an_emulator_that_ends_before_serving_says_why(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stand_in(monkeypatch, "import sys; print('starting'); sys.exit('port in use')")
    refused = pytest.raises(AssertionError, match=r"not serving.*exit 1.*starting.*port in use")
    with refused, emulation.emulating(tmp_path / "rig.toml"):
        pass


def test_an_emulator_that_never_serves_fails_instead_of_hanging(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(emulation, "EMULATOR_TIMEOUT_S", 1.0)
    stand_in(monkeypatch, "import time; time.sleep(600)")  # killed by the helper
    refused = pytest.raises(AssertionError, match=r"not serving after 1 s")
    with refused, emulation.emulating(tmp_path / "rig.toml"):
        pass
