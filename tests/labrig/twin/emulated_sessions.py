"""Recordings through the real drivers: `labrig run` on a copy of configs/bench-emulated.toml
(NI AO over gRPC, the capaNCDT's analog output on an NI AI card, the MX200's lines) against
`labrig emulate`, one emulator session per load.

The emulated bench's physics is fixed for its life, as a weight on a real bench is hung by
hand: each load is its own emulator, whose rig holds the hidden physics and that load in its
[sim.physics]. `labrig run` gets a rig with the same devices whose [sim.physics] holds only
what the bench's user states (``stated``), and a sequence with the load in its [physics]: the
operator's prompt to hang it is answered with Enter, as at the bench. Every session is
appended to one file. Used by tests/labrig/twin/test_identify_emulated.py and
bench/bench_identify.py --emulated.
"""

from __future__ import annotations

import contextlib
import io
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

from labrig.cli.main import main
from tests.labrig.emulation import emulating, rig_text

# the paper's power drive (Fig. 10) but its frequency, which a sweep may vary
DRIVE = """[drive]
waveform = "power"
amplitude_v = 100.0
frequency_hz = 500.0
rise_s = 1e-3
return_s = 20e-6
"""


def record(
    folder: Path,
    world: Mapping[str, float],
    stated: Mapping[str, float],
    loads_kg: Sequence[float],
    sweep: str,
    cycles: int,
) -> Path:
    """Every load's session of ``sweep`` (a [sweep] table's TOML) appended to one file."""
    out = folder / "emulated.h5"
    for i, load_kg in enumerate(loads_kg):
        session = folder / f"session-{i}"
        session.mkdir()
        devices = rig_text("bench-emulated.toml", session)  # its own free ports
        bench = session / "world.toml"
        bench.write_text(devices + _physics({**world, "load_kg": load_kg}), encoding="utf-8")
        rig = session / "rig.toml"
        rig.write_text(devices + _physics(stated), encoding="utf-8")
        sequence = session / "sequence.toml"
        fixed = f"[run]\ncycles = {cycles}\n[physics]\nload_kg = {load_kg!r}\n"
        sequence.write_text(DRIVE + fixed + sweep, encoding="utf-8")
        argv = ["run", str(sequence), "--rig", str(rig), "--out", str(out)]
        with emulating(bench), _operator_presses_enter():
            code = main([*argv, "--append"] if i else argv)
        if code != 0:
            raise AssertionError(f"labrig run at {load_kg * 1e3:g} g exited {code}")
    return out


def _physics(values: Mapping[str, float]) -> str:
    lines = "".join(f"{k} = {v!r}\n" for k, v in values.items())
    return f"\n[sim.physics]\n{lines}" if values else ""


@contextlib.contextmanager
def _operator_presses_enter() -> Iterator[None]:
    """Standard input as an operator who confirms each prompt (labrig run's ask_at_terminal:
    "Set load_kg to ... on the bench, then press Enter")."""
    before, sys.stdin = sys.stdin, io.StringIO("\n" * 8)
    try:
        yield
    finally:
        sys.stdin = before
