"""FILE and --run N: the arguments of a command that reads one run of a recording."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def add_file_and_run(parser: Any, run_help: str) -> None:
    """``file`` (a labrig recording) and ``--run N`` as ``args.run_number`` (None if not given),
    numbered from 1 as `labrig inspect` lists the runs."""
    parser.add_argument("file", type=Path, help="a labrig recording")
    parser.add_argument("--run", dest="run_number", type=int, metavar="N", help=run_help)
