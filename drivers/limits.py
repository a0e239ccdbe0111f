"""Limit checks every AnalogOutput implementation runs before it outputs anything."""

from __future__ import annotations

import numpy as np

from drivers.errors import LimitError
from drivers.types import OutputLimits, OutputSetup


def check_setup(setup: OutputSetup, limits: OutputLimits, device: str) -> None:
    """Refuse unknown channels and rates the device cannot clock."""
    unknown = [c for c in setup.channels if c not in limits.channels]
    if unknown or not setup.channels:
        raise LimitError(
            f"{device}: unknown channel(s) {unknown or '(none given)'}; "
            f"allowed: {', '.join(limits.channels)}"
        )
    if not 0 < setup.rate_hz <= limits.max_rate_hz:
        raise LimitError(
            f"{device}: sample rate {setup.rate_hz:g} Hz is outside (0, {limits.max_rate_hz:g}] Hz"
        )


def check_samples(
    samples_v: np.ndarray, channels: int, limits: OutputLimits, device: str
) -> np.ndarray:
    """Return the samples as a (channels, n) float64 array, or raise `LimitError`."""
    block = np.atleast_2d(np.asarray(samples_v, dtype=np.float64))
    if block.shape[0] != channels:
        raise LimitError(f"{device}: got {block.shape[0]} channel rows, the task has {channels}")
    if not np.all(np.isfinite(block)):
        raise LimitError(f"{device}: samples contain NaN or infinity")
    low, high = float(block.min(initial=0.0)), float(block.max(initial=0.0))
    if low < limits.min_v or high > limits.max_v:
        worst = low if low < limits.min_v else high
        raise LimitError(
            f"{device}: sample {worst:.4g} V is outside the output range "
            f"[{limits.min_v:g}, {limits.max_v:g}] V; nothing was written"
        )
    return block
