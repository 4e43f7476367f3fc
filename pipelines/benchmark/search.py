"""Section "search": the height decision at every distinct point of the paper's studies against a dense scan."""

from __future__ import annotations

import collections

import numpy as np
from joblib import Parallel, delayed

import atpid
from pipelines.benchmark import median_time, section, table
from pipelines.engine.plan import compose_points

# --- the height decision on every study point (issue: a height decision users can trust) ----

STUDIES = ("paper_cases", "amplitude_sensitivity", "mass_sensitivity", "gravity_sensitivity")
PAPER_MODE = atpid.DecisionSettings.paper()
DENSE, COARSE = 120, 60  # heights of the reference scan and of the 60-point baseline


def study_points() -> list[tuple[float, float, float, float]]:
    """The distinct (A, mu, g, max_height) of the paper's studies, as the sweeper composes them
    through Hydra (``pipelines.engine.plan``)."""

    points = set()
    for name in STUDIES:
        for point in compose_points([f"+experiment={name}"]):
            c = point.config
            points.add((c["amplitude"], c["grain_mass"], c["gravity"], c["plant"]["max_height"]))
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
    paper = atpid.optimise_height(plant, amplitude, PAPER_MODE)
    objective = atpid.decision.optimise.tuning_objective(plant, amplitude)
    lo, hi = max(0.4 * ours.h_start, plant.closed_height), min(2.5 * ours.h_start, h_max)
    dense = atpid.brute_force_scan(objective, np.geomspace(lo, hi, DENSE))
    coarse = atpid.brute_force_scan(objective, np.geomspace(lo, hi, COARSE))
    brent = atpid.bounded_minimum(objective, (lo, hi), xatol=0.005 * ours.h_start)
    best = dense.response_amplitude
    ratio = {
        "default": ours.x_od / best,
        "paper tuning": objective(paper.h_opt) / best,  # its height, judged by the robust measure
        "bounded Brent": brent.response_amplitude / best,
        "60-point scan": coarse.response_amplitude / best,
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
        h_pca=ours.h_start,
        h_opt=ours.h_opt,
        h_dense=dense.height,
        error_pct=ours.error_pct,
        error_dense_pct=100 * abs(ours.h_start - dense.height) / dense.height,
        simulated_s=ours.simulated_s,
    )


@section("search")
def bench_search(args) -> str:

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
