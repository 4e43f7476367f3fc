"""The designer's charts, beyond the paper: a design map's decisions as cells over (log A, mu),
one cell per map node and one panel per gravity (the data as it is: no contour smooths the
optimum's jumps), and its predictor's held-out error beside the PCA's."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.patches import Patch

from atpid.decision.pca import LoopOutcome
from atpid.learned.predictor import HeightPredictor
from pipelines.report.load import DECIDING, tagged
from pipelines.report.style import save

BEYOND = "beyond the paper"
# (column, what it is, colour map, levels) of each map
MAPS = (
    ("h_over_a", "optimal height over amplitude h_opt / A", "viridis", None),
    ("efficiency_pct", "damping efficiency d (%)", "magma", "linear"),
    # 1-2-5 steps on a log scale: the errors span three decades
    ("error_pct", "PCA error |h_PCA - h_opt| / h_opt (%)", "cividis", np.array([0, 0.5, 1, 2, 5, 10, 20, 50, 100])),
)
OUTCOMES = [o.value for o in LoopOutcome]
OUTCOME_COLOURS = ["#1b9e77", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#d95f02", "#a6761d"]


def design_map_figures(data: pd.DataFrame, out: Path, written: list[Path]) -> None:
    """Every design map among the sweeps: its maps, and its predictor's error if trained."""
    rows = tagged(data, "design_map")
    rows = rows[rows.control_mode.isin(DECIDING)]
    for sweep, d in rows.groupby("sweep"):
        if min(d.amplitude.nunique(), d.grain_mass.nunique()) < 2:  # a map needs an area
            continue
        prefix = "design_map" if sweep == "design_map" else f"design_map_{sweep}"
        _maps(d, out, prefix, written)
        predictor = Path(d.sweep_dir.iloc[0]) / "predictor.npz"
        if predictor.is_file():
            _predictor_error(predictor, out, prefix, written)


def _grid(d: pd.DataFrame, column: str):
    """(A levels, mu levels, values[mu, A]) of one gravity's rows; NaN where a point failed."""
    a, m = np.unique(d.amplitude), np.unique(d.grain_mass)
    values = np.full((len(m), len(a)), np.nan)
    ok = d[d.status == "ok"]
    values[np.searchsorted(m, ok.grain_mass), np.searchsorted(a, ok.amplitude)] = ok[column].to_numpy(float)
    return a, m, values


def _panels(gravities, title: str):
    n = len(gravities)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n + 1.2, 3.7), sharex=True, sharey=True, squeeze=False)
    fig.suptitle(f"Design map ({BEYOND}): {title}", fontsize=11)
    for ax, g in zip(axes[0], gravities, strict=True):
        ax.set_xscale("log")
        ax.set_title(f"g = {g:g} m/s²", fontsize=10)
        ax.set_xlabel("excitation amplitude A (m)")
    axes[0, 0].set_ylabel("grain mass fraction μ")
    return fig, axes[0]


