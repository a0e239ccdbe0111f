"""How fast `labrig identify` fits a 28-point recording, and which way past the staircase works.

Records configs/sequences/identify-28.toml (4 loads x 7 n, 10 cycles) on the simulated bench
with physics the fit is not told (HIDDEN, sensor noise on), then:
- times `labrig identify FILE --json` end to end in a fresh process (imports and numba's cache
  load included), the median of --repeat runs, with the machine's load;
- with --strategies, fits the same data from the rig's preset five ways and prints the
  evaluations, the time, chi2 and each identified combination's error against the hidden
  truth: one least_squares from the preset with its default finite-difference step
  (sqrt(eps)), with 1e-3 and with the shipped `DIFF_STEP`; a Powell (derivative-free) stage
  followed by least_squares; and the shipped fit (multi-start, restarts).

- with --data-resonance-hz 80e3, the data's SPA resonates there while the fit assumes the
  rig preset's (100 kHz): the shipped fit's errors are then that assumption's bias.

    .venv/bin/python bench/bench_identify.py [--repeat 5] [--strategies] [--data-resonance-hz F]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SEQUENCE = ROOT / "configs" / "sequences" / "identify-28.toml"
HIDDEN = {
    "static_friction": 0.22,
    "kinetic_friction": 0.165,
    "inertia_kg_m2": 2.4e-9,
    "stroke_m": 2.45e-7,
}
LABRIG = [sys.executable, "-m", "labrig"]


def hidden_rig(folder: Path, extra: dict[str, float] | None = None) -> Path:
    """configs/sim.toml with the hidden physics in its [sim.physics]."""
    text = (ROOT / "configs" / "sim.toml").read_text(encoding="utf-8")
    physics = {**HIDDEN, **(extra or {})}
    lines = "".join(f"{k} = {v!r}\n" for k, v in physics.items())
    rig = folder / "hidden.toml"
    rig.write_text(text.replace("[sim.physics]", "[sim.physics]\n" + lines, 1), encoding="utf-8")
    return rig


def record(folder: Path, sequence: Path = SEQUENCE, **extra: float) -> Path:
    out = folder / f"{sequence.stem}.h5"
    command = [*LABRIG, "run", str(sequence), "--rig", str(hidden_rig(folder, extra))]
    subprocess.run([*command, "--out", str(out)], check=True, capture_output=True)
    return out


def truth() -> dict[str, float]:
    from sim_backend.physics import PRESETS

    p = PRESETS["paper"].with_values(**HIDDEN)
    return {
        "static_torque_n_m": p.static_torque_n_m,
        "kinetic_torque_n_m": p.kinetic_torque_n_m,
        "inertia_kg_m2": p.inertia_kg_m2,
        "stroke_m": p.stroke_m,
    }


def time_cli(file: Path, repeat: int) -> list[float]:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run([*LABRIG, "identify", str(file), "--json"], check=True, capture_output=True)
        times.append(time.perf_counter() - start)
    return times


def strategies(file: Path) -> None:
    from scipy.optimize import least_squares, minimize

    from labrig.twin import identify as ident

    data, config = ident.read_runs(file)
    base = ident.rig_physics(config)
    names = ident.NAMES
    start = np.log([getattr(base, n) for n in names])
    args = (names, base, data)
    true = truth()

    def report(label: str, x: np.ndarray, evaluations: int, seconds: float) -> None:
        errors = "  ".join(
            f"{n.split('_')[0]} {(v / true[n] - 1) * 100:+6.2f} %"
            for n, v in zip(names, np.exp(x), strict=True)
        )
        chi2 = float(np.sum(ident.residuals(x, *args) ** 2))
        print(f"{label:<34} {evaluations:>5} evals {seconds:6.1f} s  chi2 {chi2:7.2f}  {errors}")

    ident.residuals(start, *args)  # numba's cache load outside the timings
    for label, diff_step in (
        ("least_squares, default diff_step", None),
        ("least_squares, diff_step 1e-3", 1e-3),
        (f"least_squares, diff_step {ident.DIFF_STEP:g}", ident.DIFF_STEP),
    ):
        t0 = time.perf_counter()
        result = least_squares(ident.residuals, start, args=args, diff_step=diff_step)
        report(label, result.x, result.nfev, time.perf_counter() - t0)
    t0 = time.perf_counter()

    def chi2(x: np.ndarray) -> float:
        return float(np.sum(ident.residuals(x, *args) ** 2))

    first = minimize(chi2, start, method="Powell", options={"xtol": 1e-3, "ftol": 1e-4})
    result = least_squares(ident.residuals, first.x, args=args, diff_step=ident.DIFF_STEP)
    seconds = time.perf_counter() - t0
    report("Powell, then least_squares", result.x, first.nfev + result.nfev, seconds)
    t0 = time.perf_counter()
    shipped = ident.fit(data, base, str(file))
    x = np.log([shipped.values[n] for n in names])
    report("shipped: multi-start, restarts", x, shipped.evaluations, time.perf_counter() - t0)


def bias(file: Path, resonance_hz: float) -> None:
    from labrig.twin import identify as ident

    result = ident.identify(file)
    true = truth()
    relative = result.residuals_rad / result.measured_rad
    print(
        f"data with the SPA resonance at {resonance_hz:g} Hz, model at "
        f"{result.base.spa_resonance_hz:g} Hz: chi2/dof {result.chi2_per_dof:.2f}, largest "
        f"residual {float(abs(relative).max()) * 100:.2f} % of the step"
    )
    for e in result.estimates:
        print(
            f"  {e.name:<20} {(e.value / true[e.name] - 1) * 100:+6.2f} % "
            f"(sigma {e.relative * 100:.2f} %)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--strategies", action="store_true")
    parser.add_argument("--data-resonance-hz", type=float, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        extra = (
            {} if args.data_resonance_hz is None else {"spa_resonance_hz": args.data_resonance_hz}
        )
        file = record(Path(folder), **extra)
        print(f"load average before: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
        if args.strategies:
            strategies(file)
        if extra:
            bias(file, args.data_resonance_hz)
        times = time_cli(file, args.repeat)
        print(
            f"labrig identify, 28 points x 10 cycles: median {statistics.median(times):.1f} s "
            f"(min {min(times):.1f}, max {max(times):.1f}, {len(times)} runs); load average "
            f"after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}"
        )


if __name__ == "__main__":
    main()
