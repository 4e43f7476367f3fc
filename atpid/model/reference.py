"""Reference solvers for the Complex Model, used to verify and benchmark ``atpid.simulate``.

The same equations as the kernel, written plainly: a Python right-hand side for scipy's
``solve_ivp`` (optionally with contact events and restarts), and a numba fixed-step RK4.
These are baselines; ``atpid.simulate`` is the integrator the project uses.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from scipy.integrate import solve_ivp

from atpid.model.plant import Plant
from atpid.model.simplified import excitation_frequency


def make_rhs(plant: Plant, amplitude: float, height: float, frequency: float | None = None):
    """Right-hand side f(t, y) of Eqs. (24)-(35) for y = (x_s, v_s, x_g, v_g), constant h."""
    ms, mg, ks, cs, g = plant.beam_mass, plant.grain_kg, plant.stiffness, plant.damping, plant.gravity
    kc, cc, two_r = plant.contact_stiffness, plant.contact_damping, plant.closed_height
    w = 2 * math.pi * excitation_frequency(plant, frequency)

    def rhs(t, y):
        x_s, v_s, x_g, v_g = y
        u = amplitude * math.sin(w * t)
        ud = amplitude * w * math.cos(w * t)
        f1 = f2 = 0.0
        xi1 = x_s - x_g
        if xi1 > 0:
            f1 = max(kc * xi1**1.5 + cc * (v_s - v_g) * xi1**0.25, 0.0)
        xi2 = x_g + two_r - x_s - height
        if xi2 > 0:
            f2 = max(kc * xi2**1.5 + cc * (v_g - v_s) * xi2**0.25, 0.0)
        a_s = (ks * (u - x_s) + cs * (ud - v_s) - ms * g - f1 + f2) / ms
        a_g = -g + (f1 - f2) / mg
        return [v_s, a_s, v_g, a_g]

    return rhs


def solve_scipy(
    plant: Plant,
    amplitude: float,
    height: float,
    t_end: float,
    *,
    method: str = "LSODA",
    rtol: float = 1e-6,
    atol: float = 1e-9,
    state=None,
    t0: float = 0.0,
    events: bool = False,
    frequency: float | None = None,
):
    """Integrate with scipy; with ``events`` every contact onset and release is located and
    the integration restarted there (so no step straddles a change of the force law).

    Returns (t, y, onset_times): dense arrays of step ends and the located onset times.
    """
    rhs = make_rhs(plant, amplitude, height, frequency)
    two_r = plant.closed_height
    y = np.asarray(plant.rest_state() if state is None else state, dtype=float)
    if not events:
        sol = solve_ivp(rhs, (t0, t_end), y, method=method, rtol=rtol, atol=atol)
        return sol.t, sol.y.T, np.empty(0)

    def floor_gap(t, y):
        return y[2] - y[0]

    def ceiling_gap(t, y):
        return y[0] + height - y[2] - two_r

    floor_gap.terminal = ceiling_gap.terminal = True
    ts, ys, onsets = [np.array([t0])], [y[None, :]], []
    t = t0
    while t < t_end:
        sol = solve_ivp(rhs, (t, t_end), y, method=method, rtol=rtol, atol=atol, events=(floor_gap, ceiling_gap))
        ts.append(sol.t[1:])
        ys.append(sol.y.T[1:])
        t, y = sol.t[-1], sol.y[:, -1].copy()
        if sol.status == 1:  # an event: note onsets (gap closing), restart from there
            for which, (te, ye) in enumerate(zip(sol.t_events, sol.y_events)):
                if len(te):
                    t, y = te[0], ye[0].copy()
                    closing = (y[3] - y[1]) < 0 if which == 0 else (y[1] - y[3]) < 0
                    if closing:
                        onsets.append(t)
            # nudge past the root so the same event does not fire again at once
            step = solve_ivp(rhs, (t, t + 1e-12), y, method="RK45", rtol=1e-12, atol=1e-15)
            t, y = step.t[-1], step.y[:, -1].copy()
        elif sol.status < 0:
            raise RuntimeError(sol.message)
    return np.concatenate(ts), np.concatenate(ys), np.array(onsets)


@nb.njit(cache=True)
def _rk4(p, y0, t0, t_end, dt, height):
    ms, mg, ks, cs, g, two_r, kc, cc, amp, w = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9]
    n = int(round((t_end - t0) / dt))
    out = np.empty((n + 1, 4))
    y = y0.copy()
    out[0] = y
    k = np.empty((4, 4))
    tmp = np.empty(4)
    for i in range(n):
        t = t0 + i * dt
        for s in range(4):
            if s == 0:
                ts = t
                for j in range(4):
                    tmp[j] = y[j]
            else:
                ts = t + (dt if s == 3 else 0.5 * dt)
                c = dt if s == 3 else 0.5 * dt
                for j in range(4):
                    tmp[j] = y[j] + c * k[s - 1, j]
            u = amp * math.sin(w * ts)
            ud = amp * w * math.cos(w * ts)
            f1 = 0.0
            f2 = 0.0
            xi1 = tmp[0] - tmp[2]
            if xi1 > 0:
                f1 = max(kc * xi1 * math.sqrt(xi1) + cc * (tmp[1] - tmp[3]) * math.sqrt(math.sqrt(xi1)), 0.0)
            xi2 = tmp[2] + two_r - tmp[0] - height
            if xi2 > 0:
                f2 = max(kc * xi2 * math.sqrt(xi2) + cc * (tmp[3] - tmp[1]) * math.sqrt(math.sqrt(xi2)), 0.0)
            k[s, 0] = tmp[1]
            k[s, 1] = (ks * (u - tmp[0]) + cs * (ud - tmp[1]) - ms * g - f1 + f2) / ms
            k[s, 2] = tmp[3]
            k[s, 3] = -g + (f1 - f2) / mg
        for j in range(4):
            y[j] += dt / 6.0 * (k[0, j] + 2 * k[1, j] + 2 * k[2, j] + k[3, j])
        out[i + 1] = y
    return out


def solve_rk4(
    plant: Plant,
    amplitude: float,
    height: float,
    t_end: float,
    *,
    dt: float = 1e-6,
    state=None,
    t0: float = 0.0,
    frequency: float | None = None,
):
    """Fixed-step classical RK4 (numba) at step ``dt``; returns (t, y)."""
    w = 2 * math.pi * excitation_frequency(plant, frequency)
    p = np.array(
        [
            plant.beam_mass,
            plant.grain_kg,
            plant.stiffness,
            plant.damping,
            plant.gravity,
            plant.closed_height,
            plant.contact_stiffness,
            plant.contact_damping,
            amplitude,
            w,
        ]
    )
    y0 = np.asarray(plant.rest_state() if state is None else state, dtype=float)
    y = _rk4(p, y0, float(t0), float(t_end), dt, float(height))
    return t0 + dt * np.arange(len(y)), y
