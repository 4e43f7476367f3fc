"""Section "pca": the PCA loop and tuning on the paper's cases, the measures side by side."""

from __future__ import annotations

import numpy as np

import atpid
from atpid.decision.objective import mean_amplitude
from pipelines.benchmark import median_time, section, table

# --- predictive control -------------------------------------------------------------------

PCA_CASES = [
    ("case 1", 0.1, 0.02),
    ("case 2 (mu = 0.2)", 0.2, 0.01),
    ("A = 0.09, mu = 0.3", 0.3, 0.09),
    # Sec. 3.5's cases 2 and 3 with the grain masses of Sec. 2.2 (conf/case/case_2_sec2.yaml)
    ("case 2, Sec. 2.2's mu = 0.1", 0.1, 0.01),
    ("case 3, Sec. 2.2's mu = 0.2", 0.2, 0.02),
]


def long_run_amplitude(objective, height: float, duration: float = 30.0, transient: float = 5.0) -> float:
    """The robust measure over a longer window: the mean per-period amplitude from ``transient``
    to ``duration`` of a run from the objective's start."""
    run = objective.run(height, duration)
    return mean_amplitude(run, int((duration - transient) / run.period))[0]


@section("pca")
def bench_pca(args) -> str:
    rows, notes = [], []
    for label, mu, amplitude in PCA_CASES:
        plant = atpid.Plant(grain_mass=mu)
        atpid.optimise_height(plant, amplitude)  # warm-up
        secs, result = median_time(lambda p=plant, a=amplitude: atpid.optimise_height(p, a), max(3, args.repeats // 3))
        objective = atpid.decision.optimise.tuning_objective(plant, amplitude)
        grid = np.linspace(0.3, 1.5, 60) * result.h_pred
        scan_s, scan = median_time(lambda o=objective, g=grid: atpid.brute_force_scan(o, g, n_jobs=2), 3)
        serial_s, _ = median_time(lambda o=objective, g=grid: atpid.brute_force_scan(o, g, n_jobs=1), 3)
        brent_s, brent = median_time(
            lambda o=objective, h=result.h_pred: atpid.bounded_minimum(o, (0.3 * h, 1.5 * h), xatol=0.005 * h),
            3,
        )
        methods = [
            ("PCA + cliff search (1 core)", result.cm_runs, f"{1e3 * secs:.1f}", result.h_opt, result.x_od),
            (
                "60-point scan (2 threads)",
                scan.evaluations,
                f"{1e3 * scan_s:.1f} ({1e3 * serial_s:.1f} on 1)",
                scan.height,
                scan.response_amplitude,
            ),
            (
                "scipy bounded Brent (1 core)",
                brent.evaluations,
                f"{1e3 * brent_s:.1f}",
                brent.height,
                brent.response_amplitude,
            ),
        ]
        rows += [
            [
                label,
                method,
                runs,
                ms,
                f"{height:.4f}",
                f"{amp:.4f}",
                f"{amp / scan.response_amplitude:.3f}",
                f"{100 * (1 - amp / result.x_ud):.1f}",
                f"{long_run_amplitude(objective, height):.4f}",
            ]
            for method, runs, ms, height, amp in methods
        ]
        notes.append(
            f"{label}: h_pred = {result.h_pred:.4f} m, h_PCA = {result.h_start:.4f} m after {result.pca_iterations} "
            f"CM runs ({result.loop_outcome}), {result.tuning_iterations} search steps."
        )
    header = [
        "case",
        "method",
        "CM runs",
        "median ms",
        "h (m)",
        "amplitude (m)",
        "vs scan best",
        "d %",
        "30 s mean (m)",
    ]
    return (
        "## Model-based PCA against the classical searches (issue: Predictive Control Algorithm)\n\n"
        "Every method minimises the same objective, the default robust measure: the mean per-period "
        "amplitude over periods 10-50 of a CM run from the analytic first-cycle state. The paper's "
        "controller needed 0.7 s for PCA plus tuning. The last column runs the height each method chose "
        "for 30 s from the same start and gives the mean per-period amplitude from 5 s to 30 s (the same "
        "measure over a window three times longer). The last two cases are the paper's Sec. 3.5 "
        "cases 2 and 3 with the grain masses of its Sec. 2.2 (conf/case/case_2_sec2.yaml says why).\n\n"
        + table(header, rows)
        + "\n\n"
        + "\n".join(f"- {n}" for n in notes)
        + "\n"
    )
