"""What a voltage amplifier into a capacitive piezo load does to a waveform.

A pure function, shared by the real MX200 driver (for preflight) and the simulated one (to
shape its output), so the prediction and the simulation cannot drift apart.
"""

from __future__ import annotations

import numpy as np

from drivers.types import AmplifierPrediction, AmplifierSpec


def predict(spec: AmplifierSpec, input_v: np.ndarray, rate_hz: float) -> AmplifierPrediction:
    """Gain, clipping to the output range, then the current limit's slew limit.

    ``input_v`` is one channel at ``rate_hz``; it is treated as periodic (the last sample is
    followed by the first), which is what a regenerated buffer does and what a run that
    starts and ends at 0 V amounts to.
    """
    ideal_v = spec.gain_v_per_v * np.asarray(input_v, dtype=np.float64)
    slew_v_per_s = np.diff(ideal_v, append=ideal_v[:1]) * rate_hz
    peak_slew = float(np.max(np.abs(slew_v_per_s))) if ideal_v.size else 0.0
    rms_slew = float(np.sqrt(np.mean(slew_v_per_s**2))) if ideal_v.size else 0.0

    clipped_v = np.clip(ideal_v, spec.output_min_v, spec.output_max_v)
    clipped = int(np.count_nonzero(clipped_v != ideal_v))
    output_v, limited = _slew_limit(clipped_v, spec.slew_limit_v_per_s / rate_hz)
    return AmplifierPrediction(
        output_v=output_v,
        clipped_samples=clipped,
        slew_limited_samples=limited,
        peak_slew_v_per_s=peak_slew,
        peak_current_a=spec.load_capacitance_f * peak_slew,
        rms_current_a=spec.load_capacitance_f * rms_slew,
    )


def _slew_limit(target_v: np.ndarray, max_step_v: float) -> tuple[np.ndarray, int]:
    """Follow ``target_v`` moving at most ``max_step_v`` per sample; count limited samples."""
    steps = np.diff(target_v, prepend=target_v[:1])
    if target_v.size == 0 or np.max(np.abs(steps)) <= max_step_v:
        return target_v.copy(), 0
    out = np.empty_like(target_v)
    level = float(target_v[0])
    limited = 0
    for i, want in enumerate(target_v.tolist()):
        step = want - level
        if abs(step) > max_step_v:
            step = max_step_v if step > 0 else -max_step_v
            limited += 1
        level += step
        out[i] = level
    return out, limited
