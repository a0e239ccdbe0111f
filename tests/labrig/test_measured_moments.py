"""The measured-step analysis' per-cycle mean and variance are numpy's, bit for bit: its
thresholds (the noise floors, the drift test) and so every cycle's mode depend on them, and
`labrig.analysis.measured._mean_var` computes them without numpy's wrappers."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from labrig.analysis.measured import _mean_var

# rest-window angles: µrad-scale steps on a mrad-scale position, as the sensor sees them
ANGLES = arrays(
    np.float64,
    st.integers(1, 3000),
    elements=st.floats(-1.0, 1.0, allow_nan=False, allow_subnormal=False),
)


@given(ANGLES)
@example(np.full(7, 0.1))  # a constant window: a variance of exactly 0
@example(np.array([1e-3]))  # one sample
def test_mean_and_variance_are_numpys_bit_for_bit(x: np.ndarray) -> None:
    mean, var = _mean_var(x)
    assert mean == float(x.mean()) and var == float(x.var())
    assert float(np.sqrt(var)) == float(x.std())


def test_a_sensor_window_of_noise_on_an_offset() -> None:
    # 40 samples of 10 nrad noise on 1.2 mrad: the cancellation the two-pass variance avoids
    x = 1.2e-3 + 1e-8 * np.random.default_rng(7).standard_normal(40)
    mean, var = _mean_var(x)
    assert (mean, var) == (float(x.mean()), float(x.var()))
    assert 0.5e-16 < var < 2e-16
