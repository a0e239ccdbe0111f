"""Closed-loop moves on the default simulated rig (issue 16's figures): final error parked and
held, settle time, steps, overshoot, per load × distance × direction.

Each move runs through the engine as `labrig move` runs it (the positioner as the engine's
drive source, the sensor's absolute reading, noise on) and is recorded to HDF5; its final
error is **recomputed from the file**: the mean of the recorded sensor samples over the
parked window (the move record's ``value_from_s`` … ``value_to_s`` when the file holds one,
else the window the controller reports) minus the target; the held error likewise over the
hold. Targets are random: from where the rotor is, the nominal distance × U(0.9, 1.1), each
direction in turn. The moves of one load share what the positioner learns (`Knowledge`),
as moves on one bench would.

The drive is `labrig move`'s: the default power drive (100 V, 500 Hz, T1 = 1 ms, Δt1 = 20 µs,
n = 16), whose base number the positioner lowers to suit the load (`drive.suited_n`: 16, 10,
7, 5 at 0, 0.5, 1, 1.5 g; the column "n"). "The best velocity" is the best step learned on
the load in the direction × f: the settle budget is distance / (that velocity) + 150 ms,
after the locate phase (the first write-ahead at rest, which every move spends reading where
the rotor starts).

Variants: default (daq.write_ahead_s = 0.05, the sim rig's); creep 1 %/decade + hysteresis
10 % of stroke; daq.write_ahead_s = 0.25 (the real-bench template's). ``--targets N`` per
cell (the issue asks 40; fewer when time is short). ``--rows FILE`` saves each move's row
(JSON) and ``--table FILE ...`` prints the tables of saved rows, so cells can run as
separate processes; ``--timeline`` prints each move's phases.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FAULTS = {"spa_creep_fraction_per_decade": 0.01, "spa_hysteresis_fraction": 0.10}
VARIANTS: dict[str, tuple[dict[str, float], float | None]] = {  # physics, write-ahead
    "default": ({}, None),  # configs/sim.toml: daq.write_ahead_s = 0.05
    "creep+hysteresis": (FAULTS, None),
    "write-ahead 0.25 s": ({}, 0.25),  # the real-bench template's
}
DRIVE_HZ = 500.0
SMOOTH_S = 1e-3  # overshoot: the sensor averaged over 1 ms (σ ≈ 3.5 µrad per sample)


@dataclasses.dataclass
class Row:
    load_g: float
    distance_rad: float
    direction: int
    parked_err: float
    held_err: float
    settle_s: float
    locate_s: float
    steps: int
    overshoot_rad: float
    attempts: int
    step_rad: float  # this direction's step as learned (on this load) by the move's end
    travel_rad: float  # |target - start|
    drive_n: float  # the base number the positioner chose for the load
    failed: str = ""  # the run's end when it did not complete


def run_variant(name: str, loads: list[float], distances: list[float], targets: int,
                seed: int, folder: Path, timeline: bool = False,
                save: Callable[[list[Row]], None] | None = None) -> list[Row]:  # fmt: skip
    """``save``: given the rows so far after each move (a run cut short keeps what it
    measured)."""
    from labrig.config import load_rig
    from labrig.engine import Engine
    from labrig.positioning import Knowledge, MoveSpec
    from labrig.positioning.on_rig import positioner_source
    from labrig.rig import build_rig
    from labrig.run_record import RecordingListener
    from labrig.run_state import RunStatus
    from labrig.sequence import DriveSpec, RunSpec, Sequence
    from labrig.where import AngleReference

    physics, write_ahead_s = VARIANTS[name]
    rng = np.random.default_rng(seed)
    rows = []
    for load_g in loads:
        config = load_rig(ROOT / "configs" / "sim.toml")
        sim = dataclasses.replace(config.sim, physics={**physics, "load_kg": load_g * 1e-3})
        config = dataclasses.replace(config, sim=sim)
        if write_ahead_s is not None:
            config = dataclasses.replace(
                config, daq=dataclasses.replace(config.daq, write_ahead_s=write_ahead_s)
            )
        # a watchdog and a stall check the shared machine's load cannot trip (at load ~30 a
        # 2 s watchdog did): the moves' figures are on the drive's timebase, not the wall's
        safety = dataclasses.replace(config.safety, watchdog_s=60.0, sensor_stall_s=60.0)
        config = dataclasses.replace(config, safety=safety)
        drive = DriveSpec()  # labrig move's: n = 16, lowered by the positioner to suit the load
        sequence = Sequence(Path("bench-move.toml"), "# bench_move\n", None, drive,
                            RunSpec(cycles=1, settle_s=0.0), {}, "grid", ())  # fmt: skip
        reference = AngleReference.of(config)
        rig = build_rig(config)
        knowledge = Knowledge()
        here = 0.0
        try:
            # round by round over the cells, so a run cut short has as many per cell
            for _, distance, direction in itertools.product(range(targets), distances, (1, -1)):
                target = here + direction * distance * rng.uniform(0.9, 1.1)
                spec = MoveSpec(target, hold_s=0.05, timeout_s=60.0)
                made: list = []
                source = positioner_source(rig, spec, knowledge=knowledge, made=made)
                out = folder / f"{name.replace(' ', '_')}-{load_g:g}g-{len(rows)}.h5"
                recording = RecordingListener(out, sequence)
                engine = Engine(rig, sequence, listeners=[recording], source=source,
                                zero_sensor=False)  # fmt: skip
                try:
                    (result,) = engine.run()
                finally:
                    recording.close()
                if not made or result.status is not RunStatus.COMPLETE:
                    print(f"{load_g:g} g, {direction * distance:+g} rad: "
                          f"{result.status}: {result.reason}", flush=True)  # fmt: skip
                    rows.append(Row(load_g, distance, direction, *[math.nan] * 3, 0.0, 0,
                                    math.nan, 0, math.nan, abs(target - here), math.nan,
                                    f"{result.status}: {result.reason}"))  # fmt: skip
                    out.unlink(missing_ok=True)
                    continue
                outcome = made[0].outcome()
                made[0].remember()
                step = knowledge.step_rad.get(direction, math.nan)
                rows.append(_row(out, outcome, reference, load_g, distance, direction,
                                 target, step, abs(target - here)))  # fmt: skip
                out.unlink()
                if timeline:
                    print(f"{load_g:g} g {direction * distance * 1e3:+g} mrad, settle "
                          f"{outcome.settle_s * 1e3:.0f} ms, {outcome.steps} steps: "
                          + ", ".join(f"{p.name} {p.start_s * 1e3:.0f}-{p.end_s * 1e3:.0f}"
                                      for p in outcome.phases), flush=True)  # fmt: skip
                if outcome.parked is not None:
                    here = outcome.parked.angle_rad
                if save is not None:
                    save(rows)
        finally:
            rig.close()
    return rows


def _row(out: Path, outcome, reference, load_g: float, distance: float,
         direction: int, target: float, step: float, travel: float) -> Row:  # fmt: skip
    """The move's figures, recomputed from its file."""
    from labrig.recording import reader

    with reader.open(out) as recorded:
        run = recorded.runs[-1]
        stream = next(iter(run.streams.values()))
        t, d, status = stream.time_s, stream.displacement_m, stream.status
        rate = stream.rate_hz
        move = getattr(run, "move", None)
    ok = status == 0
    t, angle = t[ok], reference.angle_rad(d[ok])
    parked = outcome.parked
    window = (parked.from_s, parked.to_s) if parked is not None else (math.nan, math.nan)
    if move is not None and math.isfinite(move.value_from_s):
        window = (move.value_from_s, move.value_to_s)  # the file's own record
    inside = (t >= window[0]) & (t <= window[1])
    parked_err = float(np.mean(angle[inside])) - target if inside.any() else math.nan
    held_err = math.nan
    if outcome.held is not None:
        inside = (t >= outcome.held.from_s) & (t <= outcome.held.to_s)
        held_err = float(np.mean(angle[inside])) - target
    width = max(1, round(SMOOTH_S * rate))
    smooth = np.convolve(angle, np.ones(width) / width, mode="valid")
    past_rad = max(0.0, float(np.max((smooth - target) * direction)))
    locate_s = outcome.phases[0].end_s if outcome.phases else 0.0
    return Row(load_g, distance, direction, parked_err, held_err, outcome.settle_s, locate_s,
               outcome.steps, past_rad, outcome.park_attempts, step, travel,
               outcome.drive_n)  # fmt: skip


