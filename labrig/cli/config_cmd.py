"""`labrig config check FILE`: validate a rig config and print it resolved."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    config = sub.add_parser("config", help="check rig configs")
    actions = config.add_subparsers(title="actions", metavar="ACTION", required=True)
    check = actions.add_parser(
        "check",
        help="validate a rig config and print it with every default filled in",
        description="Validate a rig config (TOML) and print the resolved config. "
        "Exit code 2 and one line naming file, key and allowed values if it is invalid.",
    )
    check.add_argument("file", type=Path, help="rig config, e.g. configs/sim.toml")
    check.set_defaults(run=check_config)


def check_config(args: argparse.Namespace) -> int:
    from labrig.config import load_rig, to_toml

    print(to_toml(load_rig(args.file)), end="")
    return 0
