"""Section "predictor": the design map, the height predictors it trains, and decisions and
closed loops started from the learned height, against the PCA."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from joblib import Parallel, delayed
from scipy.interpolate import RegularGridInterpolator

import atpid
from atpid.control.controllers import ControlSettings, make_controller
from atpid.learned.labels import dense_label, evaluate, response_at
from atpid.learned.predictor import KINDS, SHIPPED, HeightPredictor, _grid, shipped_predictor
from pipelines.benchmark import median_time, section, table
from pipelines.benchmark.search import study_points
from pipelines.engine.run import sweep
from pipelines.studies.train_predictor import HELDOUT, SEED, labels, map_labels, read_map

MAP = Path("data/sweeps/design_map")
DEPENDENCY = {
    "pchip": "numpy",
    "interpolation": "numpy + scipy (ndimage.map_coordinates)",
    "linear_law": "scipy (linear interpolation)",
    "network": "numpy + scipy (L-BFGS)",
}
LEARNED = atpid.DecisionSettings(atpid.PCASettings(start="learned"))  # unsure: judges the nodes' heights too
NARROW = atpid.DecisionSettings(atpid.PCASettings(start="learned", learned_unsure=0.0))  # the 6-run search alone
SPLIT = 0.03  # m: below, the optimum jumps between branches from one map node to the next


class SmoothGrid:
    """A smooth interpolation of the same grid, for comparison: scipy's RegularGridInterpolator
    on (log A, mu, g) -> log h_opt with cubic splines (the monotone cubic per axis is the
    ``pchip`` kind's). Not shipped: measured against the kinds atpid ships."""

    kind = "smooth interpolation (cubic)"

    def __init__(self, frame):
        g = _grid(frame[frame.status == "ok"])
        self.rgi = RegularGridInterpolator((g.log_amplitude, g.grain_mass, g.gravity), g.log_height, method="cubic")

    def predict(self, amplitude, grain_mass, gravity):
        a, m, g = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (amplitude, grain_mass, gravity)))
        return np.exp(self.rgi(np.column_stack([np.log(a.ravel()), m.ravel(), g.ravel()]))).reshape(a.shape)


def off_by(held: pd.DataFrame, plant, errors: tuple[float, ...]) -> np.ndarray:
    """How sharp the best height is: the robust response at h_dense (1 - e) and h_dense (1 + e)
    for each relative error e, over the dense scan's best (points x errors x 2 sides). A
    predictor whose height is off by e keeps its response within 3 % only where these are."""
    jobs = [
        delayed(response_at)(plant.replace(grain_mass=m, gravity=g), a, h * (1 + side * e))
        for a, m, g, h in zip(held.amplitude, held.grain_mass, held.gravity, held.h_dense, strict=True)
        for e in errors
        for side in (-1, 1)
    ]
    x = np.array(Parallel(n_jobs=2)(jobs), float).reshape(len(held), len(errors), 2)
    return x / held.x_dense.to_numpy()[:, None, None]


def run_map() -> tuple[float, int]:
    """The design map from scratch (``resume=never``), timed: wall seconds and points."""

    start = time.perf_counter()
    code = sweep(["+experiment=design_map", "resume=never"])
    if code != 0:
        raise SystemExit(f"the design map sweep ended with exit code {code}")
    wall = time.perf_counter() - start

    return wall, len(pd.read_parquet(MAP / "results.parquet"))


def single_call_us(predictor, repeats: int = 2000) -> float:
    """Median of five batches: one prediction per call (a scalar A, mu, g), in microseconds."""
    rng = np.random.default_rng(1)
    a = np.exp(rng.uniform(np.log(0.003), np.log(0.8), repeats))
    m, g = rng.uniform(0.06, 0.44, repeats), rng.uniform(0, 9.8, repeats)

    def batch():
        for i in range(repeats):
            predictor.predict(a[i], m[i], g[i])

    secs, _ = median_time(batch, 5)
    return 1e6 * secs / repeats


