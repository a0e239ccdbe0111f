"""The baseline a user would otherwise write: the same Coulomb stick/slip model on the same
spline-smoothed drive (see sim_backend/physics/integrator.py), with scipy's event-driven
solve_ivp for every slip phase and numpy for the stick phases.

Stick: the rotor rides on the SPA until the first sample interval whose SPA acceleration
needs more than static friction (found with numpy). Slip: solve_ivp integrates
I_eff·θ̈ = d·M_k − M_L with a terminal event on the relative velocity crossing zero
(max_step = one sample, so no crossing is stepped over); there the stick test decides
between sticking and slipping on in the other direction.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from sim_backend.physics import FrictionParams


def simulate_angle_rad(
    params: FrictionParams, spa_displacement_m: np.ndarray, rate_hz: float
) -> np.ndarray:
    """Rotor angle [rad] at the end of each sample interval, starting stuck at rest."""
    dt = 1.0 / rate_hz
    r = params.radius_m
    i_eff = params.inertia_eff_kg_m2
    eps_l = params.load_torque_n_m / i_eff
    eps_s = params.static_torque_n_m / i_eff
    eps_k = params.kinetic_torque_n_m / i_eff
    xp = np.concatenate([[0.0, 0.0], spa_displacement_m])  # the SPA idles at 0 before
    n = spa_displacement_m.size
    s_knot = 0.5 * (xp[:-1] + xp[1:]) / r  # SPA angle at the start of interval j
    v_knot = np.diff(xp) / dt / r  # SPA angular velocity there
    a_int = np.diff(xp, 2) / dt**2 / r  # SPA angular acceleration on interval j

    def spa(t: float) -> tuple[int, float, float]:
        j = min(int(t / dt), n - 1)
        tau = t - j * dt
        return j, s_knot[j] + v_knot[j] * tau + 0.5 * a_int[j] * tau**2, v_knot[j] + a_int[j] * tau

    angle = np.empty(n)
    j, offset = 0, 0.0  # stuck at knot j with θ = offset + θ_s
    t, theta, omega, d = 0.0, 0.0, 0.0, 0
    stuck = True
    while j < n:
        if stuck:
            breaks = np.flatnonzero(np.abs(a_int[j:] + eps_l) > eps_s)
            k = j + int(breaks[0]) if breaks.size else n
            angle[j:k] = offset + s_knot[j + 1 : k + 1]
            if k == n:
                break
            t, theta, omega = k * dt, offset + s_knot[k], v_knot[k]
            d = 1 if a_int[k] + eps_l > 0 else -1
            j, stuck = k, False
            continue
        accel = d * eps_k - eps_l

        def rhs(_t: float, y: np.ndarray, accel: float = accel) -> list[float]:
            return [y[1], accel]

        def relative_velocity(t_: float, y: np.ndarray) -> float:
            return float(spa(t_)[2] - y[1])

        relative_velocity.terminal = True  # type: ignore[attr-defined]
        relative_velocity.direction = -d  # type: ignore[attr-defined]
        knots_s = np.arange(j + 1, n + 1) * dt
        sol = solve_ivp(
            rhs,
            (t, n * dt),
            [theta, omega],
            t_eval=knots_s,
            events=relative_velocity,
            max_step=dt,
            rtol=1e-10,
            atol=1e-15,
        )
        angle[j : j + sol.t.size] = sol.y[0]
        if sol.status != 1:  # reached the end of the drive still slipping
            break
        t = float(sol.t_events[0][0])
        theta, omega = (float(v) for v in sol.y_events[0][0])
        je, s_e, _ = spa(t)
        demand = a_int[je] + eps_l
        if abs(demand) <= eps_s:
            offset = theta - s_e
            angle[je] = offset + s_knot[je + 1]
            j, stuck = je + 1, True
        else:
            j, d = je, (1 if demand > 0 else -1)
    return angle
