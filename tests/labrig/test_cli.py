"""The `labrig` command itself: only working commands, light start-up, one-line errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from labrig.cli.main import build_parser, main

HEAVY = ("PySide6", "numba", "h5py", "nidaqmx", "pyqtgraph", "scipy", "serial")


def test_help_lists_the_registered_commands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    subcommands = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    for name in subcommands:
        assert name in out


def test_help_imports_nothing_heavy() -> None:
    # Start-up time is benchmarked in bench/bench_startup.py; here, what makes it slow.
    probe = (
        "import sys; from labrig.cli.main import main\n"
        "try: main(['--help'])\nexcept SystemExit: pass\n"
        f"print([m for m in {HEAVY!r} if m in sys.modules])"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_unknown_command_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["frobnicate"])
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice" in err
