"""The compiled sample loops of the simulated chain, and the per-sample steps they share.

Every device and the rotor is one small per-sample function here (`slew_sample`,
`one_pole_sample`, `biquad_sample`, `faults_sample`, `spa_sample`, `rotor_step`,
`cycle_sample`, `readout_sample`); the loops are built from them: one per stage (what
`filters`, `piezo_faults` and `Rotor` call, block by block) and the fused ones, which pass each
sample through every stage in one loop without arrays between them (`spa_rotor` for
`labrig.simulation`, `bench_chain` and `sensor_block` for the simulated bench). Both give the
same numbers: the same operations on the same values in the same order
(tests/sim_backend/test_fused.py).

The physics and its events are documented in `sim_backend.physics.integrator`, the SPA in
`spa` and `piezo_faults`, the cycle windows in `labrig.analysis.steps.analyse_cycles`.

This module imports numba: it is imported on first use (by the classes that run the loops),
never by `import sim_backend`. Every function is compiled once and cached on disk.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit, types
from numba.core.caching import FunctionCache
from numba.core.runtime import rtsys
from numba.extending import overload

_step = njit(cache=True, nogil=True, inline="always")  # inlined into the loops that call it


class _CacheLoadedAsCompiled(FunctionCache):
    """numba's disk cache, loaded without the refresh of numba's registries that numba does
    before each load: that refresh imports numba's every implementation (scipy.linalg with
    them) and took ~0.5 s of a 1 s `labrig simulate`, to load machine code that calls none of
    them. The runtime it can call (NRT) is set up; a signature not in the cache is compiled
    as numba always does, its compiler refreshing the registries itself. The loads run under
    numba's compiler lock, so no compilation in another thread sees the refresh skipped."""

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        try:  # numba's internals (tested on 0.68): another numba may not have them
            rtsys.initialize(target_context)
            target_context.refresh = _no_refresh  # shadows the method for this load only
            try:
                return super().load_overload(sig, target_context)
            finally:
                del target_context.refresh
        except Exception:  # then numba's own load: slower to start, the same code
            return super().load_overload(sig, target_context)


def _no_refresh() -> None:
    pass


def _jit(func: Callable[..., Any]) -> Any:
    """njit(cache=True, nogil=True), its cache loaded as `_CacheLoadedAsCompiled` does."""
    dispatcher: Any = njit(cache=True, nogil=True)(func)
    dispatcher._cache = _CacheLoadedAsCompiled(func)
    return dispatcher


# --- per-sample steps ---------------------------------------------------------------------


@_step
def one_pole_sample(x: float, alpha: float, y: float) -> float:
    return y + alpha * (x - y)


@_step
def slew_sample(x: float, max_step: float, y: float) -> tuple[float, int]:
    step = x - y
    limited = 0
    if step > max_step:
        step = max_step
        limited = 1
    elif step < -max_step:
        step = -max_step
        limited = 1
    return y + step, limited


@_step
def biquad_sample(
    x: float, b0: float, b1: float, b2: float, a1: float, a2: float, s1: float, s2: float
) -> tuple[float, float, float]:
    # transposed direct form II: (output, next s1, next s2)
    y = b0 * x + s1
    return y, b1 * x - a1 * y + s2, b2 * x - a2 * y


@_step
def faults_sample(v: float, faults: Any) -> float:
    """Hysteresis (play operators) then creep of the volts ``v``; ``faults`` is
    `PiezoFaults.kernel_args()`, whose state arrays are updated in place."""
    thresholds, play, linear_weight, play_weight, creep_alpha, creep, creep_gain, gain, rest_v = (
        faults
    )
    shaped = linear_weight * v
    for j in range(thresholds.shape[0]):
        y = play[j]
        if y < v - thresholds[j]:
            y = v - thresholds[j]
        elif y > v + thresholds[j]:
            y = v + thresholds[j]
        play[j] = y
        shaped += play_weight * y
    crept = 0.0
    for j in range(creep_alpha.shape[0]):
        creep[j] += creep_alpha[j] * (shaped - creep[j])
        crept += creep[j] - rest_v
    return rest_v + gain * (shaped - rest_v + creep_gain * crept)


def piezo_faults(v: float, faults: Any) -> float:
    """`faults_sample`, or ``v`` itself when ``faults`` is None: chosen when a loop is
    compiled, not per sample (a branch per sample on the faults' loops costs ~4x the chain)."""
    raise NotImplementedError("compiled only")


