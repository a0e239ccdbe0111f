"""`labrig identify FILE.h5 [--runs ...] [--out PRESET.toml] [--json]`: the bench's physics
from its recordings (labrig.twin.identify, docs/twin.md)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivers.errors import ConfigError

if TYPE_CHECKING:
    from labrig.twin.identify import Identification

UNITS = {"n_m": "N m", "kg_m2": "kg m^2", "m": "m", "rad_s2": "rad/s^2"}


def register(sub: Any) -> None:
    p = sub.add_parser(
        "identify",
        help="fit the physics to recorded runs: friction torques, inertia, stroke",
        description="Fit the friction-inertial model (the simulated bench's chain) to the "
        "mean steps of recorded runs by least squares, and print the identified combinations "
        "(static and kinetic friction torque, inertia, SPA stroke) with their standard "
        "deviations. Runs at two or more loads fix the inertia; at 0 g only the ratios "
        "torque/inertia are reported, exit 2. --out writes a preset file for [sim] preset "
        "and labrig simulate --preset.",
    )
    p.add_argument("file", type=Path, help="a labrig recording, e.g. out/identify.h5")
    p.add_argument(
        "--runs",
        type=_runs,
        default=None,
        metavar="LIST",
        help="runs to fit, e.g. 1-7,9 (labrig inspect lists them); default: every run with "
        "measured cycles",
    )
    p.add_argument("--out", type=Path, default=None, help="write the identified preset here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run_identify)


MAX_RUNS = 100_000  # labrig.sequence.MAX_POINTS: no session holds more


def _runs(text: str) -> list[int]:
    numbers: list[int] = []
    try:
        for part in text.split(","):
            first, _, last = part.partition("-")
            span = range(int(first), int(last or first) + 1)
            if len(numbers) + len(span) > MAX_RUNS:  # 1-1e12 would fill the memory
                raise argparse.ArgumentTypeError(f"{text!r}: more than {MAX_RUNS} runs")
            numbers += span
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected run numbers, e.g. 1-7,9") from None
    if not numbers:
        raise argparse.ArgumentTypeError(f"{text!r}: no run in it")
    return numbers


def run_identify(args: argparse.Namespace) -> int:
    from labrig.twin.identify import identify

    if args.out is not None and args.out.suffix != ".toml":
        raise ConfigError(f"--out {args.out}: a preset file must end in .toml")
    if args.out is not None and args.out.exists():  # a rig config or sequence ends so too
        raise ConfigError(f"--out {args.out}: already exists; labrig does not overwrite it")
    ident = identify(args.file, args.runs)
    print(json.dumps(as_json(ident), indent=2) if args.json else as_text(ident))
    if not ident.inertia_identified:
        raise ConfigError(
            f"{args.file}: every run is at 0 g: the steps fix only the torques per unit inertia "
            "(and the stroke), not the inertia or the torques; record runs with a hung load"
            + (" (no preset written)" if args.out else "")
        )
    if args.out is not None:
        from labrig.twin.preset import preset_toml

        # beside it and then renamed: a kill mid-write leaves no truncated preset under its name
        part = args.out.with_name(f".{args.out.name}.part")
        try:
            part.write_text(preset_toml(ident), encoding="utf-8")
            part.replace(args.out)
        except OSError as exc:
            part.unlink(missing_ok=True)
            raise ConfigError(f"--out {args.out}: cannot write it: {exc.strerror}") from None
        print(f"preset written to {args.out}", file=sys.stderr)
    return 0


def as_json(ident: Identification) -> dict[str, Any]:
    from labrig.twin.identify import IDENTIFIED_AS

    held = [k for k in ident.base.to_dict() if k not in IDENTIFIED_AS and k != "load_kg"]
    return {
        "file": ident.file,
        "runs": list(ident.runs),
        "identified": {
            e.name: {"value": e.value, "sigma": e.sigma, "relative_sigma": e.relative}
            for e in ident.estimates
        },
        "inertia_identified": ident.inertia_identified,
        "not_identified": held,
        "held_at": {k: ident.base.to_dict()[k] for k in held},
        "covariance": {"names": list(ident.values), "matrix": ident.covariance.tolist()},
        "chi2_per_dof": ident.chi2_per_dof,
        "evaluations": ident.evaluations,
        "steps": [
            {"run": run, "measured_rad": m, "predicted_rad": p, "sigma_rad": s}
            for run, m, p, s in zip(
                ident.runs,
                ident.measured_rad.tolist(),
                ident.predicted_rad.tolist(),
                ident.sigma_rad.tolist(),
                strict=True,
            )
        ],
    }


def as_text(ident: Identification) -> str:
    lines = [f"{ident.file}: {len(ident.runs)} runs fitted, {ident.evaluations} evaluations", ""]
    lines += [f"{'identified':<40} {'value':>12} {'sigma':>10} {'rel.':>7}"]
    for e in ident.estimates:
        unit = next(u for suffix, u in UNITS.items() if e.name.endswith(suffix))
        lines.append(
            f"{e.name + ' [' + unit + ']':<40} {e.value:>12.5g} {e.sigma:>10.2g} "
            f"{e.relative * 100:>6.2f}%"
        )
    p, b = ident.params, ident.base
    relative = ident.residuals_rad / ident.measured_rad
    lines += [
        "",
        f"static_friction {p.static_friction:.4g}, kinetic_friction {p.kinetic_friction:.4g}: "
        f"only with contacts {b.contacts}, preload_n {b.preload_n:g} N, radius_m {b.radius_m:g} m "
        "taken as known (friction enters only as torques)",
        f"not identified, held at the rig's values: preload_n {b.preload_n:g} N, contacts "
        f"{b.contacts}, radius_m {b.radius_m:g} m, load_arm_m {b.arm_m:g} m, spa_resonance_hz "
        f"{b.spa_resonance_hz:g} Hz, spa_damping_ratio {b.spa_damping_ratio:g}",
        f"steps: rms residual {float((relative**2).mean() ** 0.5) * 100:.2f} % of the step, "
        f"largest {float(abs(relative).max()) * 100:.2f} % (run "
        f"{ident.runs[int(abs(relative).argmax())]}); chi2/dof {ident.chi2_per_dof:.2f}",
    ]
    return "\n".join(lines)
