"""`labrig run` plans each point once: the dry run's plans are the engine's.

The dry run (`labrig.dry_run`: warnings, predicted steps) plans every point with
`labrig.plan.plan_point` against the PCI-6733's output limits (`drivers.ni_products`); the
run hands those very plans to the `Engine`, which preflights them again but does not plan any
point a second time. A plan whose checks were made with other limits than the rig's output
reports is not reused: the engine plans that session itself, as it did before.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import labrig.dry_run
import labrig.engine
import labrig.plan
import labrig.recording
from drivers.ni_products import PCI_6733
from labrig.cli.main import main
from labrig.engine import Engine
from labrig.plan import PointPlan, plan_point

SWEEP = "[drive]\nn = 4\n[run]\ncycles = 2\n[sweep]\nn = [4, 10]\n"


def counting(made: list[PointPlan]) -> Callable[..., PointPlan]:
    """The real `plan_point`, each plan it makes kept in ``made``."""

    def plan(*args: Any, **kwargs: Any) -> PointPlan:
        made.append(plan_point(*args, **kwargs))
        return made[-1]

    return plan


def run_sweep(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> tuple[list[PointPlan], list[PointPlan], list[PointPlan]]:
    """`labrig run` of a 2-point sweep: the plans the dry run made, those the engine made,
    and those the engine ran."""
    sequence = tmp_path / "sweep.toml"
    sequence.write_text(SWEEP, encoding="utf-8")
    out = tmp_path / "sweep.h5"
    by_dry_run: list[PointPlan] = []
    by_engine: list[PointPlan] = []
    ran: list[PointPlan] = []
    monkeypatch.setattr(labrig.plan, "plan_point", counting(by_dry_run))  # dry_run imports it
    monkeypatch.setattr(labrig.engine, "plan_point", counting(by_engine))
    real_run = Engine.run

    def run(engine: Engine) -> Any:
        ran.extend(engine.plans)
        return real_run(engine)

    monkeypatch.setattr(Engine, "run", run)
    assert main(["run", str(sequence), "--out", str(out)]) == 0
    with labrig.recording.open(out) as recording:
        assert [r.parameters["n"] for r in recording.runs] == [4, 10]
    return by_dry_run, by_engine, ran


def test_the_engine_runs_the_dry_runs_plans_and_plans_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    by_dry_run, by_engine, ran = run_sweep(tmp_path, monkeypatch)
    assert len(by_dry_run) == 2 and by_engine == []
    assert all(r is d for r, d in zip(ran, by_dry_run, strict=True))  # the very objects


def test_plans_made_with_other_output_limits_are_planned_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The dry run priced against a card twice as fast as the rig's: its plans' rate check
    is not the rig's, so the engine makes its own (it would refuse the dry run's)."""
    faster = dataclasses.replace(PCI_6733.ao, max_rate_hz=2 * PCI_6733.ao.max_rate_hz)
    monkeypatch.setattr(labrig.dry_run, "PCI_6733", dataclasses.replace(PCI_6733, ao=faster))
    by_dry_run, by_engine, ran = run_sweep(tmp_path, monkeypatch)
    assert [p.limits for p in by_dry_run] == [faster] * 2
    assert len(by_engine) == 2 and all(r is e for r, e in zip(ran, by_engine, strict=True))
    assert [p.limits for p in ran] == [PCI_6733.ao] * 2
