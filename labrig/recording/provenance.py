"""Who recorded a run, with which labrig, where and when."""

from __future__ import annotations

import getpass
import socket
import subprocess
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from labrig import __version__


@dataclass(frozen=True)
class Provenance:
    labrig_version: str
    git_commit: str  # 40 hex digits, "-dirty" if the work tree had changes; "unknown" if none
    host: str
    operator: str

    @classmethod
    def current(cls, operator: str = "") -> Provenance:
        """This process: the installed labrig, this machine, ``operator`` or the login name."""
        return cls(__version__, git_commit(), socket.gethostname(), operator or _login())


def utc_now() -> str:
    """Now, as ISO 8601 UTC with microseconds: "2026-12-13T17:18:06.123456+00:00"."""
    return datetime.now(UTC).isoformat(timespec="microseconds")


def git_commit() -> str:
    """The commit of the labrig source tree this process runs from, if it is a git checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        top = _git(root, "rev-parse", "--show-toplevel")
        if Path(top).resolve() != root:  # labrig installed inside some other repository
            return "unknown"
        commit = _git(root, "rev-parse", "HEAD")
        dirty = _git(root, "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("-dirty" if dirty else "")


def _git(root: Path, *args: str) -> str:
    done = subprocess.run(
        ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=5, check=True
    )
    return done.stdout.strip()


def _login() -> str:
    try:
        return getpass.getuser()
    except (OSError, KeyError):  # no login name (some containers, services)
        return "unknown"
