"""Helpers of the tests that run `labrig` against `labrig emulate`."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import tomllib
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    """A loopback TCP port free right now (for an emulator to listen on)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# The emulated bench's time is virtual, but the watchdog and the sensor-stall check also count
# wall-clock seconds: on a loaded CI machine the default 2 s / 0.5 s failed healthy runs.
# Fault tests that need the stall check pass their own table.
GENEROUS_SAFETY = "watchdog_s = 60.0\nsensor_stall_s = 30.0"


def rig_text(name: str, tmp_path: Path, safety: str = GENEROUS_SAFETY) -> str:
    """configs/<name> on free ports, its 61x4 link in tmp_path, with ``safety`` as its
    [safety] table."""
    text = (ROOT / "configs" / name).read_text(encoding="utf-8")
    config = tomllib.loads(text)
    for old in (config["daq"]["grpc_target"].rpartition(":")[2],
                config["sensor"]["command_port"], config["sensor"]["data_port"]):  # fmt: skip
        text = text.replace(str(old), str(free_port()))
    if "serial_port" in config["sensor"]:
        text = text.replace(config["sensor"]["serial_port"], str(tmp_path / "capancdt61x4"))
    assert "safety" not in config, f"{name} has a [safety] table of its own"
    return f"{text}\n[safety]\n{safety}\n"


# How long `labrig emulate` may take to say it serves, and to end on Ctrl-C: its start
# imports numpy, scipy and gRPC and starts three servers, which on a loaded CI machine took
# more than the 10 s this waited for; generous, as the verdict must not be the machine's speed.
EMULATOR_TIMEOUT_S = 60.0
SERVING = "Ctrl-C stops"  # labrig emulate's line once every emulator listens


def emulator_argv(rig: Path) -> list[str]:
    return [sys.executable, "-m", "labrig", "emulate", "--rig", str(rig)]


@contextlib.contextmanager
def emulating(rig: Path) -> Iterator[subprocess.Popen[str]]:
    """`labrig emulate --rig RIG` in a subprocess, serving once this is entered (its
    "Ctrl-C stops." line, within EMULATOR_TIMEOUT_S); Ctrl-C'd (if it still runs) on
    leaving, and waited for as long."""
    with tempfile.TemporaryFile("w+") as stderr:  # a file: a chatty emulator cannot block
        proc = subprocess.Popen(
            emulator_argv(rig),
            stdout=subprocess.PIPE,
            stderr=stderr,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        try:
            lines = _until_serving(proc)
            if not lines or not lines[-1].startswith(SERVING):
                if proc.poll() is None:  # it hangs: not left running
                    proc.kill()
                proc.wait(timeout=EMULATOR_TIMEOUT_S)
                stderr.seek(0)
                raise AssertionError(
                    f"labrig emulate not serving after {EMULATOR_TIMEOUT_S:g} s "
                    f"(exit {proc.returncode}): {lines}, {stderr.read()}"
                )
            yield proc
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                proc.wait(timeout=EMULATOR_TIMEOUT_S)


def _until_serving(proc: subprocess.Popen[str]) -> list[str]:
    """The emulator's stdout lines up to its SERVING line, its exit, or EMULATOR_TIMEOUT_S
    (read on a thread: a pipe's readline has no timeout)."""
    lines: list[str] = []
    done = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if line.startswith(SERVING):
                break
        done.set()

    threading.Thread(target=read, daemon=True).start()
    done.wait(EMULATOR_TIMEOUT_S)
    return list(lines)