@overload(piezo_faults, inline="always")
def _piezo_faults(v: Any, faults: Any) -> Any:
    # numba wants the implementations' signatures, annotations and all, as this one's
    def off(v: Any, faults: Any) -> Any:
        return v

    def on(v: Any, faults: Any) -> Any:
        return faults_sample(v, faults)

    return off if isinstance(faults, types.NoneType) else on


@_step
def spa_sample(
    v: float,
    faults: Any,
    filter_on: bool,
    b0: float,
    b1: float,
    b2: float,
    a1: float,
    a2: float,
    m_per_v: float,
    s1: float,
    s2: float,
) -> tuple[float, float, float]:
    """Volts at the SPA to its displacement [m]: faults, resonance, stroke. The arguments
    after ``v`` are `SpaResponse.kernel_args`, then (s1, s2), the resonance's state.
    Returns (displacement, s1, s2)."""
    v = piezo_faults(v, faults)
    if filter_on:
        v, s1, s2 = biquad_sample(v, b0, b1, b2, a1, a2, s1, s2)
    return v * m_per_v, s1, s2


@_step
def rotor_step(
    theta: float,
    omega: float,
    d: int,
    v0: float,
    v1: float,
    spa_travel: float,
    dt: float,
    inv_dt: float,
    half_dt2: float,
    eps_load: float,
    eps_static: float,
    eps_kinetic: float,
) -> tuple[float, float, int, int, float]:
    """One sample interval of the rotor (`integrator` module docstring).

    v0, v1: SPA angular velocity at the interval's start and end [rad/s]; spa_travel: the
    SPA's angle travel over the interval. Returns (theta, omega, d, event, t_event): event 1
    a slip start at the interval start, 2 a stick at t_event into it, 0 none.
    """
    a = (v1 - v0) * inv_dt  # SPA angular acceleration on this interval
    demand = a + eps_load  # friction/I_eff needed to move with the SPA
    if d == 0:
        if abs(demand) <= eps_static:
            return theta + spa_travel, v1, 0, 0, 0.0
        d = 1 if demand > 0.0 else -1
        eps_r = d * eps_kinetic - eps_load
        return theta + (v0 * dt + eps_r * half_dt2), v0 + eps_r * dt, d, 1, 0.0
    eps_r = d * eps_kinetic - eps_load
    u0 = v0 - omega  # relative velocity SPA − rotor; has the sign d while slipping
    b = a - eps_r  # its rate of change
    if u0 * d <= 0.0:
        t_c = 0.0
    elif b * d < 0.0:
        t_c = -u0 / b
    else:
        t_c = 2.0 * dt  # no zero crossing in this interval
    if t_c > dt:
        return theta + (omega * dt + eps_r * half_dt2), omega + eps_r * dt, d, 0, 0.0
    theta_c = theta + omega * t_c + 0.5 * eps_r * t_c * t_c
    omega_c = v0 + a * t_c
    tau = dt - t_c
    if abs(demand) <= eps_static:
        return theta_c + (spa_travel - (v0 * t_c + 0.5 * a * t_c * t_c)), v1, 0, 2, t_c
    d = 1 if demand > 0.0 else -1
    eps_r = d * eps_kinetic - eps_load
    return theta_c + omega_c * tau + 0.5 * eps_r * tau * tau, omega_c + eps_r * tau, d, 0, 0.0


# --- the loops of one stage, block by block -----------------------------------------------


@_jit
def one_pole(x: Any, alpha: float, y: float, out: Any) -> float:
    for i in range(x.shape[0]):
        y = one_pole_sample(x[i], alpha, y)
        out[i] = y
    return y


@_jit
def slew(x: Any, max_step: float, y: float, out: Any) -> tuple[float, int]:
    limited = 0
    for i in range(x.shape[0]):
        y, hit = slew_sample(x[i], max_step, y)
        limited += hit
        out[i] = y
    return y, limited


@_jit
def biquad(x: Any, b: Any, a: Any, state: Any, out: Any) -> None:
    s1, s2 = state[0], state[1]
    b0, b1, b2, a1, a2 = b[0], b[1], b[2], a[1], a[2]
    for i in range(x.shape[0]):
        out[i], s1, s2 = biquad_sample(x[i], b0, b1, b2, a1, a2, s1, s2)
    state[0], state[1] = s1, s2


