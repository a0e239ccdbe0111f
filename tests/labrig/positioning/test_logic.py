"""The positioner's pure parts, against the numbers they stand for: the step it learns from
rest angles, the drag it learns from releases, and the drive it writes — scans below the
stick limit ε_c = (M_s − M_L)/I_eff (PHYSICS.md), edges no steeper than the release."""

from __future__ import annotations

import numpy as np
import pytest

from labrig.positioning.drive import SCAN_SHARE, PositionerDrive, suited_n
from labrig.positioning.learning import (
    LEARNED_FLOOR,
    STEP_WINDOW_CYCLES,
    DragLearner,
    EdgeLearner,
    StepLearner,
)
from labrig.positioning.timeline import Segment
from labrig.waveforms import PowerDrive
from sim_backend.physics import FrictionParams
from sim_backend.physics.analytic import step_without_loss_rad

RNG = np.random.default_rng(16)
REST_NOISE_RAD = 1.4e-6  # one cycle's rest window: 68 samples of 11.6 µrad


def _rests(learner: StepLearner, steps: list[float], start: int = 0) -> None:
    angle = 0.0
    for n, step in enumerate(steps, start=start):
        learner.rest(n, angle + RNG.normal(0.0, REST_NOISE_RAD))
        angle += step


def test_the_step_is_the_slope_of_the_rest_angles() -> None:
    learner = StepLearner(117e-6)  # φ0: the prior the physics gives before any cycle
    _rests(learner, [196e-6] * 40)
    assert learner.learned
    assert learner.step_rad == pytest.approx(196e-6, abs=0.1e-6)
    assert LEARNED_FLOOR <= learner.uncertainty < 0.01


def test_a_step_that_grows_20_percent_is_followed_within_the_window() -> None:
    learner = StepLearner(196e-6)
    _rests(learner, [196e-6] * 40 + [235e-6] * (STEP_WINDOW_CYCLES + 1))
    assert learner.step_rad == pytest.approx(235e-6, rel=0.005)


def test_a_broken_chain_starts_over_and_a_reversed_one_teaches_nothing() -> None:
    learner = StepLearner(-150e-6)  # backward
    _rests(learner, [-250e-6] * 5)
    assert learner.step_rad == pytest.approx(-250e-6, rel=0.02)
    learner.break_chain()  # an edge slipped the rotor: the next rest is a new origin
    learner.rest(0, 5.0)
    learner.rest(1, 5.0 + 1e-3)  # moved forward: not a backward step
    assert learner.step_rad == pytest.approx(-250e-6, rel=0.02)


def test_the_drag_of_a_release_is_a_line_in_its_volts() -> None:
    drag = DragLearner()
    assert drag.predict_rad(-10.0) == 0.0  # nothing seen: no guess
    drag.edge(-11.0, -1.4e-6)
    assert drag.predict_rad(-11.0) == pytest.approx(-1.4e-6)  # through zero, one edge
    for volts, shift in ((-30.0, -2.4e-6), (-60.0, -5.3e-6)):
        drag.edge(volts, shift)
    # the paper bench at 0 g: −1.3 µrad from 10 V, −2.4 from 30 V, −5.3 from 60 V
    assert drag.predict_rad(-10.0) == pytest.approx(-1.3e-6, abs=0.3e-6)
    assert drag.predict_rad(+10.0) == 0.0  # rising edges are learned apart


def _drive(load_kg: float) -> tuple[PositionerDrive, FrictionParams]:
    params = FrictionParams(load_kg=load_kg)
    forward = np.concatenate([100.0 * (np.arange(1000) / 1000) ** 16, np.zeros(1000)]) / 20.0
    drive = PositionerDrive(
        rate_hz=1e6,
        gain_v_per_v=20.0,
        spa_min_v=0.0,
        spa_max_v=150.0,
        forward_cycle_v=forward * 20.0,
        rest_from_samples=1020,
        stroke_rad_per_v=params.stroke_m_per_v / params.radius_m,
        step_prior_rad=196e-6,
        scan_accel_rad_s2=SCAN_SHARE * params.critical_accel_rad_s2,
        edge_slew_v_per_s=0.25 * 20.0 * 1e6,  # safety.release_max_step_v at 1 MS/s
    )
    return drive, params


@pytest.mark.parametrize("load_g", [0.0, 1.5])
@pytest.mark.parametrize(("from_v", "to_v"), [(0.0, 150.0), (140.0, 1.0), (20.0, 20.5)])
def test_a_scan_keeps_well_below_the_stick_limit(load_g: float, from_v: float, to_v: float) -> None:
    """ε_c = 4.8e-5 − M_L over I_eff: 2.3e4 rad/s² at 0 g, 2.3e3 at 1.5 g (I_eff 8.1e-9)."""
    drive, params = _drive(load_g * 1e-3)
    volts = np.concatenate([[from_v, from_v], drive.scan(from_v, to_v), [to_v, to_v]])
    angle = volts * drive.stroke_rad_per_v
    accel = np.diff(angle, 2) * drive.rate_hz**2
    assert volts[-3] == to_v
    assert np.max(np.abs(accel)) <= SCAN_SHARE * params.critical_accel_rad_s2 * 1.01
    assert np.all(np.diff(volts) * np.sign(to_v - from_v) >= 0)  # one way: no ringing


