"""The simulated steps converge with the DAQ rate (SPA response + integrator, as simulated).

Between 250 kS/s and 2 MS/s they cannot agree to 0.5 % for the paper drive: at 250 kS/s the
20 µs return is 5 samples and the n = 16 ramp's velocity changes 6 % within its last sample,
so the samples themselves describe another drive (docs/physics.md). What must hold is
convergence: the bench's 1 MS/s within 1 %, 2 MS/s within 0.25 %, of 4 MS/s.
"""

from __future__ import annotations

import pytest

from labrig.simulation import simulate
from labrig.waveforms import PowerDrive, SawtoothDrive
from sim_backend.physics import FrictionParams

DRIVES = [PowerDrive(100.0, 500.0, n, 1e-3, 20e-6) for n in (2, 4, 8, 12, 16, 24)]
DRIVES.append(SawtoothDrive(100.0, 500.0, 0.99))


def steady_step_rad(
    params: FrictionParams, drive: PowerDrive | SawtoothDrive, rate_hz: float
) -> float:
    return simulate(params, drive, rate_hz, 3).summary.cycles[-1].step_rad


@pytest.mark.parametrize("load_kg", [0.0, 1e-3, 1.5e-3])
@pytest.mark.parametrize("drive", DRIVES, ids=lambda d: f"n={getattr(d, 'n', 'saw')}")
def test_steps_converge_with_the_daq_rate(
    load_kg: float, drive: PowerDrive | SawtoothDrive
) -> None:
    params = FrictionParams(load_kg=load_kg)
    converged = steady_step_rad(params, drive, 4e6)
    assert steady_step_rad(params, drive, 1e6) == pytest.approx(converged, rel=0.01)
    assert steady_step_rad(params, drive, 2e6) == pytest.approx(converged, rel=0.0025)
