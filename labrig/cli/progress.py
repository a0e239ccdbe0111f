"""Progress of `labrig run` on stderr: a bar with ETA on a terminal, plain lines otherwise."""

from __future__ import annotations

import time
from typing import TextIO

from labrig.cli.console_output import ConsoleOutput, bar
from labrig.engine import PointPlan, PointResult, RunListener
from labrig.rig import Rig
from labrig.run_state import Notice, RunEvent, end_text
from labrig.sequence import Point


class Progress(ConsoleOutput, RunListener):
    """A bar with ETA on a terminal; one plain line per run otherwise. A console that went
    away (a closed terminal, a dropped SSH session) stops the output, never the run."""

    def __init__(self, stream: TextIO) -> None:
        super().__init__(stream)
        self.total, self.done = 0, 0
        self.started = time.monotonic()

    def point_started(
        self, plan: PointPlan, number: int, total: int, rig: Rig, confirmed: dict[str, float]
    ) -> None:
        if not self.tty:  # a log (or a program reading it) sees a run start; a terminal, the bar
            self._write(f"run {number}/{total} {describe_point(plan.point)}: started\n")

    def point_finished(self, result: PointResult) -> None:
        self.done += 1
        elapsed = time.monotonic() - self.started
        eta = elapsed / self.done * (self.total - self.done)
        s = result.summary
        text = (
            f"run {self.done}/{self.total} {describe(result)}: "
            f"{s.mean_step_rad * 1e6:.1f} µrad, {end_text(result.status, result.reason)}"
        )
        if self.tty:
            end = "\n" if self.done == self.total else ""
            done = f"{self.done}/{self.total}"
            self._write(
                f"\r{bar(self.done, self.total)} {done} ETA {eta:4.0f} s  {text[:60]:60}{end}"
            )
        else:
            self._write(f"{text} (ETA {eta:.0f} s)\n")

    def event(self, event: RunEvent) -> None:
        """Notices, as they come (an abort acknowledged, cycles lost, a level released); the
        safe state is `labrig run`'s last line."""
        if isinstance(event, Notice):
            warning = "labrig: warning: " if event.warning else ""
            self._write(("\n" if self.tty else "") + warning + event.text + "\n")


def describe(result: PointResult) -> str:
    """The swept values of a run, e.g. "load_kg=0.001, n=10"."""
    return describe_point(result.plan.point)


def describe_point(point: Point) -> str:
    return (
        ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in point.swept.items()
        )
        or "(no sweep)"
    )
