"""`labrig simulate`: one run of the bare physics (no devices) and its step analysis.

The cycles are printed as they are computed (`simulation.simulate_blocks`), so a run of any
length takes constant memory; the summary follows them. The rows are formatted a block at a
time, one %-format per block, not a json.dumps or an f-string per cycle: a long run's output
cost as much as its physics that way.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING, Any

from drivers.errors import ConfigError
from labrig.waveforms import DEFAULT_WAVEFORM, DIRECTION, WAVEFORMS, Waveform
from labrig.waveforms import parameters as waveform_parameters

if TYPE_CHECKING:
    from labrig.analysis import StepSummary
    from labrig.simulation import CycleBlock
    from sim_backend.physics import FrictionParams


def register(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate the rotor under one drive and print its steps",
        description="Run the friction-inertial physics (no devices, no noise) under a "
        "saw-tooth or power-function drive and analyse every cycle.",
    )
    # the drive's options are the waveform registry's parameters, defaults and all
    p.add_argument("--waveform", choices=tuple(WAVEFORMS), default=DEFAULT_WAVEFORM)
    for param in waveform_parameters():
        default = param.default if param.is_word else f"{float(param.default):g} {param.unit}"
        shapes = [name for name, shape in WAVEFORMS.items() if param in shape.parameters]
        p.add_argument(
            "--" + param.name.replace("_", "-"),
            **({"choices": param.choices} if param.is_word else {"type": float}),
            default=None,
            help=f"{param.label}"
            + (f" ({', '.join(shapes)})" if param is not DIRECTION else "")
            + f"; default {str(default).strip()}",
        )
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
    from labrig.simulation import simulate_blocks

    overrides = dict(_parse_setting(item) for item in args.set)
    if args.load_g is not None:
        overrides["load_kg"] = args.load_g * 1e-3
    if args.preload_n is not None:
        overrides["preload_n"] = args.preload_n
    params = physics_params(args.preset, overrides)
    drive = _drive(args)
    blocks = simulate_blocks(params, drive, args.rate_hz, args.cycles)
    run = Run(params, drive, args.rate_hz, args.cycles)
    lines = json_lines(run, blocks) if args.json else table_lines(run, blocks)
    sys.stdout.writelines(line + "\n" for line in lines)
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


def _drive(args: argparse.Namespace) -> Waveform:
    """The drive the options ask for; a parameter the waveform does not take is refused
    (it would be silently ignored)."""
    shape = WAVEFORMS[args.waveform]
    given = {
        p.name: getattr(args, p.name)
        for p in waveform_parameters()
        if getattr(args, p.name) is not None
    }
    own = {p.name for p in (*shape.parameters, DIRECTION)}
    stray = [name for name in given if name not in own]
    if stray:
        takes = ", ".join("--" + name.replace("_", "-") for name in sorted(own))
        raise ConfigError(
            f"--{stray[0].replace('_', '-')} is not a parameter of the {args.waveform} "
            f"waveform; it takes {takes}"
        )
    from labrig.sequence import DriveSpec

    return DriveSpec(args.waveform, **given).build()


def _shape_parameters(drive: Waveform) -> dict[str, Any]:
    """The waveform's name and its own parameters, as built."""
    name, shape = next((n, s) for n, s in WAVEFORMS.items() if isinstance(drive, s))
    return {"waveform": name} | {p.name: getattr(drive, p.name) for p in shape.parameters}


class Run:
    """What the output says of the run besides its cycles; `summary` once they are through."""

    def __init__(
        self, params: FrictionParams, drive: Waveform, rate_hz: float, cycles: int
    ) -> None:
        from labrig.analysis.steps import StepStats

        self.params, self.drive, self.rate_hz, self.cycles = params, drive, rate_hz, cycles
        self.stats = StepStats()

    def counted(self, blocks: Iterable[CycleBlock]) -> Iterator[CycleBlock]:
        for block in blocks:
            self.stats = self.stats.extended(block.step_rad.tolist(), block.mode_counts)
            yield block

    @property
    def summary(self) -> StepSummary:
        from labrig.analysis import StepSummary

        period = self.drive.period_samples(self.rate_hz)
        return StepSummary.running(self.stats, self.rate_hz / period)


