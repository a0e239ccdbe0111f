"""Files written in format 1.0 stay readable: the committed fixture, value by value."""

from __future__ import annotations

import tomllib

import numpy as np

import labrig.recording
from labrig.recording import FileState, Simulation
from tests.fixtures import make_format_v1 as v1


def test_format_v1_fixture_reads_back() -> None:
    assert v1.PATH.stat().st_size < 200_000
    with labrig.recording.open(v1.PATH) as rec:
        assert (rec.format_version, rec.state) == ("1.0", FileState.CLOSED)
        simulated, real = rec.runs
        assert (simulated.end_state, real.end_state) == ("complete", "aborted")
        assert simulated.parameters == v1.PARAMETERS
        assert simulated.operator == "fixture-operator" and simulated.git_commit == "f" * 40
        # The rig config of 2026, which later schemas may not match: text and tree agree.
        assert simulated.rig_config_toml.startswith('name = "simulated paper bench"\n')
        assert simulated.rig_config == tomllib.loads(simulated.rig_config_toml)
        assert simulated.rig_config["daq"]["rate_hz"] == 1e6
        assert simulated.sequence_text == v1.SEQUENCE_TEXT
        assert simulated.sequence == v1.SEQUENCE
        assert simulated.simulation == Simulation(1, v1.PHYSICS)
        assert simulated.steps == v1.STEPS

        drive = simulated.drive
        assert drive is not None and drive.channels == ("ao0", "ao1")
        for channel, name in enumerate(drive.channels):
            np.testing.assert_array_equal(drive.daq_v(name), v1.drive_v(channel))
            np.testing.assert_array_equal(drive.spa_v(name), v1.drive_v(channel) * 20.0)

        stream = simulated.streams["rotor"]
        assert stream.gaps == ((500, 10),)
        for got, (first, samples) in zip(stream.sample_blocks(), v1.SENSOR_BLOCKS, strict=True):
            want = v1.sensor_block(first, samples)
            assert (got.t0_s, got.dt_s, got.first_index) == (want.t0_s, want.dt_s, first)
            np.testing.assert_array_equal(got.displacement_m, want.displacement_m)
            np.testing.assert_array_equal(got.status, want.status)
            np.testing.assert_array_equal(got.raw, want.raw)

        assert real.simulation is None and real.devices == v1.DEVICES
        assert real.streams["rotor"].raw is None and real.steps is None
        assert real.rig_config["name"] == "bench"
