"""The fused chain (issue 17): `simulate` x real time, the simulated bench's device chain and
the bare integrator in ns per drive sample, the stages one after the other ("staged (same
kernels)") and fused interleaved in one run; then the `labrig simulate` command end to end in
fresh processes (its start-up, 8, 100 and 800 s of drive) and where it passes 100x. The staged
loops are today's `Rotor.advance`, `SpaResponse` and device stages, which the fusion rewrote onto
the same inlined kernels: the ratios are fused vs staged on those kernels, not vs the code before
the fusion.

Run: .venv/bin/python bench/bench_simulate.py [--runs N] [--command-only] [--tree DIR]
(--tree: time the `labrig simulate` command of another checkout, e.g. an older commit's
`git archive`, for a before/after; its numba cache is warmed first.)
Prints figures only (medians of N runs, wall and CPU time: CPU time is what a loaded
machine does not inflate); nothing here asserts on time.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drivers.types import OutputMode, OutputSetup  # noqa: E402
from labrig.analysis import analyse_cycles  # noqa: E402
from labrig.config import load_rig  # noqa: E402
from labrig.rig import sim_bench  # noqa: E402
from labrig.simulation import LOSS_TOLERANCE, cycle_steps, simulate, simulate_cycles  # noqa: E402
from labrig.waveforms import PowerDrive  # noqa: E402
from sim_backend.bench import SimBench  # noqa: E402
from sim_backend.devices import SimAnalogOutput, SimSensor  # noqa: E402
from sim_backend.physics import PRESETS, Rotor, phi0_rad  # noqa: E402
from sim_backend.physics.spa import SpaResponse  # noqa: E402

RATE_HZ = 1e6
DRIVE_S = 8.0  # of drive, the figure
DRIVE = PowerDrive(100.0, 500.0, 16, 1e-3, 20e-6)  # Fig. 10's best n at 0 g
CYCLES = round(DRIVE_S * DRIVE.frequency_hz)
CHAIN_S = 1.0  # of drive through the devices per timed run
BLOCK = 10_000  # samples per Rotor.advance, as the bench's 10 ms reads
STARTUP_S = 2e-3  # of drive: one cycle, the command's start-up
# (s of drive, --json) of the command end to end
COMMAND_CASES = [(d, j) for d in (STARTUP_S, DRIVE_S, 100.0, 800.0) for j in (False, True)]
STAGED = "staged (same kernels): one stage each"  # not the code before the fusion


def timed(run: Callable[[], object]) -> tuple[float, float]:
    """(wall, CPU) seconds of one call."""
    wall, cpu = time.perf_counter(), time.thread_time()
    run()
    return time.perf_counter() - wall, time.thread_time() - cpu


def staged_simulate() -> None:
    """`simulate` as the stages one after the other, each on today's (fused-era) kernels."""
    params = PRESETS["paper"]
    volts = DRIVE.samples(RATE_HZ, CYCLES)
    trajectory = Rotor(params, RATE_HZ).advance(SpaResponse(params, RATE_HZ)(volts))
    analyse_cycles(
        trajectory.angle_rad,
        RATE_HZ,
        period_samples=DRIVE.period_samples(RATE_HZ),
        rise_samples=round(DRIVE.rise_s * RATE_HZ),
        stuck=trajectory.stuck,
        lag_samples=1,
        loss_tolerance_rad=LOSS_TOLERANCE * phi0_rad(params, DRIVE.amplitude_v),
    )


def staged_chain(bench: SimBench) -> Callable[[np.ndarray], np.ndarray]:
    """The bench's chain staged: each device over the block in turn, on the same kernels."""

    def chain(daq_v: np.ndarray) -> np.ndarray:
        spa_v = bench.amp.output(daq_v)
        angle_rad = bench.rotor.advance(bench.spa(spa_v)).angle_rad
        bench.spa_v = float(spa_v[-1])
        return bench.sensor.front_end(angle_rad)

    return chain


