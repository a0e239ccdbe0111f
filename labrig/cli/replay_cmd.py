"""`labrig replay FILE.h5 --run N`: the recorded drive through the simulator, steps compared."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser(
        "replay",
        help="re-run a recorded drive through the simulator and compare the steps",
        description="Replay run N's drive, exactly as written to the DAQ, through the simulated "
        "bench — with the recorded physics, start state and seed (a simulated run comes back "
        "step for step), or with a physics preset — and print measured vs simulated steps.",
    )
    p.add_argument("file", type=Path, help="a labrig recording")
    p.add_argument(
        "--run", dest="run_number", type=int, default=1, help="run number (labrig inspect)"
    )
    p.add_argument("--preset", default=None, help="physics preset instead of the recorded one")
    p.set_defaults(run=run_replay)


def run_replay(args: argparse.Namespace) -> int:
    import labrig.recording
    from labrig.replay import replay

    with labrig.recording.open(args.file) as recording:
        result = replay(recording.run(args.run_number), args.preset)
    rows = [f"{'cycle':>5}  {'recorded µrad':>13}  {'replayed µrad':>13}  {'diff µrad':>10}  mode"]
    for old, new in zip(result.recorded.cycles, result.replayed.cycles, strict=False):
        rows.append(
            f"{old.index:>5}  {old.step_rad * 1e6:>13.3f}  {new.step_rad * 1e6:>13.3f}  "
            f"{(new.step_rad - old.step_rad) * 1e6:>10.3f}  {old.mode} / {new.mode}"
        )
    print("\n".join(rows))
    diff = abs(result.replayed.mean_step_rad - result.recorded.mean_step_rad)
    print(
        f"\nrun {args.run_number}, physics from {result.physics_from}: mean step recorded "
        f"{result.recorded.mean_step_rad * 1e6:.3f} µrad, replayed "
        f"{result.replayed.mean_step_rad * 1e6:.3f} µrad (difference {diff * 1e6:.3g} µrad)"
    )
    return 0