def vectorised_per_s(predictor, n: int = 100_000) -> float:
    rng = np.random.default_rng(2)
    a = np.exp(rng.uniform(np.log(0.003), np.log(0.8), n))
    m, g = rng.uniform(0.06, 0.44, n), rng.uniform(0, 9.8, n)
    secs, _ = median_time(lambda: predictor.predict(a, m, g), 5)
    return n / secs


def learned_decisions(point) -> dict:
    """One study point: the learned-start decisions (unsure and narrow), against a dense scan."""

    amplitude, mu, g, h_max = point
    plant = atpid.Plant(grain_mass=mu, gravity=g, max_height=h_max)
    x_dense = dense_label(plant, amplitude)["x_dense"]
    out = {"point": point}
    for name, settings in (("unsure", LEARNED), ("narrow", NARROW)):
        x_od, runs = decision(plant, amplitude, settings)
        out[name] = (x_od / x_dense, runs)
    return out


def decision(plant, amplitude: float, settings) -> tuple[float, int]:
    """A decision's robust response and its CM runs."""
    d = atpid.optimise_height(plant, amplitude, settings)
    return d.x_od, d.cm_runs


def decision_figures(ratio: np.ndarray, runs: np.ndarray, regular: np.ndarray) -> str:
    """Decisions judged against the dense best: within 3 % (all, below and above the split),
    the worst ratio, the CM runs."""
    low, high = (f"{np.sum(ratio[sel] <= 1.03)} / {sel.sum()}" for sel in (~regular, regular))
    return (
        f"within 3 %: {np.sum(ratio <= 1.03)} / {len(ratio)} (A < {SPLIT:g} m: {low}, A >= {SPLIT:g} m: {high}), "
        f"within 1 %: {np.sum(ratio <= 1.01)}; worst ratio {ratio.max():.3f}; CM runs median {np.median(runs):.0f}, "
        f"mean {runs.mean():.2f}, max {runs.max()}"
    )


def _misses(held: pd.DataFrame, ratio: np.ndarray, beside: np.ndarray) -> str:
    """What the held-out points that a learned decision leaves more than 3 % above the dense best
    look like in the scan: the response 1 % below and above the dense best height (``beside``,
    points x 2, over the dense best), and how many of them are isolated minima (both over 3 %)."""
    missed = np.flatnonzero(ratio > 1.03)
    if not len(missed):
        return ""
    isolated = int(np.sum((beside[missed] > 1.03).all(axis=1)))
    each = "; ".join(
        f"A = {held.amplitude.iloc[i]:.4f} m, μ = {held.grain_mass.iloc[i]:.3f}, g = {held.gravity.iloc[i]:.2f}: "
        f"ratio {ratio[i]:.3f}, the dense best's response 1 % below and above it {beside[i, 0]:.3f} and "
        f"{beside[i, 1]:.3f}"
        for i in missed
    )
    return (
        f"The held-out points the unsure search leaves more than 3 % above the dense best ({len(missed)}): {each}. "
        f"At {isolated} of them the dense best is an isolated minimum of the scan, over 3 % below the response "
        "1 % away on both sides, which a search of a few runs lands on only by chance; at the rest one side 1 % "
        "away is within 3 % of it (a sharp edge).\n\n"
    )


# the simulated compute delay of each mode: the paper's stand's 0.7 s, and the learned decision's
# (conf/experiment/schedule_learned.yaml: its measured compute, rounded up)
DELAY = {"pca": 0.7, "learned": 0.02}


def schedule_runs(measured_delay: bool) -> dict[str, dict]:
    """The schedule experiment's model-based closed loop in PCA and learned mode (Sec. 3.7)."""
    plant = atpid.Plant(grain_mass=0.1)
    out = {}
    for mode, decision in (("pca", atpid.DecisionSettings()), ("learned", LEARNED)):
        sched = ControlSettings(
            duration=15.0,
            schedule=[[0.0, 0.02], [5.0, 0.01], [10.0, 0.015]],
            compute_delay=DELAY[mode],
            measured_delay=measured_delay,
        )
        ref = atpid.run_closed_loop(plant, make_controller("closed", plant, sched), amplitude=0.02, control=sched)
        run = atpid.run_closed_loop(
            plant, make_controller("model", plant, sched, decision=decision), amplitude=0.02, control=sched
        )
        out[mode] = dict(
            reductions=100 * (1 - np.array(run.segment_amplitudes()) / np.array(ref.segment_amplitudes())),
            delays=[d for _, d in run.delays()],
            compute_ms=1e3 * run.commands.compute_s.to_numpy(),
        )
    return out