@_jit
def faults(volts: Any, faults_args: Any, out: Any) -> None:
    for i in range(volts.shape[0]):
        out[i] = faults_sample(volts[i], faults_args)


@_jit
def advance(
    x: Any,
    rotor: Any,
    state: Any,
    angle_out: Any,
    vel_out: Any,
    stuck_out: Any,
    record: bool,
    slip_t: Any,
    stick_t: Any,
) -> tuple[int, int, int]:
    """The rotor over SPA displacements ``x`` [m]. ``rotor`` = (dt, 1/R, M_L/I_eff, M_s/I_eff,
    M_k/I_eff); ``state`` = [angle, velocity, slip direction, x[k−1], x[k−2]], updated in
    place. Returns (slip starts, sticks, index of the first non-finite sample or −1)."""
    dt, inv_r, eps_load, eps_static, eps_kinetic = rotor
    theta, omega, d, x1, x2 = state[0], state[1], int(state[2]), state[3], state[4]
    inv_dt = 1.0 / dt
    k_v = inv_dt * inv_r
    half_dt2 = 0.5 * dt * dt
    v0 = (x1 - x2) * k_v  # SPA angular velocity at the start of the interval
    n_slip = 0
    n_stick = 0
    for j in range(x.shape[0]):
        x0 = x[j]
        if not abs(x0) < math.inf:
            return n_slip, n_stick, j
        v1 = (x0 - x1) * k_v
        theta, omega, d, event, t_event = rotor_step(
            theta, omega, d, v0, v1, 0.5 * (x0 - x2) * inv_r,
            dt, inv_dt, half_dt2, eps_load, eps_static, eps_kinetic,
        )  # fmt: skip
        if event == 1:
            if record:
                slip_t[n_slip] = j * dt
            n_slip += 1
        elif event == 2:
            if record:
                stick_t[n_stick] = j * dt + t_event
            n_stick += 1
        angle_out[j] = theta
        vel_out[j] = omega
        stuck_out[j] = d == 0
        x2 = x1
        x1 = x0
        v0 = v1
    state[0], state[1], state[2], state[3], state[4] = theta, omega, d, x1, x2
    return n_slip, n_stick, -1


# --- the fused loops ----------------------------------------------------------------------


