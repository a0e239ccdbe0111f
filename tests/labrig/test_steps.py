"""Step analysis on trajectories whose step, overshoot and loss are known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.types import SampleBlock, SampleStatus
from labrig.analysis import analyse_cycles
from labrig.analysis.measured import CycleTiming, MeasuredCycles
from labrig.analysis.steps import (
    CYCLE_COLUMNS,
    MODES,
    CycleResult,
    StepStats,
    StepSummary,
    cycle_rows,
    cycles_of,
)

RATE_HZ = 1000.0  # 1 ms samples keep the hand-made trajectories readable
PERIOD, RISE = 10, 4


def one_cycle(rise: list[float], after: list[float]) -> np.ndarray:
    assert len(rise) == RISE and len(rise) + len(after) == PERIOD
    return np.array(rise + after)


def test_stick_shoot_cycle() -> None:
    # rise to 100 urad at T1, coast 40 more, stay: step 140, overshoot 40, no loss
    angle = one_cycle([25, 50, 75, 100], [120, 135, 140, 140, 140, 140]) * 1e-6
    stuck = np.ones(PERIOD, dtype=bool)
    stuck[RISE : RISE + 3] = False
    (cycle,) = analyse_cycles(angle, RATE_HZ, PERIOD, RISE, stuck).cycles
    assert cycle.step_rad == pytest.approx(140e-6)
    assert cycle.overshoot_rad == pytest.approx(40e-6)
    assert cycle.loss_rad == pytest.approx(0.0)
    assert cycle.mode == "stick-shoot"


def test_stick_slip_cycle_with_loss_over_two_cycles() -> None:
    base = one_cycle([25, 50, 75, 100], [104, 95, 90, 90, 90, 90]) * 1e-6
    angle = np.concatenate([base, base + 90e-6])
    stuck = np.ones(2 * PERIOD, dtype=bool)
    summary = analyse_cycles(angle, RATE_HZ, PERIOD, RISE, stuck)
    assert [c.mode for c in summary.cycles] == ["stick-slip", "stick-slip"]
    assert summary.cycles[1].step_rad == pytest.approx(90e-6)
    assert summary.cycles[1].loss_rad == pytest.approx(14e-6)
    assert summary.mean_velocity_rad_s == pytest.approx(90e-6 * 100.0)
    assert summary.cycles[1].start_s == pytest.approx(0.010)


def test_slip_at_end_of_rise_and_never_stuck() -> None:
    angle = one_cycle([25, 50, 70, 85], [95, 99, 100, 100, 100, 100]) * 1e-6
    stuck = np.ones(PERIOD, dtype=bool)
    stuck[2:6] = False
    assert analyse_cycles(angle, RATE_HZ, PERIOD, RISE, stuck).mode == "stick-slip-shoot"
    never = np.zeros(PERIOD, dtype=bool)
    assert analyse_cycles(angle, RATE_HZ, PERIOD, RISE, never).mode == "slip-slip"


def test_backward_drive_is_measured_along_its_direction() -> None:
    angle = -one_cycle([25, 50, 75, 100], [120, 135, 140, 140, 140, 140]) * 1e-6
    stuck = np.ones(PERIOD, dtype=bool)
    (cycle,) = analyse_cycles(angle, RATE_HZ, PERIOD, RISE, stuck, direction=-1).cycles
    assert cycle.step_rad == pytest.approx(140e-6)
    assert cycle.overshoot_rad == pytest.approx(40e-6)


def test_partial_cycle_is_not_analysed() -> None:
    angle = np.linspace(0, 1e-4, PERIOD + 3)
    summary = analyse_cycles(angle, RATE_HZ, PERIOD, RISE, np.ones(PERIOD + 3, dtype=bool))
    assert len(summary.cycles) == 1


def test_running_statistics_agree_with_the_cycles_they_summarise() -> None:
    """A live run keeps only count, mean, M2 and mode tallies (issue 13 item 9): they give
    numpy's mean and (population) std of the steps and the most frequent mode."""
    rng = np.random.default_rng(3)
    steps = 1e-4 + 1e-6 * rng.standard_normal(3000)
    modes = ("stick-shoot", "slip-slip", "slip-slip")
    cycles = [CycleResult(k, k * 2e-3, float(s), 2e-5, 1e-6, modes[k % 3])
              for k, s in enumerate(steps)]  # fmt: skip
    stats = StepStats.of(cycles)
    summary = StepSummary.running(stats, 500.0)
    assert summary.cycles == () and summary.count == 3000
    assert summary.mean_step_rad == pytest.approx(np.mean(steps), rel=1e-12)
    assert summary.std_step_rad == pytest.approx(np.std(steps), rel=1e-9)
    assert summary.mode == "slip-slip" == StepSummary(tuple(cycles), 500.0).mode
    assert summary.mean_velocity_rad_s == pytest.approx(500.0 * np.mean(steps))
    assert StepSummary.running(StepStats(), 500.0).mode == "none"


def test_a_block_of_steps_adds_as_its_cycles_one_by_one() -> None:
    """`StepStats.extended` (`labrig simulate`'s blocks) gives the numbers of `added` cycle
    by cycle bit for bit, split anywhere; an empty block changes nothing."""
    rng = np.random.default_rng(4)
    steps = (1e-4 + 1e-6 * rng.standard_normal(500)).tolist()
    cycles = [CycleResult(k, 0.0, s, 0.0, 0.0, MODES[k % 4]) for k, s in enumerate(steps)]
    one_by_one = StepStats.of(cycles)
    blocks = StepStats()
    for a, b in ((0, 0), (0, 1), (1, 137), (137, 137), (137, 500)):
        counts = np.bincount([k % 4 for k in range(a, b)], minlength=len(MODES))
        blocks = blocks.extended(steps[a:b], counts)
    assert blocks == one_by_one and blocks.mode_counts == (125, 125, 125, 125, 0)
    assert StepStats().extended([], [0] * len(MODES)) == StepStats()


def test_cycle_columns_round_trip() -> None:
    cycles = tuple(CycleResult(k, k * 2e-3, 1e-4 * k, 2e-5, 1e-6, MODES[k % 4]) for k in range(9))
    columns = cycle_rows(cycles)
    assert (
        [c.name for c in CYCLE_COLUMNS]
        == list(columns)
        == [f for f in CycleResult.__dataclass_fields__ if f != "derived"]
    )
    assert cycles_of(columns) == cycles


def test_cycles_the_sensor_cannot_see_close_as_unmeasured() -> None:
    """Out of range for good from 20 ms on: the cycles after it close, unmeasured, instead of
    waiting (and being kept) for a valid sample that never comes."""
    analysis = MeasuredCycles(CycleTiming(2e-3, 1e-3, 1.02e-3, 1, 1e-4, 3e-3))
    for k in range(20):
        analysis.add_cycle(2e-3 * (k + 1))  # cycle k: [2k + 2, 2k + 4) ms
    rng, measured = np.random.default_rng(1), []
    for b in range(4):  # 10 ms blocks at 100 kS/s
        flag = SampleStatus.OUT_OF_RANGE if b >= 2 else SampleStatus.VALID
        status = np.full(1000, flag, dtype=np.uint8)
        measured += analysis.add_block(
            SampleBlock(b * 1e-2, 1e-5, b * 1000, rng.normal(0, 1e-9, 1000), status)
        )
    assert [c.index for c in measured] == list(range(9))  # all their windows before 20 ms
    assert analysis.unmeasured == 9  # closed by 39.99 ms: cycles 9 to 17
