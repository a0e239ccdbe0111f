"""`labrig gui`: the desktop GUI on the (simulated by default) bench.

Qt is imported inside `run_gui`, never at module level, so `labrig --help` stays instant.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from drivers.errors import ConfigError


def register(sub: Any) -> None:
    p = sub.add_parser(
        "gui",
        help="open the bench GUI (simulated bench by default)",
        description="Open the bench GUI: rig, waveform editor with preflight, sequences and "
        "sweeps, live plots, results and a browser of recorded files. Unattended: "
        "--sequence SEQ.toml --autorun --screenshot OUT.png --quit-when-done runs the "
        "sequence, saves a screenshot of the window and exits 0 if every run completed, "
        "1 on a fault or an abort, 2 if the sequence was refused.",
    )
    p.add_argument(
        "--rig",
        type=Path,
        default=None,
        help="rig config (default: the last one, or the sequence's, or the simulated paper bench)",
    )
    p.add_argument("--sequence", type=Path, default=None, help="sequence file to open")
    p.add_argument("--autorun", action="store_true", help="run the sequence at once")
    p.add_argument(
        "--screenshot",
        type=Path,
        default=None,
        metavar="OUT.png",
        help="save a screenshot of the window (1280×800) when the run ends",
    )
    p.add_argument("--quit-when-done", action="store_true", help="exit when the run ends")
    p.add_argument(
        "--out-dir",
        type=Path,
        default=None,
        help="folder for recordings (default: the last one, or ./out)",
    )
    p.add_argument(
        "--fast",
        action="store_true",
        help="simulate as fast as the CPU allows (no wall-clock pacing)",
    )
    p.add_argument(
        "--settings",
        type=Path,
        default=None,
        metavar="FILE.ini",
        help="keep GUI settings in this INI file instead of the user's",
    )
    p.add_argument("--operator", default="", help="who runs it, for the record")
    p.set_defaults(run=run_gui_command)


def run_gui_command(args: argparse.Namespace) -> int:
    if args.autorun and args.sequence is None:
        raise ConfigError("--autorun needs --sequence SEQ.toml")
    if args.quit_when_done and not args.autorun:
        raise ConfigError("--quit-when-done needs --autorun (it quits when the run ends)")
    # Bad files are refused here, in one line, before a window opens.
    from labrig.config import load_rig
    from labrig.sequence import load_sequence

    if args.rig is not None:
        load_rig(args.rig)
    if args.sequence is not None:
        load_sequence(args.sequence)

    from labrig.gui.app import GuiOptions, headless_platform, run_gui

    problem = headless_platform(args.quit_when_done)
    if problem is not None:
        raise ConfigError(problem)
    return run_gui(
        GuiOptions(
            rig=args.rig,
            sequence=args.sequence,
            autorun=args.autorun,
            screenshot=args.screenshot,
            quit_when_done=args.quit_when_done,
            realtime=not args.fast,
            out_dir=args.out_dir,
            settings=args.settings,
            operator=args.operator,
        )
    )


def main(argv: list[str] | None = None) -> int:
    """Run as `python -m labrig.cli.gui_cmd` until `gui` is registered in labrig.cli.main."""
    from labrig.cli.main import _fail

    parser = argparse.ArgumentParser(prog="labrig")
    register(parser.add_subparsers())
    args = parser.parse_args(["gui", *(argv or [])])
    try:
        return int(args.run(args))
    except ConfigError as exc:
        return _fail(exc, 2)


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
