"""`labrig replay`: a simulated run comes back step for step; a preset gives the model's view."""

from __future__ import annotations

from pathlib import Path

import pytest

import labrig.recording
from labrig.cli.main import main
from labrig.replay import replay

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