@section("predictor")
def bench_predictor(args) -> str:

    atpid.compile_kernels()
    wall, points = run_map()
    frame, plant = read_map(MAP)
    source = str(frame.source_hash.iloc[0])
    dense = map_labels(MAP, frame, plant)  # every node's dense scan, as the shipped predictor is fitted
    rows, fitted = [], {}
    held = None
    ship = shipped_predictor().kind
    for kind, fit_on in [*((k, dense) for k in KINDS), (ship, frame)]:
        name = kind if fit_on is dense else f"{kind} on the map's decisions (the labels before)"
        fit_s, predictor = median_time(lambda k=kind, t=fit_on: HeightPredictor.fit(t, plant, kind=k, source=source), 1)
        held = labels(MAP, predictor, plant, HELDOUT, SEED) if held is None else held
        predictor.heldout = evaluate(predictor, held, plant, n_jobs=2)
        with tempfile.TemporaryDirectory() as tmp:
            size = predictor.save(Path(tmp) / "p.npz").stat().st_size / 1024
        s = predictor.recorded
        fitted[name] = predictor
        rows.append(
            [
                name,
                f"{s['median_error_pct']:.2f}",
                f"{s['p95_error_pct']:.2f}",
                f"{s['max_error_pct']:.1f}",
                f"{100 * s['within_3pct_response']:.1f} %",
                f"{single_call_us(predictor):.0f}",
                f"{vectorised_per_s(predictor):.3g}",
                f"{size:.0f}",
                f"{fit_s:.1f}",
                DEPENDENCY[kind],
            ]
        )
    fit_s, smooth = median_time(lambda: SmoothGrid(dense), 1)
    s = evaluate(smooth, held, plant, n_jobs=2).figures()
    rows.append(
        [
            smooth.kind,
            f"{s['median_error_pct']:.2f}",
            f"{s['p95_error_pct']:.2f}",
            f"{s['max_error_pct']:.1f}",
            f"{100 * s['within_3pct_response']:.1f} %",
            f"{single_call_us(smooth, 200):.0f}",
            f"{vectorised_per_s(smooth, 2_000):.3g}",
            "(the grid's)",
            f"{fit_s:.1f}",
            "scipy",
        ]
    )
    pca_err = 100 * np.abs(held.h_pca - held.h_dense) / held.h_dense
    rows.append(
        [
            "PCA loop h_PCA (today's start)",
            f"{np.median(pca_err):.2f}",
            f"{np.percentile(pca_err, 95):.2f}",
            f"{pca_err.max():.1f}",
            "",
            "",
            "",
            "",
            "",
            "",
        ]
    )
    # the map's own labels: the default decision at the held-out points, against the same scans
    decided = Parallel(n_jobs=2, prefer="threads")(
        delayed(atpid.optimise_height)(plant.replace(grain_mass=m, gravity=g), a)
        for a, m, g in zip(held.amplitude, held.grain_mass, held.gravity, strict=True)
    )
    own_err = 100 * np.abs(np.array([d.h_opt for d in decided]) - held.h_dense) / held.h_dense
    own_ratio = np.array([d.x_od for d in decided]) / held.x_dense
    rows.append(
        [
            "the default decision itself (the map's labels)",
            f"{np.median(own_err):.2f}",
            f"{np.percentile(own_err, 95):.2f}",
            f"{own_err.max():.1f}",
            f"{100 * np.mean(own_ratio <= 1.03):.1f} %",
            "",
            "",
            "",
            "",
            "",
        ]
    )
    regular = (held.amplitude >= SPLIT).to_numpy()
    shipped_held = fitted[ship].heldout
    before_held = fitted[f"{ship} on the map's decisions (the labels before)"].heldout
    ship_ratio, ship_err = shipped_held.response_ratio, shipped_held.height_error_pct

    def split(ratio, err):
        parts = []
        for sel, where in ((regular, f"A >= {SPLIT:g} m"), (~regular, f"A < {SPLIT:g} m")):
            parts.append(
                f"{where} ({sel.sum()} points): median {np.median(err[sel]):.2f} %, p95 "
                f"{np.percentile(err[sel], 95):.1f} %, response within 3 % at {100 * np.mean(ratio[sel] <= 1.03):.0f} %"
            )
        return "; ".join(parts)

    between = ~np.isin(np.round(held.gravity, 2), [0.0, 1.62, 3.71, 9.81])
    errors = (0.005, 0.01, 0.02, 0.03, 0.05)
    node_step = float(np.exp(np.diff(np.log(np.unique(frame.amplitude))).mean()) - 1)
    off = off_by(held, plant, errors)
    sharp = off <= 1.03
    sharp_rows = [
        [where, *(f"{100 * sharp[sel, j].mean():.0f} %" for j in range(len(errors)))]
        for sel, where in (
            (~regular, f"A < {SPLIT:g} m ({(~regular).sum()} points)"),
            (regular, f"A >= {SPLIT:g} m ({regular.sum()} points)"),
        )
    ]

    # decisions started from the shipped predictor, at every distinct study point and at the
    # held-out points, where the predictor is unsure (the default) and with the narrow search alone
    study = study_points()
    judged = Parallel(n_jobs=2)(delayed(learned_decisions)(p) for p in study)
    study_regular = np.array([a >= SPLIT for a, *_ in study])
    costs = {"unsure": [], "narrow": [], "pca": []}
    for amplitude, mu, g, h_max in study:
        p = atpid.Plant(grain_mass=mu, gravity=g, max_height=h_max)
        for name, settings in (("unsure", LEARNED), ("narrow", NARROW), ("pca", atpid.DecisionSettings())):
            costs[name].append(median_time(lambda p=p, a=amplitude, s=settings: atpid.optimise_height(p, a, s), 3)[0])
    costs = {k: 1e3 * np.array(v) for k, v in costs.items()}
    decision_rows, on_held_ratio = [], {}
    for name, settings in (("unsure", LEARNED), ("narrow", NARROW)):
        ratio = np.array([j[name][0] for j in judged])
        runs = np.array([j[name][1] for j in judged])
        decision_rows.append([name, f"{len(study)} study points", decision_figures(ratio, runs, study_regular)])
        on_held = Parallel(n_jobs=2)(
            delayed(decision)(plant.replace(grain_mass=m, gravity=g), a, settings)
            for a, m, g in zip(held.amplitude, held.grain_mass, held.gravity, strict=True)
        )
        ratio = np.array([x for x, _ in on_held]) / held.x_dense.to_numpy()
        runs = np.array([r for _, r in on_held])
        decision_rows.append([name, f"{len(held)} held-out points", decision_figures(ratio, runs, regular)])
        on_held_ratio[name] = ratio
    misses = _misses(held, on_held_ratio["unsure"], off[:, errors.index(0.01), :])

    fixed, measured = schedule_runs(False), schedule_runs(True)
    sched_rows = []
    for label, result in (("control.compute_delay", fixed), ("measured_delay=true", measured)):
        for mode in ("pca", "learned"):
            r = result[mode]
            sched_rows.append(
                [
                    f"{DELAY[mode]:g} s" if result is fixed else label,
                    mode,
                    ", ".join(f"{x:.1f}" for x in r["reductions"]),
                    ", ".join(f"{d:.3f}" for d in r["delays"]),
                    ", ".join(f"{c:.1f}" for c in r["compute_ms"]),
                ]
            )
    shipped = shipped_predictor()
    return (
        "## The design map and the height predictor (issue: design maps and the learned predictor)\n\n"
        f"**The design map** (`+experiment=design_map`: 32 log-spaced A 0.0025-0.9 m x 20 μ 0.05-0.45 x g = 0, "
        f"1.62, 3.71, 9.81 m/s², decision-only rows, `control_mode=decision`): {points} points in **{wall:.1f} s** "
        f"on two workers, **{points / wall:.1f} points/s**; {int((frame.status == 'ok').sum())} ok.\n\n"
        f"**The models** fitted on it, judged on {len(held)} held-out points drawn at random in the domain "
        f"(A log-uniform, μ and g uniform: {int(between.sum())} of them at gravities other than the map's levels), "
        "each labelled by a dense scan (120 heights geometric over 0.4-2.5 h_PCA, then 11 between the best one's "
        "neighbours, the robust measure from the common start). Error: |h - h_dense| / h_dense; response: the robust "
        "response at the predicted height within 3 % of the dense scan's best. Speed on one core: a scalar call, "
        "and 10^5 points in one call.\n\n"
        + table(
            [
                "model",
                "median %",
                "p95 %",
                "max %",
                "response within 3 %",
                "µs per call",
                "predictions/s vectorised",
                "file kB",
                "fit s",
                "dependency",
            ],
            rows,
        )
        + "\n\n"
        f"The shipped predictor (`atpid/learned/predictors/paper.npz`, {SHIPPED.stat().st_size / 1024:.0f} "
        f"kB) is the `{shipped.kind}` kind; its file records: {shipped.recorded}.\n\n"
        f"By amplitude: the shipped kind (dense labels) {split(ship_ratio, ship_err)}. The same kind "
        f"on the map's decisions {split(before_held.response_ratio, before_held.height_error_pct)}. The default "
        f"decision itself {split(own_ratio.to_numpy(), own_err.to_numpy())}: a predictor of the map's decisions "
        "inherits their scatter where the optimum jumps between the cliff's edge and intermittent branches, and "
        "below A = 0.03 m an interpolation between nodes on different branches lies on neither.\n\n"
        "**How sharp the best is**: the robust response at the dense best height moved by a relative error e "
        "(down and up, each counted), within 3 % of the best at this share of the held-out points. A predictor "
        "whose height is off by e inherits these shares:\n\n"
        + table(["held-out points", *(f"e = {100 * e:g} %" for e in errors)], sharp_rows)
        + f"\n\nBelow A = {SPLIT:g} m even e = {100 * errors[0]:g} % keeps the response within 3 % at only "
        f"{100 * sharp[~regular, 0].mean():.0f} % of the points: a response within 3 % at 95 % of them asks for "
        f"heights more exact than that, everywhere in that range, where the map's nodes ({100 * node_step:.0f} % "
        "apart in A) lie on different branches; the learned decision below searches at the point instead.\n\n"
        "**Decisions started from the predictor** (`pca.start=learned`: bracket the prediction at ±3 %, golden "
        "sections, 6 CM runs, climbing only where the response falls by over 1 %; `unsure`, the default: where "
        "the map's nodes around the point, carried to its amplitude, differ from the prediction by over 5 % "
        "(`pca.learned_unsure`), each of them is judged first, one run apiece beyond the 6, and where one beats "
        "the prediction its bracket is searched too, in up to 5 runs more; `narrow`: "
        "`pca.learned_unsure=0`), judged by the robust measure against a dense scan's best:\n\n"
        + table(["search", "points", "decisions"], decision_rows)
        + "\n\n"
        + misses
        + f"Compute at the {len(study)} study points (one core, median of 3 each): unsure median "
        f"**{np.median(costs['unsure']):.1f} ms** (worst {costs['unsure'].max():.1f} ms), narrow "
        f"{np.median(costs['narrow']):.1f} ms, against the PCA start's {np.median(costs['pca']):.1f} ms in the same "
        f"process: **{np.median(costs['pca'] / costs['unsure']):.1f}x** less.\n\n"
        "**The schedule experiment in learned mode** (A = 0.02 → 0.01 → 0.015 m every 5 s, μ = 0.1, model-based "
        "controller; reductions against the closed damper per segment, adaptation delay per change, compute per "
        "decision as measured):\n\n"
        + table(["decision delay", "start", "reductions %", "adaptation delays s", "compute ms"], sched_rows)
        + "\n"
    )
