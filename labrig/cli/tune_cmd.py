"""`labrig tune --load-g G`: the best drive on the rig's twin, within the rig's preflight;
`--confirm` runs the winner and the runner-up on the rig and compares."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from labrig.twin.tune import Candidate, Tuned

# What labrig.twin.tune.Twin.value knows how to score; declared here, where argparse needs
# them, so that `labrig --help` imports no twin module (its numpy/scipy chain).
OBJECTIVES = ("velocity", "step", "step-per-charge")
HOLDS = (  # option, the search's parameter, its unit
    ("--amplitude-v", "amplitude_v", "V"),
    ("--frequency-hz", "frequency_hz", "Hz"),
    ("--n", "n", ""),
    ("--rise-share", "rise_share", ""),
)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "tune",
        help="find the drive that maximises the step, velocity or step per charge on the twin",
        description="Search waveform, amplitude, frequency, n and rise share for the drive "
        "that maximises the objective on the rig's twin (its physics preset and sim.physics, "
        "bare physics), refusing every drive the rig's preflight refuses (labrig check's "
        "limits); say which limit binds the optimum. Any of the drive's parameters can be "
        "held. --confirm runs the winner and the runner-up on the rig.",
    )
    p.add_argument("--load-g", type=float, required=True, help="hung load, g")
    p.add_argument("--objective", choices=OBJECTIVES, default="step")
    p.add_argument("--rig", type=Path, default=None, help="rig config (default: the sim rig)")
    p.add_argument("--waveform", choices=("power", "sawtooth"), default=None, help="hold it")
    for option, name, unit in HOLDS:
        shown = f", {unit}" if unit else ""
        p.add_argument(option, type=float, default=None, dest=name, help=f"hold it{shown}")
    p.add_argument("--cycles", type=int, default=20, help="cycles per candidate (default 20)")
    p.add_argument(
        "--confirm",
        action="store_true",
        help="then run the winner and the runner-up on the rig (recorded to --out) and print "
        "predicted vs measured",
    )
    p.add_argument("--out", type=Path, default=None, help="--confirm's recording")
    p.set_defaults(run=run_tune)


def run_tune(args: argparse.Namespace) -> int:
    from drivers.errors import ConfigError
    from labrig.config import load_rig
    from labrig.examples import resolve as resolve_example
    from labrig.twin.study_spec import MAX_CYCLES
    from labrig.twin.tune import tune

    if not (math.isfinite(args.load_g) and args.load_g >= 0):
        raise ConfigError(f"--load-g {args.load_g:g}: expected a load of 0 g or more")
    if not 2 <= args.cycles <= MAX_CYCLES:  # past the cap, a search that never ends
        raise ConfigError(
            f"--cycles {args.cycles}: expected 2..{MAX_CYCLES:,} (the first is not counted)"
        )
    # resolved once: the search and --confirm's runs use the same rig file (a bare name is
    # the bundled rig, which a sequence's `rig =` would look for in the working folder)
    rig = None if args.rig is None else resolve_example(args.rig, "rig")
    config = load_rig(rig)
    held = {name: getattr(args, name) for _, name, _ in HOLDS if getattr(args, name) is not None}
    waveforms = (args.waveform,) if args.waveform else ("power", "sawtooth")
    if "n" in held:  # only the power drive has an n
        if args.waveform == "sawtooth":
            raise ConfigError("--n is a parameter of the power drive, not of the saw-tooth")
        waveforms = ("power",)
    result = tune(config, args.load_g * 1e-3, args.objective, held, waveforms, args.cycles)
    print(report(result))
    if args.confirm:
        print(confirm(result, args, rig))
    return 0


def report(t: Tuned) -> str:
    lines = [
        f"tune {t.objective} at {t.load_kg * 1e3:g} g: {t.evaluations} drives tried in "
        f"{t.elapsed_s:.1f} s (free: {', '.join(t.free) or 'none'})",
        f"best:      {describe(t.best)}",
        f"           {predicted(t, t.best)}",
    ]
    if t.runner_up is not None:
        lines += [f"runner-up: {describe(t.runner_up)}", f"           {predicted(t, t.runner_up)}"]
    if t.binding:
        lines += ["bound by:  " + t.binding[0], *("           " + b for b in t.binding[1:])]
    else:
        lines.append("bound by:  no limit: an optimum of the physics inside every limit")
    return "\n".join(lines)


def predicted(t: Tuned, c: Candidate) -> str:
    step = f"step {c.step_rad * 1e6:.2f} µrad"
    if t.objective == "velocity":
        return f"{step}, velocity {c.objective * 1e3:.4g} mrad/s"
    if t.objective == "step-per-charge":
        return f"{step}, step per charge {c.objective:.4g} µrad/µC"  # rad/C = µrad/µC
    return step


def describe(c: Candidate) -> str:
    v = c.values
    text = f"{c.waveform}, {v['amplitude_v']:.4g} V, {v['frequency_hz']:.5g} Hz"
    if c.waveform == "power":
        text += f", n {v['n']:.3g}"
    return text + f", rise share {v['rise_share']:.3g}"


def confirm(t: Tuned, args: argparse.Namespace, rig: Path | None) -> str:
    """The winner and the runner-up run on the rig as `labrig run` runs them (its preflight,
    recording and safe state), and their measured steady steps against the predicted."""
    import tempfile  # here, not at the top: `labrig --help` would pay ~4 ms for it

    from drivers.errors import LabrigError
    from labrig.cli.main import EXIT_INTERRUPTED, main
    from labrig.recording import open as open_recording
    from labrig.run_state import EndedBy

    candidates = [c for c in (t.best, t.runner_up) if c is not None]
    out = args.out or Path(f"tune-{t.objective}-{t.load_kg * 1e3:g}g.h5")
    rows = []
    with tempfile.TemporaryDirectory(prefix="labrig-tune-") as folder:
        for number, c in enumerate(candidates):
            sequence = Path(folder) / f"candidate-{number}.toml"
            sequence.write_text(_sequence(c, t.load_kg, args.cycles))
            command = ["run", str(sequence), "--out", str(out)]
            if rig is not None:
                command += ["--rig", str(rig)]
            if number or out.exists():
                command.append("--append")
            before = len(_ended_by(out))
            code = main(command)
            # Ctrl-C: before any output the run exits 130; mid-run it records the run aborted
            # by it and exits 1. Either way the run is at 0 V and said so: tune is interrupted
            if code == EXIT_INTERRUPTED or (code and EndedBy.CTRL_C in _ended_by(out)[before:]):
                raise KeyboardInterrupt
            if code != 0:
                raise LabrigError(f"the run of {describe(c)} on the rig did not complete")
    with open_recording(out) as rec:
        runs = rec.runs[-len(candidates) :]
        for c, run in zip(candidates, runs, strict=True):
            steps = run.steps
            cycles = [x.step_rad for x in steps.cycles[1:]] if steps is not None else []
            rows.append((c, float(sum(cycles) / len(cycles)) if cycles else math.nan))
    lines = [
        "",
        f"confirmed on the rig ({out}):",
        "drive                                          predicted µrad  measured µrad   diff",
    ]
    for c, measured in rows:
        diff = (measured - c.step_rad) / c.step_rad * 100
        lines.append(
            f"{describe(c):46} {c.step_rad * 1e6:14.2f} {measured * 1e6:14.2f} {diff:+6.1f} %"
        )
    return "\n".join(lines)


def _sequence(c: Candidate, load_kg: float, cycles: int) -> str:
    lines = ["[drive]", f"waveform = {c.waveform!r}"]
    lines += [f"{name} = {value!r}" for name, value in c.drive.items()]
    lines += ["[run]", f"cycles = {cycles}", "[physics]", f"load_kg = {load_kg!r}"]
    return "\n".join(lines) + "\n"


def _ended_by(out: Path) -> list[str]:
    """How each run recorded in ``out`` ended (none: no file yet)."""
    from labrig.recording import open as open_recording

    if not out.exists():
        return []
    with open_recording(out) as rec:
        return [run.ended_by for run in rec.runs]
