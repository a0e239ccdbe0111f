"""A GUI run is planned once: the plans the window's check made are the engine's.

The check (`drive_check.plan_sequence`, `labrig.plan.plan_point` per point) prices every point
of the edited sequence on the connected rig; Run hands those very plans to the `Engine`, which
preflights them again but does not build, sample or time any point a second time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from pytestqt.qtbot import QtBot

import labrig.engine
import labrig.gui.drive_check
import labrig.recording
from drivers.errors import LimitError
from labrig.config import RigConfig
from labrig.engine import Engine
from labrig.gui.window import MainWindow
from labrig.plan import PointPlan, plan_point
from labrig.rig import Rig, build_rig
from labrig.sequence import load_sequence
from tests.labrig.gui.conftest import RUN_TIMEOUT_MS, type_into


def counting(calls: list[str], where: str) -> Callable[..., PointPlan]:
    def plan(*args: Any, **kwargs: Any) -> PointPlan:
        calls.append(where)
        return plan_point(*args, **kwargs)

    return plan


def test_a_sweep_run_from_the_window_is_planned_once_per_point(
    qtbot: QtBot, window: MainWindow, monkeypatch: pytest.MonkeyPatch
) -> None:
    panel = window.sequence_panel
    panel.sweep.setChecked(True)  # adds "n: 4, 10, 16"
    type_into(qtbot, panel.cycles, "2")
    calls: list[str] = []
    monkeypatch.setattr(labrig.gui.drive_check, "plan_point", counting(calls, "check"))
    monkeypatch.setattr(labrig.engine, "plan_point", counting(calls, "engine"))
    with qtbot.waitSignal(window.run_done, timeout=RUN_TIMEOUT_MS) as done:
        assert window.start_run()
        started = list(calls)
        worker = window.worker
        assert worker is not None
        assert worker.engine.plans == window.plans  # the same objects (PointPlan: eq=False)
    assert done.args[0].status == "complete"
    # start_run's check: each of the 3 points once, and the edited drive for its preview
    assert started == ["check"] * 4
    assert "engine" not in calls
    with labrig.recording.open(window.results.path) as recording:  # type: ignore[arg-type]
        assert [run.parameters["n"] for run in recording.runs] == [4, 10, 16]


def plans_for(rig_config: RigConfig, sequence_path: Path) -> tuple[Rig, list[PointPlan]]:
    rig = build_rig(rig_config)
    sequence = load_sequence(sequence_path)
    plans = [
        plan_point(rig_config, rig.output.limits, sequence.run, p, simulated=True)
        for p in sequence.points()
    ]
    return rig, plans


def test_the_engine_still_preflights_plans_it_is_given(tmp_path: Path) -> None:
    """The plan of a 1 µs return edge draws 0.75 A where the amplifier gives 0.2 A peak
    (configs' paper bench, `amplifier.peak_current_a`): refused before any output."""
    path = tmp_path / "seq.toml"
    path.write_text("[drive]\nreturn_s = 1e-6\n[run]\ncycles = 2\n", encoding="utf-8")
    rig, plans = plans_for(RigConfig(), path)
    try:
        with pytest.raises(LimitError, match="peak current at the steepest edge"):
            Engine(rig, load_sequence(path), plans=plans)
        assert rig.bench.ao.generated == 0  # type: ignore[union-attr]
    finally:
        rig.close()


def test_a_plan_of_another_output_or_point_is_a_bug(tmp_path: Path) -> None:
    """A plan made before the rig was connected (no output limits: its device checks left
    out) or for another point must never be run as if it were checked."""
    path = tmp_path / "seq.toml"
    path.write_text("[drive]\nn = 4\n[run]\ncycles = 2\n", encoding="utf-8")
    rig, plans = plans_for(RigConfig(), path)
    sequence = load_sequence(path)
    unlimited = [
        plan_point(rig.config, None, sequence.run, p, simulated=True) for p in sequence.points()
    ]
    other = load_sequence(path).points()[0]
    moved = [dataclasses.replace(plans[0], point=dataclasses.replace(other, index=7))]
    try:
        for wrong in (unlimited, moved):
            with pytest.raises(LimitError, match="the plan given was made for another point"):
                Engine(rig, sequence, plans=wrong)
        assert rig.bench.ao.generated == 0  # type: ignore[union-attr]
    finally:
        rig.close()


def test_a_plan_of_another_rig_config_or_simulation_is_refused_before_output(
    tmp_path: Path,
) -> None:
    """Same point, same output limits, but checked with another config: here the amplifier
    gives 10 V/V where this rig's gives 20 V/V, so the plan's DAQ volts (its SPA volts over
    *that* gain) would put twice the volts the preflight priced on these SPAs. Or planned as
    for a real rig (no physics resolved) on a simulated one. Refused, as a `LabrigError` (one
    line in the GUI, not a traceback), before anything is output."""
    path = tmp_path / "seq.toml"
    path.write_text("[drive]\nn = 4\n[run]\ncycles = 2\n", encoding="utf-8")
    sequence = load_sequence(path)
    config = RigConfig()
    assert config.amplifier.gain_v_per_v == 20.0
    other = dataclasses.replace(
        config, amplifier=dataclasses.replace(config.amplifier, gain_v_per_v=10.0)
    )
    rig = build_rig(config)
    limits = rig.output.limits

    def plans(config: RigConfig, *, simulated: bool) -> list[PointPlan]:
        return [
            plan_point(config, limits, sequence.run, p, simulated=simulated)
            for p in sequence.points()
        ]

    try:
        (elsewhere,) = plans(other, simulated=True)
        (mine,) = plans(config, simulated=True)
        assert elsewhere.drive_daq_v.max() == pytest.approx(2 * mine.drive_daq_v.max())
        assert not elsewhere.refused  # it passes its own preflight: only the config tells
        for wrong in ([elsewhere], plans(config, simulated=False)):
            with pytest.raises(LimitError, match="made for another point, rig config"):
                Engine(rig, sequence, plans=wrong)
        assert rig.bench.ao.generated == 0  # type: ignore[union-attr]
        assert Engine(rig, sequence, plans=[mine]).plans == [mine]  # its own: taken as it is
    finally:
        rig.close()


def test_the_window_says_a_refused_plan_in_one_line(
    qtbot: QtBot, window: MainWindow, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Were the window's check to plan with another config than the connected rig's (a bug),
    Run is refused in one line of the log (a `LabrigError`, not a traceback out of the Qt
    slot), with nothing output or recorded."""

    def elsewhere(config: RigConfig, *args: Any, **kwargs: Any) -> PointPlan:
        amplifier = dataclasses.replace(config.amplifier, gain_v_per_v=10.0)
        return plan_point(dataclasses.replace(config, amplifier=amplifier), *args, **kwargs)

    monkeypatch.setattr(labrig.gui.drive_check, "plan_point", elsewhere)
    rig = window.session.rig
    assert rig is not None
    assert not window.start_run()
    last = window.sequence_panel.log_view.toPlainText().splitlines()[-1]
    assert "not started: " in last and "made for another point, rig config" in last
    assert window.worker is None and not window.running
    assert rig.bench.ao.generated == 0  # type: ignore[union-attr]
    assert not list(window.output_dir.glob("*.h5"))
