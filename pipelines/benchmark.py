"""Benchmarks: atpid against its baselines, side by side in one process.

    python -m pipelines.benchmark                 # every section
    python -m pipelines.benchmark --only integrator

Each section prints its table and replaces its own block in ``reports/benchmark.md``.
Times are medians of repeated runs after warm-up; this machine is shared, so read ratios.
"""

from __future__ import annotations

import argparse
import collections
import datetime as dt
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import atpid
from atpid import reference

REPORT = Path(__file__).resolve().parents[1] / "reports" / "benchmark.md"
SECTIONS: dict[str, Callable[[argparse.Namespace], str]] = {}


def section(name: str):
    def register(fn):
        SECTIONS[name] = fn
        return fn

    return register


def median_time(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def table(header: list[str], rows: list[list[object]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def machine() -> str:
    import numba
    import scipy

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (
        f"{dt.date.today().isoformat()}, {cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}, numba {numba.__version__}"
    )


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
    ref_amp = tight.steady_amplitude()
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
        tr.steady_amplitude(),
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


@section("compile")
def bench_compile(args) -> str:
    """The one-off compile, from an empty numba cache, against a cache load (fresh processes)."""
    import tempfile

    code = "import time, atpid; t = time.perf_counter(); atpid.compile_kernels(); print(time.perf_counter() - t)"
    cold, warm = [], []
    for _ in range(3):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            for times in (cold, warm):  # the first process compiles, the second loads its cache
                out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
                times.append(float(out.stdout))
    return (
        "## The one-off compile (issue: results a researcher can rely on)\n\n"
        "`atpid.compile_kernels()` in a fresh process with an empty numba cache (`NUMBA_CACHE_DIR`), then "
        "in a second fresh process that loads what the first cached; three of each.\n\n"
        + table(
            ["", "median s", "min s", "max s"],
            [
                ["compile (empty cache)", f"{statistics.median(cold):.1f}", f"{min(cold):.1f}", f"{max(cold):.1f}"],
                ["load (cache warm)", f"{statistics.median(warm):.2f}", f"{min(warm):.2f}", f"{max(warm):.2f}"],
            ],
        )
        + "\n\nA sweep compiles once in its main process, after validation and before the workers start; "
        "the workers load the cache. No timing column includes either.\n"
    )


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
    return run.mean_amplitude(int((duration - transient) / run.period))[0]


@section("pca")
def bench_pca(args) -> str:
    rows, notes = [], []
    for label, mu, amplitude in PCA_CASES:
        plant = atpid.Plant(grain_mass=mu)
        atpid.optimise_height(plant, amplitude)  # warm-up
        secs, result = median_time(lambda p=plant, a=amplitude: atpid.optimise_height(p, a), max(3, args.repeats // 3))
        objective = atpid.predictive_control.tuning_objective(plant, amplitude)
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
                scan.amplitude,
            ),
            ("scipy bounded Brent (1 core)", brent.evaluations, f"{1e3 * brent_s:.1f}", brent.height, brent.amplitude),
        ]
        rows += [
            [
                label,
                method,
                runs,
                ms,
                f"{height:.4f}",
                f"{amp:.4f}",
                f"{amp / scan.amplitude:.3f}",
                f"{100 * (1 - amp / result.x_ud):.1f}",
                f"{long_run_amplitude(objective, height):.4f}",
            ]
            for method, runs, ms, height, amp in methods
        ]
        notes.append(
            f"{label}: h_pred = {result.h_pred:.4f} m, h_PCA = {result.h_pca:.4f} m after {result.pca_iterations} "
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


# --- the height decision on every study point (issue: a height decision users can trust) ----

STUDIES = ("paper_cases", "amplitude_sensitivity", "mass_sensitivity", "gravity_sensitivity")
PAPER_MODE = dict(tuning=atpid.TuningSettings.paper(), objective=atpid.ObjectiveSettings(measure="paper"))
DENSE, COARSE = 120, 60  # heights of the reference scan and of the 60-point baseline


def study_points() -> list[tuple[float, float, float, float]]:
    """The distinct (A, mu, g, max_height) of the paper's studies, read from their configs."""
    from omegaconf import OmegaConf

    conf = Path(__file__).resolve().parents[1] / "conf"
    points = set()
    for name in STUDIES:
        cfg = OmegaConf.load(conf / "experiment" / f"{name}.yaml")
        params = dict(cfg.hydra.sweeper.params)
        if "+case" in params:
            for case in str(params["+case"]).split(","):
                c = OmegaConf.load(conf / "case" / f"{case}.yaml")
                points.add((float(c.amplitude), float(c.grain_mass), 9.81, 5.0))
            continue
        values = {
            k: [float(v) for v in str(params.get(k, cfg.get(k, d))).split(",")]
            for k, d in (("amplitude", 0.02), ("grain_mass", 0.1), ("gravity", 9.81))
        }
        h_max = float(cfg.get("plant", {}).get("max_height", 5.0))
        points |= {
            (a, m, g, h_max) for a in values["amplitude"] for m in values["grain_mass"] for g in values["gravity"]
        }
    # a point in several studies counts once, with the widest ceiling travel
    widest = {}
    for a, m, g, h in points:
        widest[(a, m, g)] = max(h, widest.get((a, m, g), 0.0))
    return sorted((a, m, g, h) for (a, m, g), h in widest.items())


def judge_point(point: tuple[float, float, float, float]) -> dict:
    """One study point: the default decision, the paper's tuning, Brent and a 60-point scan, each
    chosen height judged by the robust measure against the best of a dense scan."""
    amplitude, mu, g, h_max = point
    plant = atpid.Plant(grain_mass=mu, gravity=g, max_height=h_max)
    ours = atpid.optimise_height(plant, amplitude)
    paper = atpid.optimise_height(plant, amplitude, **PAPER_MODE)
    objective = atpid.predictive_control.tuning_objective(plant, amplitude)
    lo, hi = max(0.4 * ours.h_pca, plant.closed_height), min(2.5 * ours.h_pca, h_max)
    dense = atpid.brute_force_scan(objective, np.geomspace(lo, hi, DENSE))
    coarse = atpid.brute_force_scan(objective, np.geomspace(lo, hi, COARSE))
    brent = atpid.bounded_minimum(objective, (lo, hi), xatol=0.005 * ours.h_pca)
    best = dense.amplitude
    ratio = {
        "default": ours.x_od / best,
        "paper tuning": objective(paper.h_opt) / best,  # its height, judged by the robust measure
        "bounded Brent": brent.amplitude / best,
        "60-point scan": coarse.amplitude / best,
    }
    runs = {
        "default": ours.cm_runs,
        "paper tuning": paper.cm_runs,
        "bounded Brent": brent.evaluations,
        "60-point scan": coarse.evaluations,
    }
    return dict(
        point=point,
        ratio=ratio,
        runs=runs,
        outcome=ours.loop_outcome,
        h_pca=ours.h_pca,
        h_opt=ours.h_opt,
        h_dense=dense.height,
        error_pct=ours.error_pct,
        error_dense_pct=100 * abs(ours.h_pca - dense.height) / dense.height,
        simulated_s=ours.simulated_s,
    )


@section("search")
def bench_search(args) -> str:
    from joblib import Parallel, delayed

    points = study_points()
    atpid.compile_kernels()
    judged = Parallel(n_jobs=2)(delayed(judge_point)(p) for p in points)
    # cost per decision on one core, in this process, alone: the median of three
    costs = []
    for amplitude, mu, g, h_max in points:
        plant = atpid.Plant(grain_mass=mu, gravity=g, max_height=h_max)
        secs, _ = median_time(lambda p=plant, a=amplitude: atpid.optimise_height(p, a), 3)
        costs.append(secs)
    methods = list(judged[0]["ratio"])
    rows = []
    for m in methods:
        r = np.array([j["ratio"][m] for j in judged])
        runs = np.array([j["runs"][m] for j in judged])
        worst = judged[int(np.argmax(r))]["point"]
        rows.append(
            [
                m,
                f"{np.sum(r <= 1.01)} / {len(r)}",
                f"{np.sum(r <= 1.03)} / {len(r)}",
                f"{r.max():.3f}",
                f"A = {worst[0]:g}, μ = {worst[1]:g}, g = {worst[2]:g}",
                f"{np.median(runs):.0f}",
                f"{runs.max()}",
            ]
        )
    outcomes = collections.Counter(j["outcome"] for j in judged)
    sim = np.array([j["simulated_s"] for j in judged])
    err, err_dense = np.array([j["error_pct"] for j in judged]), np.array([j["error_dense_pct"] for j in judged])
    large = np.array([j["point"][0] >= 0.3 and j["point"][1] == 0.1 and j["point"][2] > 0 for j in judged])
    no_g = np.array([j["point"][2] == 0 for j in judged])
    costs = np.array(costs)
    return (
        "## The height decision on every study point (issue: a height decision users can trust)\n\n"
        f"{len(points)} distinct points of paper_cases and the amplitude, mass and gravity studies. Every "
        "chosen height is judged by the robust measure (mean per-period amplitude over periods 10-50 from "
        f"the common start) against the best of a dense scan of {DENSE} heights from 0.4 to 2.5 h_PCA "
        "judged the same way. The paper's tuning runs as published (its own two-period measure, "
        "`tuning=paper objective=paper`); its height is then judged like the others. Brent and the "
        f"{COARSE}-point scan search the robust objective over the same interval.\n\n"
        + table(
            ["method", "within 1 %", "within 3 %", "worst ratio", "worst point", "median CM runs", "max CM runs"], rows
        )
        + "\n\n"
        f"- Cost of the default decision (SM + loop + search, one core, median of 3 each): median "
        f"**{1e3 * np.median(costs):.0f} ms**, worst **{1e3 * costs.max():.0f} ms** (the paper's stand: 0.7 s); "
        f"{np.median([j['runs']['default'] for j in judged]):.0f} CM runs and {np.median(sim):.1f} s of simulated "
        f"time per decision (median; max {sim.max():.1f} s).\n"
        "- Loop outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())) + ".\n"
        f"- PCA error |h_PCA - h_opt| / h_opt: median {np.median(err):.1f} % against the search's h_opt, "
        f"{np.median(err_dense):.1f} % against the dense scan's optimum; at A >= 0.3 m, μ = 0.1: "
        f"{np.median(err[large]):.1f} % / {np.median(err_dense[large]):.1f} % (paper ≈ 4 %); without gravity: "
        f"{np.median(err[no_g]):.1f} % / {np.median(err_dense[no_g]):.1f} % (paper ≈ 2 %). h_PCA lies below the "
        f"optimum at {np.sum([j['h_pca'] < j['h_dense'] for j in judged])} of {len(judged)} points.\n"
    )


# --- sweeps on two cores -----------------------------------------------------------------

SWEEP_POINTS = ["grain_mass=0.1,0.2,0.3", "amplitude=0.01,0.02,0.05,0.09"]  # 12 points
SWEEP_SIZES = {  # label -> (extra overrides, repeats): the long jobs are repeated less, for time
    "default jobs (15 s closed loop per point)": ([], 3),
    "long jobs (10 min closed loop per point)": (["control.duration=600"], 2),
}


def _sweep(n_jobs: int, out: Path, extra: list[str]) -> tuple[float, float, float]:
    """Whole-command wall time, the job phase (first job's start to last job's end) and the
    sum of the jobs' own wall times (which grows when two jobs slow each other down)."""
    start = time.perf_counter()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pipelines.sweep",
            *SWEEP_POINTS,
            *extra,
            f"hydra.launcher.n_jobs={n_jobs}",
            f"hydra.sweep.dir={out}",
            "control.compute_delay=0.02",
            "-m",
        ],
        cwd=REPORT.parents[1],
        check=True,
        capture_output=True,
    )
    wall = time.perf_counter() - start
    import pandas as pd

    rows = pd.read_parquet(out / "results.parquet")
    end = pd.to_datetime(rows.finished)
    begin = end - pd.to_timedelta(rows.wall_s, unit="s")
    return wall, (end.max() - begin.min()).total_seconds(), float(rows.wall_s.sum())


def _busy(_=None) -> float:
    plant = atpid.Plant()
    start = time.perf_counter()
    for _ in range(300):
        atpid.simulate(plant, 0.02, 0.3922, 5.0)
    return time.perf_counter() - start


def machine_ceiling() -> float:
    """Speed-up of two identical CPU-bound processes over running them one after the other:
    what two cores give on this machine at this moment."""
    import multiprocessing

    _busy()
    with multiprocessing.get_context("fork").Pool(2) as pool:
        pool.map(_busy, [0, 0])
        ratios = []
        for _ in range(3):
            start = time.perf_counter()
            _busy(), _busy()
            serial = time.perf_counter() - start
            start = time.perf_counter()
            pool.map(_busy, [0, 0])
            ratios.append(serial / (time.perf_counter() - start))
    return statistics.median(ratios)


@section("sweep")
def bench_sweep(args) -> str:
    import tempfile

    ceiling_before = machine_ceiling()
    rows, speedups = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for label, (extra, repeats) in SWEEP_SIZES.items():
            repeats = 1 if args.quick else repeats
            runs = {1: [], 2: []}
            for r in range(repeats):
                for n in (1, 2):  # interleaved, so that load on the shared machine hits both alike
                    runs[n].append(_sweep(n, Path(tmp) / f"{len(rows)}_{n}_{r}", extra))
            wall, phase, busy = ({n: statistics.median(m[i] for m in v) for n, v in runs.items()} for i in range(3))
            for n in (1, 2):
                rows.append([label, n, f"{wall[n]:.2f}", f"{phase[n]:.2f}", f"{busy[n]:.2f}", repeats])
            serial = wall[1] - phase[1]  # Python and Hydra start-up, composing and checking, merging
            speedups.append(
                f"{label}: whole command **{wall[1] / wall[2]:.2f}×**, job phase **{phase[1] / phase[2]:.2f}×**; "
                f"the jobs together took {100 * (busy[2] / busy[1] - 1):+.1f} % with two at once; "
                f"at most {wall[1] / (serial + phase[1] / 2):.2f}× were possible for the whole command "
                f"(its {serial:.1f} s outside the jobs stay serial)"
            )
    return (
        "## Sweeps on both cores (issue: Hydra sweeps)\n\n"
        f"The 12-point sweep `{' '.join(SWEEP_POINTS)}` (control_mode=model: PCA with tuning, then the closed "
        "loop and its closed-damper reference per point), joblib launcher with 1 and 2 workers. With 1 worker "
        "joblib runs the jobs in the sweep's own process; with 2 it starts two worker processes that each "
        "import numpy, scipy, pandas, numba and Hydra and load the cached kernels (about 1.3 s). The whole "
        "command also includes starting Python and Hydra, composing and checking every point and merging the "
        "table; the job phase runs from the first job's start to the last job's end.\n\n"
        + table(["sweep", "workers", "median wall s", "job phase s", "sum of job times s", "repeats"], rows)
        + "\n\nSpeed-up with 2 workers:\n\n"
        + "\n".join(f"- {s}" for s in speedups)
        + "\n- the machine's own ceiling, two identical CPU-bound processes against one after the other: "
        + f"{ceiling_before:.2f}× before the sweeps, {machine_ceiling():.2f}× after (the host is shared)\n"
    )


# --- closed loop and recording --------------------------------------------------------------


@section("closed_loop")
def bench_closed_loop(args) -> str:
    from atpid.closed_loop import SensorSettings, run_closed_loop
    from atpid.controllers import ControlSettings, make_controller
    from atpid.recording import RecordSettings, open_stream, record

    rows = []
    stand = atpid.Plant(grain_mass=0.2)
    control = ControlSettings(duration=15.0)
    closed = run_closed_loop(stand, make_controller("closed", stand, control), amplitude=0.01, control=control)
    x_closed = closed.segment_amplitudes()[0]
    settle = {}
    for mode in ("measured", "model", "search"):
        secs, run = median_time(
            lambda m=mode: run_closed_loop(stand, make_controller(m, stand, control), amplitude=0.01, control=control),
            5,
        )
        amp = run.segment_amplitudes()[0]
        settle[mode] = run.settle_times(control.settle_band)[0]
        rows.append(
            [mode, f"{100 * (1 - amp / x_closed):.1f}", f"{settle[mode]:.2f}", len(run.commands), f"{1e3 * secs:.0f}"]
        )
    noisy = run_closed_loop(
        stand,
        make_controller("measured", stand, control),
        amplitude=0.01,
        control=control,
        sensor=SensorSettings(noise_std=0.0004),
    )
    plant = atpid.Plant(grain_mass=0.1)
    sched = ControlSettings(duration=15.0, schedule=[[0.0, 0.02], [5.0, 0.01], [10.0, 0.015]])
    ref = run_closed_loop(plant, make_controller("closed", plant, sched), amplitude=0.02, control=sched)
    model = run_closed_loop(plant, make_controller("model", plant, sched), amplitude=0.02, control=sched)
    red = 100 * (1 - np.array(model.segment_amplitudes()) / np.array(ref.segment_amplitudes()))
    delays = [d for _, d in model.delays()]
    # recording overhead: a 15 s closed-loop run and a 60 s one, and the floor of an empty file
    import tempfile

    overhead = {}
    with tempfile.TemporaryDirectory() as tmp:
        for seconds in (15.0, 60.0):
            length = ControlSettings(duration=seconds)

            def job(length=length):  # the job's simulations: the run and its closed-damper reference
                run = run_closed_loop(stand, make_controller("measured", stand, length), amplitude=0.01, control=length)
                run_closed_loop(stand, make_controller("closed", stand, length), amplitude=0.01, control=length)
                return run

            run_s, run = median_time(job, 5)
            rec_s, _ = median_time(
                lambda run=run: record(run.trajectory, Path(tmp) / "r.rrd", commands=run.commands), 7
            )
            overhead[seconds] = (rec_s, run_s)
        empty_s, _ = median_time(
            lambda: open_stream(Path(tmp) / "e.rrd", RecordSettings(rerun=True))[0].disconnect(), 7
        )
    rec_s, run_s = overhead[15.0]
    rec_60, run_60 = overhead[60.0]
    return (
        "## Closed-loop control and recording (issues: Closed-loop control, Rerun)\n\n"
        "Stand case 1 (A = 0.01 m, μ = 0.2), 15 s from rest with the damper closed; reduction of the steady "
        f"amplitude against the closed damper ({x_closed:.4f} m).\n\n"
        + table(["controller", "reduction %", "settles after (s)", "moves", "median ms per 15 s run"], rows)
        + f"\n\n- measured settles {settle['search'] / settle['measured']:.1f}× sooner than search, model "
        f"{settle['search'] / settle['model']:.1f}× sooner.\n"
        f"- measured with 0.4 mm sensor noise (1 % of the controlled response): "
        f"{100 * (1 - noisy.segment_amplitudes()[0] / x_closed):.1f} % reduction.\n"
        f"- schedule A = 0.02 → 0.01 → 0.015 m (μ = 0.1) with the model-based controller: reductions "
        f"{', '.join(f'{r:.1f}' for r in red)} %, adaptation delays {', '.join(f'{d:.3f}' for d in delays)} s, "
        f"compute per decision {', '.join(f'{1e3 * c:.0f}' for c in model.commands.compute_s)} ms "
        "(paper: 1.2 s delay of which 0.7 s compute).\n"
        f"- recording a 15 s closed-loop run at the default 200 samples/s: {1e3 * rec_s:.1f} ms against "
        f"{1e3 * run_s:.0f} ms for the job's simulations (the run and its closed-damper reference): "
        f"**{100 * rec_s / run_s:.1f} %** more. An empty recording with the default blueprint alone costs "
        f"{1e3 * empty_s:.1f} ms ({100 * empty_s / run_s:.1f} % of the run). A 60 s run: "
        f"{1e3 * rec_60:.1f} ms against {1e3 * run_60:.0f} ms, **{100 * rec_60 / run_60:.1f} %**.\n"
    )


def write_section(name: str, body: str) -> None:
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    text = REPORT.read_text() if REPORT.exists() else "# Benchmarks\n\nWritten by `python -m pipelines.benchmark`.\n"
    begin, end = f"<!-- section: {name} -->", f"<!-- end: {name} -->"
    block = f"{begin}\n_Measured {machine()}._\n\n{body.strip()}\n{end}"
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    text = pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    REPORT.write_text(text)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated of: {', '.join(SECTIONS)}")
    parser.add_argument("--repeats", type=int, default=15, help="timed repeats of the fast runs")
    parser.add_argument("--quick", action="store_true", help="skip the slowest baselines")
    parser.add_argument("--no-write", action="store_true", help="print only, leave reports/benchmark.md")
    args = parser.parse_args(argv)
    for name in args.only.split(","):
        if name not in SECTIONS:
            parser.error(f"--only: unknown section {name!r}; choose from {', '.join(SECTIONS)}")
        body = SECTIONS[name](args)
        print(body)
        if not args.no_write:
            write_section(name, body)
    if not args.no_write:
        print(f"written to {REPORT}")


if __name__ == "__main__":
    main()