def _p(values: list[float], q: float) -> float:
    finite = [abs(v) for v in values if math.isfinite(v)]
    return float(np.percentile(finite, q)) if finite else math.nan


def table(name: str, rows: list[Row]) -> str:
    lines = [
        f"\n== {name} ==",
        f"{'load':>5} {'n':>3} {'dist':>9} {'dir':>4} | {'held p50':>8} {'p95':>6} | "
        f"{'parked p50':>10} {'p95':>6} µrad | {'settle':>7} {'budget':>7} ms | "
        f"{'steps':>6} | {'over':>5} steps | {'parks':>5}",
    ]
    cells: dict[tuple[float, float, int], list[Row]] = {}
    best: dict[tuple[float, int], float] = {}  # the best step seen: the best velocity / f
    for r in rows:
        cells.setdefault((r.load_g, r.distance_rad, r.direction), []).append(r)
        if math.isfinite(r.step_rad):
            key = (r.load_g, r.direction)
            best[key] = max(best.get(key, 0.0), abs(r.step_rad))

    def budget_s(r: Row) -> float:
        step = best.get((r.load_g, r.direction), math.nan)
        return r.locate_s + r.travel_rad / (step * DRIVE_HZ) + 0.15

    def over_steps(r: Row) -> float:
        return r.overshoot_rad / best.get((r.load_g, r.direction), math.nan)

    for (load, dist, direction), cell in sorted(cells.items()):
        held = [r.held_err for r in cell]
        parked = [r.parked_err for r in cell]
        lines.append(
            f"{load:>4g}g {cell[0].drive_n:>3g} {dist * 1e3:>6.1f}mr "
            f"{'+' if direction > 0 else '-':>4} | "
            f"{_p(held, 50) * 1e6:8.2f} {_p(held, 95) * 1e6:6.2f} | "
            f"{_p(parked, 50) * 1e6:10.2f} {_p(parked, 95) * 1e6:6.2f}      | "
            f"{np.nanmedian([r.settle_s for r in cell]) * 1e3:7.0f} "
            f"{np.nanmedian([budget_s(r) for r in cell]) * 1e3:7.0f}    | "
            f"{np.nanmedian([r.steps for r in cell]):6.0f} | "
            f"{np.nanmax([over_steps(r) for r in cell]):5.2f}       | "
            f"{np.nanmedian([r.attempts for r in cell]):5.0f}"
        )
    parked = [r.parked_err for r in rows]
    held = [r.held_err for r in rows]
    late = sum(r.settle_s > budget_s(r) for r in rows)
    failed = sum(bool(r.failed) for r in rows)
    sizes = [len(c) for c in cells.values()]
    lines.append(
        f"all {len(rows)} moves ({min(sizes)}-{max(sizes)} per cell): parked p95 "
        f"{_p(parked, 95) * 1e6:.2f} µrad (target <= 2), "
        f"held p95 {_p(held, 95) * 1e6:.2f} µrad (<= 1), overshoot max "
        f"{np.nanmax([over_steps(r) for r in rows]):.2f} steps (<= 1), settle over budget: {late}, "
        f"runs failed: {failed}"
    )
    over_s = [r.settle_s - budget_s(r) for r in rows if r.settle_s > budget_s(r)]
    if over_s:
        lines.append(f"over budget by {min(over_s) * 1e3:.0f}-{max(over_s) * 1e3:.0f} ms, "
                     f"median {np.median(over_s) * 1e3:.0f} ms")  # fmt: skip
    return "\n".join(lines)


