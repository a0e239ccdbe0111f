"""`labrig run configs/sequences/paper-fig10.toml`: wall time, peak memory, and what the
simulated bench costs over the bare physics (targets: < 30 s, < 1 GiB, bench <= 2x).

Three figures, each the median of RUNS:
1. the whole command in a fresh process (start-up, numba cache load, recording included),
   with its peak resident memory;
2. the engine on the simulated bench without recording, in-process and warm;
3. the bare physics (`labrig.simulation.simulate`: SPA response + integrator + analysis) for
   the same points and the same number of drive samples, in-process and warm.
"""

from __future__ import annotations

import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIG10 = ROOT / "configs" / "sequences" / "paper-fig10.toml"
RUNS = 3


def command_run() -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "labrig", "run", str(FIG10), "--out", f"{tmp}/fig10.h5"],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        seconds = time.perf_counter() - start
    peak_mib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return seconds, peak_mib


def engine_and_bare() -> tuple[float, float, int]:
    from labrig.config import load_rig
    from labrig.config.resolve import physics_params
    from labrig.engine import Engine
    from labrig.rig import build_rig
    from labrig.sequence import load_sequence
    from labrig.simulation import simulate

    sequence = load_sequence(FIG10)
    rig = build_rig(load_rig(None))
    start = time.perf_counter()
    Engine(rig, sequence).run()
    engine_s = time.perf_counter() - start
    ticks = rig.bench.tick  # type: ignore[attr-defined]
    start = time.perf_counter()
    per_point = ticks // len(sequence.points())
    for point in sequence.points():
        drive = point.drive.build()
        cycles = max(1, per_point // drive.period_samples(1e6))
        simulate(physics_params("paper", point.physics), drive, 1e6, cycles)
    return engine_s, time.perf_counter() - start, ticks


def chain_vs_integrator() -> tuple[float, float]:
    """Seconds per million drive samples: the whole simulated chain (DAQ quantisation,
    amplifier, SPA, rotor, sensor) driven through its devices, and the bare `Rotor`."""
    from drivers.types import OutputMode, OutputSetup
    from labrig.config import load_rig
    from labrig.rig import sim_bench
    from labrig.waveforms import PowerDrive
    from sim_backend.devices import SimAnalogOutput, SimSensor
    from sim_backend.physics import FrictionParams, Rotor

    spa_v = PowerDrive(100.0, 500.0, 10.0, 1e-3, 20e-6).samples(1e6, 500)  # 1 s
    bench = sim_bench(load_rig(None))
    output, sensor = SimAnalogOutput(bench), SimSensor(bench, "capaNCDT")
    output.configure(OutputSetup(("ao0",), 1e6, OutputMode.CONTINUOUS))
    output.write(spa_v / 20.0)
    sensor.start()
    output.start()
    start = time.perf_counter()
    while output.samples_generated < spa_v.size - 20_000:
        sensor.read(1.0)
    chain_s = (time.perf_counter() - start) / (output.samples_generated / 1e6)
    rotor, x_m = Rotor(FrictionParams(), 1e6), spa_v * 2.34e-9
    start = time.perf_counter()
    for i in range(0, x_m.size, 10_000):
        rotor.advance(x_m[i : i + 10_000])
    return chain_s, time.perf_counter() - start


def main() -> None:
    engine_and_bare()  # warm: numba caches, imports
    commands = [command_run() for _ in range(RUNS)]
    inproc = [engine_and_bare() for _ in range(RUNS)]
    wall = statistics.median(c[0] for c in commands)
    peak = max(c[1] for c in commands)
    engine_s = statistics.median(r[0] for r in inproc)
    bare_s = statistics.median(r[1] for r in inproc)
    ticks = inproc[0][2]
    chains = [chain_vs_integrator() for _ in range(RUNS)]
    chain_s = statistics.median(c[0] for c in chains)
    rotor_s = statistics.median(c[1] for c in chains)
    print(f"machine: {platform.node()} {platform.machine()}, python {platform.python_version()}")
    print(
        f"labrig run paper-fig10 (72 points x 20 cycles, recording): median {wall:.2f} s "
        f"over {RUNS} runs, peak RSS {peak:.0f} MiB"
    )
    print(
        f"engine on the simulated bench, no recording: {engine_s:.2f} s for {ticks / 1e6:.1f} M "
        f"drive samples ({engine_s / ticks * 1e9:.0f} ns/sample)"
    )
    print(
        f"bare physics, same points and samples:      {bare_s:.2f} s "
        f"({bare_s / ticks * 1e9:.0f} ns/sample)"
    )
    print(f"engine on the simulated bench / bare physics: {engine_s / bare_s:.2f}x")
    print(
        f"simulated chain through its devices: {chain_s * 1e3:.1f} ns/sample; bare integrator "
        f"{rotor_s * 1e3:.1f} ns/sample: the bench adds {chain_s / rotor_s:.1f}x"
    )


if __name__ == "__main__":
    main()
