"""Stateful sample-by-sample filters of the simulated signal chain, compiled with numba.

Both carry their state across blocks (a float passed in and returned), so a stream split
into any blocks gives the same output. Their loops are in `sim_backend.kernels` (numba,
imported on first use, not at import), where the simulated bench fuses them with the rest
of its chain.
"""

from __future__ import annotations

import math

import numpy as np


class OnePoleLowPass:
    """First-order low-pass with a -3 dB corner at ``corner_hz``, sampled at ``rate_hz``."""

    def __init__(self, corner_hz: float, rate_hz: float, initial: float = 0.0) -> None:
        # exact discretisation of dy/dt = (x - y) * 2*pi*fc over one sample
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * corner_hz / rate_hz)
        self.level = initial

    def __call__(self, x: np.ndarray) -> np.ndarray:
        from sim_backend import kernels  # numba: imported on first use

        out = np.empty_like(x)
        self.level = kernels.one_pole(x, self.alpha, self.level, out)
        return out


class SlewLimiter:
    """Follows its input moving at most ``max_slew_per_s`` (units of the input per second)."""

    def __init__(self, max_slew_per_s: float, rate_hz: float, initial: float = 0.0) -> None:
        self.max_step = max_slew_per_s / rate_hz
        self.level = initial
        self.limited_samples = 0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        from sim_backend import kernels  # numba: imported on first use

        out = np.empty_like(x)
        self.level, limited = kernels.slew(x, self.max_step, self.level, out)
        self.limited_samples += limited
        return out


class SecondOrderLowPass:
    """A resonance at ``resonance_hz`` with damping ratio ``damping`` (bilinear transform,
    pre-warped at the resonance), unity gain at DC; starts at rest at ``initial``."""

    def __init__(
        self, resonance_hz: float, damping: float, rate_hz: float, initial: float = 0.0
    ) -> None:
        w0 = 2.0 * math.pi * resonance_hz / rate_hz
        alpha = math.sin(w0) * damping  # sin(w0) / (2Q) with Q = 1 / (2 damping)
        cos_w0, a0 = math.cos(w0), 1.0 + math.sin(w0) * damping
        self.b = np.array([(1 - cos_w0) / 2, 1 - cos_w0, (1 - cos_w0) / 2]) / a0
        self.a = np.array([1.0, -2 * cos_w0 / a0, (1 - alpha) / a0])
        # steady state at `initial`: y = x = initial in the transposed form
        self.state = np.array([initial * (1 - self.b[0]), initial * (self.b[2] - self.a[2])])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float64)
        from sim_backend import kernels  # numba: imported on first use

        out = np.empty_like(x)
        kernels.biquad(x, self.b, self.a, self.state, out)
        return out