def json_lines(run: Run, blocks: Iterable[CycleBlock]) -> Iterator[str]:
    """One JSON object, indented as json.dumps(indent=2) would, its cycles first (a block
    of them as it comes), then the summary and the parameters."""
    yield '{\n  "cycles": ['
    rows_text = None  # each block is written when the next one comes, with its comma
    for block in run.counted(blocks):
        if not len(block):
            continue
        if rows_text is not None:
            yield rows_text + ","
        rows_text = _json_rows(block)
    if rows_text is not None:
        yield rows_text
    summary, drive = run.summary, run.drive
    params: dict[str, Any] = run.params.to_dict()
    params |= _shape_parameters(drive) | {
        "rise_s": drive.rise_s,
        "rest_from_s": drive.rest_from_s,
        "direction": drive.direction,
        "rate_hz": run.rate_hz,
    }
    rest = {
        "mean_step_rad": summary.mean_step_rad,
        "std_step_rad": summary.std_step_rad,
        "mean_velocity_rad_s": summary.mean_velocity_rad_s,
        "mode": summary.mode,
        "params": params,
    }
    yield "  ],\n" + "\n".join(json.dumps(rest, indent=2).splitlines()[1:])


# one cycle as json.dumps(row, indent=2) writes it at depth 2, its floats as repr writes
# them (json's float text); the mode's text already quoted
_JSON_ROW = (
    '    {\n      "index": %d,\n      "step_rad": %r,\n      "overshoot_rad": %r,\n'
    '      "loss_rad": %r,\n      "mode": %s\n    }'
)
_TABLE_ROW = "%5d  %10.2f  %14.2f  %10.2f  %s"  # a cycle: index, step, overshoot, loss [µrad]


def _rows(template: str, join: str, block: CycleBlock, scale: float, modes: Any) -> str:
    """The block's cycles in one %-format: ``template`` per cycle, of its index, step,
    overshoot and loss × ``scale`` and ``modes[mode index]``, joined by ``join``."""
    columns = (block.step_rad, block.overshoot_rad, block.loss_rad)
    index = range(block.first, block.first + len(block))
    floats = ((c * scale).tolist() for c in columns)
    texts = [modes[m] for m in block.mode_index.tolist()]
    values = [v for row in zip(index, *floats, texts, strict=True) for v in row]
    return join.join([template] * len(block)) % tuple(values)


def _json_rows(block: CycleBlock) -> str:
    import numpy as np

    from labrig.analysis.steps import MODES

    text = _rows(_JSON_ROW, ",\n", block, 1.0, [json.dumps(m) for m in MODES])
    columns = (block.step_rad, block.overshoot_rad, block.loss_rad)
    if not all(np.isfinite(c).all() for c in columns):  # as json.dumps spells them
        # values only (after a key's colon): a quoted mode name is never touched
        text = text.replace(": nan", ": NaN").replace(": inf", ": Infinity")
        text = text.replace(": -inf", ": -Infinity")
    return text


def table_lines(run: Run, blocks: Iterable[CycleBlock]) -> Iterator[str]:
    """The table of cycles, a block of lines as it comes, then the summary line."""
    from labrig.analysis.steps import MODES
    from sim_backend.physics import critical_n, phi0_rad

    drive, p = run.drive, run.params
    own = _shape_parameters(drive)
    shape = WAVEFORMS[own.pop("waveform")]
    described = ", ".join(p.text(own[p.name]) for p in shape.parameters)
    yield (
        f"{shape.label}: {described}, {drive.direction}; "
        f"load {p.load_kg * 1e3:g} g, preload {p.preload_n:g} N; "
        f"{run.cycles} cycles at {run.rate_hz:g} S/s"
    )
    yield ""
    yield f"{'cycle':>5}  {'step µrad':>10}  {'overshoot µrad':>14}  {'loss µrad':>10}  mode"
    for block in run.counted(blocks):
        if len(block):
            yield _rows(_TABLE_ROW, "\n", block, 1e6, MODES)
    summary = run.summary
    yield ""
    yield (
        f"mean step {summary.mean_step_rad * 1e6:.2f} µrad (ideal φ0 "
        f"{phi0_rad(p, drive.amplitude_v) * 1e6:.2f} µrad), "
        f"velocity {summary.mean_velocity_rad_s * 1e3:.2f} mrad/s, mode {summary.mode}; "
        f"critical n* = {critical_n(p, drive.amplitude_v, drive.rise_s):.2f}"
    )
