"""Section "contact": one contact stepped in the contact clock, right-hand-side evaluations
against accuracy, for the contact integrators that the kernel could use.

A grain meets the floor of the still beam at a closing speed v; from the onset the contact is
integrated in sigma, t = t_on + sigma^4 (where the Hertz damping's overlap^(1/4) is smooth, as
in the kernel), up to the instant the contact force falls to zero (after it the motion is
free). Each candidate is scipy's implementation with the Complex Model's right-hand side in
Python: the evaluations it needs are counted (deterministic), not timed. The error is that of
the overlap rate (relative to v) and of the contact's duration at the force's zero, against
DOP853 at rtol 1e-13.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

import atpid
from atpid.model import _kernel as K
from pipelines.benchmark import section, table

SPEEDS = (0.3, 1.0, 3.0)  # closing speeds, m/s
ADAPTIVE = (
    ("RK45", "Dormand-Prince 5(4), adaptive (the kernel's tableau, scipy's error norm)"),
    ("DOP853", "DOP853, adaptive"),
)
RTOLS = (1e-5, 1e-6, 1e-7, 1e-8)
FIXED = (6, 8, 12)  # DOP853 steps of one size in sigma, from the onset to the force's zero


def contact_clock(plant: atpid.Plant):
    """The floor contact's right-hand side in sigma, (x_s, v_s, x_g, v_g), base at rest (Eqs.
    24-29), and the force's zero as a terminal event."""
    ms, mg, ks, cs, g = plant.beam_mass, plant.grain_kg, plant.stiffness, plant.damping, plant.gravity
    kc, cc = plant.contact_stiffness, plant.contact_damping

    def rhs(s, y):
        force, _ = K._force(max(y[0] - y[2], 0.0), y[1] - y[3], kc, cc, False)  # Eqs. 28-29, as the kernel
        dt_ds = 4.0 * s * s * s
        return [
            dt_ds * y[1],
            dt_ds * ((-ks * y[0] - cs * y[1] - force) / ms - g),
            dt_ds * y[3],
            dt_ds * (force / mg - g),
        ]

    def force_zero(s, y):
        xi = y[0] - y[2]
        return kc * xi * math.sqrt(math.sqrt(xi)) + cc * (y[1] - y[3]) if xi > 0.0 else -1.0

    force_zero.terminal, force_zero.direction = True, -1
    return rhs, force_zero


def _errors(sol, exact, speed):
    s, y = sol.t_events[0][0], sol.y_events[0][0]
    s_ref, y_ref = exact
    return abs((y[1] - y[3]) - (y_ref[1] - y_ref[3])) / speed, abs(s**4 - s_ref**4) / s_ref**4


@section("contact")
def bench_contact(args) -> str:
    plant = atpid.Plant(grain_mass=0.1)
    rhs, force_zero = contact_clock(plant)
    x_s = plant.beam_equilibrium
    rows = []
    for speed in SPEEDS:
        y0 = [x_s, 0.0, x_s, -speed]
        span = (0.0, 1e-2**0.25)  # 10 ms: far beyond any contact here
        ref = solve_ivp(rhs, span, y0, method="DOP853", rtol=1e-13, atol=1e-18, events=force_zero)
        exact = (ref.t_events[0][0], ref.y_events[0][0])
        label = f"{speed:g} m/s ({1e3 * exact[0] ** 4:.3f} ms)"
        for method, name in ADAPTIVE:
            for rtol in RTOLS:
                sol = solve_ivp(rhs, span, y0, method=method, rtol=rtol, atol=rtol * 1e-6, events=force_zero)
                rate, duration = _errors(sol, exact, speed)
                rows.append([label, name, f"rtol {rtol:g}", sol.nfev, f"{rate:.1e}", f"{duration:.1e}"])
        for n in FIXED:
            h = exact[0] / n  # the contact's own duration in sigma, in n steps
            sol = solve_ivp(
                rhs, span, y0, method="DOP853", rtol=1.0, atol=1.0, first_step=h, max_step=h, events=force_zero
            )
            rate, duration = _errors(sol, exact, speed)
            rows.append([label, "DOP853, steps of one size", f"{n} steps", sol.nfev, f"{rate:.1e}", f"{duration:.1e}"])
    header = [
        "closing speed (to the force's zero)",
        "integrator",
        "setting",
        "evaluations",
        "rate error",
        "duration error",
    ]
    drop = np.array([x_s, 0.0, x_s + 1e-4, -1.0])
    kernel = atpid.simulate(plant, 0.0, 1.0, 0.004, state=drop)
    return (
        "## One contact in the contact clock (issue: free flight in closed form)\n\n"
        + __doc__.split("\n\n", 1)[1].replace("\n", " ").strip()
        + "\n\n"
        + table(header, rows)
        + f"\n\nFor scale: the kernel (rtol 1e-5) takes {kernel.n_steps} attempts for the same grain dropped from "
        "0.1 mm at 1 m/s (its flight in closed form; the contact to the force's zero in DOP853 steps, 12 "
        "evaluations each; from there to the release the free motion in closed form). Steps of one size in "
        "sigma suit the "
        "contact: it is self-similar, so their error hardly "
        "depends on the speed. Here the contact's own duration sets their size, which the kernel does not know "
        "in advance: it takes DOP853 steps of one size from the Hertz contact time at the closing speed (six "
        "over it at rtol 1e-5, more as rtol^(-1/8)), continues the force past its zero (a clamped force would "
        "put a kink inside the step that crosses it), locates the zero on that step and re-takes the step up "
        "to it. An undamped contact (`plant.contact_damping_factor=0`) is "
        "another matter: its force falls to zero with the overlap, at a singularity of overlap^(3/2) that the "
        "onset's clock does not smooth, and steps of one size converge there at about order 2.5.\n"
    )
