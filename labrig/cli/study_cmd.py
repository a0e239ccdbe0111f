"""`labrig study STUDY.toml`: a design study on Dask, streamed to a resumable HDF5 table."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from labrig.cli.console_output import ConsoleOutput, bar

if TYPE_CHECKING:
    from labrig.twin.study import StudyProgress

LINE_EVERY_S = 5.0  # without a terminal: a progress line at most this often


def register(sub: Any) -> None:
    p = sub.add_parser(
        "study",
        help="run a design study over physics and drive parameters on Dask",
        description="Simulate every point of a grid, random or Latin-hypercube design (the "
        "bare physics, as labrig simulate) on a Dask cluster, one HDF5 row per point. Run "
        "again with the same --out to resume: points already done are skipped.",
    )
    p.add_argument(
        "study", type=Path, help="the study file (TOML), e.g. configs/studies/fig10-dense.toml"
    )
    p.add_argument(
        "--out", type=Path, default=None, help="the results file (default: STUDY.h5 here)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="an existing Dask scheduler, e.g. tcp://host:8786 (default: a local cluster "
        "started and closed here)",
    )
    p.add_argument(
        "--workers",
        type=_positive,
        default=None,
        metavar="N",
        help="local cluster: worker processes (default: the machine's cores)",
    )
    p.add_argument(
        "--threads",
        action="store_true",
        help="local cluster: threads in this process instead of worker processes",
    )
    p.add_argument(
        "--plot",
        nargs=3,
        metavar=("X", "Y", "RESULT"),
        default=None,
        help="then draw RESULT over axes X and Y into OUT.png, e.g. n load_kg mean_step_rad",
    )
    p.set_defaults(run=run_study_cmd)


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value}: at least 1")
    return value


def run_study_cmd(args: argparse.Namespace) -> int:
    import sys

    from drivers.errors import ConfigError
    from labrig.twin.study import cluster_client, run_study
    from labrig.twin.study_spec import load_study

    study = load_study(args.study)
    out = args.out or Path(args.study.stem + ".h5")
    if args.scheduler is not None and (args.workers is not None or args.threads):
        raise ConfigError("--workers and --threads are for the local cluster, not --scheduler")
    if args.plot:  # a bad name is refused before hours of computing, not after
        _check_plot(study, args.plot)
    bar = Bar(sys.stderr)
    with cluster_client(args.scheduler, args.workers, processes=not args.threads) as client:
        if link := getattr(client, "dashboard_link", None):
            bar.say(f"study: Dask dashboard at {link}\n")
        final = run_study(study, out, client, bar.update)
    bar.finish()
    rate = final.computed / final.elapsed_s if final.elapsed_s > 0 else 0.0
    print(
        f"{out}: {final.done}/{final.total} points done "
        f"({final.computed} computed now, {rate:.0f} points/s)"
    )
    if final.done == final.total:
        _refuse_all_refused(study, out)
    if args.plot:
        from labrig.twin.heatmap import heat_map, render_png

        png = out.with_suffix(".png")
        render_png(heat_map(out, *args.plot), png)
        print(f"heat map: {png}")
    return 0


def _refuse_all_refused(study: Any, out: Path) -> None:
    """A study whose every point was refused (a drive or physics the model cannot run) is a
    failure, not a file of NaNs: said with the first point's reason."""
    import numpy as np

    from drivers.errors import LabrigError
    from labrig.twin.points import STATUS, STATUS_OK, refusal
    from labrig.twin.study_file import read_results

    with read_results(out) as data:
        if (data[STATUS][()] == STATUS_OK).any():
            return
    first = study.design.values(np.arange(1))[0]
    named = ", ".join(f"{n} = {v:g}" for n, v in zip(study.design.names, first, strict=True))
    why = refusal(study.setting, study.design.names, first)
    raise LabrigError(f"every point of {study.path} was refused; the first ({named}): {why}")


def _check_plot(study: Any, plot: list[str]) -> None:
    from drivers.errors import ConfigError
    from labrig.twin.points import RESULT_NAMES

    x, y, result = plot
    for name in (x, y):
        if name not in study.design.names:
            raise ConfigError(
                f"--plot {name!r} is not an axis of {study.path}; "
                f"axes: {', '.join(study.design.names)}"
            )
    if result not in RESULT_NAMES:
        raise ConfigError(
            f"--plot result {result!r} is unknown; results: {', '.join(RESULT_NAMES)}"
        )


class Bar(ConsoleOutput):
    """`labrig run`'s progress conventions (labrig.cli.progress): a bar with ETA on a terminal,
    a plain line now and then otherwise; a console gone stops the output, never the study."""

    def __init__(self, stream: TextIO) -> None:
        super().__init__(stream)
        self.last_line_s = -LINE_EVERY_S

    def update(self, p: StudyProgress) -> None:
        rate = p.computed / p.elapsed_s if p.elapsed_s > 0 else 0.0
        left = p.total - p.done
        eta = f"ETA {left / rate:5.0f} s" if rate > 0 else "ETA     ? s"
        text = f"{p.done}/{p.total} points, {rate:.0f} points/s, {eta}"
        if self.tty:
            self._write(f"\r{bar(p.done, p.total)} {text}  ")
        elif p.elapsed_s - self.last_line_s >= LINE_EVERY_S or left == 0:
            self.last_line_s = p.elapsed_s
            self._write(f"study: {text}\n")

    def say(self, text: str) -> None:
        self._write(text)

    def finish(self) -> None:
        if self.tty:
            self._write("\n")
