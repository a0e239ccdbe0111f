"""The closed-loop positioner: a `labrig.drive_source.DriveSource` that takes the rotor to an
angle on the sensor — locate, coarse, fine, hold, park (re-approach) — and reports how well.

* *locate*: the first write-ahead is a rest at 0 V; its samples say where the rotor starts.
* *coarse*: bursts of stick-slip cycles toward the target. The number per burst comes from
  the step of this direction (`learning.StepLearner`: the drive's physics first, then the
  slope of the measured rest angles) and the write-ahead's latency: cycles written but not
  yet measured count at their predicted step, with its uncertainty, so that even the worst
  case stops short of the target. While the step is not learned, a burst is one cycle and
  waits for its measurement (so no move overshoots by more than one step).
* *fine*: the SPA's own stroke. The voltage that puts the rotor on the target follows from
  the origin measured last (`timeline`) and the stroke per volt; the SPA is scanned there
  (`drive.PositionerDrive.scan`, a tenth of the stick limit). Measuring the origin with the
  newest samples and commanding the absolute voltage again is a PI loop on the averaged
  angle: the proportional part is the stroke's inverse, the integral part the origin, which
  takes up any error of the stroke per volt (hysteresis, creep) until the angle is on the
  target. When the voltage would leave the stroke, the SPA is re-centred by a fast edge (a
  slip: the rotor stays but for the drag) and the scan goes on. Before parking the volts
  are kept in a band at the stroke's low end (`RECENTRE_LANDING_V` ± `FINAL_BAND_V`, up to
  `FINAL_MAX_V`), re-centred into it the same way: a release from there drags the rotor
  little, and by what earlier releases from there showed. The phase ends when the newest
  `SETTLE_WINDOW_S` of samples, all taken after the last change of the voltage, average
  within the tolerance: that window's start is the settle time.
* *hold*: the same loop on the target, for `MoveSpec.hold_s`; the held angle is the mean
  over the hold, its drift the last minus the first 10–50 ms (a quarter of the hold).
* *park*: the voltage is moved by the drag the release is predicted to cause (learned from
  earlier releases, `learning.DragLearner`), held 1 ms, then released to 0 V by a fast edge;
  the angle is read `PARKED_WINDOW_S` from `EDGE_GUARD_S` after the edge. Outside the
  tolerance, the move re-approaches (fine from 0 V) and releases again, up to
  `MoveSpec.park_attempts` times. The run ends there (`end_s`), the SPA at 0 V.

Soft limits: the target is checked before any output (`MoveSpec`); a measured angle beyond a
limit by more than the tolerance, or the timeout, fails the run (`LimitError`): the engine
makes the bench safe as for any failed run.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.errors import LimitError
from drivers.types import SampleBlock, SampleStatus
from labrig.drive_source import DriveBlock, StreamTime
from labrig.positioning.drive import PositionerDrive
from labrig.positioning.learning import Knowledge, StepLearner, StrokeLearner
from labrig.positioning.move import (
    PARKED_WINDOW_S,
    AngleWindow,
    MoveOutcome,
    MovePhase,
    MoveSpec,
    PhaseSpan,
)
from labrig.positioning.timeline import Segment, Written

# While this direction's step is only predicted, one cycle at a time (so that even a step far
# larger than predicted overshoots by at most itself: backward under load the step is up to
# 20 times the forward one the analytic model gives), and none within FINE_ONLY_STEPS
# predicted steps of the target: the SPA's stroke, re-centred, goes there.
FIRST_BURST = 1
FINE_ONLY_STEPS = 3.0
LOCATE_GUARD_S, LOCATE_WINDOW_S = 1e-3, 0.01
CYCLE_GUARD_S = 0.3e-3  # past a cycle's rest_from: the rotor's shoot is over (≤ 0.25 ms)
EDGE_GUARD_S = 0.5e-3  # past an edge: the drag's slide is over
SCAN_GUARD_S = 0.2e-3  # past a scan: the SPA's resonance has settled
ORIGIN_WINDOW_S = 0.02  # fine: the origin is read over the newest 20 ms (σ ≈ 0.26 µrad) ...
# ... and over the newest 60 ms of samples taken within 1 V of the newest (σ ≈ 0.15 µrad): a
# polish of a few tenths of a µrad moves the SPA < 1 V, and a stroke per volt wrong by the
# 20 % of hysteresis after a reversal biases those by < 0.25 µrad; a 20 ms estimate's noise
# alone made the loop chase itself (±1 µrad corrections, 60 ms apart)
MIX_HISTORY_S, MIX_NEAR_V = 0.06, 1.0
DEADBAND_SHARE, DEADBAND_SIGMAS = 0.3, 2.0  # corrections below these are not made
HOLD_WINDOW_S = 0.05  # hold: over 50 ms, creep is slow
SETTLE_WINDOW_S = 0.01
SETTLED_SHARE = 0.8  # settled: the window's mean this close (its noise is ~0.4 µrad)
MIN_ORIGIN_SAMPLES = 20
LEARN_SAMPLES = 200  # a segment still open (a hold, a park) feeds the learners from here
EDGE_LEARN_SAMPLES = 50  # a re-centre's shift is learned from this many samples either side
PARK_PRE_HOLD_S = 1e-3
RECENTRE_LANDING_V = 10.0  # above the stroke's bottom, where a re-centre aims to land
FINAL_MAX_V = 40.0  # fine ends at most here: a release from low volts drags little ...
FINAL_BAND_V = 5.0  # ... and no lower than the landing less this: the drag is learned there
STROKE_MARGIN_V = 1.0
DRIFT_WINDOWS_S = (0.01, 0.05)  # the drift's windows: a quarter of the hold, within these


@dataclass(frozen=True)
class _Op:
    spa_v: np.ndarray
    phase: str
    slip: str = ""  # "cycle", "edge" or "" (no slip: a scan or a hold)
    direction: int = 0


class Positioner:
    """One move on a rig (see the module's docstring)."""

    def __init__(
        self,
        spec: MoveSpec,
        drive: PositionerDrive,
        *,
        zero_m: float,
        sensor_radius_m: float,
        sensor_lag_s: float = 10e-6,
        knowledge: Knowledge | None = None,
        by_rad: float | None = None,
    ) -> None:
        """``by_rad``: a relative move, the target this far from where the rotor starts
        (checked against the soft limits once located, before the rotor moves)."""
        self.spec, self.drive = spec, drive
        self.zero_m, self.sensor_radius_m = zero_m, sensor_radius_m
        self.knowledge = knowledge if knowledge is not None else Knowledge()
        self.by_rad = by_rad
        self.target_rad: float | None = None if by_rad is not None else spec.target_rad
        rate = drive.rate_hz
        self._lag = round(sensor_lag_s * rate + 1.5)  # and the SPA's own 1.5 samples
        k = self.knowledge
        self.steps = {
            d: StepLearner(d * drive.step_prior_rad) for d in (1, -1)
        }  # the learned steps, signed
        for d, learner in self.steps.items():
            if d in k.step_rad:
                learner.seed(k.step_rad[d])
        self.stroke = StrokeLearner(k.stroke_rad_per_v or drive.stroke_rad_per_v)
        self.drag, self.recentre = k.drag, k.recentre
        self.written = Written(0.0)
        self.segments: list[Segment] = []
        self._slip_starts: list[int] = []
        self._closed_below = 0  # segments before this one are complete
        self._learned_below = 0  # ... and have fed the learners
        self._chains: list[dict[int, tuple[int, int]]] = []  # per segment: d -> (chain, pos)
        self._next_chain = 0
        self._fed: dict[int, int] = {1: -1, -1: -1}  # the chain each learner follows
        self.ops: deque[_Op] = deque()
        self.phase = MovePhase.LOCATE
        self.phases: list[PhaseSpan] = []
        self._phase_start_s = 0.0
        self.direction = 0
        self.cycles = 0
        self._still_since = 0  # written index from which the voltage has not changed
        self._end_s: float | None = None
        self.settle_s = math.nan
        self._hold_from_s = math.nan
        self.held: AngleWindow | None = None
        self.held_drift_rad = math.nan
        self._hold_t: list[np.ndarray] = []  # every sample of the hold (it may be long)
        self._hold_theta: list[np.ndarray] = []
        self.parked: AngleWindow | None = None
        self.park_attempts = 0
        self._park_from: int | None = None  # written index the parked window starts at
        self._park_queued = False
        self._park_edge_v = (0.0, 0.0)  # the release being read: from, to
        self._park_expected_rad = math.nan  # the angle before it, as the hold measured
        # what this move's last release shifted the rotor beyond the drag's line: the next
        # release, from about the same volts after the same kind of approach, will too
        self._park_residual_rad = 0.0
        v_min, v_max = drive.spa_min_v, drive.spa_max_v
        self._v_lo, self._v_hi = v_min + STROKE_MARGIN_V, v_max - STROKE_MARGIN_V

    # --- DriveSource --------------------------------------------------------------------

    first_v = 0.0
    kept_in: tuple[Path, str] | None = None  # where its knowledge is kept (`on_rig`)

    @property
    def unit_samples(self) -> int:
        return self.drive.period_samples

    @property
    def end_s(self) -> float | None:
        return self._end_s

    def start(self, stream: StreamTime) -> None:
        self.written.skip_to(stream.written)
        self._open_segment(stream.written, "start", guard_s=LOCATE_GUARD_S)
        self._still_since = stream.written

    def next_block(self, room: int, stream: StreamTime) -> DriveBlock:
        self._check_time(stream)
        if not self.ops and self.phase is not MovePhase.DONE:
            if stream.paused and self.phase in (MovePhase.COARSE, MovePhase.FINE):
                return self._hold(min(room, stream.write_ahead), paused=True)
            self._plan(room, stream)
        if self.ops:
            return self._pop(stream)
        return self._hold(max(1, min(room, stream.write_ahead)))

    def measured(self, block: SampleBlock, stream: StreamTime) -> None:
        self._check_in_range(block)
        valid = (block.status == SampleStatus.VALID) & np.isfinite(block.displacement_m)
        if not np.any(valid):
            return
        t_s = block.time_s[valid]
        theta = (block.displacement_m[valid] - self.zero_m) / self.sensor_radius_m
        self._check_limits(theta)
        index = np.round(t_s * self.drive.rate_hz).astype(np.int64) - 1 - self._lag
        volts = self.written.volts_at(index)
        where = np.searchsorted(np.asarray(self._slip_starts), index, side="right") - 1
        for k in np.unique(where):
            seg = self.segments[k]
            sel = (where == k) & (index >= seg.valid_from)
            seg.add(t_s[sel], volts[sel], theta[sel])
        newest = int(where[-1])
        for seg in self.segments[self._closed_below : newest]:
            seg.closed = True
        self._closed_below = max(self._closed_below, newest)
        if self.phase is MovePhase.HOLD:
            self._hold_t.append(t_s)
            self._hold_theta.append(theta)
        self._learn()
        self._advance(stream)
        self.written.forget_before(int(index[-1]) - self.drive.period_samples)

    def finished(self, stream: StreamTime) -> None:
        if self.phases and self.phases[-1].name == self.phase.value:
            return
        if self.phase is not MovePhase.DONE:  # closed by a failure or an abort, at the sensor's
            # time: a phase begun at the write front, ahead of it, ends where it began
            end_s = max(stream.sensor_s, self._phase_start_s)
            self.phases.append(PhaseSpan(self.phase.value, self._phase_start_s, end_s))

    # --- what the move reports ----------------------------------------------------------

    def outcome(self) -> MoveOutcome:
        return MoveOutcome(
            target_rad=math.nan if self.target_rad is None else self.target_rad,
            tolerance_rad=self.spec.tolerance_rad,
            parked=self.parked,
            held=self.held,
            held_drift_rad=self.held_drift_rad,
            settle_s=self.settle_s,
            steps=self.cycles,
            learned_step_forward_rad=self._learned(1),
            learned_step_backward_rad=self._learned(-1),
            park_attempts=self.park_attempts,
            park_drag_rad_per_v=(self.drag.rad_per_v(-1), self.drag.rad_per_v(1)),
            phases=tuple(self.phases),
            drive_n=math.nan if self.drive.base_n is None else self.drive.base_n,
        )

    def _learned(self, direction: int) -> float:
        learner = self.steps[direction]
        return learner.step_rad if learner.learned else math.nan

    def remember(self) -> Knowledge:
        """What this move learned, for the next move on the rig."""
        k = self.knowledge
        for d, learner in self.steps.items():
            if learner.learned:
                k.step_rad[d] = learner.step_rad
        k.stroke_rad_per_v = self.stroke.rad_per_v
        return k

    # --- bookkeeping --------------------------------------------------------------------

    def _enter(self, phase: MovePhase, at_s: float) -> None:
        self.phases.append(PhaseSpan(self.phase.value, self._phase_start_s, at_s))
        self.phase, self._phase_start_s = phase, at_s

    def _open_segment(
        self,
        slip_start: int,
        cause: str,
        *,
        guard_s: float,
        direction: int = 0,
        edge_v: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        rate = self.drive.rate_hz
        valid_from = slip_start + round(guard_s * rate)
        if cause == "cycle":
            valid_from = slip_start + self.drive.rest_from_samples + round(guard_s * rate)
        seg = Segment(slip_start, valid_from, cause, direction, *edge_v)
        chains: dict[int, tuple[int, int]] = {}
        previous = self._chains[-1] if self._chains else {}
        for d in (1, -1):
            if cause == "cycle" and d == direction and d in previous:
                chain, pos = previous[d]
                chains[d] = (chain, pos + 1)
            else:
                chains[d] = (self._next_chain, 0)
                self._next_chain += 1
        self.segments.append(seg)
        self._slip_starts.append(slip_start)
        self._chains.append(chains)

    def _pop(self, stream: StreamTime) -> DriveBlock:
        op = self.ops.popleft()
        if not op.slip and op.spa_v.size > stream.write_ahead:  # a long rest: in pieces
            rest = _Op(op.spa_v[stream.write_ahead :], op.phase, op.slip, op.direction)
            self.ops.appendleft(rest)
            op = _Op(op.spa_v[: stream.write_ahead], op.phase, op.slip, op.direction)
        at = stream.written
        if op.slip == "cycle":
            period = self.drive.period_samples
            for j in range(op.spa_v.size // period):
                self._open_segment(at + j * period, "cycle", guard_s=CYCLE_GUARD_S,
                                   direction=op.direction)  # fmt: skip
            self.cycles += op.spa_v.size // period
        elif op.slip == "edge":
            edge_v = (self.written.front_v, float(op.spa_v[-1]))
            cause = "release" if self.phase is MovePhase.PARK else "edge"
            self._open_segment(at, cause, guard_s=EDGE_GUARD_S, edge_v=edge_v)
        self.written.add(op.spa_v)
        if op.slip or (op.spa_v.size > 1 and op.spa_v[0] != op.spa_v[-1]):
            guard = SCAN_GUARD_S if not op.slip else EDGE_GUARD_S
            self._still_since = self.written.count + round(guard * self.drive.rate_hz)
        if self.phase is MovePhase.PARK and op.slip == "edge":
            self._park_from = self.segments[-1].valid_from
        return DriveBlock(op.spa_v / self.drive.gain_v_per_v, op.phase)

    def _hold(self, samples: int, *, paused: bool = False) -> DriveBlock:
        spa_v = np.full(samples, self.written.front_v)
        self.written.add(spa_v)
        return DriveBlock(spa_v / self.drive.gain_v_per_v, self.phase.value, paused=paused)

    def _scan(self, from_v: float, to_v: float) -> np.ndarray:
        """A scan the rotor follows, no faster than the move's velocity limit (an edge moves
        the SPA under the rotor, which stays: the limit does not slow it)."""
        v = self.spec.velocity_rad_s
        span_rad = self.stroke.rad_per_v * abs(to_v - from_v)
        if math.pi * span_rad / (2.0 * v) > self.spec.timeout_s:  # and it is never allocated
            raise LimitError(
                f"move: velocity_rad_s = {v:.3g} is slower than a scan of {span_rad:.3g} rad "
                f"within the timeout of {self.spec.timeout_s:g} s"
            )
        return self.drive.scan(from_v, to_v, v)

    def _queue(self, spa_v: np.ndarray, slip: str = "", direction: int = 0) -> None:
        """Queue ``spa_v`` in pieces of at most a write-ahead (the engine's largest block is
        the write-ahead, and never less than a period)."""
        if spa_v.size:
            self.ops.append(_Op(spa_v, self.phase.value, slip, direction))

    # --- the origin: what is measured, and what is predicted past it --------------------

    def _measured_segment(self) -> int | None:
        for k in range(len(self.segments) - 1, -1, -1):
            if self.segments[k].count >= MIN_ORIGIN_SAMPLES:
                return k
        return None

    def _shift_rad(self, k: int) -> float:
        """The predicted shift of the origin at segment ``k``'s slip."""
        seg, stroke = self.segments[k], self.stroke.rad_per_v
        if seg.cause == "cycle":
            return self.steps[seg.direction].step_rad
        dv = seg.edge_to_v - seg.edge_from_v
        if seg.cause == "edge":  # a re-centre: as such edges did, else as the releases
            learned = self.recentre.predict_rad(dv)
            return -stroke * dv + (self.drag.predict_rad(dv) if learned is None else learned)
        if seg.cause == "release":
            return -stroke * dv + self.drag.predict_rad(dv)
        return 0.0

    def _front(self, window_s: float = ORIGIN_WINDOW_S) -> tuple[float, int, float, float]:
        """(origin at the write front, cycles pending, their worst-case error, the measured
        origin's standard error), rad."""
        m = self._measured_segment()
        if m is None:
            raise AssertionError("no segment measured")  # the move is located first
        # at rest since the last change of volts, every sample since counts: the longer the
        # rotor is still, the less noise the loop has to see
        since_s = self._still_since / self.drive.rate_hz
        origin, noise = self.segments[m].origin_rad(
            self.stroke.rad_per_v, window_s, since_s, history_s=MIX_HISTORY_S, near_v=MIX_NEAR_V
        )
        pending, spread = 0, 0.0
        for k in range(m + 1, len(self.segments)):
            shift = self._shift_rad(k)
            origin += shift
            if self.segments[k].cause == "cycle":
                pending += 1
                spread += abs(shift) * self.steps[self.segments[k].direction].uncertainty
        return origin, pending, spread, noise

    # --- learning from complete segments ------------------------------------------------

    def _learn(self) -> None:
        for k in range(self._learned_below, len(self.segments)):
            seg = self.segments[k]
            if not (seg.closed or seg.count >= LEARN_SAMPLES):
                break  # in order: a chain's rests are fed as the cycles came
            self._learned_below = k + 1
            if seg.cause == "edge":
                self._learn_edge(k)
            if seg.count >= MIN_ORIGIN_SAMPLES:
                stroke = self.stroke.rad_per_v
                origin = seg.origin_rad(stroke, 1.0)[0]
                for d, (chain, pos) in self._chains[k].items():
                    learner = self.steps[d]
                    if self._fed[d] != chain:
                        learner.break_chain()
                        self._fed[d] = chain
                    learner.rest(pos, origin + stroke * self.drive.rest_v(d))

    def _learn_edge(self, k: int) -> None:
        """The re-centring edge that opened segment ``k``: the origin's shift across it,
        beyond −k·ΔV, from the newest samples before it to the earliest after it."""
        before, after = self.segments[k - 1], self.segments[k]
        if after.first is None or after.first[0].size < EDGE_LEARN_SAMPLES:
            return
        t, v, th = before.latest(ORIGIN_WINDOW_S)
        if t.size < EDGE_LEARN_SAMPLES:
            return
        stroke = self.stroke.rad_per_v
        _, v_after, th_after = after.first
        shift = float(np.mean(th_after - stroke * v_after) - np.mean(th - stroke * v))
        dv = after.edge_to_v - after.edge_from_v
        self.recentre.edge(dv, shift + stroke * dv)

    # --- the phases ---------------------------------------------------------------------

    def _advance(self, stream: StreamTime) -> None:
        """Phase changes that measurements decide."""
        if self.phase is MovePhase.LOCATE:
            t, _, th = self.segments[0].samples()
            if t.size and t[-1] - t[0] >= LOCATE_WINDOW_S:
                here = float(np.mean(th))
                if self.target_rad is None:
                    assert self.by_rad is not None
                    self.target_rad = here + self.by_rad
                    self.spec.require_within_limits(self.target_rad)
                self.direction = 1 if self.target_rad >= here else -1
                self._enter(MovePhase.COARSE, stream.next_write_s)
        elif self.phase in (MovePhase.FINE, MovePhase.REAPPROACH):
            settled_at = self._settled()
            if settled_at is not None:
                if math.isnan(self.settle_s):
                    self.settle_s = self._in_band_since(settled_at)
                if self.phase is MovePhase.FINE:
                    self._hold_from_s = settled_at
                    self._enter(MovePhase.HOLD, settled_at)
                    t, _, th = self.segments[-1].samples()
                    self._hold_t, self._hold_theta = [t[t >= settled_at]], [th[t >= settled_at]]
                else:
                    self._enter(MovePhase.PARK, stream.next_write_s)
                    self._park_queued = False
        hold_end_s = self._hold_from_s + max(self.spec.hold_s, SETTLE_WINDOW_S)
        if self.phase is MovePhase.HOLD and stream.sensor_s >= hold_end_s:
            self._end_hold(stream)
        if self.phase is MovePhase.PARK and self._park_from is not None:
            self._read_park(stream)

    def _settled(self) -> float | None:
        """When the newest samples, all taken at the voltage now held, show the target."""
        m = self._measured_segment()
        if self.ops or m is None or m != len(self.segments) - 1:
            return None
        t, _, th = self.segments[m].samples()
        since_s = self._still_since / self.drive.rate_hz
        t_still = t >= since_s
        if not np.any(t_still) or t[-1] - t[t_still][0] < SETTLE_WINDOW_S:
            return None
        window = t_still & (t >= t[-1] - SETTLE_WINDOW_S)
        assert self.target_rad is not None
        miss_rad = abs(float(np.mean(th[window])) - self.target_rad)
        if miss_rad > SETTLED_SHARE * self.spec.tolerance_rad:
            return None
        return float(t[t_still][0])

    def _in_band_since(self, still_from_s: float) -> float:
        """The settle time: from when the rotor has stayed within the band, back from
        ``still_from_s`` (the last change of volts) by whole `SETTLE_WINDOW_S` windows that
        each average within it — a last correction made inside the band (a polish the
        loop makes on the origin's own noise) does not restart the clock; a slip does."""
        assert self.target_rad is not None
        t, _, th = self.segments[-1].samples()
        band_rad = SETTLED_SHARE * self.spec.tolerance_rad
        full = np.count_nonzero(t >= t[-1] - SETTLE_WINDOW_S)  # samples in a whole window
        since_s = still_from_s
        while True:
            sel = (t >= since_s - SETTLE_WINDOW_S) & (t < since_s)
            if np.count_nonzero(sel) < 0.9 * full:
                return since_s
            if abs(float(np.mean(th[sel])) - self.target_rad) > band_rad:
                return since_s
            since_s -= SETTLE_WINDOW_S

    def _end_hold(self, stream: StreamTime) -> None:
        end_s = self._hold_from_s + self.spec.hold_s
        t, th = np.concatenate(self._hold_t), np.concatenate(self._hold_theta)
        inside = t < max(end_s, self._hold_from_s + SETTLE_WINDOW_S)
        t, th = t[inside], th[inside]
        self._hold_t, self._hold_theta = [], []
        if th.size >= 2:
            self.held = _window(t, th)
            # wide windows where the hold allows: two 10 ms means differ by 0.52 µrad RMS
            # from the sensor's noise alone, two of 50 ms by 0.23 µrad
            window_s = float(np.clip((t[-1] - t[0]) / 4, *DRIFT_WINDOWS_S))
            first = th[t < t[0] + window_s]
            last = th[t >= t[-1] - window_s]
            self.held_drift_rad = float(np.mean(last) - np.mean(first))
        self._enter(MovePhase.PARK, max(end_s, stream.next_write_s))
        self._park_queued = False

    def _samples_between(self, from_s: float, to_s: float) -> tuple[np.ndarray, np.ndarray]:
        ts, ths = [], []
        for seg in self.segments:
            t, _, th = seg.samples()
            sel = (t >= from_s) & (t < to_s)
            ts.append(t[sel])
            ths.append(th[sel])
        return np.concatenate(ts), np.concatenate(ths)

    def _read_park(self, stream: StreamTime) -> None:
        assert self._park_from is not None and self.target_rad is not None
        from_s = self._park_from / self.drive.rate_hz
        to_s = from_s + PARKED_WINDOW_S
        if stream.sensor_s < to_s:
            return
        t, th = self._samples_between(from_s, to_s)
        if th.size < 2:
            raise LimitError(f"move: no sensor samples from {from_s:.4f} to {to_s:.4f} s "
                             "after parking: the final angle is not known")  # fmt: skip
        self.parked = _window(t, th)
        self.park_attempts += 1
        from_v, to_v = self._park_edge_v
        shift_rad = self.parked.angle_rad - self._park_expected_rad
        self.drag.edge(to_v - from_v, shift_rad)
        self._park_residual_rad = shift_rad - self.drag.predict_rad(to_v - from_v)
        self._park_from = None
        error = self.parked.angle_rad - self.target_rad
        if abs(error) <= self.spec.tolerance_rad:
            self._enter(MovePhase.DONE, to_s)
            self._end_s = to_s
        elif self.park_attempts >= self.spec.park_attempts:  # the run fails, parked recorded
            raise LimitError(
                f"move: parked {error:+.3g} rad off the target after {self.park_attempts} "
                f"releases, outside the tolerance of {self.spec.tolerance_rad:.3g} rad"
            )
        else:
            self._enter(MovePhase.REAPPROACH, stream.next_write_s)

    # --- planning the next writes -------------------------------------------------------

    def _plan(self, room: int, stream: StreamTime) -> None:
        if self.phase is MovePhase.COARSE:
            self._plan_coarse(room)
        if self.phase in (MovePhase.FINE, MovePhase.REAPPROACH):
            self._plan_fine(True, ORIGIN_WINDOW_S, stream)
        elif self.phase is MovePhase.HOLD:
            self._plan_fine(False, HOLD_WINDOW_S, stream)
        elif self.phase is MovePhase.PARK and not self._park_queued:
            self._plan_park()

    def _plan_coarse(self, room: int) -> None:
        assert self.target_rad is not None
        d, drive = self.direction, self.drive
        learner = self.steps[d]
        origin, pending, spread, _ = self._front()
        rest_v = drive.rest_v(d)
        remaining = (self.target_rad - (origin + self.stroke.rad_per_v * rest_v)) * d
        step, u = abs(learner.step_rad), learner.uncertainty
        n = math.floor((remaining - spread) / (step * (1 + u)))
        if not learner.learned:
            if pending:
                return  # wait: the first burst shows the step
            n = 0 if remaining < FINE_ONLY_STEPS * step else min(n, FIRST_BURST)
        if n < 1 and pending and remaining >= step * (1 + u):
            return  # only the pending cycles' uncertainty stops the next: wait for their
            # measurement (fine would walk the SPA's stroke over the steps left, re-centring
            # by an edge each ~150 µrad, each edge's slip unknown by a few µrad)
        if n < 1:  # within a step (as learned), or the first burst's measurement says so
            self._enter(MovePhase.FINE, self.written.count / drive.rate_hz)
            return
        period = drive.period_samples
        pad = 0
        if math.isfinite(self.spec.velocity_rad_s):
            pad = max(0, math.ceil(period * (step * drive.rate_hz / period
                                             / self.spec.velocity_rad_s - 1)))  # fmt: skip
        if pad > self.spec.timeout_s * drive.rate_hz:  # and no rest of it is ever made
            raise LimitError(
                f"move: velocity_rad_s = {self.spec.velocity_rad_s:.3g} is slower than one "
                f"step ({step:.3g} rad) within the timeout of {self.spec.timeout_s:g} s"
            )
        n = min(n, max(1, room // (period + pad)))
        if self.written.front_v != rest_v:
            self._queue(drive.edge(self.written.front_v, rest_v), "edge")
        cycle = drive.cycle(d)
        for _ in range(n if pad else 1):
            self._queue(np.tile(cycle, 1 if pad else n), "cycle", d)
            if pad:
                self._queue(np.full(pad, rest_v))

    def _change_seen(self, stream: StreamTime) -> bool:
        """The sensor has measured the volts written last for a settle window."""
        return stream.sensor_s >= self._still_since / self.drive.rate_hz + SETTLE_WINDOW_S

    def _plan_fine(self, final: bool, window_s: float, stream: StreamTime) -> None:
        """Scan to the volts that put the rotor on the target, or re-centre first. ``final``:
        the move will park from here, so the volts are kept in the band the release's drag
        is learned at (`RECENTRE_LANDING_V` ± `FINAL_BAND_V`, up to `FINAL_MAX_V`)."""
        assert self.target_rad is not None
        origin, _, _, noise = self._front(window_s)
        k = self.stroke.rad_per_v
        need_v = (self.target_rad - origin) / k
        front = self.written.front_v
        lo, hi = self._v_lo, self._v_hi
        landing = lo + RECENTRE_LANDING_V
        low, high = (landing - FINAL_BAND_V, FINAL_MAX_V) if final else (lo, hi)
        if low <= need_v <= high:
            # a correction smaller than the origin's own noise would chase the noise
            deadband = max(DEADBAND_SHARE * self.spec.tolerance_rad, DEADBAND_SIGMAS * noise)
            if not self._change_seen(stream):  # the last correction is not measured yet:
                deadband = max(deadband, self.spec.tolerance_rad)  # only a gross miss counts
            if abs(need_v - front) * k > deadband:
                self._queue(self._scan(front, need_v))
            return
        if need_v > high:  # carry the rotor up (to the target), then slip the SPA down
            top = min(need_v, hi)
            edge_to = max(lo, top - (need_v - landing))
        else:  # slip the SPA up under the rotor, by what puts the target at `landing`
            rise = min(landing - need_v, hi - lo)
            top = front if front + rise <= hi else hi - rise
            edge_to = top + rise
        if top != front:
            self._queue(self._scan(front, top))
        self._queue(self.drive.edge(top, edge_to), "edge")

    def _plan_park(self) -> None:
        front, k = self.written.front_v, self.stroke.rad_per_v
        release_to = max(0.0, self.drive.spa_min_v)
        origin, _, _, _ = self._front(HOLD_WINDOW_S)
        assert self.target_rad is not None
        # where the rotor must be before the release, for the drag to put it on the target
        # (a re-approach: the drag as the last release showed it, which one line fitted to
        # every release moves little: with hysteresis a release's shift depends on the
        # approach, and 5 releases in a row could miss the same way)
        drag_rad = self.drag.predict_rad(release_to - front) + self._park_residual_rad
        aim = self.target_rad - drag_rad
        pre_v = float(np.clip((aim - origin) / k, self._v_lo, self._v_hi))
        if abs(pre_v - front) * k > DEADBAND_SHARE * self.spec.tolerance_rad:
            self._queue(self._scan(front, pre_v))
        else:
            pre_v = front
        self._park_edge_v = (pre_v, release_to)
        self._park_expected_rad = origin + k * pre_v
        self._queue(np.full(round(PARK_PRE_HOLD_S * self.drive.rate_hz), pre_v))
        self._queue(self.drive.edge(pre_v, release_to), "edge")
        self._park_queued = True

    # --- failures -----------------------------------------------------------------------

    def _check_time(self, stream: StreamTime) -> None:
        if stream.sensor_s > self.spec.timeout_s and self.phase is not MovePhase.DONE:
            raise LimitError(
                f"move: not parked within tolerance after the timeout of "
                f"{self.spec.timeout_s:g} s (phase {self.phase.value})"
            )

    def _check_in_range(self, block: SampleBlock) -> None:
        # the sensor clips a reading past its range and flags it: such a sample never reaches
        # _check_limits, and the default soft limits are that range, so a rotor out of range
        # would be driven unseen until the timeout; any such sample fails the move at once
        out = (block.status & SampleStatus.OUT_OF_RANGE) != 0
        if np.any(out):
            spec = self.spec
            raise LimitError(
                f"move: the rotor left the sensor's range at t = "
                f"{float(block.time_s[out][0]):.4f} s (soft limits "
                f"[{spec.soft_limit_min_rad:.9g}, {spec.soft_limit_max_rad:.9g}] rad): stopped"
            )

    def _check_limits(self, theta: np.ndarray) -> None:
        spec, tol = self.spec, self.spec.tolerance_rad
        low, high = float(theta.min()), float(theta.max())
        if low < spec.soft_limit_min_rad - tol or high > spec.soft_limit_max_rad + tol:
            worst = low if low < spec.soft_limit_min_rad - tol else high
            raise LimitError(
                f"move: the rotor at {worst:.9g} rad passed a soft limit "
                f"[{spec.soft_limit_min_rad:.9g}, {spec.soft_limit_max_rad:.9g}] rad"
            )


def _window(t_s: np.ndarray, theta: np.ndarray) -> AngleWindow:
    spread = float(np.std(theta, ddof=1)) if theta.size > 1 else math.nan
    return AngleWindow(
        float(np.mean(theta)), spread / math.sqrt(theta.size), float(t_s[0]), float(t_s[-1])
    )
