"""Section "integrator": the Complex Model's integrator against scipy's LSODA and a fixed-step RK4."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

import atpid
from atpid.decision.objective import steady_amplitude
from atpid.model import reference
from pipelines.benchmark import median_time, section, table

# --- integrator ---------------------------------------------------------------------------


def _amplitude_on_samples(t: np.ndarray, x: np.ndarray, period: float) -> float:
    sel = t >= t[-1] - 2 * period
    return 0.5 * float(x[sel].max() - x[sel].min())


def _onsets_on_samples(plant: atpid.Plant, y: np.ndarray, height: float) -> int:
    """Contact onsets seen on a sampled solution: a gap closing between two samples."""
    floor = y[:, 2] - y[:, 0]
    ceiling = y[:, 0] + height - y[:, 2] - plant.closed_height
    return sum(int(np.sum((g[:-1] >= 0) & (g[1:] < 0))) for g in (floor, ceiling))


def _cold_start() -> tuple[float, float]:
    """Import time and first-call time of atpid.simulate in a fresh process (cache warm)."""
    code = (
        "import time; t0 = time.perf_counter(); import atpid; t1 = time.perf_counter(); "
        "atpid.simulate(atpid.Plant(), 0.02, 0.3922, 5.0); t2 = time.perf_counter(); "
        "print(t1 - t0, t2 - t1)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    imp, first = (float(v) for v in out.stdout.split())
    return imp, first


def _integrator_case(label, plant, amplitude, height, t_end, repeats, rk4=True):
    period = 1 / plant.resonance_hz
    t_ref, y_ref, onsets = reference.solve_scipy(
        plant, amplitude, height, t_end, method="DOP853", rtol=1e-10, atol=1e-12, events=True
    )
    # the reference's steady amplitude, on a continuous solution at a tolerance as tight
    tight = atpid.simulate(plant, amplitude, height, t_end, solver=atpid.SolverSettings(rtol=1e-11, atol=1e-13))
    ref_amp = steady_amplitude(tight)
    n_ref = len(onsets)
    rows = []

    def agrees_until(t, x):
        """Time until the beam departs from the reference by 1 mm."""
        off = np.abs(np.interp(t_ref, t, x) - y_ref[:, 0]) > 1e-3
        return f"{t_ref[np.argmax(off)]:.2f}" if off.any() else f"{t_end:g} (whole run)"

    def row(name, seconds, amp, n_imp, until, note=""):
        rows.append(
            [
                name,
                f"{1e3 * seconds:.2f}",
                f"{amp:.5f}",
                f"{100 * (amp / ref_amp - 1):+.3f}",
                n_imp,
                until,
                note,
            ]
        )

    atpid.simulate(plant, amplitude, height, t_end)  # warm-up (JIT / cache load)
    t_atpid, tr = median_time(lambda: atpid.simulate(plant, amplitude, height, t_end), repeats)
    row(
        "atpid.simulate (DP5 + events, rtol 1e-5)",
        t_atpid,
        steady_amplitude(tr),
        len(tr.impacts),
        agrees_until(t_ref, tr.at(t_ref)[:, 0]),
    )
    times = {"atpid": t_atpid}
    for method in ("LSODA", "RK45"):
        secs, (t, y, _) = median_time(
            lambda m=method: reference.solve_scipy(plant, amplitude, height, t_end, method=m, rtol=1e-6),
            3,
        )
        times[method] = secs
        row(
            f"scipy {method} rtol 1e-6 (Python RHS)",
            secs,
            _amplitude_on_samples(t, y[:, 0], period),
            _onsets_on_samples(plant, y, height),
            agrees_until(t, y[:, 0]),
            f"{len(t)} steps",
        )
    if rk4:
        reference.solve_rk4(plant, amplitude, height, 0.01)  # compile
        secs, (t, y) = median_time(lambda: reference.solve_rk4(plant, amplitude, height, t_end, dt=1e-6), 3)
        times["RK4"] = secs
        row(
            "numba RK4, fixed dt = 1e-6 s",
            secs,
            _amplitude_on_samples(t, y[:, 0], period),
            _onsets_on_samples(plant, y, height),
            agrees_until(t, y[:, 0]),
        )
    rows.append(
        [
            "reference: scipy DOP853 rtol 1e-10 + events",
            "",
            f"{ref_amp:.5f}",
            "",
            n_ref,
            "",
            "amplitude on atpid's rtol 1e-11 dense output",
        ]
    )
    header = [
        "solver",
        "median ms",
        "steady amplitude (m)",
        "vs ref. %",
        "impacts",
        "within 1 mm until (s)",
        "note",
    ]
    text = f"**{label}**\n\n" + table(header, rows) + "\n\n"
    ratios = [
        f"LSODA / atpid = **{times['LSODA'] / t_atpid:.0f}×**",
        f"RK45 / atpid = {times['RK45'] / t_atpid:.0f}×",
    ]
    if rk4:
        ratios.append(f"RK4 / atpid = **{times['RK4'] / t_atpid:.0f}×**")
    return text + "Speed-up: " + ", ".join(ratios) + "\n"


@section("integrator")
def bench_integrator(args) -> str:
    parts = ["## Complex Model integrator (issue: Foundation)\n"]
    case1 = atpid.Plant(grain_mass=0.1)
    parts.append(
        _integrator_case(
            "Case 1: A = 0.02 m, mu = 0.1, h = 0.3922 m, 5 s from rest",
            case1,
            0.02,
            0.3922,
            5.0,
            args.repeats,
        )
    )
    heavy = atpid.Plant(grain_mass=0.3)
    h_pred = atpid.predict_height(heavy, atpid.simplified_amplitude(heavy, 0.09))
    parts.append(
        _integrator_case(
            f"Heavy case: A = 0.09 m, mu = 0.3, h = h_pred = {h_pred:.4f} m, 10 s",
            heavy,
            0.09,
            h_pred,
            10.0,
            max(3, args.repeats // 3),
            rk4=not args.quick,
        )
    )
    parts.append(
        "At h_pred the heavy case is in the irregular regime of the paper's Fig. 19: the motion is chaotic, "
        "so any two solvers (the reference at rtol 1e-10 against itself at 1e-11 included) part by 1 mm "
        "after a few seconds and the last-two-period amplitude is one draw of a fluctuating quantity. "
        "There the speed and the time the solvers stay within 1 mm of the reference are the comparison, "
        "not the amplitude.\n"
    )
    imports, first = _cold_start()
    parts.append(
        f"Cold start in a fresh process with numba's cache warm: `import atpid` {imports:.2f} s, "
        f"first `simulate` of case 1 {first:.2f} s (the first run after a change of the kernel compiles "
        "it, about 10-20 s, once).\n"
    )
    return "\n".join(parts)
