"""`labrig replay`: a simulated run comes back step for step; a preset gives the model's view."""

from __future__ import annotations

from pathlib import Path

import h5py
import pytest

import labrig.recording
import labrig.replay
from labrig.analysis.steps import CycleResult, StepSummary
from labrig.cli.main import main
from labrig.replay import Replay, replay

DEMO = Path(__file__).resolve().parents[2] / "configs" / "sequences" / "demo.toml"


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay") / "demo.h5"
    assert main(["run", str(DEMO), "--out", str(out)]) == 0
    return out


def test_every_run_replays_exactly(demo_file: Path) -> None:
    with labrig.recording.open(demo_file) as recording:
        for run in recording.runs:
            result = replay(run)
            assert result.replayed.steps_rad.tolist() == result.recorded.steps_rad.tolist()
            assert [c.mode for c in result.replayed.cycles] == [
                c.mode for c in result.recorded.cycles
            ]


def test_a_preset_changes_the_physics_not_the_drive(demo_file: Path) -> None:
    with labrig.recording.open(demo_file) as recording:
        loaded = replay(recording.run(1), preset="paper-1g")  # n = 4 under 1 g
    assert loaded.physics_from == "preset paper-1g"
    assert len(loaded.replayed.cycles) == len(loaded.recorded.cycles) == 20
    assert loaded.replayed.mean_step_rad > loaded.recorded.mean_step_rad + 3e-6


def test_replay_command(demo_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(demo_file), "--run", "2"]) == 0
    out = capsys.readouterr().out
    assert "physics from the record" in out and "(difference 0 µrad)" in out
    assert main(["replay", str(demo_file), "--run", "9"]) == 2
    assert "run 9" in capsys.readouterr().err


def test_replay_leaves_the_recorded_faults_out(tmp_path: Path) -> None:
    # fault times count from when the bench was built: this window falls in run 1 of the
    # recording, but a replay's fresh bench starts at 0, where run 2 would have met it
    (tmp_path / "rig.toml").write_text(
        "[faults]\nsensor_out_of_range_at_s = 0.05\nsensor_out_of_range_s = 0.012\n",
        encoding="utf-8",
    )
    (tmp_path / "seq.toml").write_text(
        'rig = "rig.toml"\n[drive]\nfrequency_hz = 500.0\n[run]\ncycles = 50\n'
        "[sweep]\nn = [10, 16]\n",
        encoding="utf-8",
    )
    out = tmp_path / "faults.h5"
    assert main(["run", str(tmp_path / "seq.toml"), "--out", str(out)]) == 0
    with labrig.recording.open(out) as recording:
        run_1, run_2 = recording.runs
        assert len(run_1.steps.cycles) < 50 == len(run_2.steps.cycles)  # type: ignore[union-attr]
        result = replay(run_2)
    assert result.replayed.steps_rad.tolist() == result.recorded.steps_rad.tolist()


def test_replay_command_matches_cycles_by_index(
    demo_file: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def summary(indices: list[int]) -> StepSummary:
        cycles = tuple(CycleResult(i, i * 2e-3, i * 1e-6, 0.0, 0.0, "stick-slip") for i in indices)
        return StepSummary(cycles, 500.0)

    fake = Replay(summary([0, 1, 2, 3]), summary([0, 1, 3]), "the record")
    monkeypatch.setattr(labrig.replay, "replay", lambda run, preset: fake)
    assert main(["replay", str(demo_file), "--run", "1"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split() for line in out.splitlines()[1:5]}
    assert rows["3"][1:4] == ["3.000", "3.000", "0.000"]  # cycle 3 against cycle 3
    assert rows["2"][1:3] == ["2.000", "-"]
    assert "4 cycles recorded, 3 replayed: 1 only recorded, 0 only replayed" in out


def test_a_physics_parameter_this_labrig_does_not_know_is_one_line(
    demo_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A file from another labrig, whose physics has a parameter this one lacks: replay says
    so in one line (exit 2), as the reader's reanalysis does, not a TypeError."""
    other = tmp_path / "other.h5"
    other.write_bytes(demo_file.read_bytes())
    with h5py.File(other, "r+") as f:
        f["session_0001/run_0001/simulation/physics"].attrs["tomorrows_friction"] = 0.1
    assert main(["replay", str(other), "--run", "1"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "run 1" in err and "tomorrows_friction" in err
