"""Drive-and-measure runs on the simulated bench, as `labrig run` and the GUI use them."""

from __future__ import annotations

import dataclasses
import io
import json
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

import labrig.recording
from drivers.errors import LimitError
from drivers.types import HeldLevel, OutputMode, OutputSetup
from labrig.analysis.steps import CycleResult, StepSummary
from labrig.cli.main import main
from labrig.cli.run_cmd import EXIT_CHECK_BENCH, EXIT_NOT_MEASURED
from labrig.config import RigConfig, load_rig
from labrig.config.resolve import physics_params
from labrig.engine import NOT_MEASURED_REASON, Engine, PointResult, RunControl, RunListener
from labrig.output_name import default_output_path
from labrig.rig import Rig, build_rig
from labrig.run_state import EndedBy, Notice, RunEvent, RunStatus, SessionEnd
from labrig.sequence import load_sequence
from labrig.simulation import simulate
from sim_backend.devices import SimAmplifier

ROOT = Path(__file__).resolve().parents[2]
SEQUENCES = ROOT / "configs" / "sequences"


def sequence_file(tmp_path: Path, text: str, name: str = "seq.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def rig_with(**sections: dict[str, object]) -> Rig:
    config = RigConfig()
    for name, changes in sections.items():
        config = dataclasses.replace(
            config, **{name: dataclasses.replace(getattr(config, name), **changes)}
        )
    return build_rig(config)


def run_points(rig: Rig, path: Path, **kwargs: object) -> list[PointResult]:
    return Engine(rig, load_sequence(path), **kwargs).run()  # type: ignore[arg-type]


# --- the main job ----------------------------------------------------------------------------


def test_demo_runs_records_and_summarises(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo.h5"
    assert main(["run", str(SEQUENCES / "demo.toml"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "complete: 3 of 3 runs recorded in" in printed and "stick-shoot" in printed
    with labrig.recording.open(out) as recording:
        assert [r.end_state for r in recording.runs] == ["complete"] * 3
        run = recording.runs[2]
        assert run.parameters["n"] == 16
        assert len(run.steps.cycles) == 20  # type: ignore[union-attr]
        assert run.simulation is not None and run.simulation.seed == 1


def test_json_contract_and_agreement_with_the_bare_physics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Measured through DAQ, amplifier and a noisy, quantising sensor, the steps agree with
    `labrig simulate` within the sensor noise (plus <= 0.5 % for the amplifier's bandwidth)."""
    seq = sequence_file(
        tmp_path, "[run]\ncycles = 20\n[sweep]\nload_kg = [0.0, 1e-3]\nn = [2, 6, 12]\n"
    )
    assert main(["run", str(seq), "--out", str(tmp_path / "a.h5"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "complete" and out["file"].endswith("a.h5")
    assert len(out["points"]) == 6
    for point in out["points"]:
        assert set(point) >= {"params", "mean_step_rad", "mean_velocity_rad_s", "mode", "cycles"}
        assert point["cycles"] == 20
        params = physics_params("paper", {"load_kg": point["params"]["load_kg"]})
        drive = load_sequence(seq).drive
        expected = simulate(params, drive.replace(n=point["params"]["n"]).build(), 1e6, 3)
        bare = expected.summary.cycles[-1].step_rad
        noise = 4 * point["std_step_rad"] / np.sqrt(point["cycles"])
        assert abs(point["mean_step_rad"] - bare) <= noise + 0.005 * bare, point


def test_fig10_trend_from_measured_data(tmp_path: Path) -> None:
    seq = sequence_file(
        tmp_path,
        "[run]\ncycles = 10\n[sweep]\nload_kg = [0.0, 1e-3, 1.5e-3]\n"
        "n = [2, 4, 6, 8, 10, 14, 18, 22]\n",
    )
    results = run_points(build_rig(load_rig(None)), seq)
    best = {}
    for load in (0.0, 1e-3, 1.5e-3):
        steps = {
            r.plan.point.swept["n"]: r.summary.mean_step_rad
            for r in results
            if r.plan.point.swept["load_kg"] == load
        }
        best[load] = max(steps, key=steps.__getitem__)
    assert best[0.0] > best[1e-3] > best[1.5e-3]
    assert 14 <= best[0.0] <= 22 and 4 <= best[1e-3] <= 10


# --- preflight: each limit refuses before anything is output ---------------------------------

REFUSALS = {
    "DAQ range": ({}, "amplitude_v = 210.0", r"DAQ output 10\.5 V .*must be <= 10.*amplitude_v"),
    "amplifier output": (
        {"amplifier": {"output_max_v": 120.0}},
        "amplitude_v = 130.0",
        r"amplifier output 130 V .*<= 120",
    ),
    "SPA limit": ({}, "amplitude_v = 160.0", r"SPA voltage 160 V .*<= 150"),
    "DAQ resolution": ({}, "amplitude_v = 0.5", r"DAQ codes over the drive 81\.9.*>= 100"),
    # 100 V in one sample into 6 nF through 200 kHz: C·ω·100 V (amplifier_model)
    "peak current": ({}, "return_s = 1e-6", r"peak current at the steepest edge 0\.749\d A .*_s"),
    "RMS current": ({"amplifier": {"rms_current_a": 0.002}}, "", r"RMS current 0\.003.*<= 0\.002"),
    "DAQ rate": (
        {"daq": {"rate_hz": 2e6}, "sensor": {"rate_hz": 1e5}},
        "",
        r"(DAQ sample rate 2e\+06 Hz .*<= 1e\+06|rate)",
    ),
}


@pytest.mark.parametrize("limit", sorted(REFUSALS))
def test_preflight_refuses_each_limit_before_output(limit: str, tmp_path: Path) -> None:
    sections, drive_line, pattern = REFUSALS[limit]
    rig = rig_with(**sections)  # type: ignore[arg-type]
    seq = sequence_file(tmp_path, f"[drive]\n{drive_line}\n[run]\ncycles = 2\n")
    with pytest.raises(LimitError, match=pattern):
        Engine(rig, load_sequence(seq))
    assert rig.bench.ao.generated == 0 and rig.bench.tick == 0  # type: ignore[attr-defined]


def test_preflight_refusal_is_exit_2_on_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    seq = sequence_file(tmp_path, "[drive]\nreturn_s = 1e-6\n")
    assert main(["run", str(seq), "--out", str(tmp_path / "x.h5")]) == 2
    err = capsys.readouterr().err
    assert "preflight refused" in err and err.count("\n") == 1
    assert not (tmp_path / "x.h5").exists()


# --- pause, abort, faults: every exit leaves 0 V ---------------------------------------------


class After(RunListener):
    """Calls ``action`` once, when ``cycles`` cycles of the first run have been analysed."""

    def __init__(self, cycles: int, action: object) -> None:
        self.cycles, self.action, self.seen = cycles, action, 0

    def cycle_analysed(self, cycle: object) -> None:
        self.seen += 1
        if self.seen == self.cycles:
            self.action()  # type: ignore[operator]


def test_pause_and_resume_give_the_same_steps(tmp_path: Path) -> None:
    # 60 cycles: more than the engine's write-ahead (50 ms = 25 cycles), which a pause lets
    # play out before the hold begins
    seq = sequence_file(tmp_path, "[drive]\nn = 8\n[run]\ncycles = 60\n")

    class Cycles(RunListener):  # a run's summary keeps statistics; its cycles are events
        def __init__(self) -> None:
            self.cycles: list[CycleResult] = []

        def cycle_analysed(self, cycle: CycleResult) -> None:
            self.cycles.append(cycle)

    plain_run = Cycles()
    run_points(build_rig(load_rig(None)), seq, listeners=[plain_run])
    plain = StepSummary(tuple(plain_run.cycles), 500.0)
    control = RunControl()

    class Resume(RunListener):
        blocks = 0

        def sensor_block(self, block: object) -> None:
            if control.paused:
                self.blocks += 1
                if self.blocks == 5:
                    control.resume()

    resume, paused_run = Resume(), Cycles()
    listeners = [After(3, control.pause), resume, paused_run]
    result = run_points(build_rig(load_rig(None)), seq, control=control, listeners=listeners)[0]
    assert result.status == "complete" and resume.blocks == 5
    paused = StepSummary(tuple(paused_run.cycles), 500.0)
    assert paused.count == result.summary.count == len(plain.cycles) == 60
    # the pause added rest between cycles, not motion: steps agree within the sensor noise
    diff = paused.steps_rad - plain.steps_rad
    assert np.abs(diff).max() < 5 * plain.std_step_rad + 1e-6
    starts = [c.start_s for c in paused.cycles]
    gaps = np.diff(starts)
    assert gaps.max() > 0.04 and np.median(gaps) == pytest.approx(2e-3)


def test_abort_mid_run_leaves_0_v_and_an_aborted_record(tmp_path: Path) -> None:
    from labrig.run_record import RecordingListener

    seq_path = sequence_file(tmp_path, "[drive]\nn = 8\n[run]\ncycles = 50\n[sweep]\nn = [4, 8]\n")
    seq = load_sequence(seq_path)
    rig = build_rig(load_rig(None))
    control = RunControl()
    recording = RecordingListener(tmp_path / "r.h5", seq)
    results = Engine(
        rig, seq, control=control, listeners=[recording, After(10, control.abort)]
    ).run()
    recording.close()
    assert [r.status for r in results] == ["aborted"]
    bench = rig.bench
    assert bench.ao.hold_v.tolist() == [0.0] and abs(bench.spa_v) < 1e-3  # type: ignore[attr-defined]
    assert not rig.amplifier.enabled
    with labrig.recording.open(tmp_path / "r.h5") as f:
        assert [r.end_state for r in f.runs] == ["aborted", "not-run"]  # the second never ran
        drive = f.runs[0].drive
        assert drive is not None and drive.daq_v("ao0")[-1] >= 0  # the record holds the drive


def test_an_abort_before_the_run_starts_never_energises_the_spas(tmp_path: Path) -> None:
    """The GUI's Stop (or Esc, or a close) between Go and the engine's start: the session
    ends aborted at the safe state, recorded so, and the amplifier is never enabled (the
    simulated MX200 counts every time its enable input is asserted) nor anything output."""
    from labrig.run_record import RecordingListener

    seq = load_sequence(sequence_file(tmp_path, "[run]\ncycles = 5\n[sweep]\nn = [4, 8]\n"))
    rig = build_rig(load_rig(None))
    control = RunControl()
    control.abort()
    recording, seen = RecordingListener(tmp_path / "r.h5", seq), Seen()
    assert Engine(rig, seq, control=control, listeners=[recording, seen]).run() == []
    recording.close()
    bench = rig.bench
    assert bench is not None
    assert bench.amp.enables == 0 and bench.ao.generated == 0
    assert not rig.amplifier.enabled
    end = seen.end
    assert end is not None
    assert (end.status, end.ended_by, end.reason) == (
        RunStatus.ABORTED,
        EndedBy.OPERATOR,
        "aborted by the operator",
    )
    assert (end.planned, end.done) == (2, 0) and end.safe.at_zero
    with labrig.recording.open(tmp_path / "r.h5") as f:
        assert [r.end_state for r in f.runs] == ["not-run", "not-run"]
        (session,) = f.sessions
        record = session.record
        assert record is not None
        assert (record.status, record.ended_by, record.runs_done) == ("aborted", "operator", 0)
        assert record.safe_state.at_zero and record.safe_state.amplifier == "disabled"


def test_amplifier_fault_mid_run_fails_the_run_at_0_v(tmp_path: Path) -> None:
    seq = sequence_file(tmp_path, "[run]\ncycles = 30\n")
    rig = build_rig(load_rig(None))

    def trip() -> None:
        rig.bench.amp.fault = "over-current shutdown"  # type: ignore[attr-defined]

    (result,) = run_points(rig, seq, listeners=[After(5, trip)])
    assert (result.status, result.reason) == ("failed", "amplifier: over-current shutdown")
    assert rig.bench.ao.hold_v.tolist() == [0.0]  # type: ignore[attr-defined]


# --- determinism, sweeps, the operator -------------------------------------------------------


def test_same_seed_same_bytes_other_seed_other_noise(tmp_path: Path) -> None:
    files = []
    for name, seed in (("a", "7"), ("b", "7"), ("c", "8")):
        out = tmp_path / f"{name}.h5"
        assert main(["run", str(SEQUENCES / "demo.toml"), "--out", str(out), "--seed", seed]) == 0
        with labrig.recording.open(out) as f:
            files.append(f.runs[1].streams["displacement"].displacement_m.copy())
    assert np.array_equal(files[0], files[1])
    assert not np.array_equal(files[0], files[2])


def test_sweep_expansion_grid_zip_and_ranges(tmp_path: Path) -> None:
    grid = load_sequence(
        sequence_file(
            tmp_path, "[sweep]\nload_kg = [0, 1e-3]\nn = {start = 2, stop = 6, step = 2}\n"
        )
    )
    assert [p.swept for p in grid.points()] == [
        {"load_kg": load, "n": n} for load in (0.0, 1e-3) for n in (2.0, 4.0, 6.0)
    ]
    assert grid.points()[4].drive.n == 4.0 and grid.points()[4].physics == {"load_kg": 1e-3}
    zipped = load_sequence(
        sequence_file(
            tmp_path,
            '[sweep]\nmode = "zip"\nn = [2, 4]\ndirection = ["forward", "backward"]\n',
            "z.toml",
        )
    )
    assert [(p.drive.n, p.drive.direction) for p in zipped.points()] == [
        (2.0, "forward"),
        (4.0, "backward"),
    ]
    spaced = load_sequence(
        sequence_file(
            tmp_path, "[sweep]\npreload_n = {start = 0.04, stop = 0.08, num = 3}\n", "r.toml"
        )
    )
    assert [p.swept["preload_n"] for p in spaced.points()] == pytest.approx([0.04, 0.06, 0.08])
    shipped = {
        name: len(load_sequence(SEQUENCES / f"{name}.toml").points())
        for name in ("demo", "paper-fig10", "sawtooth-load", "preload")
    }
    assert shipped == {"demo": 3, "paper-fig10": 72, "sawtooth-load": 7, "preload": 28}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[sweep]\nfrequency = [1, 2]\n", "cannot sweep 'frequency'"),
        ('[sweep]\nmode = "zip"\nn = [1, 2]\nload_kg = [0]\n', "lists of one length"),
        ("[sweep]\nn = {start = 1, stop = 3}\n", "needs start, stop and num"),
        ("[run]\ncycles = 0\n", "run.cycles = 0 is out of range"),
        ("[drive]\nrise_s = 1.5e-3\nreturn_s = 0.6e-3\n", "exceeds the period"),
        ("[sweep]\nn = []\n", "no values"),
        ("[drve]\nn = 3\n", "unknown key drve; did you mean drive?"),
    ],
)
def test_bad_sequences_are_one_line_exit_2(
    text: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    seq = sequence_file(tmp_path, text)
    assert main(["run", str(seq), "--out", str(tmp_path / "x.h5")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_operator_is_asked_for_each_new_load_and_the_answer_recorded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text(
        (ROOT / "configs" / "sim.toml")
        .read_text()
        .replace("realtime = false", "realtime = false\nask_operator = true"),
        encoding="utf-8",
    )
    seq = sequence_file(tmp_path, "[run]\ncycles = 3\n[sweep]\nload_kg = [0.0, 1e-3]\nn = [4, 6]\n")
    monkeypatch.setattr("sys.stdin", io.StringIO("\n0.00098\n"))  # confirm 0 g; 0.98 g set
    out = tmp_path / "op.h5"
    assert main(["run", str(seq), "--rig", str(rig), "--out", str(out)]) == 0
    prompts = capsys.readouterr().out.count("on the bench, then press Enter")
    assert prompts == 2  # once per load, not per point
    with labrig.recording.open(out) as f:
        confirmed = [r.parameters.get("load_kg_confirmed") for r in f.runs]
    assert confirmed == [0.0, None, 0.00098, None]


# --- the level the card holds before a session, typed end states, file names -----------------


class Seen(RunListener):
    """What a user sees: events, the first drive written, how the session ended."""

    def __init__(self) -> None:
        self.events: list[object] = []
        self.first_drive: np.ndarray | None = None
        self.end: SessionEnd | None = None

    def point_started(self, *args: object) -> None:
        self.events.append("point started")

    def drive_written(self, samples_daq_v: np.ndarray) -> None:
        if self.first_drive is None:
            self.first_drive = samples_daq_v.copy()

    def event(self, event: RunEvent) -> None:
        self.events.append(event)

    def session_finished(self, end: SessionEnd) -> None:
        self.end = end


def hold(rig: Rig, volts: float) -> None:
    """Leave the DAQ holding ``volts``, as an earlier process that died while driving would
    (the driver knows it from its state file), with the amplifier off."""
    rate_hz = rig.config.daq.rate_hz
    ramp = np.linspace(0.0, volts, 1 + int(volts * rate_hz / rig.safe_slew_v_per_s))
    rig.output.configure(OutputSetup(("ao0",), rate_hz, OutputMode.FINITE, ramp.size))
    rig.output.write(ramp[None, :])
    rig.output.start()
    rig.output.wait_until_done(1.0)
    rig.output.stop()
    assert rig.output.held_levels["ao0"] == HeldLevel.exactly(volts)


def test_a_level_held_from_before_is_released_before_the_session_drives(tmp_path: Path) -> None:
    rig = build_rig(load_rig(None))
    hold(rig, 2.5)  # 50 V at the SPA once the amplifier is enabled
    seen = Seen()
    (result,) = run_points(rig, sequence_file(tmp_path, "[run]\ncycles = 5\n"), listeners=[seen])
    assert result.status is RunStatus.COMPLETE
    notice = seen.events[0]
    assert isinstance(notice, Notice)
    assert notice.text == "the DAQ holds ao0 2.5 V from before: releasing it to 0 V first"
    assert seen.events[1] == "point started"  # released before anything else
    assert seen.first_drive is not None
    step_v = rig.safe_slew_v_per_s / rig.config.daq.rate_hz
    assert abs(seen.first_drive[0, 0]) <= step_v  # the ramp in starts from 0 V, not 2.5 V
    assert seen.end is not None and seen.end.safe.at_zero


def test_an_unknown_level_is_refused_before_any_output(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A card whose level nobody knows (the last process died mid-write) is never driven:
    one line, exit 4, the last line says so, the amplifier is not enabled."""
    from sim_backend.devices import SimAnalogOutput

    unknown = {"ao0": HeldLevel.spanning(0.0, 5.0)}
    monkeypatch.setattr(SimAnalogOutput, "held_levels", property(lambda self: unknown))
    enabled: list[bool] = []
    monkeypatch.setattr(SimAmplifier, "enable", lambda self: enabled.append(True))
    out = tmp_path / "x.h5"
    assert main(["run", str(SEQUENCES / "demo.toml"), "--out", str(out)]) == EXIT_CHECK_BENCH
    captured = capsys.readouterr()
    said = "output level UNKNOWN (last known 0…5 V): check the bench"
    assert f"labrig: error: NI PCI-6733 (simulated): before the run: {said}" in captured.err
    assert captured.out.rstrip().splitlines()[-1] == f"{said}; amplifier disabled"
    assert "failed: 0 of 3 runs recorded" in captured.out
    assert not enabled


def test_a_run_that_measured_no_cycle_is_not_complete(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The sensor out of range for the whole run: it ran, it measured nothing — its own end
    state with the reason apart, and its own exit code."""
    rig = tmp_path / "rig.toml"
    text = (ROOT / "configs" / "sim.toml").read_text(encoding="utf-8")
    rig.write_text(
        text.replace("[faults]", "[faults]\nsensor_out_of_range_at_s = 0.0\n"
                     "sensor_out_of_range_s = 10.0"),
        encoding="utf-8",
    )  # fmt: skip
    (result,) = run_points(build_rig(load_rig(rig)), sequence_file(tmp_path, "[run]\ncycles = 5\n"))
    assert (result.status, result.reason) == (RunStatus.NOT_MEASURED, NOT_MEASURED_REASON)
    assert result.ended_by is EndedBy.END
    seq = sequence_file(tmp_path, "[run]\ncycles = 5\n", "five.toml")
    code = main(["run", str(seq), "--rig", str(rig), "--out", str(tmp_path / "n.h5")])
    assert code == EXIT_NOT_MEASURED
    printed = capsys.readouterr().out
    assert f"not-measured: 1 of 1 runs recorded in {tmp_path / 'n.h5'} ({NOT_MEASURED_REASON})" in (
        printed
    )
    assert printed.rstrip().splitlines()[-1] == "outputs at 0 V, amplifier disabled"


def test_default_file_names_are_unique_within_a_second(tmp_path: Path) -> None:
    now = datetime(2026, 12, 17, 18, 0, 0, 123456, tzinfo=UTC)
    first = default_output_path(tmp_path, "demo", now)
    assert first.name == "demo-20261217-180000-123456.h5"
    first.touch()
    assert default_output_path(tmp_path, "demo", now).name == "demo-20261217-180000-123456-2.h5"
    later = datetime(2026, 12, 17, 18, 0, 0, 123457, tzinfo=UTC)
    assert default_output_path(tmp_path, "demo", later) != first


def test_two_runs_in_the_same_second_write_two_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    seq = sequence_file(tmp_path, "[run]\ncycles = 2\n")
    assert main(["run", str(seq)]) == 0
    assert main(["run", str(seq)]) == 0
    assert len(list((tmp_path / "out").glob("seq-*.h5"))) == 2


def test_an_abort_between_two_runs_is_the_sessions_end(tmp_path: Path) -> None:
    """Issue 13 item 6: Ctrl-C after run 1 of 3 finished: run 1 stays complete, and the
    session's end — what the recorder stores — says aborted, by whom, 1 of 3 done, at 0 V."""
    control = RunControl()

    class AbortAfterFirst(Seen):
        def point_finished(self, result: PointResult) -> None:
            control.abort("interrupted (Ctrl-C)", EndedBy.CTRL_C)

    seen = AbortAfterFirst()
    seq = sequence_file(tmp_path, "[run]\ncycles = 3\n[sweep]\nn = [4, 6, 8]\n")
    results = run_points(build_rig(load_rig(None)), seq, control=control, listeners=[seen])
    assert [r.status for r in results] == [RunStatus.COMPLETE]
    end = seen.end
    assert end is not None
    assert (end.status, end.ended_by, end.reason) == (
        RunStatus.ABORTED,
        EndedBy.CTRL_C,
        "interrupted (Ctrl-C)",
    )
    assert (end.planned, end.done) == (3, 1) and end.safe.at_zero
