"""`labrig tune`: the twin's optimum drive within the rig's own preflight.

Nothing here is timed (the < 30 s of the issue is bench/bench_study.py's figure).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import labrig.dry_run
from drivers.ni_products import PCI_6733
from labrig.cli.main import main
from labrig.config import load_rig
from labrig.engine import OpenLoopSource
from labrig.plan import plan_point
from labrig.recording import open as open_recording
from labrig.sequence import DriveSpec, Point, RunSpec
from labrig.twin.points import Setting, evaluate
from labrig.twin.tune import Candidate, tune

FIG10 = {"amplitude_v": 100.0, "frequency_hz": 500.0, "rise_share": 0.5}  # T1 = 1 ms


def sweep_best(load_kg: float, cycles: int = 20) -> tuple[float, float]:
    """Fig. 10's sweep, n = 1 ... 32, on the paper preset: (best n, its steady step)."""
    fixed = {"load_kg": load_kg, "amplitude_v": 100.0, "frequency_hz": 500.0, "rise_s": 1e-3}
    setting = Setting("paper", "power", tuple(fixed.items()), cycles, 1e6)
    n = np.arange(1.0, 33.0)
    steps = evaluate(setting, ("n",), n[:, None])["mean_step_rad"]
    best = int(np.nanargmax(steps))
    return float(n[best]), float(steps[best])


def refused(config_path: Path | None, c: Candidate, load_kg: float) -> list[str]:
    """The rig's own preflight of a candidate, as labrig check plans it."""
    config = load_rig(config_path)
    point = Point(0, {}, DriveSpec(c.waveform, **c.drive), {"load_kg": load_kg})
    plan = plan_point(config, PCI_6733.ao, RunSpec(cycles=20), point, simulated=True)
    return [str(x) for x in plan.refused]


@pytest.mark.parametrize("load_g", [1.0, 0.0])
def test_with_figure_10s_drive_held_it_finds_the_sweeps_best_n_and_no_smaller_step(
    load_g: float,
) -> None:
    best_n, best_step = sweep_best(load_g * 1e-3)
    t = tune(load_rig(None), load_g * 1e-3, "step", FIG10, ("power",))
    assert t.free == ("n",)
    assert abs(t.best.values["n"] - best_n) <= 1
    assert t.best.step_rad >= best_step
    assert t.runner_up is not None and t.runner_up.objective <= t.best.objective


def test_with_the_drive_free_the_optimum_is_bound_by_the_spa_voltage(tmp_path: Path) -> None:
    """The paper rig's SPAs take 150 V at most (spa.max_v): a larger step needs more stroke,
    so the optimum sits at that limit and says so; a rig whose SPAs take 120 V finds its
    optimum at 120 V. The winner passes the rig's own preflight."""
    t = tune(load_rig(None), 1e-3, "step")
    # V0 may pass 150 V by a hair: the preflight checks the samples, and the rise's last
    # one falls short of T1 where the rise is no whole number of samples
    assert 149.0 <= t.best.values["amplitude_v"] <= 151.0
    assert any(b.startswith("SPA voltage") and "150 V" in b for b in t.binding)
    assert refused(None, t.best, 1e-3) == []
    assert t.best.step_rad > sweep_best(1e-3)[1]  # 150 V beats 100 V
    rig = tmp_path / "rig.toml"
    rig.write_text('name = "low-voltage SPAs"\n[spa]\nmax_v = 120.0\n')
    low = tune(load_rig(rig), 1e-3, "step")
    assert 119.0 <= low.best.values["amplitude_v"] <= 121.0
    assert any(b.startswith("SPA voltage") and "120 V" in b for b in low.binding)
    assert refused(rig, low.best, 1e-3) == []


def test_velocity_is_bound_by_the_amplifiers_current_or_the_spa_voltage() -> None:
    t = tune(load_rig(None), 0.0, "velocity")
    assert t.best.objective == pytest.approx(t.best.step_rad * t.best.values["frequency_hz"])
    assert t.best.values["frequency_hz"] > 500.0  # faster than Fig. 10's drive
    assert t.binding and all(
        b.startswith(("SPA voltage", "peak current", "RMS current", "sensor samples", "the search"))
        for b in t.binding
    )
    assert refused(None, t.best, 0.0) == []


