"""The file says the mode `labrig run` said: a run's mode read back from its recording.

`labrig run` decides a run's mode from the ensemble average of its cycles (the mean lag at T1
against its noise, from the rest windows' spread: docs/physics.md, "The measured mode and its
noise floor"); the file keeps each cycle's own mode. The reader analyses the recorded sensor
blocks again by the same function, so `labrig inspect --json` and `labrig export --summary`
give the run's mode, not the most frequent cycle mode. The point: Fig. 10's 1 g, n = 8 on the
simulated paper bench (seed 1), whose slip starts at ~94.5 % of the rise: most of its cycles
lag less than one cycle's noise floor ("near n*"), the 20 cycles' mean more than 3 sigma of
its own (stick-slip-shoot).
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import h5py
import pytest

from labrig import recording
from labrig.analysis.steps import StepStats
from labrig.cli.main import main

FIG10_1G_N8 = """\
[drive]
waveform = "power"
amplitude_v = 100.0
frequency_hz = 500.0
rise_s = 1e-3
return_s = 20e-6
[run]
cycles = 20
[sweep]
mode = "grid"
load_kg = [1.0e-3]
n = [8]
"""


def cli_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    capsys.readouterr()
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_run_inspect_and_export_give_the_ensembles_mode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sequence, out, summary = tmp_path / "p.toml", tmp_path / "p.h5", tmp_path / "summary.csv"
    sequence.write_text(FIG10_1G_N8, encoding="utf-8")

    ran = cli_json(capsys, "run", str(sequence), "--out", str(out), "--seed", "1", "--json")
    run_mode = ran["points"][0]["mode"]  # the engine's own summary
    assert run_mode == "stick-slip-shoot"
    with recording.open(out) as rec:  # resolved by the ensemble only: the cycles say less
        cycles = rec.run(1).steps
        assert cycles is not None and cycles.count == 20
        assert StepStats.of(cycles.cycles).mode != run_mode

    assert ran["sessions"][0]["runs"][0]["step_summary"]["mode"] == run_mode
    inspected = cli_json(capsys, "inspect", str(out), "--json")
    assert inspected["sessions"][0]["runs"][0]["step_summary"]["mode"] == run_mode
    detail = cli_json(capsys, "inspect", str(out), "--run", "1", "--json")
    assert detail["run"]["step_summary"]["mode"] == run_mode
    assert main(["export", str(out), "--summary", "--csv", str(summary)]) == 0
    with summary.open(encoding="utf-8", newline="") as f:
        (row,) = csv.DictReader(f)
    assert row["mode"] == run_mode

    # a stream damaged after the fact (here: its displacements gone): the step table still
    # reads, with its cycles' most frequent mode, the only one it can back
    damaged = tmp_path / "damaged.h5"
    shutil.copy(out, damaged)
    with h5py.File(damaged, "r+") as f:
        del f["session_0001/run_0001/sensor_displacement/displacement_m"]
    inspected = cli_json(capsys, "inspect", str(damaged), "--json")
    assert (
        inspected["sessions"][0]["runs"][0]["step_summary"]["mode"]
        == StepStats.of(cycles.cycles).mode
    )
