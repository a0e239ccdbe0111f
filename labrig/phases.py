"""A named span of a run's time: a move's phases (locate, coarse, fine, hold, park), as the
positioner reports them and its record (`labrig.recording.positioner`) holds them.

Light on purpose (no h5py): `labrig.positioning` reports phases without loading the recorder.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PhaseSpan:
    """One phase, on the run's drive timebase (t = 0 at the AO start trigger), s."""

    name: str
    start_s: float
    end_s: float
