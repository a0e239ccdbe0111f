"""`labrig move`'s plumbing, through the CLI's own entry point: the JSON contract, the run of
kind "move" in the file (NXpositioner names), one rotor across `move` and `where`, soft limits
refused before any output, an abort that ends at the safe state.

The closed-loop controller is labrig.positioning's (tested there); here a source of the
test's own stands in for it — N forward cycles of the planned drive, then a rest at 0 V whose
samples give the parked angle — so that what is checked is what the command does around
any controller, with numbers known in advance.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import labrig.recording
from drivers.types import SampleBlock
from labrig.cli import move_cmd
from labrig.cli.main import main
from labrig.config import load_rig
from labrig.drive_source import DriveBlock, StreamTime
from labrig.plan import PointPlan
from labrig.positioning import memory
from labrig.positioning.move import AngleWindow, MoveOutcome, MoveSpec, PhaseSpan
from labrig.rig import Rig
from labrig.where import AngleReference, HoldAndRead, mean_angle
from sim_backend.devices.amplifier import SimAmplifier

PARK_GUARD_S, PARK_WINDOW_S = 0.005, 0.025
CYCLES = 10  # the default drive (power, 100 V, n = 16) steps ~0.2 mrad on the paper bench
CONTRACT = {"file", "run", "target_rad", "final_angle_rad", "final_error_rad",
            "error_uncertainty_rad", "settle_s", "steps", "phases", "end_state"}  # fmt: skip


class StepsThenPark:
    """A stand-in for the controller: CYCLES forward cycles, then 0 V, the parked angle the
    mean of the sensor from PARK_GUARD_S after the last cycle for PARK_WINDOW_S."""

    first_v = 0.0
    cycles = CYCLES

    def __init__(self, plan: PointPlan, spec: MoveSpec, reference: AngleReference) -> None:
        self.cycle, self.spec, self.reference = plan.drive_daq_v, spec, reference
        self.unit_samples = int(self.cycle.size)
        self.cycles_left = self.cycles
        self.end_s: float | None = None
        self.park_from_s = math.nan
        self.blocks: list[SampleBlock] = []
        self.phases: list[PhaseSpan] = []

    def start(self, stream: StreamTime) -> None:
        pass

    def next_block(self, room: int, stream: StreamTime) -> DriveBlock:
        if self.cycles_left:
            periods = min(self.cycles_left, max(1, room // self.cycle.size))
            self.cycles_left -= periods
            return DriveBlock(np.tile(self.cycle, periods), "coarse")
        if self.end_s is None:
            self.phases.append(PhaseSpan("coarse", 0.0, stream.next_write_s))
            self.park_from_s = stream.next_write_s + PARK_GUARD_S
            self.end_s = self.park_from_s + PARK_WINDOW_S
        return DriveBlock(np.zeros(max(1, min(room, stream.write_ahead))), "park")

    def measured(self, block: SampleBlock, stream: StreamTime) -> None:
        self.blocks.append(block)

    def finished(self, stream: StreamTime) -> None:
        if self.end_s is not None:
            self.phases.append(PhaseSpan("park", self.phases[-1].end_s, stream.sensor_s))

    def outcome(self) -> MoveOutcome:
        parked = None
        b = self.blocks
        if self.end_s is not None and b and b[-1].t0_s + len(b[-1]) * b[-1].dt_s >= self.end_s:
            reading = mean_angle(
                self.reference,
                np.concatenate([x.time_s for x in b]),
                np.concatenate([x.displacement_m for x in b]),
                np.concatenate([x.status for x in b]),
                self.park_from_s,
                self.end_s,
            )
            parked = AngleWindow(
                reading.angle_rad, reading.uncertainty_rad, reading.from_s, reading.to_s
            )
        return MoveOutcome(
            target_rad=self.spec.target_rad,
            tolerance_rad=self.spec.tolerance_rad,
            parked=parked,
            held=None,
            held_drift_rad=math.nan,
            settle_s=self.park_from_s,
            steps=self.cycles - self.cycles_left,
            learned_step_forward_rad=math.nan,
            learned_step_backward_rad=math.nan,
            park_attempts=1,
            park_drag_rad_per_v=(math.nan, math.nan),
            phases=tuple(self.phases),
        )


def standing_in(kind: type[StepsThenPark], seen: list[StepsThenPark]) -> Any:
    """`labrig.positioning.on_rig.positioner_source`, with ``kind`` for the positioner;
    each one made is in ``seen`` too."""

    def source(
        rig: Rig, spec: MoveSpec, *, by_rad: float | None, made: list[Any]
    ) -> Callable[[PointPlan], StepsThenPark]:
        def make(plan: PointPlan) -> StepsThenPark:
            made.append(kind(plan, spec, AngleReference.of(rig.config)))
            seen.append(made[-1])
            return made[-1]

        return make

    return source


@pytest.fixture
def stand_in(monkeypatch: pytest.MonkeyPatch) -> list[StepsThenPark]:
    made: list[StepsThenPark] = []
    monkeypatch.setattr(move_cmd, "POSITIONER_SOURCE", standing_in(StepsThenPark, made))
    return made


def rig_file(tmp_path: Path) -> Path:
    """The sim rig keeping its rotor in ``tmp_path``, with a watchdog and a stall check that
    a loaded machine cannot trip (the tests' verdicts are on the drive's timebase)."""
    path = tmp_path / "rig.toml"
    path.write_text(
        f'[sim]\nrotor_state_file = "{tmp_path / "rotor.json"}"\n'
        "[safety]\nwatchdog_s = 60.0\nsensor_stall_s = 60.0\n",
        encoding="utf-8",
    )
    return path


def test_a_move_is_a_run_of_kind_move_and_where_sees_the_same_rotor(
    tmp_path: Path, stand_in: list[StepsThenPark], capsys: pytest.CaptureFixture[str]
) -> None:
    rig, out = rig_file(tmp_path), tmp_path / "move.h5"
    argv = ["move", "--to", "2e-3", "--tolerance-rad", "1e-3", "--rig", str(rig)]
    code = main([*argv, "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.err.splitlines()[-1] == "outputs at 0 V, amplifier disabled"
    shown = json.loads(captured.out)
    assert set(shown) >= CONTRACT
    assert (shown["file"], shown["run"]) == (str(out), "session_0001/run_0001")
    assert (shown["end_state"], shown["steps"], shown["target_rad"]) == ("complete", 10, 2e-3)
    assert len(stand_in) == 1
    assert [p["name"] for p in shown["phases"]] == ["coarse", "park"]
    assert 1.5e-3 < shown["final_angle_rad"] < 2.5e-3  # ten steps
    assert shown["final_error_rad"] == pytest.approx(shown["final_angle_rad"] - 2e-3)
    with labrig.recording.open(out) as recording:
        run = recording.run(1)
        assert (run.kind, run.status) == ("move", "complete")
        record = run.move
        assert record is not None
        assert (record.target_rad, record.tolerance_rad, record.steps) == (2e-3, 1e-3, 10)
        assert record.value_rad == shown["final_angle_rad"]
        assert [p.name for p in record.phases] == ["coarse", "park"]
        # any reader recomputes the final angle from the recorded samples and the window
        stream = run.streams["displacement"]
        again = mean_angle(
            AngleReference(zero_m=1e-3, radius_m=3e-3, range_m=2e-3),  # the sim rig's
            stream.time_s,
            stream.displacement_m,
            stream.status,
            record.value_from_s,
            record.value_to_s,
        )
        assert again.angle_rad == pytest.approx(record.value_rad, abs=1e-12)
    assert main(["where", "--rig", str(rig), "--json"]) == 0
    where = json.loads(capsys.readouterr().out)
    assert where["angle_rad"] == pytest.approx(shown["final_angle_rad"], abs=1e-6)


def test_a_target_beyond_the_soft_limits_is_refused_before_any_output(
    tmp_path: Path, stand_in: list[StepsThenPark], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "move.h5"
    argv = ["move", "--to", "0.01", "--max-rad", "0.005", "--rig", str(rig_file(tmp_path))]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith("labrig: error: move: target 0.01 rad is outside the soft limits")
    assert "nothing was output" in err[-1]
    assert stand_in == [] and not out.exists() and not (tmp_path / "rotor.json").exists()


def test_soft_limits_beyond_what_the_sensor_sees_are_refused(
    tmp_path: Path, stand_in: list[StepsThenPark], capsys: pytest.CaptureFixture[str]
) -> None:
    # the sim rig's sensor: 2 mm at 3 mm radius, zero mid-range: ±333 mrad
    argv = ["move", "--to", "0", "--max-rad", "0.5", "--rig", str(rig_file(tmp_path))]
    assert main([*argv, "--out", str(tmp_path / "m.h5")]) == 2
    assert "beyond what the sensor sees" in capsys.readouterr().err
    assert stand_in == []


HELP = " (see labrig move --help)"


@pytest.mark.parametrize("by", ["nan", "1", "-0.7"])
def test_a_relative_move_beyond_the_soft_limits_is_refused_before_any_output(
    tmp_path: Path, stand_in: list[StepsThenPark], capsys: pytest.CaptureFixture[str], by: str
) -> None:
    """The sim rig's sensor sees ±333 mrad: no --by of 0.667 rad or more (or NaN) can end
    within it, wherever the rotor starts; refused before the rig is built (it was refused
    once the amplifier was enabled and the rotor located)."""
    out = tmp_path / "m.h5"
    argv = ["move", "--by", by, "--rig", str(rig_file(tmp_path)), "--out", str(out)]
    if by == "nan":  # no angle at all: refused as the arguments are read, in one line
        with pytest.raises(SystemExit) as refused:
            main(argv)
        assert refused.value.code == 2
        err = capsys.readouterr().err.splitlines()
        assert err == [f"labrig move: error: argument --by: {by!r} is not an angle in rad{HELP}"]
    else:
        assert main(argv) == 2
        err = capsys.readouterr().err.splitlines()
        assert err[-1].startswith(f"labrig: error: move: --by {float(by):.9g} rad is not a move")
    assert stand_in == [] and not out.exists()


def test_a_move_interrupted_mid_way_ends_at_the_safe_state_and_says_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    class Interrupted(StepsThenPark):
        cycles = 50  # 0.1 s of drive: the Ctrl-C comes in the middle

        def measured(self, block: SampleBlock, stream: StreamTime) -> None:
            if self.blocks and self.blocks[-1].t0_s < 0.007 <= block.t0_s:  # 3 cycles out
                os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C
            super().measured(block, stream)

    monkeypatch.setattr(move_cmd, "POSITIONER_SOURCE", standing_in(Interrupted, []))
    enables = []
    enable = SimAmplifier.enable

    def counted_enable(self: SimAmplifier) -> None:
        enables.append(1)
        enable(self)

    monkeypatch.setattr(SimAmplifier, "enable", counted_enable)
    out = tmp_path / "move.h5"
    argv = ["move", "--to", "2e-3", "--rig", str(rig_file(tmp_path)), "--out", str(out)]
    code = main([*argv, "--json"])
    captured = capsys.readouterr()
    assert code == 1, captured.err
    # the operator's abort is final: the read of where the rotor rests energises nothing
    assert len(enables) == 1, "the amplifier was enabled again after the abort"
    assert captured.err.splitlines()[-1] == "outputs at 0 V, amplifier disabled"
    shown = json.loads(captured.out)
    assert (shown["end_state"], shown["ended_by"]) == ("aborted", "ctrl-c")
    assert shown["final_angle_rad"] is None  # never parked: null, not NaN (strict JSON)
    rotor = json.loads((tmp_path / "rotor.json").read_text(encoding="utf-8"))
    # the steps made until the abort: the engine reads 10 ms blocks (5 cycles) at a time
    assert 2 * 0.2e-3 < rotor["angle_rad"] < 25 * 0.2e-3
    # where the rotor rests after the release: read at 0 V, and in the file
    rest = shown["rest"]
    assert rest["run"] == "session_0002/run_0001"
    assert rest["angle_rad"] == pytest.approx(rotor["angle_rad"], abs=5 * rest["uncertainty_rad"])
    with labrig.recording.open(out) as recording:
        run = recording.run(1)
        assert (run.kind, run.status, run.ended_by) == ("move", "aborted", "ctrl-c")
        assert run.move is not None and run.move.target_rad == 2e-3
        after = recording.run(2)
        assert (after.kind, after.status) == ("move", "complete")
        assert after.move is not None and after.move.value_rad == rest["angle_rad"]
        assert [p.name for p in after.move.phases] == ["rest"]


def test_a_second_ctrl_c_ends_the_read_of_where_the_rotor_rests(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The first Ctrl-C ends the move, and the read of where the rotor rests follows it; a
    Ctrl-C during that read (at its first sensor block) ends it at 0 V: the file records it
    aborted by Ctrl-C with no angle, stderr says the rest was not read, in the command's
    "labrig: warning:" form, and the exit is the move's (1, aborted)."""

    class Interrupted(StepsThenPark):
        cycles = 50

        def measured(self, block: SampleBlock, stream: StreamTime) -> None:
            if self.blocks and self.blocks[-1].t0_s < 0.007 <= block.t0_s:
                os.kill(os.getpid(), signal.SIGINT)  # the first Ctrl-C: the move's
            super().measured(block, stream)

    measured = HoldAndRead.measured
    reads: list[SampleBlock] = []

    def interrupted_read(self: HoldAndRead, block: SampleBlock, stream: StreamTime) -> None:
        if not reads:
            os.kill(os.getpid(), signal.SIGINT)  # the second: the read's
        reads.append(block)
        measured(self, block, stream)

    monkeypatch.setattr(move_cmd, "POSITIONER_SOURCE", standing_in(Interrupted, []))
    monkeypatch.setattr(HoldAndRead, "measured", interrupted_read)
    out = tmp_path / "move.h5"
    argv = ["move", "--to", "2e-3", "--rig", str(rig_file(tmp_path)), "--out", str(out)]
    code = main([*argv, "--json"])
    captured = capsys.readouterr()
    assert code == 1, captured.err
    err = captured.err.splitlines()
    assert err[-1] == "outputs at 0 V, amplifier disabled"
    assert "labrig: warning: where the rotor rests: not read: interrupted (Ctrl-C)" in err
    shown = json.loads(captured.out)
    assert (shown["end_state"], shown["ended_by"]) == ("aborted", "ctrl-c")
    assert shown["rest"] is None
    assert len(reads) == 1  # ended at the block the Ctrl-C came in, not after its window
    with labrig.recording.open(out) as recording:
        after = recording.run(2)
        assert (after.status, after.ended_by) == ("aborted", "ctrl-c")
        assert after.move is not None and math.isnan(after.move.value_rad)