def _first(rows: list[Row], per_cell: int | None) -> list[Row]:
    """The first ``per_cell`` moves of each cell (a run cut short: the same number in all)."""
    seen: dict[tuple[float, float, int], int] = {}
    kept = []
    for r in rows:
        key = (r.load_g, r.distance_rad, r.direction)
        seen[key] = seen.get(key, 0) + 1
        if per_cell is None or seen[key] <= per_cell:
            kept.append(r)
    return kept


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--targets", type=int, default=40, help="random targets per cell")
    parser.add_argument("--loads", default="0,0.5,1,1.5", help="gram-force, comma-separated")
    parser.add_argument("--distances", default="1e-4,1e-3,1e-2,1e-1", help="rad")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated")
    parser.add_argument("--seed", type=int, default=16)
    parser.add_argument("--rows", type=Path, help="save the moves' rows here (JSON)")
    parser.add_argument("--table", type=Path, nargs="+", help="print the tables of saved rows")
    parser.add_argument("--timeline", action="store_true", help="print each move's phases")
    parser.add_argument("--per-cell", type=int, help="--table: the first N moves of each cell")
    args = parser.parse_args()
    if args.table:
        saved: dict[str, list[Row]] = {}
        for path in args.table:
            for name, rows in json.loads(path.read_text()).items():
                saved.setdefault(name, []).extend(Row(**r) for r in rows)
        for name, rows in saved.items():
            print(table(name, _first(rows, args.per_cell)))
        return
    loads = [float(v) for v in args.loads.split(",")]
    distances = [float(v) for v in args.distances.split(",")]
    print(f"machine: {platform.node()} {platform.machine()}, Python {platform.python_version()}; "
          f"{args.targets} target(s) per cell")  # fmt: skip
    done: dict[str, list[dict[str, object]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.variants.split(","):
            start = time.perf_counter()

            def save(rows: list[Row], name: str = name) -> None:
                if args.rows:
                    done[name] = [dataclasses.asdict(r) for r in rows]
                    args.rows.write_text(json.dumps(done))

            rows = run_variant(name, loads, distances, args.targets, args.seed, Path(tmp),
                               args.timeline, save)  # fmt: skip
            print(table(name, rows))
            print(f"({time.perf_counter() - start:.0f} s wall)", flush=True)


if __name__ == "__main__":
    main()