def device_chain(fused: bool) -> tuple[float, float]:
    """(wall, CPU) ns per drive sample of the simulated devices run as `labrig run` does:
    the NI-6733 continuous task fed once, the capaNCDT read in 10 ms blocks (DAQ hold,
    amplifier, SPA, rotor, sensor sampling, noise and quantisation)."""
    drive = PowerDrive(100.0, 500.0, 10.0, 1e-3, 20e-6)
    spa_v = drive.samples(RATE_HZ, round(CHAIN_S * drive.frequency_hz))
    bench = sim_bench(load_rig(None))
    if not fused:
        bench._chain = staged_chain(bench)  # type: ignore[assignment,method-assign]
    output, sensor = SimAnalogOutput(bench), SimSensor(bench, "capaNCDT")
    output.configure(OutputSetup(("ao0",), RATE_HZ, OutputMode.CONTINUOUS))
    output.write(spa_v / 20.0)
    sensor.start()
    output.start()

    def reads() -> None:
        while output.samples_generated < spa_v.size - 20_000:
            sensor.read(1.0)

    wall, cpu = timed(reads)
    samples = output.samples_generated
    return wall / samples * 1e9, cpu / samples * 1e9


def bare_integrator() -> tuple[float, float]:
    params = PRESETS["paper"]
    x_m = DRIVE.samples(RATE_HZ, round(CHAIN_S * DRIVE.frequency_hz)) * params.stroke_m_per_v
    rotor = Rotor(params, RATE_HZ)

    def blocks() -> None:
        for i in range(0, x_m.size, BLOCK):
            rotor.advance(x_m[i : i + BLOCK])

    wall, cpu = timed(blocks)
    return wall / x_m.size * 1e9, cpu / x_m.size * 1e9


# the command as `labrig` runs it, then its own peak memory on stderr: VmHWM [kB], which
# exec resets (ru_maxrss keeps the forking parent's peak)
_COMMAND = (
    "import pathlib, sys; from labrig.cli.main import main; code = main(sys.argv[1:]); "
    "status = pathlib.Path('/proc/self/status').read_text().split('VmHWM:')[1]; "
    "print(status.split()[0], file=sys.stderr); sys.exit(code)"
)


