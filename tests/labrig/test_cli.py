"""The `labrig` command itself: only working commands, light start-up, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from labrig.cli.main import build_parser, main

HEAVY = (  # packages (with their submodules) that argument parsing must not import
    *("PySide6", "numba", "h5py", "nidaqmx", "pyqtgraph", "scipy", "serial"),
    *("dask", "distributed", "sim_backend", "labrig.twin"),
)


def test_help_lists_the_registered_commands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    subcommands = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    for name in subcommands:
        assert name in out


def _heavy_imported_by(calls: str) -> list[str]:
    """The HEAVY packages loaded in a fresh interpreter once ``calls`` ran (``main`` and
    ``build_parser`` in scope; SystemExit, as --help ends, caught)."""
    probe = (
        "import contextlib, io, json, sys\n"
        "from labrig.cli.main import build_parser, main\n"
        f"try:\n    {calls}\nexcept SystemExit:\n    pass\n"
        f"heavy = {HEAVY!r}\n"
        "loaded = {h for h in heavy for m in sys.modules if m == h or m.startswith(h + '.')}\n"
        "print(json.dumps(sorted(loaded)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout
    return list(json.loads(out.strip().splitlines()[-1]))


def test_help_imports_nothing_heavy() -> None:
    # Start-up time is benchmarked in bench/bench_startup.py; here, what makes it slow.
    assert _heavy_imported_by("main(['--help'])") == []


def test_every_command_parses_without_importing_anything_heavy() -> None:
    # Each command's own --help is the whole of its parse: its parser built, its options'
    # choices and defaults formatted (tune's objectives, simulate's waveform parameters)
    each_help = (
        "for name in build_parser()._subparsers._group_actions[0].choices:\n"
        "        with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
        "            main([name, '--help'])"
    )
    assert _heavy_imported_by(each_help) == []


def test_unknown_command_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["frobnicate"])
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice" in err
