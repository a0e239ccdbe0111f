"""The piezo's own faults: hysteresis and creep of the shear plates, between volts and stroke.

Both act on the voltage before the SPA's resonance (`sim_backend.physics.spa`), as a voltage
"equivalent" whose stroke is `stroke_m_per_v` per volt; both are off (0) in the paper preset.

* Hysteresis, a Prandtl–Ishlinskii model: a linear part plus `PLAY_OPERATORS` play (backlash)
  operators with thresholds spread evenly over (0, V_ref/2], V_ref = `stroke_ref_v`.
  `spa_hysteresis_fraction` h is the widest gap between the rising and the falling branch of
  the periodic 0 ↔ V_ref loop (at V_ref/2), as a fraction of that loop's stroke, which stays
  `stroke_m` (the calibration). A small loop is narrower, as on piezos ("around 2 %
  small-signal, widening to 10–15 % under large-signal conditions, the highest in shear
  actuators": PI, piezo tutorial, "Hysteresis (open-loop piezo operation)").
* Creep, logarithmic: after a voltage change ΔV the stroke goes on moving by
  `spa_creep_fraction_per_decade` γ of ΔV's stroke per decade of time, from 0.1 s to 10⁴ s
  (PI's ΔL(t) ≈ ΔL(0.1 s)·(1 + γ·lg(t / 0.1 s)), "γ on the order of 0.01 to 0.02": PI piezo
  tutorial, "Creep / drift (open-loop piezo operation)"). Made linear and stateful as one
  first-order relaxation per decade, time constants 0.1 s … 10⁴ s, each adding γ at its
  decade: the sum of (1 − e^(−t/τ_j)) over decades grows by one per decade of t.

Typical values of a PZT shear plate: γ = 0.01–0.02, h = 0.10–0.15 (the sources above).
A fault model starts at rest at its first voltage (no history: output = input there).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim_backend.physics.params import FrictionParams

PLAY_OPERATORS = 16  # enough that the loop's kinks (one per threshold) are each small
CREEP_FROM_S, CREEP_DECADES = 0.1, 5  # relaxation times 0.1 s, 1 s, …, 10⁴ s


def play_weight_fraction(hysteresis_fraction: float) -> float:
    """The share a of the play operators, for the gap h of the periodic 0 ↔ V_ref loop.

    An operator of threshold r on that loop spans V_ref − 2r, and at V_ref/2 opens a gap of
    2r (r ≤ V_ref/4) or V_ref − 2r (beyond); with r uniform on (0, V_ref/2] the gap is
    a·V_ref/4 and the stroke (1 − a/2)·V_ref, so h = (a/4)/(1 − a/2), a = 4h/(1 + 2h)."""
    return 4 * hysteresis_fraction / (1 + 2 * hysteresis_fraction)


class PiezoFaults:
    """Volts in, volts-equivalent of stroke out, stateful across blocks (any split gives the
    same output)."""

    def __init__(self, params: FrictionParams, rate_hz: float, initial_v: float = 0.0) -> None:
        a = play_weight_fraction(params.spa_hysteresis_fraction)
        ref_v = params.stroke_ref_v
        self._thresholds = (np.arange(PLAY_OPERATORS) + 0.5) / PLAY_OPERATORS * ref_v / 2
        self._play = np.full(PLAY_OPERATORS, float(initial_v))
        self._linear, self._play_weight = 1.0 - a, a / PLAY_OPERATORS
        self._gain = 1.0 / (1.0 - a / 2)  # the 0 ↔ V_ref loop's stroke stays the calibrated one
        taus_s = CREEP_FROM_S * 10.0 ** np.arange(CREEP_DECADES)
        self._creep_alpha = 1.0 - np.exp(-1.0 / (rate_hz * taus_s))
        self._creep = np.full(CREEP_DECADES, float(initial_v))
        self._creep_gain = params.spa_creep_fraction_per_decade
        self._rest_v = float(initial_v)
        self.active = a > 0 or self._creep_gain > 0

    def kernel_args(self) -> tuple[Any, ...]:
        """What `sim_backend.kernels.faults_sample` takes after the volts (the state arrays
        among them, updated in place)."""
        return (
            self._thresholds,
            self._play,
            self._linear,
            self._play_weight,
            self._creep_alpha,
            self._creep,
            self._creep_gain,
            self._gain,
            self._rest_v,
        )

    def __call__(self, volts: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(volts, dtype=np.float64)
        if not self.active:
            return x
        from sim_backend import kernels  # numba: imported on first use

        out = np.empty_like(x)
        kernels.faults(x, self.kernel_args(), out)
        return out
