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
import numpy as np
import pytest
from pytestqt.qtbot import QtBot

from labrig import recording
from labrig.analysis import measured
from labrig.analysis.steps import StepStats
from labrig.cli.main import main
from labrig.gui.browser import Browser
from labrig.recording.reader import Run
from tests.labrig.paper_sequences import power_sweep

FIG10_1G_N8 = power_sweep(20, [1.0e-3], [8])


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
        assert cycles.mode == StepStats.of(cycles.cycles).mode  # the table as recorded
        decided = rec.run(1).decided_steps()
        assert decided is not None and decided.mode == run_mode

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


@pytest.fixture
def stick_run(tmp_path: Path) -> Path:
    """A file whose one run's mode only the re-analysis of its samples decides."""
    sequence, out = tmp_path / "p.toml", tmp_path / "p.h5"
    sequence.write_text(FIG10_1G_N8, encoding="utf-8")
    assert main(["run", str(sequence), "--out", str(out), "--seed", "1"]) == 0
    return out


def analyses(monkeypatch: pytest.MonkeyPatch) -> list[object]:
    """The re-analyses of a recorded run from here on (`measured.analysed`: the reader's
    only way to its mode; the engine analyses block by block, not through it)."""
    calls: list[object] = []
    real = measured.analysed

    def spy(*args: object, **kwargs: object) -> object:
        calls.append(args)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(measured, "analysed", spy)
    return calls


SAMPLES = ("displacement_m", "time_s", "status", "raw", "daq_v", "spa_v")  # a run's series


def test_the_check_before_an_append_reads_no_sample(
    stick_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`opening._check_whole`, before every --append: "Samples are not read: their chunks
    carry no checksum, and a session appended after a damaged chunk does not touch it". Here
    every chunk of the run's sensor series is zeroed (deflate refuses it: not a zlib
    stream), and the run's mode would need them: the append still goes ahead, reading no
    sample series and analysing nothing."""
    stream = "session_0001/run_0001/sensor_displacement"
    with h5py.File(stick_run, "r") as f:
        chunks = [
            f[stream][name].id.get_chunk_info(i)
            for name in ("displacement_m", "time_s", "status")
            for i in range(f[stream][name].id.get_num_chunks())
        ]
    with stick_run.open("r+b") as raw:
        for chunk in chunks:
            raw.seek(chunk.byte_offset)
            raw.write(bytes(chunk.size))
    with h5py.File(stick_run, "r") as f, pytest.raises(OSError):
        f[stream]["displacement_m"][:]  # unreadable indeed

    read: list[str] = []
    real_read = Run.read

    def spy_read(run: Run, dataset: h5py.Dataset, stop: int | None = None) -> np.ndarray:
        read.append(dataset.name)
        return real_read(run, dataset, stop)

    monkeypatch.setattr(Run, "read", spy_read)
    calls = analyses(monkeypatch)
    sequence = tmp_path / "again.toml"
    sequence.write_text(FIG10_1G_N8.replace("cycles = 20", "cycles = 2"), encoding="utf-8")
    assert main(["run", str(sequence), "--out", str(stick_run), "--append", "--seed", "1"]) == 0
    assert any(name.endswith("/steps/step_rad") for name in read)  # the check read the table
    assert [n for n in read if n.rsplit("/", 1)[-1] in SAMPLES] == []
    assert calls == []
    with recording.open(stick_run) as rec:
        assert len(rec.sessions) == 2 and rec.run(2).steps is not None


def test_the_browser_lists_and_shows_runs_without_analysing_them_again(
    stick_run: Path, qtbot: QtBot, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The browser lists a file's runs (and plots one) on the GUI thread: the table as
    recorded, not the run's mode, which would read and analyse every run's samples."""
    calls = analyses(monkeypatch)
    browser = Browser()
    qtbot.addWidget(browser)
    assert browser.open_file(stick_run)
    assert browser.runs.topLevelItemCount() == 1
    assert browser.runs.topLevelItem(0).text(3) != "—"  # type: ignore[union-attr]  # its mean step
    assert calls == []
    with recording.open(stick_run) as rec:  # the run is one the mode needs analysing for
        run = rec.run(1)
        decided = run.decided_steps()
        assert decided is not None and decided.point_mode is not None and len(calls) == 1
        again = run.decided_steps()  # decided once per Run
        assert again is not None and again.mode == decided.mode and len(calls) == 1
