"""`labrig identify`: fit the friction-inertial physics to recorded runs (issue 17).

The model is the simulated bench's own chain (PHYSICS.md): the drive of each run, quantised by
the PCI-6733 and shaped by the amplifier (gain, current-limited slew, bandwidth) as the rig
config the recording holds says, then the SPA response and the stick/slip integrator of
`sim_backend.physics`. The bare physics without the DAQ and amplifier is 3-11 % off the bench
at 1-1.5 g (the DAQ's code steps are acceleration spikes the low critical acceleration of a
loaded rotor does not survive), so the chain is not optional. The volts at the SPA do not
depend on the fitted parameters: they are built once per run.

What is fitted (PHYSICS.md, "What the data can tell"): friction enters only as torques, so the
parameters are M_s = N_c·F·f_s·R and M_k = N_c·F·f_d·R (at the rig's preload F), the rotor's
inertia I (I_eff = I + m·r_L² with the known hung mass) and the SPA stroke S0. f_s and f_d are
reported only with N_c, F, R taken as known; those, the load arm and the SPA's resonance are
held at the rig's values and marked not identified. With every run at 0 g the steps scale
with M/I: the fit then holds I and reports only M_s/I and M_k/I.

Why scipy's `least_squares` and not lmfit: one fewer dependency (scipy is there anyway), and
its Jacobian at the optimum gives the covariance directly, cov = (JᵀJ)⁻¹·s², s² the residual
variance χ²/(N−p).

The staircase: a stuck rotor can break free only at a sample-interval start, so in
stick-slip-shoot mode the step is a staircase in M_s (one stair ~ (n−2)·dt/T4 ≈ 1-2 % of M_s).
least_squares' default finite-difference step (√eps relative) sees a zero derivative there
and leaves M_s where it started; see `DIFF_STEP` for what was measured.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivers.errors import ConfigError

if TYPE_CHECKING:
    from labrig.config.schema import RigConfig
    from labrig.recording.reader import Run
    from labrig.waveforms import Waveform
    from sim_backend.bench import SimBench
    from sim_backend.physics import FrictionParams

# The first cycle starts from rest, the next ones from where the last left the rotor: a
# power drive rests at each cycle's end (the first is as the rest), a sawtooth does not (its
# first is 6-48 % over the next ones). So both sides drop the first cycle: the measured mean
# is over cycles 1.. of the run, the model's over cycles 1..MODEL_CYCLES-1 of its own, and
# a drive whose modelled cycles 1 and 2 differ by over REPEAT_TOLERANCE (no repeating cycle
# yet) is refused rather than fitted to a mean the model does not reach.
MODEL_CYCLES = 3
REPEAT_TOLERANCE = 2e-3
# A measured mean step is known no better than this share of it in the model: the staircase
# (a stair is ~0.1-0.5 % of the step) and the sample grid's one-sample timing.
MODEL_FLOOR = 1e-3
# Relative finite-difference step of the Jacobian, in the log parameters: it spans a few
# stairs (bench/bench_identify.py --strategies, docs/twin.md: sqrt(eps) and 1e-3 stall).
DIFF_STEP = 2e-2
# The fit starts from the rig's values with the static torque and the inertia scaled so (the
# staircase leaves local minima along the soft direction M/I = const), and each start's
# least squares is begun again while that lowers chi2 by over RESTART_GAIN: a stair collapses
# the trust region (scipy ends on `xtol`), a restart gives it back its full size.
START_SCALES = {"static_torque_n_m": (0.9, 1.0, 1.1), "inertia_kg_m2": (0.85, 1.0, 1.15)}
RESTART_GAIN, MAX_RESTARTS = 0.01, 6
# The best of the starts is then polished with finer steps: a step spanning stairs can stop
# on a ridge a finer one sees past (identify-28 with the first cycles left out: chi2 48 at
# M_k -2.4 % after the starts, 1.6 at -0.1 % after a 5e-3 polish).
POLISH_DIFF_STEPS = (5e-3, 1e-3)
# which parameter of `FrictionParams` each identified combination sets
IDENTIFIED_AS = {
    "static_friction": "static_torque_n_m",
    "kinetic_friction": "kinetic_torque_n_m",
    "inertia_kg_m2": "inertia_kg_m2",
    "stroke_m": "stroke_m",
}
NAMES = ("static_torque_n_m", "kinetic_torque_n_m", "inertia_kg_m2", "stroke_m")


@dataclass(frozen=True, eq=False)
class RunData:
    """One recorded run as the fit sees it."""

    number: int
    load_kg: float
    preload_n: float
    drive: Waveform
    spa_v: np.ndarray  # the chain's volts at the SPA over MODEL_CYCLES periods
    rate_hz: float
    step_rad: float  # the measured mean step along the drive direction, the first cycle left out
    sigma_rad: float  # its standard error, floored at MODEL_FLOOR of it


@dataclass(frozen=True)
class Estimate:
    name: str
    value: float
    sigma: float  # one standard deviation, from the covariance

    @property
    def relative(self) -> float:
        return self.sigma / abs(self.value)


@dataclass(frozen=True, eq=False)
class Identification:
    file: str
    runs: tuple[int, ...]
    base: FrictionParams  # the rig's values, held where not identified
    values: dict[str, float]  # the fitted parameters (NAMES, less the inertia at 0 g)
    covariance: np.ndarray  # of `values`, in their units, in their order
    measured_rad: np.ndarray
    predicted_rad: np.ndarray
    sigma_rad: np.ndarray
    evaluations: int

    @property
    def inertia_identified(self) -> bool:
        """False when every run is at 0 g: the steps then fix only torque/inertia ratios."""
        return "inertia_kg_m2" in self.values

    @property
    def estimates(self) -> tuple[Estimate, ...]:
        """The identified combinations with their standard deviations: the torques, inertia
        and stroke; at 0 g the torques per unit inertia and the stroke instead."""
        sigmas = np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))
        out = []
        for (name, value), sigma in zip(self.values.items(), sigmas, strict=True):
            if not self.inertia_identified and name.endswith("_torque_n_m"):
                inertia = self.base.inertia_kg_m2  # held: only the ratio means anything
                name = name.removesuffix("_n_m") + "_per_inertia_rad_s2"
                value, sigma = value / inertia, sigma / inertia
            out.append(Estimate(name, float(value), float(sigma)))
        return tuple(out)

    @property
    def params(self) -> FrictionParams:
        """The identified parameter set at 0 g (the rig's values where not identified)."""
        return _params(self.base, self.values, self.base.preload_n, 0.0)

    @property
    def residuals_rad(self) -> np.ndarray:
        return self.measured_rad - self.predicted_rad

    @property
    def chi2_per_dof(self) -> float:
        dof = max(1, self.measured_rad.size - len(self.values))
        return float(np.sum((self.residuals_rad / self.sigma_rad) ** 2) / dof)


def read_runs(path: Path, numbers: Sequence[int] | None = None) -> tuple[list[RunData], RigConfig]:
    """The runs to fit (all measuring runs with cycles, or ``numbers``) and the rig config."""
    from labrig import recording
    from labrig.config import rig_from_text
    from labrig.rig import sim_bench

    with recording.open(path) as rec:
        chosen = [rec.run(n) for n in numbers] if numbers else list(rec.runs)
        if not chosen:
            raise ConfigError(f"{path}: no runs to fit")
        config = rig_from_text(chosen[0].rig_config_toml, f"{path} run {chosen[0].number}")
        base = rig_physics(config, f"{path} run {chosen[0].number} rig config")
        # the bench's DAQ and amplifier, physics aside (they do not depend on it)
        bench = sim_bench(dataclasses.replace(config, faults=type(config.faults)()), base)
        data = []
        for run in chosen:
            if _after_the_first(run).size == 0:
                if numbers:
                    raise ConfigError(
                        f"{path}: run {run.number} has no measured cycle after the first to fit"
                    )
                continue
            data.append(_run_data(run, config, base, bench))
            _require_repeating(data[-1], base, path)
        if not data:
            raise ConfigError(
                f"{path}: none of its {len(chosen)} runs has a measured cycle after the first"
            )
    return data, config


def rig_physics(config: RigConfig, where: str = "rig config") -> FrictionParams:
    """The rig's values of everything the fit holds, and its starting point.

    A simulated bench: its preset with its preset file's values (`sim.preset_physics`), never
    the bench's own [sim.physics] overrides (its truth, which a test hides). A real rig: the
    preset with its [sim.physics] (the bench's preload, load arm, resonance, ... as its user
    states them; a preset file's values under them) and [motor]'s contact radius, which
    [sim.physics] may repeat but not contradict (a one-line `ConfigError` naming both), and
    [motor]'s stroke to start from unless [sim.physics] gives one (an identified preset's)."""
    from labrig.config.resolve import physics_params

    if config.uses_sim:
        return physics_params(config.sim.preset, config.sim.preset_physics)
    own, radius_m = config.sim.physics, config.motor.contact_radius_m
    try:
        params = physics_params(config.sim.preset, own)
    except ConfigError as exc:
        raise ConfigError(f"{where}: sim.physics: {exc}") from None
    if "radius_m" in own and not math.isclose(own["radius_m"], radius_m, rel_tol=1e-9):
        raise ConfigError(
            f"{where}: sim.physics.radius_m = {own['radius_m']:g} m contradicts "
            f"motor.contact_radius_m = {radius_m:g} m: a real rig's contact radius is [motor]'s"
        )
    stroke_m = own.get("stroke_m", config.motor.stroke_m_per_v * params.stroke_ref_v)
    return params.with_values(
        radius_m=radius_m,
        stroke_m=float(stroke_m),
        load_arm_m=params.load_arm_m if "load_arm_m" in own else None,  # None: [motor]'s radius
    )


def _after_the_first(run: Run) -> np.ndarray:
    """The measured steps of ``run`` but its first cycle's (from rest), the unmeasured left out."""
    steps = run.steps
    measured = [c.step_rad for c in steps.cycles if c.index >= 1] if steps is not None else []
    values = np.array(measured, dtype=float)
    return values[np.isfinite(values)]


def _require_repeating(run: RunData, base: FrictionParams, path: Path) -> None:
    """`ConfigError` if the model of ``run`` at the rig's values has no repeating cycle by its
    second (a drive without a rest whose rotor keeps speeding up or slowing down)."""
    ends = _model_ends(_params(base, {}, run.preload_n, run.load_kg), run)
    change = _cycle_change(ends[1] - ends[0], ends[2] - ends[1])
    if change is not None:
        raise ConfigError(
            f"{path}: run {run.number}: its drive's cycles still change after the first "
            f"({change}), so its mean step depends on how many were run; identify fits "
            "drives whose cycles repeat"
        )


def _cycle_change(second_rad: float, third_rad: float) -> str | None:
    """How the modelled third cycle's step differs from the second's, None within
    REPEAT_TOLERANCE (two steps of 0 rad repeat: a drive that does not move)."""
    if abs(third_rad - second_rad) <= REPEAT_TOLERANCE * abs(second_rad):
        return None
    if second_rad == 0:  # no ratio to a step that did not move
        return f"the second does not move, the third steps {third_rad:.3g} rad"
    return f"{(third_rad / second_rad - 1) * 100:+.2g} % from the second to the third"


def _run_data(run: Run, config: RigConfig, base: FrictionParams, bench: SimBench) -> RunData:
    from labrig.sequence import DriveSpec, drive_keys

    names = {p.name for p in drive_keys()}
    drive = DriveSpec(**{k: v for k, v in run.parameters.items() if k in names}).build()
    rate_hz = run.drive.rate_hz if run.drive is not None else config.daq.rate_hz
    daq_v = bench.ao.quantise(drive.samples(rate_hz, MODEL_CYCLES) / config.amplifier.gain_v_per_v)
    bench.restore({"level_v": float(daq_v[0])}, config.sim.seed)  # at rest at the drive's start
    spa_v = bench.amp.output(daq_v)
    measured = _after_the_first(run)
    mean = float(measured.mean())
    spread = float(measured.std(ddof=1) / math.sqrt(measured.size)) if measured.size > 1 else 0.0
    return RunData(
        number=run.number,
        load_kg=_mechanical(run, "load_kg", base.load_kg),
        preload_n=_mechanical(run, "preload_n", base.preload_n),
        drive=drive,
        spa_v=spa_v,
        rate_hz=rate_hz,
        step_rad=mean,
        sigma_rad=max(spread, MODEL_FLOOR * abs(mean)),
    )


def _mechanical(run: Run, name: str, rig_value: float) -> float:
    """A load or preload as set for ``run``: what the operator confirmed, else the sweep's
    value, else the sequence's fixed [physics] one (not among the run's parameters), else
    the rig's."""
    fixed = run.sequence.get("physics", {})
    for value in (run.parameters.get(f"{name}_confirmed"), run.parameters.get(name)):
        if value is not None:
            return float(value)
    return float(fixed.get(name, rig_value)) if isinstance(fixed, dict) else rig_value


def _params(
    base: FrictionParams, values: dict[str, float], preload_n: float, load_kg: float
) -> FrictionParams:
    """``base`` with the fitted torques (at the base's preload), inertia and stroke, at a run's
    preload and load; the coefficients clipped into what the model can describe (f_d <= f_s,
    a load M_k holds), so an iterate of the fit past them is still a number."""
    per_unit_f = base.contacts * base.preload_n * base.radius_m  # torque per unit coefficient
    f_s = values.get("static_torque_n_m", base.static_torque_n_m) / per_unit_f
    f_d = values.get("kinetic_torque_n_m", base.kinetic_torque_n_m) / per_unit_f
    load_torque = load_kg * base.gravity_m_s2 * base.arm_m
    f_hold = 1.001 * load_torque / (base.contacts * preload_n * base.radius_m)
    f_d = min(max(f_d, f_hold, 1e-6), 10.0)
    f_s = min(max(f_s, f_d), 10.0)
    return base.with_values(
        static_friction=f_s,
        kinetic_friction=f_d,
        inertia_kg_m2=min(max(values.get("inertia_kg_m2", base.inertia_kg_m2), 1e-15), 1.0),
        stroke_m=min(max(values.get("stroke_m", base.stroke_m), 1e-12), 1e-3),
        preload_n=preload_n,
        load_kg=load_kg,
    )


def model_step_rad(params: FrictionParams, run: RunData) -> float:
    """The mean step of ``run``'s drive on the bench chain with ``params``, the first cycle
    (from rest) left out as in the measured mean."""
    ends = _model_ends(params, run)
    return float(ends[-1] - ends[0]) / (ends.size - 1)


def _model_ends(params: FrictionParams, run: RunData) -> np.ndarray:
    """The angle at each modelled cycle's end [rad] along the drive direction, from 0 rad."""
    from sim_backend.physics import Rotor, RotorState
    from sim_backend.physics.spa import SpaResponse

    rest_v = float(run.spa_v[0])  # the drive's start, held before it (a backward one: V0)
    rest_m = rest_v * params.stroke_m_per_v
    x_m = SpaResponse(params, run.rate_hz, rest_v)(run.spa_v)
    rotor = Rotor(params, run.rate_hz, RotorState(0.0, 0.0, 0, rest_m, rest_m))
    angle = rotor.advance(x_m).angle_rad  # from 0 rad
    period = run.drive.period_samples(run.rate_hz)
    ends = angle[period - 1 :: period]
    sign = 1.0 if run.drive.direction == "forward" else -1.0
    return sign * ends


def predict(base: FrictionParams, values: dict[str, float], data: Sequence[RunData]) -> np.ndarray:
    return np.array(
        [model_step_rad(_params(base, values, r.preload_n, r.load_kg), r) for r in data]
    )


def residuals(
    log_x: np.ndarray, names: Sequence[str], base: FrictionParams, data: Sequence[RunData]
) -> np.ndarray:
    """Weighted residuals (measured − model)/σ of each run at log parameters ``log_x``."""
    values = dict(zip(names, np.exp(log_x), strict=True))
    measured = np.array([r.step_rad for r in data])
    sigma = np.array([r.sigma_rad for r in data])
    return (measured - predict(base, values, data)) / sigma


def identify(path: Path, numbers: Sequence[int] | None = None) -> Identification:
    """Fit the runs of ``path`` (see the module docstring); `ConfigError` if they cannot."""
    data, config = read_runs(path, numbers)
    base = rig_physics(config)
    return fit(data, base, str(path))


def fit(data: Sequence[RunData], base: FrictionParams, file: str) -> Identification:
    """Least squares from the rig's values; the covariance from the Jacobian, scaled by the
    residual variance."""
    loads_kg = sorted({r.load_kg for r in data})
    at_zero = loads_kg == [0.0]  # steps scale with M/I: I is not fixed
    if len(loads_kg) == 1 and not at_zero:
        # M_L/I_eff is in the data then, but weakly: a trial at 1 g alone put I +18 % off
        # (3 of its sigmas) and M_k +6 % (5 sigmas)
        raise ConfigError(
            f"{file}: every run is at one load ({loads_kg[0] * 1e3:g} g): it fixes the "
            "inertia and the torques too weakly to report; record runs at two loads or more"
        )
    names = tuple(n for n in NAMES if not (at_zero and n == "inertia_kg_m2"))
    if len(data) <= len(names):
        raise ConfigError(
            f"{file}: {len(data)} runs with cycles cannot fix {len(names)} parameters; "
            f"record at least {len(names) + 1}"
        )
    result, evaluations = _least_squares(names, base, data)
    values = np.exp(result.x)
    s2 = float(np.sum(result.fun**2)) / (len(data) - len(names))
    jac = _spanning_jacobian(result.x, names, base, data)
    cov_log = np.linalg.pinv(jac.T @ jac) * s2
    fitted = dict(zip(names, map(float, values), strict=True))
    return Identification(
        file=file,
        runs=tuple(r.number for r in data),
        base=base,
        values=fitted,
        covariance=cov_log * np.outer(values, values),  # d(value) = value·d(log value)
        measured_rad=np.array([r.step_rad for r in data]),
        predicted_rad=predict(base, fitted, data),
        sigma_rad=np.array([r.sigma_rad for r in data]),
        evaluations=evaluations,
    )


def _spanning_jacobian(
    log_x: np.ndarray, names: Sequence[str], base: FrictionParams, data: Sequence[RunData]
) -> np.ndarray:
    """The residuals' Jacobian at ``log_x`` by central differences of ±`DIFF_STEP`: across
    stairs, as the fit's own steps. The polish's last Jacobian (steps of 1e-3) can fall on
    one stair, where M_s has no slope, or across one edge, a cliff: on 8 runs through the
    emulated drivers it put M_s's sigma at 0.00 % or 3-7 % for a value 1 % off."""
    columns = []
    for j in range(len(names)):
        shift = np.zeros_like(log_x)
        shift[j] = DIFF_STEP
        up = residuals(log_x + shift, names, base, data)
        down = residuals(log_x - shift, names, base, data)
        columns.append((up - down) / (2 * DIFF_STEP))
    return np.column_stack(columns)


def _least_squares(
    names: Sequence[str], base: FrictionParams, data: Sequence[RunData]
) -> tuple[Any, int]:
    """The best of least_squares from every start (`START_SCALES`), each restarted while it
    gains, then polished (`POLISH_DIFF_STEPS`): scipy's result of the best (its Jacobian at
    its optimum), and the evaluations."""
    best, evaluations = None, 0
    for scales in itertools.product(*(START_SCALES.get(n, (1.0,)) for n in names)):
        x = np.log([getattr(base, n) * k for n, k in zip(names, scales, strict=True)])
        result, used = _descend(x, names, base, data, DIFF_STEP)
        evaluations += used
        if best is None or result.cost < best.cost:
            best = result
    assert best is not None
    for diff_step in POLISH_DIFF_STEPS:
        result, used = _descend(best.x, names, base, data, diff_step)
        evaluations += used
        if result.cost < best.cost:
            best = result
    return best, evaluations


def _descend(
    x: np.ndarray,
    names: Sequence[str],
    base: FrictionParams,
    data: Sequence[RunData],
    diff_step: float,
) -> tuple[Any, int]:
    """least_squares from ``x``, begun again while that gains: the result, the evaluations."""
    from scipy.optimize import least_squares

    result, evaluations = None, 0
    for _ in range(MAX_RESTARTS):
        again = least_squares(
            residuals, x, args=(names, base, data), diff_step=diff_step, xtol=1e-4
        )
        evaluations += again.nfev
        if result is not None and again.cost > result.cost * (1 - RESTART_GAIN):
            break
        result, x = again, again.x
    assert result is not None
    return result, evaluations