def _maps(d: pd.DataFrame, out: Path, prefix: str, written: list[Path]) -> None:
    d = d.assign(h_over_a=d.h_opt / d.amplitude)
    gravities = sorted(d.gravity.unique())
    points = f"{len(d)} decisions, {int((d.status == 'ok').sum())} ok, one cell each; white: failed"
    for column, what, cmap, levels in MAPS:
        fig, axes = _panels(gravities, what)
        values = d.loc[d.status == "ok", column]
        if levels is None:  # h_opt / A: log-spaced over the data's span
            levels = np.geomspace(max(values.min(), 1e-3), values.max(), 12)
        elif isinstance(levels, str):  # the efficiency: 2.5 % steps from the data's lowest to 100 %
            levels = np.arange(2.5 * np.floor(values.min() / 2.5), 100.0 + 1e-9, 2.5)
        extend = "max" if values.max() > levels[-1] else "neither"
        norm = BoundaryNorm(levels, plt.get_cmap(cmap).N, extend=extend)
        for ax, g in zip(axes, gravities, strict=True):
            a, m, v = _grid(d[d.gravity == g], column)
            cells = ax.pcolormesh(_edges(a, log=True), _edges(m), np.ma.masked_invalid(v), cmap=cmap, norm=norm)
        bar = fig.colorbar(cells, ax=list(axes), shrink=0.9, pad=0.02, extend=extend)
        bar.set_label(what)
        if column in ("h_over_a", "error_pct"):
            ticks = levels[::2] if column == "h_over_a" else levels
            bar.set_ticks(ticks, labels=[f"{x:.2g}" for x in ticks])
        fig.text(0.01, 0.99, points, fontsize=7, color="0.35", va="top")
        save(fig, out, f"{prefix}_{column}", written, layout=False)
    fig, axes = _panels(gravities, "how the PCA loop ended")
    cmap = ListedColormap(OUTCOME_COLOURS[: len(OUTCOMES)])
    norm = BoundaryNorm(np.arange(len(OUTCOMES) + 1) - 0.5, cmap.N)
    for ax, g in zip(axes, gravities, strict=True):
        sub = d[d.gravity == g]
        code = sub.loop_outcome.map({o: i for i, o in enumerate(OUTCOMES)}).astype(float)
        a, m, v = _grid(sub.assign(code=code), "code")
        ax.pcolormesh(_edges(a, log=True), _edges(m), np.ma.masked_invalid(v), cmap=cmap, norm=norm)
    seen = [o for o in OUTCOMES if o in set(d.loop_outcome)]
    handles = [Patch(color=OUTCOME_COLOURS[OUTCOMES.index(o)], label=o.replace("_", " ")) for o in seen]
    fig.subplots_adjust(right=0.88)
    fig.legend(
        handles=handles,
        loc="center left",
        bbox_to_anchor=(0.885, 0.5),
        fontsize=8,
        title="loop outcome",
        title_fontsize=8,
    )
    fig.text(0.01, 0.99, points, fontsize=7, color="0.35", va="top")
    save(fig, out, f"{prefix}_loop_outcome", written, layout=False)


def _edges(levels: np.ndarray, log: bool = False) -> np.ndarray:
    """Cell edges half-way between grid levels (geometrically on a log axis)."""
    x = np.log(levels) if log else levels
    mid = 0.5 * (x[1:] + x[:-1])
    edges = np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])
    return np.exp(edges) if log else edges


def _predictor_error(path: Path, out: Path, prefix: str, written: list[Path]) -> None:
    """The predictor's and the PCA's height error on the held-out points, over A (in the style
    of Figs. 27b-29b), against the dense scans' optimum."""

    predictor = HeightPredictor.load(path)
    held = predictor.heldout
    if held is None or "h_pca" not in held.frame:
        return
    f = held.frame
    learned = held.height_error_pct
    pca = 100 * np.abs(f.h_pca - f.h_dense) / f.h_dense
    floor = 0.01  # %: an error below it is drawn on it (the nodes' own points are exact)
    fig, ax = plt.subplots(figsize=(7.4, 4.6))
    ax.scatter(f.amplitude, np.maximum(pca, floor), marker="x", color="0.55", s=18, lw=0.8, label="h_PCA (the loop)")
    scatter = ax.scatter(
        f.amplitude,
        np.maximum(learned, floor),
        c=f.gravity,
        cmap="plasma",
        s=20,
        zorder=3,
        ec="k",
        lw=0.3,
        label=f"learned ({predictor.kind})",
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(0.5 * floor, 2 * max(np.max(learned), np.max(pca), 1.0))
    ax.axhline(5.0, color="0.3", ls=":", lw=0.9, label="5 %")
    ax.set(xlabel="excitation amplitude A (m)", ylabel=f"|h - h_dense| / h_dense (%), below {floor:g} % at {floor:g}")
    s = held.figures()
    ax.set_title(
        f"Height error on {s['points']} held-out points ({BEYOND}): learned median {s['median_error_pct']:.2f} %, "
        f"PCA {np.median(pca):.1f} %",
        fontsize=10,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.colorbar(scatter, ax=ax, pad=0.02).set_label("g (m/s²), learned points")
    save(fig, out, f"{prefix}_predictor_error", written)
