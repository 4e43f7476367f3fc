"""The figures of the paper's studies: the sensitivity figures (Figs. 27-31), the search's
candidates (Fig. 24) and the schedule (Figs. 25-26)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import BoundaryNorm

from pipelines.report.load import DECIDING, nearest, paper_mode, tagged, trace
from pipelines.report.reference import PAPER_AMPLITUDES
from pipelines.report.style import log_if_wide, outcome_legend, outcome_points, save, series_label

PAPER_MODE_SUFFIX = "_paper_mode"  # the same figures from rows of the paper's tuning and measure


def sensitivity_figures(model: pd.DataFrame, out: Path, suffix: str = "") -> list[Path]:
    """The sensitivity figures of the paper's Sec. 4 from the model-based rows (one per point:
    several studies share points, e.g. the robustness study's, and agree on them). With
    ``suffix`` (the paper-mode rows) the file names and titles say so."""
    written: list[Path] = []
    if "h_opt" not in model or model.h_opt.isna().all():  # no decision among the rows (a schedule, closed loops)
        return written
    tag = " [paper's tuning and measure]" if suffix else ""
    ok = model[model.h_opt.notna()].drop_duplicates(["amplitude", "grain_mass", "gravity"], keep="last")
    outcome = ok.loop_outcome if "loop_outcome" in ok else pd.Series("criteria_met", index=ok.index)
    ok = ok.assign(outcome=outcome.fillna("run_failed"))
    if ok.amplitude.nunique() > 1:
        written += amplitude_figures(ok, out, suffix, tag)
    if ok.grain_mass.nunique() > 1:
        written += mass_figures(ok, out, suffix, tag)
    return written


def amplitude_figures(ok: pd.DataFrame, out: Path, suffix: str, tag: str) -> list[Path]:
    """Figs. 27a-29a (h_opt against A) and 27b-29b (the PCA's and Eq. (15)'s errors), one
    series per (mu, g)."""
    written: list[Path] = []
    vary_g = ok.gravity.nunique() > 1
    groups = list(ok.groupby(["grain_mass", "gravity"]))
    colours = {key: f"C{i}" for i, (key, _) in enumerate(groups)}
    fig, ax = plt.subplots(figsize=(7.4, 4.8))
    for (mu, g), d in groups:
        d = d.sort_values("amplitude")
        # without gravity the optimum lies close to the g = 9.81 curve: drawn wide and light beneath
        # it, so that both show where they coincide
        style = dict(ls="-", lw=5.0, alpha=0.35, zorder=1) if vary_g and g == 0 else dict(ls="-", lw=1.4, zorder=3)
        ax.plot(d.amplitude, d.h_opt, color=colours[mu, g], label=series_label(mu, g, vary_g), **style)
        outcome_points(ax, d.amplitude, d.h_opt, d.outcome, colours[mu, g])
    log_if_wide(ax, ok.amplitude, "x")
    log_if_wide(ax, ok.h_opt)
    ax.set(xlabel="excitation amplitude A (m)", ylabel="optimal height h_opt (m)")
    ax.set_title("Optimal ATPID height against amplitude (Figs. 27a-29a)" + tag, fontsize=10 if tag else None)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    outcome_legend(ax, ok.outcome)
    save(fig, out, "fig27-29a_optimal_height_vs_amplitude" + suffix, written)

    # small multiples: one panel per (mu, g), both errors in it (six series in one panel zig-zag)
    columns = min(3, len(groups))
    rows_n = -(-len(groups) // columns)
    fig, axes = plt.subplots(
        rows_n, columns, figsize=(4.3 * columns, 3.0 * rows_n + 0.8), sharex=True, sharey=True, squeeze=False
    )
    for ax, ((mu, g), d) in zip(axes.flat, groups, strict=False):
        d = d.sort_values("amplitude")
        ax.plot(d.amplitude, d.error_pct, "-", color=colours[mu, g], label="h_PCA (the loop)")
        outcome_points(ax, d.amplitude, d.error_pct, d.outcome, colours[mu, g])
        ax.plot(d.amplitude, d.error_pred_pct, ":", color="0.45", marker=".", label="h_pred (Eq. 15)")
        ax.set_title(series_label(mu, g, vary_g), fontsize=9)
        log_if_wide(ax, ok.amplitude, "x")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes.flat[len(groups) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("excitation amplitude A (m)")
    for ax in axes[:, 0]:
        ax.set_ylabel("|h - h_opt| / h_opt (%)")
    axes.flat[0].legend(fontsize=7, loc="upper right")
    outcome_legend(axes.flat[columns - 1], ok.outcome, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("PCA error against amplitude (Figs. 27b-29b)" + tag)
    save(fig, out, "fig27-29b_pca_error_vs_amplitude" + suffix, written)
    return written


def mass_figures(ok: pd.DataFrame, out: Path, suffix: str, tag: str) -> list[Path]:
    """Figs. 30 (h_opt against mu) and 31 (the efficiency), one line per amplitude (the paper's
    four where the study has them)."""
    written: list[Path] = []
    lines = [(key, d.sort_values("grain_mass")) for key, d in ok.groupby(["amplitude", "gravity"]) if len(d) > 1]
    chosen = [x for x in lines if any(np.isclose(x[0][0], a) for a in PAPER_AMPLITUDES)]
    swept = len(lines)
    lines = chosen or lines  # the paper's four amplitudes where the study has them
    subset = f" ({len(lines)} of the {swept} amplitudes swept: the paper's)" if len(lines) < swept else ""
    several_g = len({g for (_, g), _ in lines}) > 1
    line_colours = plt.cm.viridis(np.linspace(0, 0.9, len(lines)))  # ordered by amplitude
    for col, ylabel, name, title in (
        ("h_opt", "optimal height h_opt (m)", "fig30_optimal_height_vs_grain_mass", "against μ (Fig. 30)"),
        ("efficiency_pct", "efficiency d (%)", "fig31_efficiency_vs_grain_mass", "against μ (Fig. 31)"),
    ):
        fig, ax = plt.subplots(figsize=(7.8, 4.8))
        for ((a, g), d), colour in zip(lines, line_colours, strict=True):
            label = f"A = {a:g} m" + (f", g = {g:g}" if several_g else "")
            ax.plot(d.grain_mass, d[col], "-", color=colour, label=label)
            outcome_points(ax, d.grain_mass, d[col], d.outcome, colour)
        ax.set(xlabel="grain mass μ (fraction of the whole mass)", ylabel=ylabel)
        ax.set_title(("Optimal height " if col == "h_opt" else "Damping efficiency ") + title + tag + subset)
        if col == "h_opt":
            log_if_wide(ax, pd.concat([d[col] for _, d in lines]))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        outcome_legend(ax, pd.concat([d.outcome for _, d in lines]), loc="lower left", bbox_to_anchor=(1.01, 0.0))
        save(fig, out, name + suffix, written)
    return written


def tuning_figure(data: pd.DataFrame, out: Path, written: list[Path]) -> None:
    """Fig. 24: every candidate of the search at case 1 (A = 0.02 m, mu = 0.1), in order, for
    the default search and, where a sweep ran it, the paper's tuning."""
    data = tagged(data, "tuning")
    model = data[data.control_mode.isin(DECIDING) & data.h_opt.notna()] if "h_opt" in data else data[:0]
    found = []
    for mode, label in ((False, "default: cliff search, robust measure"), (True, "paper's tuning and measure")):
        row = nearest(model[paper_mode(model) == mode], amplitude=0.02, grain_mass=0.1, gravity=9.81)
        candidates = None if row is None else trace(row, "tuning_candidates")
        if candidates is not None:
            found.append((label, row, candidates))
    if not found:
        return
    fig, axes = plt.subplots(1, len(found), figsize=(6.8 * len(found), 4.6), squeeze=False)
    for ax, (label, row, c) in zip(axes[0], found, strict=True):
        # the order in discrete steps: one colour per candidate, its number in the colour bar
        n = int(c.iteration.max() - c.iteration.min() + 1)
        cmap = plt.get_cmap("viridis", n)
        bounds = np.arange(c.iteration.min() - 0.5, c.iteration.max() + 1.0)
        order = dict(cmap=cmap, norm=BoundaryNorm(bounds, cmap.N))
        dots = ax.scatter(c.height, c.response_amplitude, c=c.iteration, s=26, zorder=3, label="candidates", **order)
        bar = fig.colorbar(dots, ax=ax, label="candidate number, in the search's order", pad=0.01)
        bar.set_ticks(np.arange(c.iteration.min(), c.iteration.max() + 1, max(1, n // 10)))
        best = c[c.kept]
        ax.plot(
            best.height, best.response_amplitude, "*", ms=14, color="C3", mec="k", label=f"h_opt = {row.h_opt:.4f} m"
        )
        ax.axvline(row.h_start, color="0.5", ls="--", lw=0.8, label=f"h_PCA = {row.h_start:.4f} m")
        measure = "the paper's measure" if "paper" in label else "the robust measure"
        ax.set(xlabel="container height h (m)", ylabel=f"response by {measure} (m)", title=label)
        ax.grid(True, alpha=0.3)
        near = c[(c.height / row.h_opt - 1).abs() < 0.03]
        ax.legend(fontsize=8, loc="upper left" if len(near) > 3 else "best")  # clear of the inset
        if len(near) > 3:  # the edge, enlarged, with each candidate's number
            inset = ax.inset_axes([0.52, 0.1, 0.45, 0.42])  # lower right: the heights above the edge respond high
            inset.scatter(near.height, near.response_amplitude, c=near.iteration, s=20, zorder=3, **order)
            inset.plot(best.height, best.response_amplitude, "*", ms=11, color="C3", mec="k")
            # numbers at alternating heights, in the order of height, and only where the neighbours
            # leave room: the colour says the rest (the edge's candidates pile up)
            span = float(near.height.max() - near.height.min()) or 1.0
            last = -np.inf
            for k, (h, i, a) in enumerate(sorted(zip(near.height, near.iteration, near.response_amplitude))):
                if (h - last) / span < 0.06:
                    continue
                last = h
                inset.annotate(
                    str(i), (h, a), textcoords="offset points", xytext=(3, 5 if k % 2 else -9), fontsize=6, color="0.3"
                )
            inset.margins(y=0.3)  # room for the numbers below the lowest candidates
            inset.tick_params(labelsize=6)
            inset.set_title(f"within 3 % of h_opt: {len(near)} candidates", fontsize=7)
            inset.grid(True, alpha=0.3)
    fig.suptitle("Case 1 (A = 0.02 m, μ = 0.1): the search's candidates in order (Fig. 24)")
    save(fig, out, "fig24_tuning_candidates", written)


def schedule_figures(data: pd.DataFrame, out: Path, written: list[Path]) -> None:
    """Figs. 25-26 from the sweep tagged ``schedule``: the model-based controller's height and the
    excitation against time, and its beam against the closed damper's."""
    sched = tagged(data, "schedule")
    model, closed = nearest(sched, control_mode="model"), nearest(sched, control_mode="closed")
    ts = None if model is None else trace(model, "time_series")
    ref = None if closed is None else trace(closed, "time_series")
    if ts is None or ref is None:
        return
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8.4, 5.4), sharex=True)
    top.plot(ts.t, ts.excitation_amplitude, color="0.4")
    top.set(ylabel="excitation A (m)", title="Excitation and damper height under the schedule (Fig. 25)")
    bottom.plot(ts.t, ts.h, color="C4")
    bottom.set(xlabel="time (s)", ylabel="container height h (m)")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    save(fig, out, "fig25_schedule_height", written)

    fig, ax = plt.subplots(figsize=(8.4, 4.2))
    ax.plot(ref.t, ref.x_s - ref.x_s.mean(), color="k", lw=0.7, label="closed damper")
    ax.plot(ts.t, ts.x_s - ts.x_s.mean(), color="C3", lw=0.7, label="model-based PCA")
    a = ts.excitation_amplitude.to_numpy()
    for i, t in enumerate(ts.t.to_numpy()[1:][np.diff(a) != 0]):  # the schedule's changes
        ax.axvline(t, color="0.5", ls="--", lw=0.9, label="excitation changes" if i == 0 else None)
    ax.set(xlabel="time (s)", ylabel="beam tip about its mean (m)")
    steps = a[np.r_[True, np.diff(a) != 0]]
    ax.set_title(f"Controlled beam against the closed damper, A = {' → '.join(f'{x:g}' for x in steps)} m (Fig. 26)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right", ncol=2)
    ax.set_ylim(top=1.35 * max(abs(ref.x_s - ref.x_s.mean()).max(), 1e-9))  # room for the legend
    save(fig, out, "fig26_schedule_response", written)