def command(cycles: int, as_json: bool, tree: Path = ROOT) -> tuple[float, float, float]:
    """`labrig simulate --n 16 --cycles N [--json]` in a fresh process, its output to
    /dev/null: (wall s, CPU s, peak RSS MiB); start-up and numba's cache load included."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    args = ["simulate", "--n", "16", "--cycles", str(cycles), *(["--json"] if as_json else [])]
    done = subprocess.run(
        [sys.executable, "-c", _COMMAND, *args],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tree,  # `python -c` imports labrig from there
    )
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    return wall, cpu, int(done.stderr.split()[-1]) / 1024


def median_pair(pairs: Sequence[tuple[float, ...]], i: int) -> float:
    return statistics.median(p[i] for p in pairs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--command-only", action="store_true", help="only the command's figures")
    parser.add_argument("--tree", type=Path, default=ROOT, help="the checkout whose command")
    args = parser.parse_args()
    runs = args.runs
    if args.command_only:
        command(1, False, args.tree)  # its numba cache warm
        print(f"load before: {os.getloadavg()[0]:.1f} (1 min), {os.cpu_count()} logical CPUs")
        print_commands(time_commands(runs, args.tree))
        print(f"load after: {os.getloadavg()[0]:.1f} (1 min)")
        return
    params = PRESETS["paper"]
    cases: dict[str, Callable[[], object]] = {
        STAGED: staged_simulate,
        "fused: simulate (trajectory kept)": lambda: simulate(params, DRIVE, RATE_HZ, CYCLES),
        "fused: simulate_cycles (streamed)": lambda: list(
            simulate_cycles(params, DRIVE, RATE_HZ, CYCLES)
        ),
        "fused: cycle_steps": lambda: cycle_steps(params, DRIVE, RATE_HZ, CYCLES),
    }
    for case in cases.values():  # numba caches loaded, imports done
        timed(case)
    device_chain(True), device_chain(False), bare_integrator()
    print(f"load before: {os.getloadavg()[0]:.1f} (1 min), {os.cpu_count()} logical CPUs")

    simulate_times: dict[str, list[tuple[float, float]]] = {name: [] for name in cases}
    chain: dict[bool, list[tuple[float, float]]] = {False: [], True: []}
    bare: list[tuple[float, float]] = []
    for _ in range(runs):  # interleaved, so the load falls on all alike
        for name, case in cases.items():
            simulate_times[name].append(timed(case))
        for is_fused in (False, True):
            chain[is_fused].append(device_chain(is_fused))
        bare.append(bare_integrator())
    commands = time_commands(max(3, runs // 2), ROOT)
    print(f"load after: {os.getloadavg()[0]:.1f} (1 min)")

    print(
        f"\nsimulate, n = 16 at 0 g, {DRIVE_S:g} s of drive at {RATE_HZ / 1e6:g} MS/s "
        f"({CYCLES} cycles, {CYCLES * DRIVE.period_samples(RATE_HZ) / 1e6:g} M samples), "
        f"median of {runs}:"
    )
    base_wall = median_pair(simulate_times[STAGED], 0)
    base_cpu = median_pair(simulate_times[STAGED], 1)
    for name, pairs in simulate_times.items():
        wall, cpu = median_pair(pairs, 0), median_pair(pairs, 1)
        print(
            f"  {name:38} wall {wall * 1e3:7.1f} ms = {DRIVE_S / wall:6.1f}x real time; "
            f"CPU {cpu * 1e3:7.1f} ms = {DRIVE_S / cpu:6.1f}x real time "
            f"(x{base_wall / wall:.1f} / x{base_cpu / cpu:.1f} on staged)"
        )
    print(f"\nns per drive sample, median of {runs} (wall / CPU):")
    staged = (median_pair(chain[False], 0), median_pair(chain[False], 1))
    fused = (median_pair(chain[True], 0), median_pair(chain[True], 1))
    rotor = (median_pair(bare, 0), median_pair(bare, 1))
    print(f"  device chain, staged (same kernels): {staged[0]:6.1f} / {staged[1]:6.1f}")
    print(
        f"  device chain, fused:                 {fused[0]:6.1f} / {fused[1]:6.1f}  "
        f"(x{staged[0] / fused[0]:.1f} / x{staged[1] / fused[1]:.1f} faster)"
    )
    print(
        f"  bare integrator (Rotor.advance):     {rotor[0]:6.1f} / {rotor[1]:6.1f}  "
        f"(the fused chain costs x{fused[0] / rotor[0]:.1f} / x{fused[1] / rotor[1]:.1f} of it)"
    )
    print_commands(commands)


Timings = dict[tuple[float, bool], list[tuple[float, float, float]]]


def time_commands(runs: int, tree: Path) -> Timings:
    """`command` for each of `COMMAND_CASES`, ``runs`` rounds, interleaved."""
    commands: Timings = {case: [] for case in COMMAND_CASES}
    for _ in range(runs):
        for drive_s, as_json in COMMAND_CASES:
            cycles = round(drive_s * DRIVE.frequency_hz)
            commands[drive_s, as_json].append(command(cycles, as_json, tree))
    return commands


def print_commands(commands: Timings) -> None:
    """The command end to end, and where it passes 100x real time: its start-up (the run of
    one cycle) plus the cost per second of drive of the longest run, in CPU time."""
    repeats = len(next(iter(commands.values())))
    print(
        "\nlabrig simulate command end to end: `labrig simulate --n 16 --cycles N [--json]` in "
        f"a fresh process, output to /dev/null, start-up included, median of {repeats}:"
    )
    for (drive_s, as_json), results in commands.items():
        wall, cpu = median_pair(results, 0), median_pair(results, 1)
        cycles = round(drive_s * DRIVE.frequency_hz)
        peak = max(r[2] for r in results)
        print(
            f"  {drive_s:5g} s of drive ({cycles:6} cycles), {'--json' if as_json else 'table '}: "
            f"wall {wall:5.2f} s = {drive_s / wall:6.1f}x real time, CPU {cpu:5.2f} s = "
            f"{drive_s / cpu:6.1f}x; peak RSS {peak:.0f} MiB"
        )
    longest = max(drive_s for drive_s, _ in commands)
    for as_json in (False, True):
        start_s = median_pair(commands[STARTUP_S, as_json], 1)
        per_s = (median_pair(commands[longest, as_json], 1) - start_s) / (longest - STARTUP_S)
        passes = (
            f"passes 100x real time from {start_s / (0.01 - per_s):.0f} s of drive"
            if per_s < 0.01
            else "never passes 100x real time"
        )
        print(
            f"  {'--json' if as_json else 'table '}: CPU start-up {start_s:.2f} s + "
            f"{per_s * 1e3:.2f} ms per s of drive ({1 / per_s:.0f}x real time after start-up): "
            f"{passes}"
        )


if __name__ == "__main__":
    main()
