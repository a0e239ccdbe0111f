"""The shear piezo actuator: tangential displacement for the voltage across it.

Displacement is `stroke_m_per_v` × volts, through the SPA's own resonance (a second-order
low-pass, `spa_resonance_hz`, `spa_damping_ratio`). Besides being real, the resonance keeps
the rigid Coulomb contact from reacting to the DAQ's 16-bit code steps, each of which would
otherwise be an acceleration spike of ~7e3 rad/s² at 1 MS/s (docs/physics.md).
"""

from __future__ import annotations

import numpy as np

from sim_backend.filters import SecondOrderLowPass
from sim_backend.physics.params import FrictionParams


class SpaResponse:
    """Stateful across blocks: feed volts block by block, get metres."""

    def __init__(self, params: FrictionParams, rate_hz: float, initial_v: float = 0.0) -> None:
        self._m_per_v = params.stroke_m_per_v
        self._filter = (
            SecondOrderLowPass(
                params.spa_resonance_hz, params.spa_damping_ratio, rate_hz, initial_v
            )
            if params.spa_resonance_hz > 0
            else None
        )

    def __call__(self, volts: np.ndarray) -> np.ndarray:
        shaped = self._filter(volts) if self._filter is not None else np.asarray(volts, float)
        return shaped * self._m_per_v
