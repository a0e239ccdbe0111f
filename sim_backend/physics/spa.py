"""The shear piezo actuator: tangential displacement for the voltage across it.

Displacement is `stroke_m_per_v` × volts, through the SPA's own resonance (a second-order
low-pass, `spa_resonance_hz`, `spa_damping_ratio`). Besides being real, the resonance keeps
the rigid Coulomb contact from reacting to the DAQ's 16-bit code steps, each of which would
otherwise be an acceleration spike of ~7e3 rad/s² at 1 MS/s (docs/physics.md).
Before the resonance, the piezo's own hysteresis and creep (`piezo_faults`), off by default.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim_backend.filters import SecondOrderLowPass
from sim_backend.physics.params import FrictionParams
from sim_backend.physics.piezo_faults import PiezoFaults


class SpaResponse:
    """Stateful across blocks: feed volts block by block, get metres."""

    def __init__(
        self,
        params: FrictionParams,
        rate_hz: float,
        initial_v: float = 0.0,
        continues: SpaResponse | None = None,
    ) -> None:
        """At rest at ``initial_v``; ``continues``: the SPA this one replaces (new physics
        of the same plates), whose hysteresis and creep history it keeps when they are the
        same, so a change of load between runs does not jump the stroke."""
        self._m_per_v = params.stroke_m_per_v
        self.params: FrictionParams = params
        self.faults: PiezoFaults = (
            continues.faults
            if continues is not None and _fault_params(continues.params) == _fault_params(params)
            else PiezoFaults(params, rate_hz, initial_v)
        )
        self._filter = (
            SecondOrderLowPass(
                params.spa_resonance_hz, params.spa_damping_ratio, rate_hz, initial_v
            )
            if params.spa_resonance_hz > 0
            else None
        )
        f = self._filter
        no_taps = (False, 0.0, 0.0, 0.0, 0.0, 0.0)
        taps = (True, *f.b.tolist(), *f.a[1:].tolist()) if f is not None else no_taps
        faults = self.faults.kernel_args() if self.faults.active else None
        # this SPA as `sim_backend.kernels.spa_sample` takes it: the faults' `kernel_args`
        # (None while off), resonance on, its taps b0, b1, b2, a1, a2, stroke [m/V]; and
        # the resonance's two delay values (a throwaway pair without it). The fused loops
        # update the state arrays in both in place.
        self.kernel_args: tuple[Any, ...] = (faults, *taps, self._m_per_v)
        self.resonance_state: np.ndarray = f.state if f is not None else np.zeros(2)

    def __call__(self, volts: np.ndarray) -> np.ndarray:
        stroke_v = self.faults(volts)
        shaped = self._filter(stroke_v) if self._filter is not None else stroke_v
        return shaped * self._m_per_v


def _fault_params(params: FrictionParams) -> tuple[float, ...]:
    return (
        params.spa_creep_fraction_per_decade,
        params.spa_hysteresis_fraction,
        params.stroke_ref_v,
    )
