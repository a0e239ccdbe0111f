"""`labrig study` on configs/studies/fig10-dense.toml (10^5 points of 20 cycles): points/s
with 1 and 2 Dask workers in one run (scaling efficiency), worker processes against threads,
and a study killed with SIGKILL, resumed, losing no finished point.

    .venv/bin/python bench/bench_study.py [--n-values 1000] [--rounds 2] [--tune]

--n-values thins the n axis (the design is n x 100 loads; 1000 is the whole 10^5): on a loaded
machine run what fits, and the figures say what the whole would take. The configurations are
interleaved round by round (1 process, 2 processes, 2 threads, ...) so that a change in the
machine's load falls on all of them; each figure is the median over rounds. Each run has a
fresh file and a fresh LocalCluster; points/s counts from the first batch sent, after every
worker has compiled the kernel (`labrig.twin.study.warm_up`).

The kill: `labrig study` as a subprocess with 2 workers, SIGKILLed once a quarter of its points
are done (polled from the file, read as SWMR); the rows done then are read, the study resumed
to the end, and the rows compared: every row done before the kill is there, unchanged.

--tune: also time `labrig tune` on Fig. 10's drive at 1 g (the issue's < 30 s) and free.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "configs" / "studies" / "fig10-dense.toml"
CONFIGS = (("1 process", 1, True), ("2 processes", 2, True), ("2 threads", 2, False))


def thinned(folder: Path, n_values: int) -> Path:
    path = folder / "fig10-bench.toml"
    path.write_text(STUDY.read_text().replace("num = 1000", f"num = {n_values}"))
    return path


def rate(study_path: Path, out: Path, workers: int, processes: bool) -> tuple[float, int]:
    from labrig.twin.study import cluster_client, run_study
    from labrig.twin.study_spec import load_study

    study = load_study(study_path)
    with cluster_client(None, workers, processes=processes) as client:
        final = run_study(study, out, client)
    return final.computed / final.elapsed_s, final.computed


def done_rows(out: Path) -> tuple[np.ndarray, np.ndarray]:
    from labrig.twin.study_file import read_results

    with read_results(out) as data:
        return data["done"][()] == 1, data["mean_step_rad"][()]


def kill_and_resume(study_path: Path, out: Path) -> None:
    from labrig.twin.study_spec import load_study

    total = load_study(study_path).design.size
    command = [sys.executable, "-m", "labrig", "study", str(study_path), "--out", str(out)]
    child = subprocess.Popen(
        [*command, "--workers", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    while True:
        time.sleep(0.5)
        if out.exists() and int(done_rows(out)[0].sum()) >= total // 4:
            break
        if child.poll() is not None:
            raise SystemExit("the study ended before the kill")
    workers = _descendants(child.pid)
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    _end_orphans(workers)
    done_at_kill, steps_at_kill = done_rows(out)
    resumed = subprocess.run(
        [*command, "--workers", "2"], capture_output=True, text=True, check=True
    )
    done_after, steps_after = done_rows(out)
    lost = int((done_at_kill & ~done_after).sum())
    changed = int((steps_at_kill[done_at_kill] != steps_after[done_at_kill]).sum())
    print(
        f"kill -9 at {int(done_at_kill.sum())} of {total} points done; resumed: "
        f"{resumed.stdout.strip()}\n  after: {int(done_after.sum())} done, {lost} finished "
        f"points lost, {changed} finished rows changed"
    )


def _descendants(pid: int) -> list[int]:
    found = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True, check=False)
    children = [int(p) for p in found.stdout.split()]
    return children + [g for c in children for g in _descendants(c)]


def _end_orphans(pids: list[int]) -> None:
    """The killed client's worker processes (this bench started them): they stop once they
    find the scheduler gone; any left after 30 s is ended, by its id, so the next figure
    has the cores."""
    deadline = time.monotonic() + 30
    while pids and time.monotonic() < deadline:
        pids = [p for p in pids if Path(f"/proc/{p}").exists()]
        time.sleep(0.5)
    for p in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(p, signal.SIGTERM)
    if pids:
        print(f"  ({len(pids)} orphaned worker processes ended)")


def tune_times() -> None:
    from labrig.config import load_rig
    from labrig.twin.tune import tune

    held = {"amplitude_v": 100.0, "frequency_hz": 500.0, "rise_share": 0.5}
    for name, kwargs in (
        ("Fig. 10 drive held, n free", {"held": held, "waveforms": ("power",)}),
        ("all free, step", {}),
        ("all free, velocity", {"objective": "velocity"}),
    ):
        t = tune(load_rig(None), 1e-3, **kwargs)
        values = ", ".join(f"{k}={v:.4g}" for k, v in t.best.values.items())
        print(
            f"tune at 1 g, {name}: {t.elapsed_s:.1f} s, {t.evaluations} drives; "
            f"{t.best.waveform} {values}: step {t.best.step_rad * 1e6:.2f} µrad; "
            f"bound by {'; '.join(t.binding) or 'no limit'}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-values", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--tune", action="store_true")
    parser.add_argument("--no-kill", action="store_true")
    args = parser.parse_args()
    print(f"load before: {os.getloadavg()[0]:.1f} (1 min), {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        study = thinned(folder, args.n_values)
        rates: dict[str, list[float]] = {name: [] for name, *_ in CONFIGS}
        for round_ in range(args.rounds):
            for name, workers, processes in CONFIGS:
                out = folder / f"r{round_}-{workers}-{processes}.h5"
                points_s, points = rate(study, out, workers, processes)
                rates[name].append(points_s)
                print(f"round {round_ + 1}, {name}: {points} points, {points_s:.0f} points/s")
                out.unlink()
        median = {name: statistics.median(r) for name, r in rates.items()}
        one, two = median["1 process"], median["2 processes"]
        print(
            f"median points/s: 1 process {one:.0f}, 2 processes {two:.0f} (scaling efficiency "
            f"{two / (2 * one):.0%}), 2 threads {median['2 threads']:.0f}; "
            f"10^5 points would take {1e5 / one:.0f} s on 1, {1e5 / two:.0f} s on 2 workers"
        )
        if not args.no_kill:
            kill_and_resume(study, folder / "killed.h5")
    if args.tune:
        tune_times()
    print(f"load after: {os.getloadavg()[0]:.1f} (1 min)")


if __name__ == "__main__":
    main()
