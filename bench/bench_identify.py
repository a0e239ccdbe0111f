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
- with --emulated, the same 28 drives (and drives not fitted on: n 6, 10, 18 at 400 Hz) are
  recorded through the real drivers instead, against `labrig emulate` holding HIDDEN, one
  emulator session per load (tests/labrig/twin/emulated_sessions.py); it prints the
  identified combinations against the truth, the unfitted drives' prediction errors, the
  0 g-only refusal, and times identify on the fit's runs.

    .venv/bin/python bench/bench_identify.py [--repeat 5] [--strategies] [--data-resonance-hz F]
    .venv/bin/python bench/bench_identify.py --emulated [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import resource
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


def time_cli(file: Path, repeat: int, runs: list[int] | None = None) -> tuple[list[float], ...]:
    """The wall and CPU seconds (the child's user + system) of each `labrig identify`."""
    walls, cpus = [], []
    chosen = ["--runs", ",".join(map(str, runs))] if runs else []
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        command = [*LABRIG, "identify", str(file), *chosen, "--json"]
        subprocess.run(command, check=True, capture_output=True)
        walls.append(time.perf_counter() - start)
        cpus.append(_cpu_s(resource.getrusage(resource.RUSAGE_CHILDREN)) - _cpu_s(before))
    return walls, cpus


def _cpu_s(usage: resource.struct_rusage) -> float:
    return usage.ru_utime + usage.ru_stime


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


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


EMULATED_LOADS_KG = (0.0, 0.5e-3, 1.0e-3, 1.5e-3)  # identify-28's
EMULATED_FIT_NS = (3, 5, 8, 12, 16, 20, 24)  # at 500 Hz, identify-28's
EMULATED_CHECK_NS = (6, 10, 18)  # at 400 Hz: not fitted on


def emulated(folder: Path, repeat: int) -> None:
    """identify-28 recorded through the real drivers against `labrig emulate`, then fitted."""
    sys.path.insert(0, str(ROOT))  # the tests' emulator helpers
    from labrig import recording
    from labrig.twin import identify as ident
    from tests.labrig.twin.emulated_sessions import record as record_sessions

    os.environ["LABRIG_STATE_DIR"] = str(folder / "state")  # never the machine's level files
    ns = [*EMULATED_FIT_NS, *EMULATED_CHECK_NS]
    hz = [500.0] * len(EMULATED_FIT_NS) + [400.0] * len(EMULATED_CHECK_NS)
    sweep = f'[sweep]\nmode = "zip"\nn = {ns}\nfrequency_hz = {hz}\n'
    print(f"load average before recording: {_load()}")
    cpu0, wall0 = _cpu_s(resource.getrusage(resource.RUSAGE_SELF)), time.perf_counter()
    children0 = _cpu_s(resource.getrusage(resource.RUSAGE_CHILDREN))
    file = record_sessions(folder, HIDDEN, {}, EMULATED_LOADS_KG, sweep, 10)
    cpu = _cpu_s(resource.getrusage(resource.RUSAGE_SELF)) - cpu0
    emulators = _cpu_s(resource.getrusage(resource.RUSAGE_CHILDREN)) - children0
    print(
        f"recorded {len(EMULATED_LOADS_KG)} emulator sessions x {len(ns)} runs x 10 cycles in "
        f"{time.perf_counter() - wall0:.1f} s ({cpu:.1f} s CPU here, {emulators:.1f} s in the "
        f"emulators); load average after: {_load()}"
    )
    with recording.open(file) as rec:
        fit = [r.number for r in rec.runs if r.parameters["frequency_hz"] == 500.0]
        check = [r.number for r in rec.runs if r.parameters["frequency_hz"] == 400.0]
        zero = [n for n in fit if rec.run(n).sequence["physics"]["load_kg"] == 0.0]
    result = ident.identify(file, fit)
    true = truth()
    relative = result.residuals_rad / result.measured_rad
    print(
        f"identified from {len(fit)} runs: chi2/dof {result.chi2_per_dof:.2f}, largest "
        f"residual {float(abs(relative).max()) * 100:.2f} % of the step"
    )
    for e in result.estimates:
        print(
            f"  {e.name:<20} {(e.value / true[e.name] - 1) * 100:+6.2f} % "
            f"(sigma {e.relative * 100:.2f} %)"
        )
    data, _ = ident.read_runs(file, check)
    measured = np.array([r.step_rad for r in data])
    errors = (ident.predict(result.base, result.values, data) / measured - 1) * 100
    listed = ", ".join(
        f"{r.load_kg * 1e3:g} g n {r.drive.n:g}: {e:+.2f} %"  # type: ignore[attr-defined]
        for r, e in zip(data, errors, strict=True)
    )
    print(f"drives not fitted on (400 Hz), predicted vs measured: {listed}")
    command = [*LABRIG, "identify", str(file), "--runs", ",".join(map(str, zero))]
    refused = subprocess.run(command, capture_output=True, text=True)
    print(f"0 g only ({len(zero)} runs): exit {refused.returncode}: {refused.stderr.strip()}")
    report_times(file, repeat, f"{len(fit)} emulated points x 10 cycles", fit)


def report_times(file: Path, repeat: int, what: str, runs: list[int] | None = None) -> None:
    walls, cpus = time_cli(file, repeat, runs)
    print(
        f"labrig identify, {what}: median {statistics.median(walls):.1f} s (min "
        f"{min(walls):.1f}, max {max(walls):.1f}, {len(walls)} runs), CPU median "
        f"{statistics.median(cpus):.1f} s; load average after: {_load()}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--strategies", action="store_true")
    parser.add_argument("--data-resonance-hz", type=float, default=None)
    parser.add_argument("--emulated", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        if args.emulated:
            emulated(Path(folder), args.repeat)
            return
        extra = (
            {} if args.data_resonance_hz is None else {"spa_resonance_hz": args.data_resonance_hz}
        )
        file = record(Path(folder), **extra)
        print(f"load average before: {_load()}")
        if args.strategies:
            strategies(file)
        if extra:
            bias(file, args.data_resonance_hz)
        report_times(file, args.repeat, "28 points x 10 cycles")


if __name__ == "__main__":
    main()