def test_confirm_runs_both_on_the_simulated_rig_and_prints_predicted_vs_measured(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "confirm.h5"
    held = ["--amplitude-v", "100", "--frequency-hz", "500", "--rise-share", "0.5"]
    args = ["tune", "--load-g", "1", *held, "--waveform", "power", "--cycles", "6"]
    assert main([*args, "--confirm", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    rows = [line for line in text.splitlines() if line.startswith("power, 100 V, 500 Hz")]
    assert len(rows) == 2  # the winner and the runner-up
    for row in rows:
        predicted, measured, diff = (float(x) for x in row.split()[-4:-1])
        # the rig's devices (amplifier bandwidth, sensor noise) against the bare physics
        assert measured == pytest.approx(predicted, rel=0.06)
        assert diff == pytest.approx((measured - predicted) / predicted * 100, abs=0.1)
    from labrig.recording import open as open_recording

    with open_recording(out) as rec:
        assert [r.status for r in rec.runs] == ["complete", "complete"]


def test_confirm_runs_on_the_bundled_rig_tune_searched_when_the_rig_is_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`--rig sim` names the bundled rig (no file "sim" in the working folder): the search and
    both confirmation runs use that one file, not "<cwd>/sim"."""
    monkeypatch.chdir(tmp_path)
    held = ["--amplitude-v", "100", "--frequency-hz", "500", "--rise-share", "0.5"]
    args = ["tune", "--load-g", "1", *held, "--waveform", "power", "--cycles", "4"]
    assert main([*args, "--rig", "sim", "--confirm", "--out", "c.h5"]) == 0
    assert "confirmed on the rig" in capsys.readouterr().out
    from labrig.recording import open as open_recording

    with open_recording(tmp_path / "c.h5") as rec:
        assert [r.status for r in rec.runs] == ["complete", "complete"]
        assert all(r.rig_config["name"] == "simulated paper bench" for r in rec.runs)


@pytest.mark.parametrize("when", ["before any output", "mid-run"])
def test_ctrl_c_in_a_confirmation_run_ends_tune_as_interrupted(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    when: str,
) -> None:
    """A Ctrl-C during --confirm's `labrig run` ends it at 0 V (it exits 130 before any output,
    1 with the run recorded "aborted, ctrl-c" mid-run); tune then ends at once with 130 and
    "interrupted", the runner-up never run, not exit 1 saying the run did not complete."""
    sent: list[int] = []

    def ctrl_c_once(original: Callable[..., Any]) -> Callable[..., Any]:
        def hooked(*args: Any, **kwargs: Any) -> Any:
            if not sent:
                sent.append(1)
                os.kill(os.getpid(), signal.SIGINT)  # the run's own handler takes it
            return original(*args, **kwargs)

        return hooked

    if when == "before any output":  # while the run plans (dry run): nothing output yet
        monkeypatch.setattr(labrig.dry_run, "dry_run", ctrl_c_once(labrig.dry_run.dry_run))
    else:  # after the first sensor block of the drive
        measured = OpenLoopSource.measured
        monkeypatch.setattr(OpenLoopSource, "measured", ctrl_c_once(measured))
    out = tmp_path / "confirm.h5"
    held = ["--amplitude-v", "100", "--frequency-hz", "500", "--rise-share", "0.5"]
    args = ["tune", "--load-g", "1", *held, "--waveform", "power", "--cycles", "20"]
    assert main([*args, "--confirm", "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert sent and err.splitlines()[-1] == "labrig: interrupted", err
    assert "did not complete" not in err
    if when == "mid-run":
        with open_recording(out) as rec:
            assert [(r.status, r.ended_by) for r in rec.runs] == [("aborted", "ctrl-c")]
    else:
        assert not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--load-g", "-1"], "0 g or more"),
        (["--load-g", "5"], "can hold"),
        (["--load-g", "1", "--amplitude-v", "500", "--waveform", "power"], "preflight"),
        (["--load-g", "1", "--n", "8", "--waveform", "sawtooth"], "power drive"),
        (["--load-g", "1", "--cycles", "1"], "--cycles 1: expected 2..100,000"),
        # the study's cap (study.cycles): past it each candidate is a simulation without end
        (["--load-g", "1", "--cycles", "1000000000"], "expected 2..100,000"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    assert main(["tune", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