def test_an_edge_steps_no_more_than_the_release_and_lands_exactly() -> None:
    drive, _ = _drive(0.0)
    edge = drive.edge(37.3, 0.0)
    steps_daq_v = np.abs(np.diff(np.concatenate([[37.3], edge]))) / drive.gain_v_per_v
    assert edge[-1] == 0.0 and np.all(edge >= 0.0)  # never a round-off below the SPA's 0 V
    assert steps_daq_v.max() <= 0.25 + 1e-12
    assert edge.size == 8  # 37.3 V at 5 V per µs: the SPAs slip, the rotor stays


@pytest.mark.parametrize(
    ("load_g", "expected_n"), [(0.0, 16.0), (0.5, 10.0), (1.0, 7.0), (1.5, 5.0)]
)
def test_the_base_number_suits_the_load(load_g: float, expected_n: float) -> None:
    """Fig. 10 (Zhang 2018): the best n falls with the load, 16-18, 10, 4-10, lower at 1.5 g
    (measured: 16, 10, 8, 4); the analytic step without loss peaks at 17, 10, 7, 5, and the
    drive's own n = 16 is the fastest rise allowed (the preflight passed it)."""
    params = FrictionParams(load_kg=load_g * 1e-3)
    drive = PowerDrive(amplitude_v=100.0, frequency_hz=500.0, n=16.0, rise_s=1e-3,
                       return_s=20e-6)  # fmt: skip
    n = suited_n(params, drive)
    assert n == expected_n
    chosen = step_without_loss_rad(params, 100.0, 1e-3, n)
    assert chosen >= step_without_loss_rad(params, 100.0, 1e-3, 16.0)
    if load_g == 1.5:  # n = 16 steps 43 µrad forward there: the suited drive ~3 times that
        assert chosen > 3 * step_without_loss_rad(params, 100.0, 1e-3, 16.0)
    assert suited_n(None, drive) is None  # a real rig: the plan's own drive


def test_a_velocity_limit_stretches_a_scan() -> None:
    """A raised cosine over span S in T peaks at π·S/(2T): at 2 mrad/s, 150 V (176 µrad)
    takes 0.14 s instead of the stick limit's 0.28 ms."""
    drive, _ = _drive(0.0)
    volts = np.concatenate([[0.0], drive.scan(0.0, 150.0, max_velocity_rad_s=2e-3)])
    velocity = np.abs(np.diff(volts)) * drive.stroke_rad_per_v * drive.rate_hz
    assert velocity.max() <= 2e-3 * 1.001
    assert volts.size / drive.rate_hz == pytest.approx(
        np.pi * 150.0 * drive.stroke_rad_per_v / (2 * 2e-3), rel=1e-3
    )
    assert drive.scan(0.0, 150.0).size < 1000  # unlimited: the stick limit's pace


def test_a_recentres_shift_is_learned_locally_in_its_volts() -> None:
    """The paper bench at 0 g: a falling edge drags −1.3 µrad from 10 V, −11.1 from 100 V,
    −21.2 from 150 V (docs/positioning.md): not a line. The fine phase's edges predict from
    the edges seen at about their volts, and nothing for an edge unlike any seen."""
    edges = EdgeLearner()
    assert edges.predict_rad(-100.0) is None  # nothing seen: the caller falls back
    for volts, shift in [(10.0, -1.3e-6), (100.0, -11.1e-6), (150.0, -21.2e-6)] * 3:
        edges.edge(-volts * RNG.uniform(0.97, 1.03), shift)
    assert edges.predict_rad(-100.0) == pytest.approx(-11.1e-6, rel=0.1)
    assert edges.predict_rad(-150.0) == pytest.approx(-21.2e-6, rel=0.1)
    assert edges.predict_rad(-10.0) == pytest.approx(-1.3e-6, rel=0.1)
    assert edges.predict_rad(-2.0) is None  # below a factor 2 of any seen: no intercept
    assert edges.predict_rad(+100.0) is None  # rising edges are learned apart
    edges.edge(-100.0, +50e-6)  # one edge whose approach left the SPA on another branch
    assert edges.predict_rad(-100.0) == pytest.approx(-11.1e-6, rel=0.1)


def test_the_origin_is_read_over_the_recent_samples_near_the_volts_held() -> None:
    """The fine loop's integral: the origin θ − k·V over the newest 20 ms, and over the
    newest 60 ms of samples taken within 1 V of the newest (a polish moves the SPA less;
    with 10 % hysteresis the stroke per volt is ~20 % off after a reversal, which biases a
    sample 1 V away by < 0.25 µrad): here 5000 samples of 11.6 µrad, not 2000 (σ 0.16 µrad,
    not 0.26, which made the loop chase its own noise). Samples after a larger change of volts
    are left out (a k·ΔV wrong by 20 % of 8 V is 1.9 µrad)."""
    k, rate = 1.17e-6, 1e5
    seg = Segment(0, 0, "edge")
    t = np.arange(12_000) / rate
    volts = np.where(t < 0.07, 12.0, np.where(t < 0.08, 20.0, 20.6))  # a re-centre, a polish
    true_origin = -1.98e-3
    theta = true_origin + k * volts + RNG.normal(0.0, 11.6e-6, t.size)
    theta[t < 0.07] += 1.9e-6  # the SPA's k·ΔV wrong across the 8 V change
    seg.add(t, volts, theta)
    origin, sigma = seg.origin_rad(k, 0.02, history_s=0.06, near_v=1.0)
    assert sigma == pytest.approx(11.6e-6 / np.sqrt(5000), rel=0.05)  # 10 ms at 12 V out
    assert origin == pytest.approx(true_origin, abs=4 * sigma)
    assert seg.origin_rad(k, 0.02)[1] == pytest.approx(11.6e-6 / np.sqrt(2000), rel=0.05)
