"""Sequence files of the paper's power drive (Fig. 10: 100 V, 500 Hz, T1 = 1 ms, Δt1 = 20 µs)
over a grid of loads and base numbers, as tests write them."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def power_sweep(
    cycles: int, loads_kg: Sequence[float], ns: Sequence[float], rig: Path | None = None
) -> str:
    """The sequence's TOML text; ``rig`` named in it when given."""
    named = f'rig = "{rig.as_posix()}"\n' if rig is not None else ""
    return (
        f"{named}[drive]\n"
        'waveform = "power"\n'
        "amplitude_v = 100.0\nfrequency_hz = 500.0\nrise_s = 1e-3\nreturn_s = 20e-6\n"
        f"[run]\ncycles = {cycles}\n"
        f'[sweep]\nmode = "grid"\nload_kg = {list(loads_kg)}\nn = {list(ns)}\n'
    )