@_jit
def spa_rotor(
    volts: Any,
    src: int,
    count: int,
    spa: Any,
    spa_state: Any,
    rotor: Any,
    state: Any,
    keep: bool,
    angle_out: Any,
    vel_out: Any,
    stuck_out: Any,
    cycle_shape: Any,
    cyc: Any,
    cycles_out: Any,
) -> tuple[int, int, int]:
    """``count`` samples of a drive through the SPA and the rotor, and their cycles' steps.

    The samples are ``volts[src], volts[src + 1], …``, wrapping round to ``volts[0]`` (one
    period of a periodic drive, or all of it). ``spa``, ``spa_state``: `SpaResponse`'s;
    ``rotor``, ``state``: as in `advance`. With ``keep`` the trajectory goes to the
    ``*_out`` arrays (``count`` long); else they are not touched.

    ``cycle_shape`` = (period, rise, direction, samples in the run) in samples; ``cyc`` =
    [intervals done, place in the cycle (from −lag), and the open cycle's start angle, angle
    at the rise's end, peak after it, any stuck, stuck at the rise's end] (along the drive
    direction), updated in place. Each cycle that closes (`analyse_cycles`'s windows: at its
    period's end, or the run's last sample) adds a row [step, overshoot, loss, any stuck,
    stuck at the rise's end] to ``cycles_out``. Returns (next src, rows added, index of the
    first non-finite displacement or −1; state is then partly advanced).
    """
    dt, inv_r, eps_load, eps_static, eps_kinetic = rotor
    period, rise, direction, last = cycle_shape
    last -= 1
    theta, omega, d, x1, x2 = state[0], state[1], int(state[2]), state[3], state[4]
    s1, s2 = spa_state[0], spa_state[1]
    spa_faults, filter_on, b0, b1, b2, a1, a2, m_per_v = spa
    i, pos = int(cyc[0]), int(cyc[1])
    c_start, c_rise, c_peak, c_any, c_srise = cyc[2], cyc[3], cyc[4], cyc[5], cyc[6]
    inv_dt = 1.0 / dt
    k_v = inv_dt * inv_r
    half_dt2 = 0.5 * dt * dt
    v0 = (x1 - x2) * k_v
    n_src = volts.shape[0]
    rows = 0
    j = 0
    while j < count:  # a stretch of the cycle at a time: the lag, the rise, or after it
        if pos == 0:
            c_start = direction * theta
            c_any = 0.0
        end = 0 if pos < 0 else rise if pos < rise else period  # of the stretch, in pos
        stretch = min(end - pos, count - j, last - i + 1)  # it ends at the run's last sample
        tracked, after_rise = pos >= 0, pos >= rise
        for k in range(j, j + stretch):
            x0, s1, s2 = spa_sample(
                volts[src], spa_faults, filter_on, b0, b1, b2, a1, a2, m_per_v, s1, s2
            )
            src += 1
            if src == n_src:
                src = 0
            if not abs(x0) < math.inf:
                return src, rows, k
            v1 = (x0 - x1) * k_v
            theta, omega, d, _, _ = rotor_step(
                theta, omega, d, v0, v1, 0.5 * (x0 - x2) * inv_r,
                dt, inv_dt, half_dt2, eps_load, eps_static, eps_kinetic,
            )  # fmt: skip
            x2 = x1
            x1 = x0
            v0 = v1
            if keep:
                angle_out[k] = theta
                vel_out[k] = omega
                stuck_out[k] = d == 0
            if tracked and d == 0:
                c_any = 1.0
            if after_rise:
                along = direction * theta
                if along > c_peak:
                    c_peak = along
        j += stretch
        i += stretch
        pos += stretch  # the place of the next sample; the stretch's last was pos - 1
        along = direction * theta
        if pos == rise:
            c_rise = along
            c_peak = along
            c_srise = 1.0 if d == 0 else 0.0
        if pos > 0 and (pos == period or i == last + 1):
            cycles_out[rows, 0] = along - c_start
            cycles_out[rows, 1] = c_peak - c_rise
            cycles_out[rows, 2] = c_peak - along
            cycles_out[rows, 3] = c_any
            cycles_out[rows, 4] = c_srise
            rows += 1
            pos = 0
    state[0], state[1], state[2], state[3], state[4] = theta, omega, d, x1, x2
    spa_state[0], spa_state[1] = s1, s2
    cyc[0], cyc[1], cyc[2], cyc[3], cyc[4], cyc[5], cyc[6] = (
        i, pos, c_start, c_rise, c_peak, c_any, c_srise
    )  # fmt: skip
    return src, rows, -1


@_jit
def bench_chain(
    daq_v: Any,
    amp: Any,
    amp_state: Any,
    spa: Any,
    spa_state: Any,
    rotor: Any,
    state: Any,
    sensor: Any,
    sensor_state: Any,
    sheet_out: Any,
) -> tuple[int, int]:
    """The simulated bench after the DAQ: amplifier, SPA, rotor and the sensor's front end.

    ``amp`` = (gain, lowest and highest output [V], on, largest step per sample [V], low-pass
    alpha); ``amp_state`` = [slew level, low-pass level = output] [V]. ``spa``…``state``
    as in `spa_rotor`. ``sensor`` = (radius of the sheet [m], low-pass alpha), its state
    [low-pass level] [m]; the low-passed sheet displacement goes to ``sheet_out``. Returns
    (samples the slew limit held back, index of the first non-finite displacement or −1).
    """
    gain, out_min, out_max, amp_on, max_step, amp_alpha = amp
    dt, inv_r, eps_load, eps_static, eps_kinetic = rotor
    sheet_r, sensor_alpha = sensor
    slew_y, lp_y = amp_state[0], amp_state[1]
    sheet = sensor_state[0]
    theta, omega, d, x1, x2 = state[0], state[1], int(state[2]), state[3], state[4]
    s1, s2 = spa_state[0], spa_state[1]
    spa_faults, filter_on, b0, b1, b2, a1, a2, m_per_v = spa
    inv_dt = 1.0 / dt
    k_v = inv_dt * inv_r
    half_dt2 = 0.5 * dt * dt
    v0 = (x1 - x2) * k_v
    limited = 0
    for j in range(daq_v.shape[0]):
        target = 0.0
        if amp_on:
            target = gain * daq_v[j]
            if target < out_min:  # np.clip's order: the lower bound, then the upper
                target = out_min
            if target > out_max:
                target = out_max
        slew_y, hit = slew_sample(target, max_step, slew_y)
        limited += hit
        lp_y = one_pole_sample(slew_y, amp_alpha, lp_y)
        x0, s1, s2 = spa_sample(lp_y, spa_faults, filter_on, b0, b1, b2, a1, a2, m_per_v, s1, s2)
        if not abs(x0) < math.inf:
            return limited, j
        v1 = (x0 - x1) * k_v
        theta, omega, d, _, _ = rotor_step(
            theta, omega, d, v0, v1, 0.5 * (x0 - x2) * inv_r,
            dt, inv_dt, half_dt2, eps_load, eps_static, eps_kinetic,
        )  # fmt: skip
        x2 = x1
        x1 = x0
        v0 = v1
        sheet = one_pole_sample(sheet_r * theta, sensor_alpha, sheet)
        sheet_out[j] = sheet
    amp_state[0], amp_state[1] = slew_y, lp_y
    sensor_state[0] = sheet
    state[0], state[1], state[2], state[3], state[4] = theta, omega, d, x1, x2
    spa_state[0], spa_state[1] = s1, s2
    return limited, -1


