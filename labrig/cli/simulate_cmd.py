"""`labrig simulate`: one run of the bare physics (no devices) and its step analysis."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

from drivers.errors import ConfigError

if TYPE_CHECKING:
    from labrig.simulation import SimulatedRun


def register(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate the rotor under one drive and print its steps",
        description="Run the friction-inertial physics (no devices, no noise) under a "
        "saw-tooth or power-function drive and analyse every cycle.",
    )
    p.add_argument("--waveform", choices=("power", "sawtooth"), default="power")
    p.add_argument("--n", type=float, default=16.0, help="base number of the power drive")
    p.add_argument("--amplitude-v", type=float, default=100.0, help="V0 at the SPA, V")
    p.add_argument("--frequency-hz", type=float, default=500.0)
    p.add_argument("--rise-s", type=float, default=1e-3, help="rise time T1, s")
    p.add_argument(
        "--return-s",
        type=float,
        default=None,
        help="return time Δt1, s (power: default 20e-6; saw-tooth: the rest of the period)",
    )
    p.add_argument("--direction", choices=("forward", "backward"), default="forward")
    p.add_argument("--load-g", type=float, default=None, help="hung load, g")
    p.add_argument("--preload-n", type=float, default=None, help="preload per contact face, N")
    p.add_argument("--cycles", type=int, default=5)
    p.add_argument("--rate-hz", type=float, default=1e6, help="drive sample rate, Hz")
    p.add_argument("--preset", default="paper", help="physics preset (default: paper)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any physics parameter, SI (repeatable), e.g. --set kinetic_friction=0.16",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    from labrig.config.resolve import physics_params
    from labrig.simulation import simulate

    overrides = dict(_parse_setting(item) for item in args.set)
    if args.load_g is not None:
        overrides["load_kg"] = args.load_g * 1e-3
    if args.preload_n is not None:
        overrides["preload_n"] = args.preload_n
    params = physics_params(args.preset, overrides)
    result = simulate(params, _drive(args), args.rate_hz, args.cycles)
    print(json.dumps(as_json(result), indent=2) if args.json else as_table(result))
    return 0


def _parse_setting(item: str) -> tuple[str, float]:
    key, sep, text = item.partition("=")
    try:
        if not sep:
            raise ValueError
        return key.strip(), float(text)
    except ValueError:
        raise ConfigError(
            f"--set {item!r}: expected KEY=NUMBER, e.g. kinetic_friction=0.16"
        ) from None


def _drive(args: argparse.Namespace) -> Any:
    from labrig.waveforms import PowerDrive, SawtoothDrive

    if args.waveform == "sawtooth":
        period_s = 1.0 / args.frequency_hz
        if args.return_s is not None and abs(args.rise_s + args.return_s - period_s) > 1e-12:
            raise ConfigError(
                f"--rise-s {args.rise_s:g} + --return-s {args.return_s:g} must equal the period "
                f"{period_s:g} s for a saw-tooth (it has no pause); give only --rise-s"
            )
        return SawtoothDrive(
            args.amplitude_v, args.frequency_hz, args.rise_s * args.frequency_hz, args.direction
        )
    return_s = 20e-6 if args.return_s is None else args.return_s
    return PowerDrive(
        args.amplitude_v, args.frequency_hz, args.n, args.rise_s, return_s, args.direction
    )


def as_json(result: SimulatedRun) -> dict[str, Any]:
    drive, summary = result.drive, result.summary
    params: dict[str, Any] = result.params.to_dict()
    params |= {
        "amplitude_v": drive.amplitude_v,
        "frequency_hz": drive.frequency_hz,
        "rise_s": drive.rise_s,
        "return_s": drive.return_s,
        "n": getattr(drive, "n", 1.0),
        "waveform": "power" if hasattr(drive, "n") else "sawtooth",
        "direction": drive.direction,
        "rate_hz": result.rate_hz,
    }
    return {
        "mean_step_rad": summary.mean_step_rad,
        "std_step_rad": summary.std_step_rad,
        "mean_velocity_rad_s": summary.mean_velocity_rad_s,
        "mode": summary.mode,
        "cycles": [
            {
                "index": c.index,
                "step_rad": c.step_rad,
                "overshoot_rad": c.overshoot_rad,
                "loss_rad": c.loss_rad,
                "mode": c.mode,
            }
            for c in summary.cycles
        ],
        "params": params,
    }


def as_table(result: SimulatedRun) -> str:
    from sim_backend.physics import critical_n, phi0_rad

    drive, summary, p = result.drive, result.summary, result.params
    shape = f"power n = {drive.n:g}" if hasattr(drive, "n") else "saw-tooth"
    lines = [
        f"{shape}, {drive.amplitude_v:g} V, {drive.frequency_hz:g} Hz, "
        f"T1 = {drive.rise_s * 1e3:g} ms, Δt1 = {drive.return_s * 1e6:g} µs, {drive.direction}; "
        f"load {p.load_kg * 1e3:g} g, preload {p.preload_n:g} N; "
        f"{len(summary.cycles)} cycles at {result.rate_hz:g} S/s",
        "",
        f"{'cycle':>5}  {'step µrad':>10}  {'overshoot µrad':>14}  {'loss µrad':>10}  mode",
    ]
    lines += [
        f"{c.index:>5}  {c.step_rad * 1e6:>10.2f}  {c.overshoot_rad * 1e6:>14.2f}  "
        f"{c.loss_rad * 1e6:>10.2f}  {c.mode}"
        for c in summary.cycles
    ]
    lines += [
        "",
        f"mean step {summary.mean_step_rad * 1e6:.2f} µrad (ideal φ0 "
        f"{phi0_rad(p, drive.amplitude_v) * 1e6:.2f} µrad), "
        f"velocity {summary.mean_velocity_rad_s * 1e3:.2f} mrad/s, mode {summary.mode}; "
        f"critical n* = {critical_n(p, drive.amplitude_v, drive.rise_s):.2f}",
    ]
    return "\n".join(lines)
