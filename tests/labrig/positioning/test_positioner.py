"""The closed-loop positioner on the default simulated rig (the paper bench, sensor noise
on), through the engine: its phases, the tolerance it parks within (recomputed from the
sensor's samples), no overshoot past one step, the step it learns, and its soft limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.errors import ConfigError
from drivers.types import SampleBlock
from labrig.engine import RunControl
from labrig.positioning import Knowledge, MovePhase, MoveSpec, Positioner
from labrig.positioning.learning import DragLearner
from labrig.run_state import Paused, Resumed, RunStatus
from tests.labrig.positioning.moves import move, sim_rig

TOL = 1e-6


def _phase_names(names: list[str]) -> None:
    assert names[:5] == ["locate", "coarse", "fine", "hold", "park"]
    assert names[-1] == "park"
    for extra in names[5:]:  # a park outside tolerance is followed by a re-approach
        assert extra in ("re-approach", "park")


def test_a_move_goes_coarse_fine_hold_park_and_parks_within_tolerance() -> None:
    with sim_rig() as rig:
        done = move(rig, MoveSpec(1.3e-3, tolerance_rad=TOL, hold_s=0.05))
        bench_angle = rig.bench.rotor.state.angle_rad  # the simulator's truth
    assert done.result.status is RunStatus.COMPLETE, done.result.reason
    out = done.positioner.outcome()
    _phase_names([p.name for p in out.phases])
    starts = [p.start_s for p in out.phases]
    assert starts == sorted(starts) and all(p.end_s >= p.start_s for p in out.phases)
    # the final angle: the sensor's mean over >= 20 ms after the last release, as any
    # reader of the samples recomputes it
    parked = out.parked
    assert parked is not None and parked.to_s - parked.from_s >= 0.02
    again = done.record.mean_angle(parked.from_s, parked.to_s + 1e-9)
    assert again == pytest.approx(parked.angle_rad, abs=1e-12)
    assert abs(again - 1.3e-3) <= TOL
    assert abs(bench_angle - 1.3e-3) <= 2 * TOL  # the rotor, not only its reading
    assert parked.uncertainty_rad < 0.3e-6  # 3000 samples of 35 nm at r = 3 mm
    assert abs(out.held_error_rad) <= TOL
    assert out.steps >= 5  # 1.3 mrad at ~196 µrad a cycle, then the SPA's stroke
    # parked: the SPA released to 0 V, the engine had nothing left to release
    assert np.concatenate(done.record.drive)[-1] == 0.0
    assert rig.output.held_levels["ao0"].at_zero


def test_no_overshoot_past_one_step_and_settles_near_the_travel_time() -> None:
    with sim_rig() as rig:
        done = move(rig, MoveSpec(10e-3, tolerance_rad=TOL))
    out = done.positioner.outcome()
    assert done.result.status is RunStatus.COMPLETE and out.within_tolerance
    step = out.learned_step_forward_rad
    assert step == pytest.approx(196e-6, rel=0.05)  # the paper bench at 0 g, n = 16
    _, angle = done.record.angles()
    smooth = np.convolve(angle, np.ones(100) / 100, mode="valid")  # 1 ms: σ ≈ 3.5 µrad
    assert float(smooth.max()) - 10e-3 <= step
    # settled within the travel at the measured velocity, the first write-ahead's look at
    # where the rotor starts, and 150 ms
    velocity = step * 500.0
    assert out.settle_s <= 10e-3 / velocity + 0.05 + 0.15


@pytest.mark.parametrize("load_g", [0.0, 1.5])
def test_backward_moves_learn_a_negative_step(load_g: float) -> None:
    with sim_rig(load_kg=load_g * 1e-3) as rig:
        done = move(rig, MoveSpec(-2e-3, tolerance_rad=TOL))
    out = done.positioner.outcome()
    assert done.result.status is RunStatus.COMPLETE and out.within_tolerance, out
    assert out.learned_step_backward_rad < -100e-6
    assert math.isnan(out.learned_step_forward_rad)  # never stepped forward


def test_under_1_5_g_the_move_steps_with_a_base_number_that_suits_the_load() -> None:
    """The sequence's n = 16 steps 43 µrad forward at 1.5 g on the paper bench (stick-slip-
    shoot, n* = 5): the move drives n = 5 and steps ~2.7 times that (Fig. 10: the best n
    falls with the load)."""
    with sim_rig(load_kg=1.5e-3) as rig:
        done = move(rig, MoveSpec(2e-3, tolerance_rad=TOL))
    out = done.positioner.outcome()
    assert done.result.status is RunStatus.COMPLETE and out.within_tolerance, out
    assert out.drive_n == 5.0
    assert out.learned_step_forward_rad > 100e-6


def test_a_bench_whose_step_grows_20_percent_mid_move_still_converges() -> None:
    """The SPA's stroke grows by 20 % 40 ms into the coarse phase: the step learned is the
    new one (a reference move on that bench says which), and the move still parks within
    tolerance."""
    with sim_rig(stroke_m=1.2 * 0.234e-6) as rig:
        reference = move(rig, MoveSpec(8e-3, tolerance_rad=TOL)).positioner.outcome()
    with sim_rig() as rig:
        longer = rig.bench.rotor.params.with_values(stroke_m=1.2 * 0.234e-6)
        changed = []

        def grow(block: object) -> None:
            if not changed and rig.bench.time_s > 0.1:
                rig.bench.set_physics(longer)
                changed.append(rig.bench.time_s)

        done = move(rig, MoveSpec(8e-3, tolerance_rad=TOL), on_block=grow)
    out = done.positioner.outcome()
    assert changed and done.result.status is RunStatus.COMPLETE, done.result.reason
    assert out.within_tolerance
    new_step = reference.learned_step_forward_rad
    assert new_step == pytest.approx(1.2 * 196e-6, rel=0.05)  # the step grew with the stroke
    assert out.learned_step_forward_rad == pytest.approx(new_step, rel=0.02)


def test_with_creep_and_hysteresis_it_still_holds_and_parks_within_tolerance() -> None:
    """1 %/decade creep and 10 % hysteresis (PI's figures for PZT): the stroke per volt is
    not the calibrated one after a reversal, and the held SPA creeps; the loop takes both."""
    with sim_rig(
        load_kg=1e-3, spa_creep_fraction_per_decade=0.01, spa_hysteresis_fraction=0.10
    ) as rig:
        done = move(rig, MoveSpec(0.7e-3, tolerance_rad=TOL, hold_s=0.5))
    out = done.positioner.outcome()
    assert done.result.status is RunStatus.COMPLETE, done.result.reason
    assert abs(out.held_error_rad) <= TOL and out.within_tolerance


def test_coarse_leaves_fine_no_more_than_a_step_when_only_pending_cycles_stop_it() -> None:
    """A step seeded from an earlier move is trusted to 5 %: after a first burst of 4
    cycles of 196 µrad toward 5.15 steps, their worst case (4 × 5 %) stops a fifth,
    though 1.15 steps are left. Fine would walk the SPA's stroke over it, re-centring by
    an edge whose slip is unknown; coarse waits for the 4 cycles' measurement instead
    and steps once more, so fine starts within a step of the target."""
    step = 196.2e-6  # the paper bench at 0 g, n = 16, as learned
    target = 5.15 * step
    with sim_rig() as rig:
        done = move(rig, MoveSpec(target, tolerance_rad=TOL), knowledge=Knowledge({1: step}))
    out = done.positioner.outcome()
    assert done.result.status is RunStatus.COMPLETE and out.within_tolerance
    fine_s = next(p.start_s for p in out.phases if p.name == "fine")
    at_rest = done.record.mean_angle(fine_s - 0.5e-3, fine_s)  # the last cycle's rest, 0 V
    assert out.steps == 5 and target - at_rest < 0.5 * step


def test_fine_learns_the_drag_of_its_own_re_centring_edges() -> None:
    """A move of 5.65 steps ends coarse 0.65 step short and re-centres the SPA by a
    falling edge of ~100 V, which drags the rotor −11.1 µrad on the paper bench at 0 g
    (docs/positioning.md). The releases' line (from 6-40 V) extrapolated there says about
    −6: each such move's first fine scan missed by ~5 µrad, a write-ahead's reaction. Moves
    on one bench learn the re-centres' own drag, and the next settles within the budget."""
    knowledge, step = Knowledge(), 196.2e-6
    with sim_rig() as rig:
        for n in range(1, 6):
            target = n * 5.65 * step
            done = move(rig, MoveSpec(target, tolerance_rad=TOL), knowledge=knowledge)
            out = done.positioner.outcome()
            assert done.result.status is RunStatus.COMPLETE and out.within_tolerance
            done.positioner.remember()
    learned = knowledge.recentre.predict_rad(-100.0)
    assert learned == pytest.approx(-11.1e-6, abs=2e-6)
    assert abs(knowledge.drag.predict_rad(-100.0) - learned) > 3e-6  # why it is learned
    locate_s = out.phases[0].end_s
    assert out.settle_s <= locate_s + 5.65 * step / (step * 500.0) + 0.15


def test_a_release_that_missed_corrects_the_next_by_what_it_showed() -> None:
    """A drag learned wrong (64 releases that said none, where at 1.5 g a release from
    10-30 V drags the rotor back 3.4-6.4 µrad): the first park misses by that. One more
    release in the line's fit moves it by a 65th, so five releases in a row missed the
    same way (two such moves failed with creep and hysteresis); the re-approach now aims
    by what the last release showed and parks within tolerance at the second."""
    told_none = DragLearner({-1: [(v, 0.0) for v in np.linspace(6.0, 40.0, 64)], 1: []})
    with sim_rig(load_kg=1.5e-3) as rig:
        done = move(rig, MoveSpec(2e-3, tolerance_rad=TOL), knowledge=Knowledge(drag=told_none))
    out = done.positioner.outcome()
    assert done.result.status is RunStatus.COMPLETE, done.result.reason
    assert out.within_tolerance and out.park_attempts == 2


def test_a_target_beyond_the_soft_limits_is_refused_in_one_line() -> None:
    with pytest.raises(ConfigError) as refused:
        MoveSpec(2e-3, soft_limit_min_rad=-1e-3, soft_limit_max_rad=1e-3)
    message = str(refused.value)
    assert "\n" not in message and "soft limits" in message and "nothing was output" in message
    for bad in ({"tolerance_rad": 0.0}, {"tolerance_rad": math.nan}, {"hold_s": -1.0}):
        with pytest.raises(ConfigError, match="move: "):
            MoveSpec(0.0, **bad)


def test_a_relative_move_beyond_the_limits_fails_before_the_rotor_moves() -> None:
    """`--by`: the target is known once the rotor is located; beyond a soft limit the run
    fails in one line, and the only drive written was the rest at 0 V."""
    with sim_rig() as rig:
        start = rig.bench.rotor.state.angle_rad
        spec = MoveSpec(0.0, soft_limit_min_rad=-1e-3, soft_limit_max_rad=1e-3)
        done = move(rig, spec, by_rad=5e-3)
        end = rig.bench.rotor.state.angle_rad
    assert done.result.status is RunStatus.FAILED
    assert "soft limits" in done.result.reason and "\n" not in done.result.reason
    assert np.all(np.concatenate(done.record.drive) == 0.0)
    assert end == start


@pytest.mark.slow
def test_a_10_s_hold_under_1_5_g_with_creep_stays_within_tolerance() -> None:
    """10 virtual seconds held energised at 1.5 g, the SPA creeping 1 %/decade: the loop moves
    the SPA against the creep, and the held mean and every 0.5 s of it stay within
    tolerance (the drift it reports is what the loop left)."""
    with sim_rig(load_kg=1.5e-3, spa_creep_fraction_per_decade=0.01) as rig:
        done = move(rig, MoveSpec(3e-3, tolerance_rad=TOL, hold_s=10.0, timeout_s=60.0))
    out = done.positioner.outcome()
    assert done.result.status is RunStatus.COMPLETE, done.result.reason
    held = out.held
    assert held is not None and held.to_s - held.from_s == pytest.approx(10.0, abs=0.01)
    assert abs(out.held_error_rad) <= TOL and abs(out.held_drift_rad) <= TOL
    for start in np.arange(held.from_s, held.to_s - 0.5, 0.5):
        assert abs(done.record.mean_angle(start, start + 0.5) - 3e-3) <= TOL
    drive_v = np.concatenate(done.record.drive) * rig.config.amplifier.gain_v_per_v
    t_s = np.arange(drive_v.size) / rig.config.daq.rate_hz
    during = drive_v[(t_s > held.from_s + 0.1) & (t_s < held.to_s)]
    assert np.ptp(during) > 0.01  # the loop did move the SPA (creep: ~1 % of its volts)
    assert out.within_tolerance


def test_a_move_pauses_between_cycles_and_goes_on() -> None:
    """Paused mid-coarse, the positioner holds the rest level (no cycle goes out) until
    resumed; the move then ends within tolerance."""
    control = RunControl()
    paused_blocks = []

    def operator(block: SampleBlock) -> None:
        if block.t0_s > 0.1 and not paused_blocks:
            control.pause()
        if control.paused:
            paused_blocks.append(block.t0_s)
            if len(paused_blocks) >= 5:
                control.resume()

    with sim_rig() as rig:
        done = move(rig, MoveSpec(20e-3, tolerance_rad=TOL), on_block=operator, control=control)
    out = done.positioner.outcome()
    assert done.result.status is RunStatus.COMPLETE and out.within_tolerance
    kinds = [type(e) for e in done.record.events if isinstance(e, Paused | Resumed)]
    assert kinds == [Paused, Resumed]


def test_an_abort_mid_move_ends_at_the_safe_state() -> None:
    control = RunControl()

    def operator(block: SampleBlock) -> None:
        if block.t0_s > 0.12:
            control.abort()

    with sim_rig() as rig:
        done = move(rig, MoveSpec(20e-3, tolerance_rad=TOL), on_block=operator, control=control)
        assert rig.output.held_levels["ao0"].at_zero
    assert done.result.status is RunStatus.ABORTED
    out = done.positioner.outcome()
    assert out.parked is None and not out.within_tolerance  # it never parked: it was stopped
    assert out.phases[-1].name == "coarse"


def test_a_phase_closed_by_a_failure_ends_no_earlier_than_it_began(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Fine begins at the write front, ahead of the sensor by the write-ahead; a failure the
    moment it begins closes it at the sensor's time, which is earlier: the span is recorded
    ending where it began, never before (it read "fine 146.0-110.0 ms")."""
    control = RunControl()
    enter = Positioner._enter

    def fail_on_fine(self: Positioner, phase: MovePhase, at_s: float) -> None:
        enter(self, phase, at_s)
        if phase is MovePhase.FINE:
            control.abort("a failure as fine begins")

    monkeypatch.setattr(Positioner, "_enter", fail_on_fine)
    with sim_rig() as rig:
        done = move(rig, MoveSpec(1.3e-3, tolerance_rad=TOL), control=control)
    assert done.result.status is RunStatus.ABORTED
    phases = done.positioner.outcome().phases
    assert [p.name for p in phases] == ["locate", "coarse", "fine"]
    assert all(p.end_s >= p.start_s for p in phases), phases
    assert phases[-1].end_s == phases[-1].start_s  # the sensor had not reached it yet


def test_a_velocity_limit_slows_the_coarse_steps_and_is_kept() -> None:
    """The rests between cycles a low velocity asks for are longer than the write-ahead: they
    go out in pieces (one block of 0.2 s was an internal error), and the coarse phase's mean
    velocity stays within the limit."""
    with sim_rig() as rig:
        done = move(rig, MoveSpec(1.3e-3, tolerance_rad=TOL, velocity_rad_s=2e-3))
    out = done.positioner.outcome()
    assert done.result.status is RunStatus.COMPLETE, done.result.reason
    (coarse,) = [p for p in out.phases if p.name == "coarse"]
    travelled = out.steps * out.learned_step_forward_rad
    assert travelled / (coarse.end_s - coarse.start_s) <= 2e-3 * 1.05
    # the fine phase's scans too: the rotor follows the SPA (k = 1.17 µrad/V), so no scan
    # sample steps the SPA faster than the limit; edges (>= 1 V a sample at the SPA) slip
    # the SPA under the rotor, which stays
    drive = done.positioner.drive
    written = np.concatenate(done.record.drive) * drive.gain_v_per_v
    (fine,) = [p for p in out.phases if p.name == "fine"]
    span = written[round(fine.start_s * drive.rate_hz) : round(fine.end_s * drive.rate_hz)]
    steps_v = np.abs(np.diff(span))
    scans = steps_v[(steps_v > 0) & (steps_v < 1.0)]
    assert scans.size > 100  # it scanned
    assert scans.max() * drive.stroke_rad_per_v * drive.rate_hz <= 2e-3 * 1.01


def test_a_velocity_below_one_step_within_the_timeout_fails_before_it_steps() -> None:
    with sim_rig() as rig:
        done = move(rig, MoveSpec(1.3e-3, tolerance_rad=TOL, velocity_rad_s=1e-9))
    assert done.result.status is RunStatus.FAILED
    assert "slower than one step" in done.result.reason
    assert done.positioner.outcome().steps == 0