@_step
def readout_sample(
    reading_m: float, range_m: float, analog: bool, out_of_range: int, valid: int
) -> tuple[Any, float, int]:
    """One capaNCDT reading [m] as its output quantises it (the analog 0–10 V read by a
    16-bit ±10 V AI card, or the 24-bit digital stream; rounding half to even, as np.round):
    (AI code or count, metres, status: out of range past 0 … range_m)."""
    lsb_v = 20.0 / 2**16
    clipped = reading_m
    if clipped < 0.0:  # np.clip's order: the lower bound, then the upper
        clipped = 0.0
    if clipped > range_m:
        clipped = range_m
    if analog:
        raw = np.int32(np.rint(clipped / range_m * 10.0 / lsb_v))
        measured_m = raw * lsb_v / 10.0 * range_m
    else:
        raw = np.int32(np.rint(clipped / range_m * 0xFFFFFF))
        measured_m = raw / 0xFFFFFF * range_m
    status = out_of_range if reading_m < 0.0 or reading_m > range_m else valid
    return raw, measured_m, status


@_jit
def sensor_readout(
    reading_m: Any,
    range_m: float,
    analog: bool,
    out_of_range: int,
    valid: int,
    raw_out: Any,
    measured_out: Any,
    status_out: Any,
) -> None:
    """The capaNCDT's readings [m] as its output quantises them (`readout_sample`) into AI
    codes or counts, metres and their status."""
    for i in range(reading_m.shape[0]):
        raw_out[i], measured_out[i], status_out[i] = readout_sample(
            reading_m[i], range_m, analog, out_of_range, valid
        )


@_jit
def sensor_block(
    sheet_m: Any,
    first: int,
    step: int,
    mid_m: float,
    noise_m: float,
    noise: Any,
    beyond: Any,
    beyond_m: float,
    range_m: float,
    analog: bool,
    out_of_range: int,
    valid: int,
    offset_m: float,
    raw_out: Any,
    measured_out: Any,
    status_out: Any,
) -> float:
    """A block of capaNCDT samples from the sheet displacement [m] (`bench_chain`'s): every
    ``step``-th sample from ``first``, at ``mid_m`` + it, plus its white noise (``noise``:
    standard normal draws, scaled as numpy's normal(0, noise_m) scales them), ``beyond_m``
    where ``beyond`` (empty: nowhere), quantised (`readout_sample`), less ``offset_m`` (the
    zero): the operations numpy did on the block, in the same order, so the same numbers.
    Returns the last reading [m] before the offset."""
    count = raw_out.shape[0]
    for i in range(count):  # the readings first, in measured_out: the quantising loop
        reading_m = mid_m + sheet_m[first + i * step]  # below then vectorises (4x faster)
        reading_m = reading_m + (0.0 + noise_m * noise[i])  # numpy's normal: loc + scale·z
        if beyond.shape[0] and beyond[i]:
            reading_m = beyond_m
        measured_out[i] = reading_m
    last_m = math.nan
    if count:
        last_m = readout_sample(measured_out[count - 1], range_m, analog, out_of_range, valid)[1]
    for i in range(count):
        raw_out[i], measured_m, status_out[i] = readout_sample(
            measured_out[i], range_m, analog, out_of_range, valid
        )
        measured_out[i] = measured_m - offset_m
    return last_m
