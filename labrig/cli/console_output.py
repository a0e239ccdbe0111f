"""Where the CLI's progress goes: a console that may go away mid-run, and the bar drawn on it."""

from __future__ import annotations

from typing import TextIO

BAR_WIDTH = 30  # characters of '#' and '-'


class ConsoleOutput:
    """Text written and flushed as it comes; once the console is gone (EIO, EPIPE: a closed
    terminal, a dropped SSH session) nothing more is written, and the command goes on."""

    def __init__(self, stream: TextIO) -> None:
        self.stream: TextIO | None = stream
        self.tty = stream.isatty()

    def _write(self, text: str) -> None:
        if self.stream is None:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except OSError:
            self.stream = None


def bar(done: int, total: int) -> str:
    """``[####------]``: ``done`` of ``total``."""
    filled = round(BAR_WIDTH * done / max(total, 1))
    return f"[{'#' * filled}{'-' * (BAR_WIDTH - filled)}]"
