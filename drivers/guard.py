"""A guard around any AnalogOutput: no write may take the SPAs outside their limits.

The preflight in labrig.rig refuses a whole waveform with advice before a run; this guard is
the last line below every caller (CLI, GUI, scripts): each block written is checked, with the
sample before it, against the amplifier's output range and current-limited slew and the SPA
voltage limits, and refused with `LimitError` before anything is output. Only a config change
(which is recorded with every run) moves these limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivers.errors import LimitError
from drivers.interfaces import AnalogOutput
from drivers.types import AmplifierSpec, DeviceInfo, OutputLimits, OutputSetup


@dataclass(frozen=True)
class SpaLimits:
    min_v: float
    max_v: float


class GuardedOutput(AnalogOutput):
    """``inner`` with every write checked at the SPA through ``amplifier`` on ``drive_channels``."""

    def __init__(
        self,
        inner: AnalogOutput,
        amplifier: AmplifierSpec,
        spa: SpaLimits,
        drive_channels: tuple[str, ...],
    ) -> None:
        self.inner, self.amplifier, self.spa = inner, amplifier, spa
        self.drive_channels = drive_channels
        self._rows: list[int] = []  # rows of a written block that drive the amplifier
        self._last_spa_v: np.ndarray | None = None  # per drive row, for the slew across blocks
        self._rate_hz = 0.0

    @property
    def info(self) -> DeviceInfo:
        return self.inner.info

    @property
    def limits(self) -> OutputLimits:
        return self.inner.limits

    @property
    def samples_generated(self) -> int:
        return self.inner.samples_generated

    def configure(self, setup: OutputSetup) -> None:
        self.inner.configure(setup)
        self._rows = [i for i, c in enumerate(setup.channels) if c in self.drive_channels]
        self._rate_hz = setup.rate_hz

    def write(self, samples_v: np.ndarray) -> None:
        block = np.atleast_2d(np.asarray(samples_v, dtype=np.float64))
        spa_v = self.amplifier.gain_v_per_v * block[self._rows]
        self._check(spa_v)
        self.inner.write(samples_v)
        if spa_v.shape[1]:
            self._last_spa_v = spa_v[:, -1]

    def _check(self, spa_v: np.ndarray) -> None:
        if not spa_v.size:
            return
        low = max(self.spa.min_v, self.amplifier.output_min_v)
        high = min(self.spa.max_v, self.amplifier.output_max_v)
        worst_low, worst_high = float(spa_v.min()), float(spa_v.max())
        if worst_low < low or worst_high > high:
            worst = worst_low if worst_low < low else worst_high
            raise LimitError(
                f"guard: {worst:.4g} V at the SPA is outside [{low:g}, {high:g}] V "
                "(SPA limits and amplifier output range); nothing was written"
            )
        before = self._last_spa_v if self._last_spa_v is not None else spa_v[:, 0]
        steps_v = np.diff(np.concatenate([before[:, None], spa_v], axis=1), axis=1)
        slew_v_per_s = float(np.max(np.abs(steps_v))) * self._rate_hz
        current_a = slew_v_per_s * self.amplifier.load_capacitance_f
        if current_a > self.amplifier.peak_current_a * (1 + 1e-9):
            raise LimitError(
                f"guard: an edge of {slew_v_per_s:.3g} V/s at the SPA needs {current_a:.3g} A "
                f"into {self.amplifier.load_capacitance_f:.3g} F, over the "
                f"{self.amplifier.peak_current_a:g} A limit; nothing was written"
            )

    def start(self) -> None:
        self.inner.start()

    def wait_until_done(self, timeout_s: float) -> None:
        self.inner.wait_until_done(timeout_s)

    def stop(self) -> None:
        self.inner.stop()

    def drive_idle(self, max_slew_v_per_s: float) -> None:
        self.inner.drive_idle(max_slew_v_per_s)
        self._last_spa_v = None  # at 0 V, whatever was written before

    def close(self) -> None:
        self.inner.close()