def test_what_a_move_could_not_keep_is_said_on_stderr(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The real controller; `motor.positioner_state_file` in a folder that does not exist:
    the move completes (exit 0) and one warning line says what was not kept."""
    rig = rig_file(tmp_path)
    kept = tmp_path / "no such folder" / "learned.json"
    with rig.open("a", encoding="utf-8") as f:
        f.write(f'[motor]\npositioner_state_file = "{kept.as_posix()}"\n')
    argv = ["move", "--to", "1e-3", "--rig", str(rig), "--out", str(tmp_path / "m.h5")]
    code = main(argv)
    err = capsys.readouterr().err.splitlines()
    assert code == 0, err
    (said,) = [line for line in err if "not kept" in line]
    assert said.startswith(f"labrig: warning: {kept}: what the move learned was not kept: ")


def test_a_sequence_positions_measures_and_returns(
    tmp_path: Path, stand_in: list[StepsThenPark], capsys: pytest.CaptureFixture[str]
) -> None:
    sequence = tmp_path / "around.toml"
    sequence.write_text(
        f'rig = "{rig_file(tmp_path)}"\n[run]\ncycles = 5\n[sweep]\nn = [4, 16]\n'
        "[move]\nbefore_rad = 0.002\nafter_rad = 0.0\ntolerance_rad = 0.1\n",
        encoding="utf-8",
    )
    out = tmp_path / "around.h5"
    assert main(["run", str(sequence), "--out", str(out)]) == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    assert "moved to 0.002 rad" in err and "moved to 0 rad" in err
    with labrig.recording.open(out) as recording:
        kinds = [recording.run(n).kind for n in range(1, 5)]
        assert kinds == ["move", "measure", "measure", "move"]
        before, after = recording.run(1).move, recording.run(4).move
        assert before is not None and after is not None
        assert (before.target_rad, after.target_rad) == (0.002, 0.0)
        # one reference for all: the sweep's samples read on, absolute, from the first move's
        sweep_start_m = float(
            np.nanmean(recording.run(2).streams["displacement"].displacement_m[:50])
        )
        assert (sweep_start_m - 1e-3) / 3e-3 == pytest.approx(before.value_rad, abs=5e-6)
    assert len(stand_in) == 2


def test_a_sequences_move_beyond_the_sensor_is_refused_before_any_output(
    tmp_path: Path, stand_in: list[StepsThenPark], capsys: pytest.CaptureFixture[str]
) -> None:
    sequence = tmp_path / "far.toml"
    sequence.write_text(
        f'rig = "{rig_file(tmp_path)}"\n[run]\ncycles = 5\n[move]\nafter_rad = 0.5\n',
        encoding="utf-8",
    )
    out = tmp_path / "far.h5"
    assert main(["run", str(sequence), "--out", str(out)]) == 2
    assert "target 0.5 rad is outside the soft limits" in capsys.readouterr().err
    assert not out.exists() and stand_in == []


@pytest.mark.parametrize("kept_in", ["beside the rotor", "motor.positioner_state_file"])
def test_a_second_move_starts_from_the_steps_the_first_learned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kept_in: str
) -> None:
    """Two `labrig move` commands with the real controller on one simulated bench: the
    second starts from the forward step the first learned (kept beside the rotor's state,
    or where ``motor.positioner_state_file`` says: a real bench's key), so its coarse phase
    steps at once instead of one cycle and a write-ahead (0.05 s) to measure it; the step
    it then learns is the same bench's, within 2 %."""
    rig = rig_file(tmp_path)
    kept_file = tmp_path / "rotor.json.positioner.json"
    if kept_in != "beside the rotor":
        kept_file = tmp_path / "motor" / "learned.json"
        kept_file.parent.mkdir()
        with rig.open("a", encoding="utf-8") as f:
            f.write(f'[motor]\npositioner_state_file = "{kept_file.as_posix()}"\n')
    shown = []
    for n, target in enumerate(("2e-3", "4e-3")):
        argv = ["move", "--to", target, "--rig", str(rig), "--out", str(tmp_path / f"{n}.h5")]
        code = main([*argv, "--json"])
        captured = capsys.readouterr()
        assert code == 0, captured.err
        shown.append(json.loads(captured.out))
        assert kept_file.exists()
    first, second = shown
    kept = json.loads(kept_file.read_text(encoding="utf-8"))["conditions"]
    (condition,) = kept.values()  # one drive on one load
    assert condition["step_rad"]["1"] == pytest.approx(first["learned_step_forward_rad"], rel=0.02)
    coarse = [next(p["end_s"] - p["start_s"] for p in s["phases"] if p["name"] == "coarse")
              for s in shown]  # fmt: skip
    # the first: one cycle, a write-ahead (0.05 s) to learn the step, then bursts; the
    # second: ~9 cycles (18 ms) at once, and at most one wait for their measurement (a step
    # kept from before is trusted to 5 %: their worst case may stop the tenth)
    assert coarse[0] > coarse[1] + 0.04
    assert second["learned_step_forward_rad"] == pytest.approx(
        first["learned_step_forward_rad"], rel=0.02
    )
    assert first["drive_n"] == second["drive_n"] == 16.0  # 0 g: the sequence's n suits it
    assert list(tmp_path.glob("*.positioner.json")) == ([kept_file] if kept_in[0] == "b" else [])


def test_a_real_bench_keeps_what_its_moves_learn_where_its_config_says(tmp_path: Path) -> None:
    """The real-bench template keeps nothing until `motor.positioner_state_file` names a
    file (a real rig has no simulated rotor state to keep it beside)."""
    bench = load_rig(Path(__file__).resolve().parents[2] / "configs" / "bench-ni6733.toml")
    assert not bench.uses_sim and memory.path_of(bench) is None
    kept = tmp_path / "bench.positioner.json"
    motor = dataclasses.replace(bench.motor, positioner_state_file=str(kept))
    assert memory.path_of(dataclasses.replace(bench, motor=motor)) == kept


def test_a_memory_that_does_not_read_is_refused_before_any_output(
    tmp_path: Path, stand_in: list[StepsThenPark], capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "rotor.json.positioner.json").write_text("{not json", encoding="utf-8")
    out = tmp_path / "m.h5"
    argv = ["move", "--to", "1e-3", "--rig", str(rig_file(tmp_path)), "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert "not what a positioner learned" in err[-1] and "delete it" in err[-1]
    assert stand_in == [] and not out.exists()


def test_a_rotor_that_leaves_the_sensors_range_fails_the_move_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The real controller, the sensor reporting out of range from 0.1 s (mid-coarse) for
    20 ms, as the sim sensor does for a rotor past its range (it clips and flags the reading:
    such a sample is never valid, so the soft limits, the range itself by default, could not
    see it and the rotor was driven blind until the 30 s timeout). The move fails in one
    line within a 10 ms block of the first such sample, at the safe state, and the file
    records why."""
    rig = rig_file(tmp_path)
    with rig.open("a", encoding="utf-8") as f:
        f.write("[faults]\nsensor_out_of_range_at_s = 0.1\nsensor_out_of_range_s = 0.02\n")
    out = tmp_path / "m.h5"
    code = main(["move", "--to", "4e-3", "--rig", str(rig), "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 1, captured.err
    err = captured.err.splitlines()
    assert err[-1] == "outputs at 0 V, amplifier disabled"
    (said,) = [line for line in err if "left the sensor's range" in line]
    assert "soft limits [-0.333333333, 0.333333333] rad" in said
    shown = json.loads(captured.out)
    assert (shown["end_state"], shown["ended_by"]) == ("failed", "error")
    assert shown["safe_state"]["at_zero"] and shown["safe_state"]["amplifier"] == "disabled"
    with labrig.recording.open(out) as recording:
        run = recording.run(1)
        assert (run.kind, run.status) == ("move", "failed")
        assert "left the sensor's range at t = 0.1000 s" in run.end_reason
        stream = run.streams["displacement"]
        assert stream.time_s[-1] < 0.1 + 0.02  # stopped within a block or two of it


def test_a_move_records_the_drive_the_positioner_chose_for_the_load(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """At 1.5 g the positioner drives n = 5 (the paper bench's best for that load, not the
    sequence's 16): the run's recorded drive parameters say n = 5, and the recorded drive
    trace holds whole cycles of that waveform and none of the n = 16 one."""
    from numpy.lib.stride_tricks import sliding_window_view

    from labrig.sequence import DriveSpec

    rig = rig_file(tmp_path)
    with rig.open("a", encoding="utf-8") as f:
        f.write("[sim.physics]\nload_kg = 1.5e-3\n")
    out = tmp_path / "m.h5"
    code = main(["move", "--to", "2e-3", "--rig", str(rig), "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert json.loads(captured.out)["drive_n"] == 5.0
    with labrig.recording.open(out) as recording:
        run = recording.run(1)
        parameters = {k: v for k, v in run.parameters.items() if k != "cycles"}
        assert parameters["n"] == 5.0
        session = recording.sessions[0].record
        assert session is not None and session.points["n"] == [5.0]  # the points table too
        spa_v = run.drive.spa_v("ao0")
        rate_hz = run.drive.rate_hz
    cycle_v = DriveSpec(**parameters).build().samples(rate_hz, 1)
    sixteen_v = DriveSpec(**{**parameters, "n": 16.0}).build().samples(rate_hz, 1)
    windows = sliding_window_view(spa_v, cycle_v.size)
    assert np.count_nonzero(np.abs(windows - cycle_v).max(axis=1) < 1e-9) >= 5  # its steps
    assert np.abs(windows - sixteen_v).max(axis=1).min() > 1.0
