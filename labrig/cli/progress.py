"""Progress of `labrig run` on stderr: a bar with ETA on a terminal, plain lines otherwise."""

from __future__ import annotations

import time
from typing import TextIO

from labrig.engine import PointResult, RunListener


class Progress(RunListener):
    """A bar with ETA on a terminal; one plain line per run otherwise."""

    def __init__(self, stream: TextIO) -> None:
        self.stream, self.total, self.done = stream, 0, 0
        self.started = time.monotonic()
        self.tty = stream.isatty()

    def point_finished(self, result: PointResult) -> None:
        self.done += 1
        elapsed = time.monotonic() - self.started
        eta = elapsed / self.done * (self.total - self.done)
        s = result.summary
        text = (
            f"run {self.done}/{self.total} {describe(result)}: "
            f"{s.mean_step_rad * 1e6:.1f} µrad, {result.status}"
        )
        if self.tty:
            filled = round(30 * self.done / max(self.total, 1))
            bar = "#" * filled + "-" * (30 - filled)
            end = "\n" if self.done == self.total else ""
            self.stream.write(
                f"\r[{bar}] {self.done}/{self.total} ETA {eta:4.0f} s  {text[:60]:60}{end}"
            )
        else:
            self.stream.write(f"{text} (ETA {eta:.0f} s)\n")
        self.stream.flush()

    def status(self, text: str) -> None:
        if "paused" not in text:
            self.stream.write(("\n" if self.tty else "") + text + "\n")


def _params(result: PointResult) -> str:
    return (
        ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in result.plan.point.swept.items()
        )
        or "(no sweep)"
    )


def describe(result: PointResult) -> str:
    """The swept values of a run, e.g. "load_kg=0.001, n=10"."""
    return (
        ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in result.plan.point.swept.items()
        )
        or "(no sweep)"
    )
