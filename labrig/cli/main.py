"""The `labrig` command: parse arguments, dispatch, and turn every user error into one line.

Start-up stays light: command modules import numpy, numba, h5py, Qt or nidaqmx inside the
function that runs the command, never at module level, so `labrig --help` is instant.

A reader that goes away (`labrig inspect F | head -1`) ends the command quietly with exit
141, what a shell reports for a process killed by SIGPIPE. SIGPIPE itself stays ignored (as
Python sets it), not SIG_DFL: a `labrig run` whose output pipe closes must still take the
safe-state path, which a process killed by the signal could not.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from drivers.errors import ConfigError, DriverError, LabrigError, LimitError
from labrig import __version__, console
from labrig.cli import (
    check_cmd,
    config_cmd,
    emulate_cmd,
    export_cmd,
    gui_cmd,
    identify_cmd,
    init_cmd,
    inspect_cmd,
    move_cmd,
    recover_cmd,
    replay_cmd,
    reproduce_cmd,
    run_cmd,
    simulate_cmd,
    study_cmd,
    tune_cmd,
    where_cmd,
)

# Exit codes, shared by every command; 70 is sysexits' EX_SOFTWARE, "internal software error".
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 70, 130
EXIT_PIPE_CLOSED = 128 + 13  # 128 + SIGPIPE, as a shell reports a process the signal ended
CRASH_DIR_ENV = "LABRIG_CRASH_DIR"  # where crash logs go; unset: the temp directory
EXIT_CODES = (
    f"exit codes: {EXIT_OK} done; {EXIT_FAILED} a run or a device failed; {EXIT_BAD_INPUT} "
    f"bad input (a one-line message says what); {EXIT_INTERNAL} internal error, a bug in "
    f"labrig (its traceback is saved to the file the message names, in ${CRASH_DIR_ENV} or "
    f"the temp directory); {EXIT_INTERRUPTED} interrupted; {EXIT_PIPE_CLOSED} the reader of "
    "the output went away (e.g. | head), nothing said; labrig run also: "
    f"{run_cmd.EXIT_NOT_MEASURED} a run measured no cycle, {run_cmd.EXIT_CHECK_BENCH} the "
    "outputs are not confirmed at 0 V at the end (level UNKNOWN, or held): check the bench"
)

COMMANDS = (
    init_cmd,
    config_cmd,
    check_cmd,
    run_cmd,
    move_cmd,
    where_cmd,
    inspect_cmd,
    export_cmd,
    replay_cmd,
    recover_cmd,
    simulate_cmd,
    reproduce_cmd,
    identify_cmd,
    study_cmd,
    tune_cmd,
    gui_cmd,
    emulate_cmd,
)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error instead of the usage block."""

    def error(self, message: str) -> NoReturn:
        # an argument may hold a newline or other control characters: shown escaped, the
        # message stays one line
        shown = "".join(c if c.isprintable() else repr(c)[1:-1] for c in message)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {shown} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="labrig",
        description="Drive, measure, record and analyse the friction-inertial rotary piezo bench.",
        epilog=EXIT_CODES,
    )
    parser.add_argument("--version", action="version", version=f"labrig {__version__}")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND", parser_class=_Parser)
    for command in COMMANDS:
        command.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    console.install()  # before any output, --help included: no console fails on µ, φ, Δ
    try:
        try:
            return _main(sys.argv[1:] if argv is None else list(argv))
        finally:  # a reader gone away shows here, not in the interpreter's last flush
            if sys.stdout is not None:
                sys.stdout.flush()
    except BrokenPipeError:
        return _reader_gone()


def _main(argv: list[str]) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return EXIT_BAD_INPUT
    args.argv = argv  # for a command that reports its own failure (`report`)
    try:
        return int(args.run(args))
    except BrokenPipeError:
        raise  # not a bug: main() ends quietly
    except (Exception, KeyboardInterrupt) as exc:
        return report(exc, argv)


def report(exc: BaseException, argv: list[str]) -> int:
    """Say what a command failed on, in one line; its exit code."""
    if isinstance(exc, ConfigError | LimitError):
        return _fail(exc, EXIT_BAD_INPUT)
    if isinstance(exc, DriverError | LabrigError):
        return _fail(exc, EXIT_FAILED)
    if isinstance(exc, KeyboardInterrupt):
        print("labrig: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    assert isinstance(exc, Exception)
    return _internal_error(exc, argv)  # a bug: one line for the user, the traceback saved


def _reader_gone() -> int:
    """The output's reader closed the pipe: stdout goes to the null device so that nothing
    fails again when the interpreter flushes it on exit, and the exit code says so."""
    with contextlib.suppress(OSError, ValueError, AttributeError):  # a test's StringIO
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return EXIT_PIPE_CLOSED


def _fail(exc: Exception, code: int) -> int:
    message = " ".join(str(exc).split())  # one line, whatever the exception carried
    print(f"labrig: error: {message}", file=sys.stderr)
    return code


def _internal_error(exc: Exception, argv: list[str]) -> int:
    """Save what a bug report needs to a new file in $LABRIG_CRASH_DIR, else the temp
    directory (always writable, and not among the user's outputs); say so in one line."""
    import platform
    import shlex
    import tempfile
    import traceback
    from datetime import UTC, datetime

    from labrig.config import files_read

    now = datetime.now(UTC)
    try:
        with tempfile.NamedTemporaryFile(
            "w",
            prefix=f"labrig-crash-{now:%Y%m%d-%H%M%S}-",
            suffix=".log",
            dir=os.environ.get(CRASH_DIR_ENV) or None,
            delete=False,
            encoding="utf-8",
        ) as log:
            log.write(
                f"labrig {__version__}\n"
                f"command: {shlex.join(['labrig', *argv])}\n"
                f"config files: {', '.join(map(str, files_read())) or 'none read'}\n"
                f"python {platform.python_version()} ({platform.python_implementation()}) "
                f"on {platform.platform()}\n"
                f"time: {now:%Y-%m-%dT%H:%M:%SZ}\n\n"
            )
            traceback.print_exception(exc, file=log)
        details = f"details in {log.name}"
    except OSError as log_error:
        details = f"traceback not saved: {log_error}"
    message = " ".join(f"{type(exc).__name__}: {exc}".split())
    print(f"labrig: internal error: {message} ({details})", file=sys.stderr)
    return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
