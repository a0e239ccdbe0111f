"""Throughput of the stick/slip integrator at 1 MS/s, and the same model on scipy's solve_ivp.

Run: .venv/bin/python bench/bench_integrator.py
Prints figures only; nothing here asserts on wall time.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np
import scipy

sys.path.insert(0, str(Path(__file__).resolve().parent))
from solve_ivp_baseline import simulate_angle_rad

from labrig.waveforms import PowerDrive
from sim_backend.physics import PRESETS, FrictionParams, Rotor

RATE_HZ = 1e6
SECONDS = 10.0  # of drive per timed run
RUNS = 7
BASELINE_CYCLES = 10


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return (
        f"{cpu}, {os.cpu_count()} logical CPUs, {platform.system()} {platform.release()}; "
        f"Python {platform.python_version()}, numpy {np.__version__}, numba "
        f"{numba.__version__}, scipy {scipy.__version__}"
    )


def median_s(run: Callable[[], object], runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def steps_rad(angle_rad: np.ndarray, period_samples: int) -> np.ndarray:
    return np.diff(np.concatenate([[0.0], angle_rad[period_samples - 1 :: period_samples]]))


def bench_integrator(params: FrictionParams, drive: PowerDrive, label: str) -> float:
    cycles = round(SECONDS * drive.frequency_hz)
    x_m = drive.samples(RATE_HZ, cycles) * params.stroke_m_per_v
    Rotor(params, RATE_HZ).advance(x_m[:10_000])  # warm-up: compile or load the cache
    rates = {}
    for events in (False, True):

        def run(events: bool = events) -> None:
            Rotor(params, RATE_HZ).advance(x_m, events=events)

        t = median_s(run, RUNS)
        rates[events] = x_m.size / t
        print(
            f"  {label}, events={events!s:5}: {rates[events] / 1e6:7.1f} M samples/s "
            f"(median of {RUNS} runs of {x_m.size / 1e6:.0f} M samples), "
            f"real-time factor {rates[events] / RATE_HZ:,.0f}x at {RATE_HZ / 1e6:g} MS/s"
        )
    return rates[False]


def bench_baseline(
    params: FrictionParams, drive: PowerDrive, label: str, integrator_rate: float
) -> None:
    x_m = drive.samples(RATE_HZ, BASELINE_CYCLES) * params.stroke_m_per_v
    n = drive.period_samples(RATE_HZ)
    ours = steps_rad(Rotor(params, RATE_HZ).advance(x_m).angle_rad, n)
    theirs = steps_rad(simulate_angle_rad(params, x_m, RATE_HZ), n)
    t = median_s(lambda: simulate_angle_rad(params, x_m, RATE_HZ), 3)
    rate = x_m.size / t
    worst = float(np.max(np.abs(theirs / ours - 1)))
    print(
        f"  {label}: solve_ivp {rate / 1e3:7.1f} k samples/s over {BASELINE_CYCLES} cycles "
        f"-> integrator is {integrator_rate / rate:,.0f}x faster; steady step "
        f"{ours[-1] * 1e6:.3f} vs {theirs[-1] * 1e6:.3f} µrad, largest step difference "
        f"{worst:.1e} ({'same' if worst < 0.01 else 'DIFFERENT'} within 1 %)"
    )


def main() -> None:
    print(f"machine: {machine()}")
    cases = [
        (PRESETS["paper"], PowerDrive(100.0, 500.0, 16, 1e-3, 20e-6), "n=16, 0 g"),
        (PRESETS["paper-1g"], PowerDrive(100.0, 500.0, 10, 1e-3, 20e-6), "n=10, 1 g"),
    ]
    print("integrator (one core):")
    rates = [bench_integrator(p, d, label) for p, d, label in cases]
    print("scipy.integrate.solve_ivp baseline, same model and drive:")
    for (p, d, label), rate in zip(cases, rates, strict=True):
        bench_baseline(p, d, label, rate)


if __name__ == "__main__":
    main()
