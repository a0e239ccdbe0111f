"""`labrig replay FILE.h5 --run N`: the recorded drive through the simulator, steps compared."""

from __future__ import annotations

import argparse
from typing import Any

from labrig.cli.run_args import add_file_and_run


def register(sub: Any) -> None:
    p = sub.add_parser(
        "replay",
        help="re-run a recorded drive through the simulator and compare the steps",
        description="Replay run N's drive, exactly as written to the DAQ, through the simulated "
        "bench — with the recorded physics, start state and seed (a simulated run comes back "
        "step for step), or with a physics preset — and print measured vs simulated steps.",
    )
    add_file_and_run(p, "run number (labrig inspect); default: the first, and it says so")
    p.add_argument("--preset", default=None, help="physics preset instead of the recorded one")
    p.set_defaults(run=run_replay)


def run_replay(args: argparse.Namespace) -> int:
    import sys

    import labrig.recording
    from labrig.replay import replay

    with labrig.recording.open(args.file) as recording:
        number = 1 if args.run_number is None else args.run_number
        run = recording.run(number)
        result = replay(run, args.preset)
        if args.run_number is None:  # said once it worked: a refusal stays one line
            print(
                f"replayed run {number} ({run.name}) of {len(recording.runs)} in the file; "
                "another with --run N (labrig inspect lists them)",
                file=sys.stderr,
            )
    rows = [f"{'cycle':>5}  {'recorded µrad':>13}  {'replayed µrad':>13}  {'diff µrad':>10}  mode"]
    recorded = {c.index: c for c in result.recorded.cycles}
    replayed = {c.index: c for c in result.replayed.cycles}
    for index in sorted(recorded.keys() | replayed.keys()):
        old, new = recorded.get(index), replayed.get(index)
        rows.append(
            f"{index:>5}  {_urad(old.step_rad if old else None):>13}  "
            f"{_urad(new.step_rad if new else None):>13}  "
            f"{_urad(new.step_rad - old.step_rad if old and new else None):>10}  "
            f"{old.mode if old else '-'} / {new.mode if new else '-'}"
        )
    only_recorded, only_replayed = (
        recorded.keys() - replayed.keys(),
        replayed.keys() - recorded.keys(),
    )
    if only_recorded or only_replayed:
        rows.append(
            f"\n{len(recorded)} cycles recorded, {len(replayed)} replayed: "
            f"{len(only_recorded)} only recorded, {len(only_replayed)} only replayed (shown as -)"
        )
    print("\n".join(rows))
    diff = abs(result.replayed.mean_step_rad - result.recorded.mean_step_rad)
    print(
        f"\nrun {number}, physics from {result.physics_from}: mean step recorded "
        f"{result.recorded.mean_step_rad * 1e6:.3f} µrad, replayed "
        f"{result.replayed.mean_step_rad * 1e6:.3f} µrad (difference {diff * 1e6:.3g} µrad)"
    )
    return 0


def _urad(rad: float | None) -> str:
    return "-" if rad is None else f"{rad * 1e6:.3f}"
