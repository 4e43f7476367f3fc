"""Figures and a summary from sweep tables.

    python -m pipelines.report data/sweeps/NAME                 # -> reports/NAME/
    python -m pipelines.report data/sweeps/A data/sweeps/B --out reports/paper

Each figure is drawn when its axes vary in the data; ``summary.md`` holds the tables and
the paper's reference numbers beside ours.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from .results import MERGED, CorruptFile, read_table, source_hash  # noqa: E402
from .store import read_trace  # noqa: E402

ROOT = Path.cwd()  # outputs go under the folder the command runs in, never into the installed package


def load(sweep_dirs: list[Path]) -> pd.DataFrame:
    frames = []
    for d in sweep_dirs:
        path = d / MERGED if d.is_dir() else d
        if not path.exists():
            raise SystemExit(f"sweep_dir={str(d)!r}: no {MERGED} there (run python -m pipelines.collect {d})")
        try:
            frame = read_table(path)
        except CorruptFile as exc:
            raise SystemExit(f"error: cannot read the sweep's table {exc} (re-merge: python -m pipelines.collect {d})")
        frame["sweep"] = path.parent.name
        frame["sweep_dir"] = str(path.parent)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def trace(row: pd.Series, name: str) -> pd.DataFrame | None:
    """A point's trace table (``traces/<name>/``, its rows of the point), None when it has none."""
    try:
        return read_trace(Path(row.sweep_dir), name, row.point)
    except CorruptFile as exc:
        print(f"warning: figure drawn without a trace that cannot be read: {exc}", file=sys.stderr)
        return None


def _series_label(grain_mass: float, gravity: float, vary_g: bool) -> str:
    label = f"μ = {grain_mass:g}"
    return label + (f", g = {gravity:g} m/s²" if vary_g else "")


# How figures are written: ``--format`` (png, pdf, svg) and ``--dpi`` (raster output).
OUTPUT = {"format": "png", "dpi": 130}
FORMATS = ("png", "pdf", "svg")
matplotlib.rcParams["svg.fonttype"] = "none"  # vector output keeps text as text
matplotlib.rcParams["pdf.fonttype"] = 42  # TrueType in PDF: text stays selectable and searchable


def _save(fig, out: Path, name: str, written: list[Path], layout: bool = True) -> None:
    if layout:
        fig.tight_layout()
    path = out / f"{name}.{OUTPUT['format']}"
    legends = [a for ax in fig.axes for a in ax.get_children() if isinstance(a, matplotlib.legend.Legend)]
    legends += fig.get_default_bbox_extra_artists()  # an explicit list replaces the default one
    # legends outside the axes kept
    fig.savefig(path, dpi=OUTPUT["dpi"], bbox_inches="tight", bbox_extra_artists=legends)
    plt.close(fig)
    written.append(path)


# Each figure's paper counterpart, by file name (summary.md says it beside the figure).
PAPER_FIGURE = {
    "fig16_simplified_against_complex_model": "Fig. 16: Simplified against Complex Model, ceiling out of reach",
    "fig17_beam_at_h_pred": "Fig. 17: the beam's response at h_pred",
    "fig18_first_cycle": "Fig. 18: the grain's analytic first cycle at h_pred",
    "fig19_cm1_at_h_pred": "Fig. 19: grain and walls in CM_1 at h_pred",
    "fig20_cm2_at_h_pca": "Fig. 20: grain and walls at the loop's new height",
    "fig21-23_motion_at_h_opt": "Figs. 21-23: grain and walls from the common start (the first cycle's end), cases 1-3",
    "fig09-12_stand_responses": "Figs. 9-12: the stand's beam response, PCA (unknown system) against the closed damper",
    "fig24_tuning_candidates": "Fig. 24: the search's candidates around h_PCA (the paper's red points), the default "
    "cliff search beside the paper's precise tuning",
    "fig25_schedule_height": "Fig. 25: excitation amplitude and damper height against time under the schedule",
    "fig26_schedule_response": "Fig. 26: the controlled beam against the closed damper under the schedule",
    "fig27-29a_optimal_height_vs_amplitude": "Figs. 27a-29a: optimal height against amplitude (mu, g)",
    "fig27-29b_pca_error_vs_amplitude": "Figs. 27b-29b: PCA error against amplitude",
    "fig30_optimal_height_vs_grain_mass": "Fig. 30: optimal height against grain mass",
    "fig31_efficiency_vs_grain_mass": "Fig. 31: damping efficiency against grain mass",
    "closed_loop_responses": "no counterpart: this sweep's closed loops, beam and height against time",
    "controller_comparison": "no counterpart: the controllers side by side, reduction, settling time and moves",
    "impact_phase_vs_height": "no counterpart: why h_PCA lies below the optimum (python -m pipelines.impact_phase)",
}


def counterpart(stem: str) -> str:
    """A figure's paper counterpart, and whether it shows the paper's tuning and measure."""
    stem = re.sub(r"_p\d+$", "", stem)  # a further page of a paginated figure
    stem = re.sub(r"^(controller_comparison)_.+$", r"\1", stem)  # one per sweep
    base = stem.removesuffix(PAPER_MODE_SUFFIX)
    text = PAPER_FIGURE.get(base, "no counterpart")
    return text + (", with the paper's tuning and measure" if base != stem else "")


# The loop outcome in the marker: filled where the criteria were met, open otherwise.
OUTCOME_MARKER = {
    "criteria_met": ("o", True),
    "fixed_point": ("s", False),
    "iteration_limit": ("^", False),
    "no_cycle_end": ("v", False),
    "clamped_closed": ("D", False),
    "run_failed": ("x", False),
}
PAPER_AMPLITUDES = (0.09, 0.03, 0.01, 0.0025)  # the amplitudes A1-A4 of the paper's Figs. 30-31


def _outcome_points(ax, x, y, outcomes, colour) -> None:
    """Markers by loop outcome over a line already drawn."""
    for outcome, (marker, filled) in OUTCOME_MARKER.items():
        sel = np.asarray(outcomes) == outcome
        if sel.any():
            ax.scatter(
                np.asarray(x)[sel],
                np.asarray(y)[sel],
                marker=marker,
                s=30,
                facecolors=colour if filled else "white",
                edgecolors=colour,
                zorder=3,
            )


def _outcome_legend(ax, present, **where) -> None:
    """A second legend for the markers, beside the series legend already on ``ax``."""
    series = ax.get_legend()
    handles = [
        plt.Line2D([], [], ls="", marker=m, markerfacecolor="0.3" if f else "white", markeredgecolor="0.3", label=o)
        for o, (m, f) in OUTCOME_MARKER.items()
        if o in set(present)
    ]
    ax.legend(handles=handles, title="loop outcome", fontsize=7, title_fontsize=7, **(where or {"loc": "lower right"}))
    if series is not None:
        ax.add_artist(series)


def _log_if_wide(ax, values, axis: str = "y") -> None:
    """A log axis only where the values span more than a decade."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values) & (values > 0)]
    if len(values) and values.max() > 10 * values.min():
        (ax.set_yscale if axis == "y" else ax.set_xscale)("log")


PAPER_MODE_SUFFIX = "_paper_mode"  # the same figures from rows of the paper's tuning and measure


def figures(model: pd.DataFrame, out: Path, suffix: str = "") -> list[Path]:
    """The sensitivity figures of the paper's Sec. 4 from the model-based rows (one per point:
    several studies share points, e.g. the robustness study's, and agree on them). With
    ``suffix`` (the paper-mode rows) the file names and titles say so."""
    written: list[Path] = []
    tag = " [paper's tuning and measure]" if suffix else ""
    ok = model[model.h_opt.notna()].drop_duplicates(["amplitude", "grain_mass", "gravity"], keep="last")
    outcome = ok.loop_outcome if "loop_outcome" in ok else pd.Series("criteria_met", index=ok.index)
    ok = ok.assign(outcome=outcome.fillna("run_failed"))
    vary_g = ok.gravity.nunique() > 1
    groups = list(ok.groupby(["grain_mass", "gravity"]))
    colours = {key: f"C{i}" for i, (key, _) in enumerate(groups)}
    if ok.amplitude.nunique() > 1:
        fig, ax = plt.subplots(figsize=(7.4, 4.8))
        for (mu, g), d in groups:
            d = d.sort_values("amplitude")
            # without gravity the optimum lies on the g = 9.81 curve's line: dashed and on top, not hidden
            style = dict(ls="--", lw=1.8, zorder=4) if vary_g and g == 0 else dict(ls="-", zorder=2)
            ax.plot(d.amplitude, d.h_opt, color=colours[mu, g], label=_series_label(mu, g, vary_g), **style)
            _outcome_points(ax, d.amplitude, d.h_opt, d.outcome, colours[mu, g])
        _log_if_wide(ax, ok.amplitude, "x")
        _log_if_wide(ax, ok.h_opt)
        ax.set(xlabel="excitation amplitude A (m)", ylabel="optimal height h_opt (m)")
        ax.set_title("Optimal ATPID height against amplitude (Figs. 27a-29a)" + tag, fontsize=10 if tag else None)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
        _outcome_legend(ax, ok.outcome)
        _save(fig, out, "fig27-29a_optimal_height_vs_amplitude" + suffix, written)

        # small multiples: one panel per (mu, g), both errors in it (six series in one panel zig-zag)
        columns = min(3, len(groups))
        rows_n = -(-len(groups) // columns)
        fig, axes = plt.subplots(
            rows_n, columns, figsize=(4.3 * columns, 3.0 * rows_n + 0.8), sharex=True, sharey=True, squeeze=False
        )
        for ax, ((mu, g), d) in zip(axes.flat, groups, strict=False):
            d = d.sort_values("amplitude")
            ax.plot(d.amplitude, d.error_pct, "-", color=colours[mu, g], label="h_PCA (the loop)")
            _outcome_points(ax, d.amplitude, d.error_pct, d.outcome, colours[mu, g])
            ax.plot(d.amplitude, d.error_pred_pct, ":", color="0.45", marker=".", label="h_pred (Eq. 15)")
            ax.set_title(_series_label(mu, g, vary_g), fontsize=9)
            _log_if_wide(ax, ok.amplitude, "x")
            ax.grid(True, which="both", alpha=0.3)
        for ax in axes.flat[len(groups) :]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("excitation amplitude A (m)")
        for ax in axes[:, 0]:
            ax.set_ylabel("|h - h_opt| / h_opt (%)")
        axes.flat[0].legend(fontsize=7, loc="upper right")
        _outcome_legend(axes.flat[columns - 1], ok.outcome, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig.suptitle("PCA error against amplitude (Figs. 27b-29b)" + tag)
        _save(fig, out, "fig27-29b_pca_error_vs_amplitude" + suffix, written)
    if ok.grain_mass.nunique() > 1:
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
                _outcome_points(ax, d.grain_mass, d[col], d.outcome, colour)
            ax.set(xlabel="grain mass μ (fraction of the whole mass)", ylabel=ylabel)
            ax.set_title(("Optimal height " if col == "h_opt" else "Damping efficiency ") + title + tag + subset)
            if col == "h_opt":
                _log_if_wide(ax, pd.concat([d[col] for _, d in lines]))
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
            _outcome_legend(ax, pd.concat([d.outcome for _, d in lines]), loc="lower left", bbox_to_anchor=(1.01, 0.0))
            _save(fig, out, name + suffix, written)
    return written


def _nearest(data: pd.DataFrame, **where) -> pd.Series | None:
    """The first row with these values (floats compared with a tolerance)."""
    sel = np.ones(len(data), bool)
    for key, value in where.items():
        column = data[key]
        sel &= np.isclose(column.to_numpy(float), value) if isinstance(value, float) else (column == value).to_numpy()
    rows = data[sel]
    return None if rows.empty else rows.iloc[0]


def tuning_figure(data: pd.DataFrame, out: Path, written: list[Path]) -> None:
    """Fig. 24: every candidate of the search at case 1 (A = 0.02 m, mu = 0.1), in order, for
    the default search and, where a sweep ran it, the paper's tuning."""
    model = data[(data.control_mode == "model") & data.h_opt.notna()]
    found = []
    for mode, label in ((False, "default: cliff search, robust measure"), (True, "paper's tuning and measure")):
        row = _nearest(model[paper_mode(model) == mode], amplitude=0.02, grain_mass=0.1, gravity=9.81)
        candidates = None if row is None else trace(row, "tuning_candidates")
        if candidates is not None:
            found.append((label, row, candidates))
    if not found:
        return
    fig, axes = plt.subplots(1, len(found), figsize=(6.8 * len(found), 4.6), squeeze=False)
    for ax, (label, row, c) in zip(axes[0], found, strict=True):
        # the order by colour (the searches close in on the edge: numbers there would pile up)
        order = dict(cmap="viridis", vmin=c.iteration.min(), vmax=c.iteration.max())
        dots = ax.scatter(c.height, c.response_amplitude, c=c.iteration, s=26, zorder=3, label="candidates", **order)
        fig.colorbar(dots, ax=ax, label="candidate, in the search's order", pad=0.01)
        best = c[c.kept]
        ax.plot(best.height, best.response_amplitude, "*", ms=14, color="C3", mec="k", label=f"h_opt = {row.h_opt:.4f} m")
        ax.axvline(row.h_pca, color="0.5", ls="--", lw=0.8, label=f"h_PCA = {row.h_pca:.4f} m")
        ax.set(xlabel="container height h (m)", ylabel="steady response (m)", title=label)
        ax.grid(True, alpha=0.3)
        near = c[(c.height / row.h_opt - 1).abs() < 0.03]
        ax.legend(fontsize=8, loc="upper left" if len(near) > 3 else "best")  # clear of the inset
        if len(near) > 3:  # the edge, enlarged, with each candidate's number
            inset = ax.inset_axes([0.52, 0.1, 0.45, 0.42])  # lower right: the heights above the edge respond high
            inset.scatter(near.height, near.response_amplitude, c=near.iteration, s=20, zorder=3, **order)
            inset.plot(best.height, best.response_amplitude, "*", ms=11, color="C3", mec="k")
            for i, h, a in zip(near.iteration, near.height, near.response_amplitude, strict=True):
                inset.annotate(str(i), (h, a), textcoords="offset points", xytext=(3, 2), fontsize=6, color="0.3")
            inset.tick_params(labelsize=6)
            inset.set_title(f"within 3 % of h_opt: {len(near)} candidates", fontsize=7)
            inset.grid(True, alpha=0.3)
    fig.suptitle("Case 1 (A = 0.02 m, μ = 0.1): the search's candidates in order (Fig. 24)")
    _save(fig, out, "fig24_tuning_candidates", written)


def schedule_figures(data: pd.DataFrame, out: Path, written: list[Path]) -> None:
    """Figs. 25-26 from the schedule sweep: the model-based controller's height and the
    excitation against time, and its beam against the closed damper's."""
    sched = data[data.sweep == "schedule"]
    model, closed = _nearest(sched, control_mode="model"), _nearest(sched, control_mode="closed")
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
    _save(fig, out, "fig25_schedule_height", written)

    fig, ax = plt.subplots(figsize=(8.4, 4.2))
    ax.plot(ref.t, ref.x_s - ref.x_s.mean(), color="k", lw=0.7, label="closed damper")
    ax.plot(ts.t, ts.x_s - ts.x_s.mean(), color="C3", lw=0.7, label="model-based PCA")
    a = ts.excitation_amplitude.to_numpy()
    for i, t in enumerate(ts.t.to_numpy()[1:][np.diff(a) != 0]):  # the schedule's changes
        ax.axvline(t, color="0.5", ls="--", lw=0.9, label="excitation changes" if i == 0 else None)
    ax.set(xlabel="time (s)", ylabel="beam tip about its mean (m)")
    ax.set_title("Controlled beam against the closed damper, A = 0.02 → 0.01 → 0.015 m (Fig. 26)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right", ncol=2)
    ax.set_ylim(top=1.35 * max(abs(ref.x_s - ref.x_s.mean()).max(), 1e-9))  # room for the legend
    _save(fig, out, "fig26_schedule_response", written)


PANELS_PER_PAGE = 6


def response_figure(rows: pd.DataFrame, out: Path, written: list[Path], name: str, title: str) -> None:
    """Per point: the controlled beam against the closed damper's and the height, from the
    traces (closed-loop time series; the closed damper's own run where the sweep has it). Each
    panel names its own controller, amplitude and mu; more than ``PANELS_PER_PAGE`` points
    are drawn on further pages (``<name>_p2``, ...), each saying which of them it shows."""
    panels = []
    for _, row in rows.iterrows():
        ts = trace(row, "time_series")
        if ts is None:
            continue
        keys = {k: row[k] for k in ("amplitude", "grain_mass", "gravity") if k in row}
        same = rows
        for k, v in keys.items():
            same = same[np.isclose(same[k], v)]
        closed_row = _nearest(same, control_mode="closed")
        ref = None
        if closed_row is not None:
            ref = trace(closed_row, "time_series")
            ref = ref if ref is not None else trace(closed_row, "trajectory")
        panels.append((row, ts, ref))
    pages = [panels[i : i + PANELS_PER_PAGE] for i in range(0, len(panels), PANELS_PER_PAGE)]
    for number, page in enumerate(pages, start=1):
        first = PANELS_PER_PAGE * (number - 1) + 1
        shown = f" (runs {first}-{first + len(page) - 1} of {len(panels)})"
        page_title = title + (shown if len(pages) > 1 else "")
        _response_page(page, out, written, name if number == 1 else f"{name}_p{number}", page_title)


def _response_page(panels: list, out: Path, written: list[Path], name: str, title: str) -> None:
    fig, axes = plt.subplots(
        len(panels), 1, figsize=(8.4, 2.3 * len(panels) + 0.9), squeeze=False, sharex=True, layout="constrained"
    )
    for ax, (row, ts, ref) in zip(axes[:, 0], panels, strict=True):
        if ref is not None:
            ax.plot(ref.t, ref.x_s - ref.x_s.mean(), color="k", lw=0.6, label="closed damper")
        ax.plot(ts.t, ts.x_s - ts.x_s.mean(), color="C3", lw=0.6, label="controlled beam")
        ax.set_ylabel("beam (m)")
        height = ax.twinx()
        height.plot(ts.t, ts.h, color="C4", lw=1.2, label="height h")
        height.set_ylabel("h (m)", color="C4")
        case = f"{row['case']}, " if "case" in row and isinstance(row["case"], str) else ""
        ax.set_title(
            f"{case}{row.control_mode} controller, A = {row.amplitude:g} m, μ = {row.grain_mass:g}: "
            f"reduction {row.reduction_pct:.0f} %",
            fontsize=9,
        )
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    handles = [h for ax in (axes[0, 0], height) for h in ax.get_legend_handles_labels()[0]]
    labels = [lab for ax in (axes[0, 0], height) for lab in ax.get_legend_handles_labels()[1]]
    fig.suptitle(title)
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=8)  # below the panels: no data hidden
    _save(fig, out, name, written, layout=False)


def controller_figure(data: pd.DataFrame, out: Path, written: list[Path]) -> None:
    """For each sweep over two or more controllers: reduction, settling time and moves against
    the sweep's axis (the parameter that varies most, else its cases), one series per controller."""
    runs = data[data.control_mode.isin(["measured", "model", "search"]) & data.get("reduction_pct").notna()]
    sweeps = [name for name, d in runs.groupby("sweep") if d.control_mode.nunique() >= 2]
    for sweep in sweeps:
        d = runs[runs.sweep == sweep]
        varying = [k for k in ("amplitude", "grain_mass", "gravity") if d[k].nunique() > 1]
        cases = "case" in d and d["case"].notna().all() and d["case"].nunique() > 1
        axis = max(varying, key=lambda k: d[k].nunique()) if varying and not cases else None
        if axis is None:  # the paper's cases (each its own A and mu), or nothing but the controller
            labels = d["case"] if cases else d.control_mode
            order = sorted(labels.unique())
            x, ticks = labels.map({lab: i for i, lab in enumerate(order)}), order
        else:
            x, ticks = d[axis], None
        fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
        for (mode, rows), marker in zip(d.groupby("control_mode"), "osd^", strict=False):
            xs = x.loc[rows.index]
            order = np.argsort(xs.to_numpy())
            for ax, column in zip(axes, ("reduction_pct", "settle_s", "moves"), strict=True):
                style = marker + ("-" if ticks is None else "")  # categories (cases) are not joined by lines
                ax.plot(xs.to_numpy()[order], rows[column].to_numpy(dtype=float)[order], style, label=mode, ms=7)
        for ax, label in zip(
            axes, ("reduction against the closed damper (%)", "settling time (s)", "moves"), strict=True
        ):
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            if ticks is not None:
                ax.set_xticks(range(len(ticks)), ticks, rotation=30, fontsize=8)
            else:
                ax.set_xlabel({"amplitude": "A (m)", "grain_mass": "μ", "gravity": "g (m/s²)"}[axis])
                _log_if_wide(ax, d[axis], axis="x")
        axes[0].legend(title="controller", fontsize=8)
        fig.suptitle(f"The controllers side by side: {sweep}")
        name = "controller_comparison" + (f"_{sweep}" if len(sweeps) > 1 else "")
        _save(fig, out, name, written)


def closed_loop_figures(data: pd.DataFrame, out: Path, written: list[Path]) -> None:
    stand = data[(data.sweep == "measured_cases") & data.control_mode.isin(["measured", "closed"])]
    if len(stand):
        response_figure(
            stand.sort_values("case"),
            out,
            written,
            "fig09-12_stand_responses",
            "The stand's cases, measured-response PCA against the closed damper (Sec. 2.2, Figs. 9-12)",
        )
    others = data[
        ~data.sweep.isin(["measured_cases", "schedule", "robustness_sensor", "robustness_model"])
        & data.reduction_pct.notna()
    ]
    others = others[others.control_mode != "closed"] if "reduction_pct" in others else others.iloc[:0]
    if len(others) and len(others) <= 60:  # a sweep of closed loops: each one's response, in pages of six
        response_figure(
            others.sort_values(["control_mode", "grain_mass", "amplitude"]),
            out,
            written,
            "closed_loop_responses",
            "Closed-loop runs: the beam and the ceiling height against time",
        )
    elif len(others):
        print(f"closed_loop_responses: {len(others)} closed loops, more than 60: not drawn one by one", file=sys.stderr)
    controller_figure(data, out, written)


def paper_mode(data: pd.DataFrame) -> pd.Series:
    """Rows searched with the paper's precise tuning (``tuning=paper``), not the default search."""
    return data["search"].eq("paper").fillna(False) if "search" in data else pd.Series(False, index=data.index)


def reference_table(data: pd.DataFrame) -> str:
    """The paper's numbers beside ours, where the data has the point: the default
    search and robust measure, and the paper's tuning and measure where a sweep ran them."""
    model = data[(data.control_mode == "model") & ~paper_mode(data)]
    reproduced = data[(data.control_mode == "model") & paper_mode(data)]
    lines = ["| quantity | paper | atpid |", "|---|---|---|"]

    def add(name, paper, value):
        lines.append(f"| {name} | {paper} | {value} |")

    c1 = _nearest(model, amplitude=0.02, grain_mass=0.1, gravity=9.81)
    if c1 is not None:
        add("A_pred (A = 0.02, μ = 0.1)", "0.1826 m", f"{c1.a_pred:.4f} m")
        add("h_pred, Eq. 15 (same)", "0.549 m", f"{c1.h_pred:.4f} m")
        add("closed damper amplitude (same)", "not given", f"{c1.x_ud:.4f} m")
        add("optimal height, case 1", "0.3922 m", f"h_PCA {c1.h_pca:.4f} m, h_opt {c1.h_opt:.4f} m")
        add("efficiency d, case 1", "not given", f"{c1.efficiency_pct:.1f} %")
    stand = _nearest(model, amplitude=0.01, grain_mass=0.2, gravity=9.81)
    if stand is not None:  # the stand's Fig. 10: "approximately 0.4 m" with the damper closed
        add("closed damper amplitude (A = 0.01, μ = 0.2, Fig. 10)", "≈ 0.4 m", f"{stand.x_ud:.4f} m")

    def cases(frame, points, suffix, value):
        for name, amplitude, mu, paper in points:
            row = _nearest(frame, amplitude=amplitude, grain_mass=mu, gravity=9.81)
            if row is not None:
                add(f"optimal height, {name}{suffix} (A = {amplitude:g}, μ = {mu:g})", paper, value(row))

    # case 2 as the paper's Sec. 3.5 gives it, then Sec. 3.5's cases 2 and 3 with the grain masses that
    # Sec. 2.2 gives them (conf/case/case_2_sec2.yaml); then case 1 and those two in paper mode
    sec2 = [
        ("case 2 with Sec. 2.2's mass", 0.01, 0.1, "0.205 m"),
        ("case 3 with Sec. 2.2's mass", 0.02, 0.2, "0.198 m"),
    ]
    cases(
        model, [("case 2", 0.01, 0.2, "0.205 m"), *sec2], "", lambda r: f"h_PCA {r.h_pca:.4f} m, h_opt {r.h_opt:.4f} m"
    )
    cases(
        reproduced,
        [("case 1", 0.02, 0.1, "0.3922 m"), *sec2],
        ", the paper's tuning and measure",
        lambda r: f"h_opt {r.h_opt:.4f} m, d {r.efficiency_pct:.1f} %",
    )
    c3 = _nearest(model, amplitude=0.09, grain_mass=0.3, gravity=9.81)
    if c3 is not None:
        add("efficiency d, A = 0.09, μ = 0.3", "≈ 92 %", f"{c3.efficiency_pct:.1f} %")
    g = model[np.isclose(model.gravity, 9.81) & np.isclose(model.grain_mass, 0.1)]
    if len(g) > 2:
        small, large = g[g.amplitude <= 0.01], g[g.amplitude >= 0.3]
        if len(small) and len(large):
            add(
                "PCA error, small A (≤ 0.01 m), μ = 0.1",
                "10-50 %",
                f"{small.error_pct.min():.1f}-{small.error_pct.max():.1f} %",
            )
            add("PCA error, large A (≥ 0.3 m), μ = 0.1", "≈ 4 %", f"median {large.error_pct.median():.1f} %")
    g0 = model[np.isclose(model.gravity, 0.0)]
    if len(g0):
        add(
            "PCA error without gravity",
            "≈ 2 % over the range",
            f"median {g0.error_pct.median():.1f} %, max {g0.error_pct.max():.1f} %",
        )
    if "reduction_pct" in data:
        stand = (
            data[(data.control_mode == "measured") & data.case.astype("string").str.startswith("stand").fillna(False)]
            if "case" in data
            else data.iloc[:0]
        )
        if len(stand):
            add(
                "reduction, measured mode (the three stand cases)",
                "75-80 %",
                ", ".join(f"{r:.0f} %" for r in stand.sort_values("case").reduction_pct),
            )
        sched = data[(data.sweep == "schedule") & (data.control_mode == "model")]
        if len(sched):
            row = sched.iloc[0]
            add(
                "schedule 0.02 → 0.01 → 0.015 m, model-based: worst segment reduction",
                "up to ≈ 75 %",
                f"{row.min_segment_reduction_pct:.0f} %",
            )
            add(
                "schedule: adaptation delay (change to ceiling in place)",
                "≈ 1.2 s (0.7 s compute)",
                f"{row.max_delay_s:.2f} s ({row.max_decision_delay_s:g} s compute, `control.compute_delay`)",
            )
    return "\n".join(lines)


CLOSED_LOOP = ["reduction_pct", "min_segment_reduction_pct", "max_delay_s", "settle_s", "moves", "final_height"]


def closed_loop_tables(data: pd.DataFrame) -> list[str]:
    """Per sweep with closed-loop rows: one line per point over its swept knobs (the robustness
    study's table among them)."""
    parts = []
    rows = data[data.reduction_pct.notna()] if "reduction_pct" in data else data.iloc[:0]
    for sweep, d in rows.groupby("sweep"):
        knobs = [c for c in d.columns if "." in c and d[c].nunique() > 1]  # swept overrides, e.g. sensor.noise_std
        if not knobs and d.control_mode.nunique() == 1:
            continue  # a sensitivity study: its closed loops are in the table of all points
        if "case" in d and d.case.notna().any():
            knobs.insert(0, "case")
        keys = [c for c in ("amplitude", "grain_mass") if d[c].nunique() > 1] + knobs + ["control_mode"]
        cols = keys + [c for c in CLOSED_LOOP if c in d]
        parts += [f"### {sweep}", "", d[cols].sort_values(keys).to_markdown(index=False, floatfmt=".3g"), ""]
        if knobs:  # how much reduction survives each knob, averaged over the others
            for knob in knobs:
                pivot = d.pivot_table(index=knob, columns="control_mode", values="reduction_pct", aggfunc="mean")
                fmt = ("g",) + (".1f",) * pivot.shape[1]
                parts += [f"Mean reduction (%) by `{knob}`:", "", pivot.to_markdown(floatfmt=fmt), ""]
    return parts


def closed_loop_section(data: pd.DataFrame) -> list[str]:
    """The closed-loop tables under their heading, or nothing where the data has none."""
    tables = closed_loop_tables(data)
    if not tables:
        return []
    intro = (
        "Reduction of the steady amplitude against the closed damper under the same excitation (last "
        "segment, and the worst segment), adaptation delay, settling time, moves, final height."
    )
    return ["## Closed-loop runs", "", intro, "", *tables]


COLUMNS = [
    "sweep",
    "amplitude",
    "grain_mass",
    "gravity",
    "control_mode",
    "status",
    "loop_outcome",
    "criteria_at_h_opt",
    "h_pred",
    "h_pca",
    "h_opt",
    "x_ud",
    "x_od",
    "efficiency_pct",
    "error_pct",
    "error_pred_pct",
    "cm_runs",  # deterministic; wall-clock costs are in reports/benchmark.md
    "reduction_pct",
    "steady_amplitude",
    "max_delay_s",
    "settle_s",
]


def provenance(data: pd.DataFrame) -> str:
    """Which code computed the rows (source hash and git revision of each, see pipelines.results)."""
    if "source_hash" not in data:
        return "Rows from code of unknown source (tables written before rows recorded their source hash)."
    codes = data.groupby(["source_hash", "revision"], dropna=False).size()
    made = "; ".join(f"source `{h}` (revision `{r}`): {n} rows" for (h, r), n in codes.items())
    current = "the current code" if set(data.source_hash) == {source_hash()} else f"not the current `{source_hash()}`"
    return f"Computed by {made}; that is {current}."


def summary(data: pd.DataFrame, written: list[Path], out: Path) -> Path:
    cols = [c for c in COLUMNS if c in data.columns]
    table = data[cols].sort_values(
        [c for c in ("sweep", "control_mode", "grain_mass", "gravity", "amplitude") if c in cols]
    )
    status = data.status.value_counts().to_dict()
    counts = [f"{len(data)} points; status: " + ", ".join(f"{k} {v}" for k, v in status.items()) + "."]
    if "loop_outcome" in data:
        for search, rows in data[data.loop_outcome.notna()].groupby("search"):
            outcomes = rows.loop_outcome.value_counts().to_dict()
            counts.append(
                f"Loop outcomes, `tuning.method={search}` ({len(rows)} rows): "
                + ", ".join(f"{k} {v}" for k, v in outcomes.items())
                + "."
            )
    if "measure" in data:
        measures = data.groupby(["search", "measure"]).size()
        counts.append(
            "Heights searched and judged by: "
            + "; ".join(f"`tuning.method={s}`, {m} ({n} rows)" for (s, m), n in measures.items())
            + ". Efficiencies and x_od use the same measure as their search."
        )
    text = [
        f"# Sweep report: {', '.join(sorted(data.sweep.unique()))}",
        "",
        *counts,
        "Regenerate with `python -m pipelines.report "
        + " ".join(f"data/sweeps/{s}" for s in sorted(data.sweep.unique()))
        + f" --out {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}`.",
        "",
        provenance(data),
        "",
        "## The paper's numbers beside ours",
        "",
        reference_table(data),
        "",
        "## Figures",
        "",
        *[f"- **{p.stem}** ({counterpart(p.stem)})\n\n  ![{p.stem}]({p.name})\n" for p in written],
        "",
        *closed_loop_section(data),
        "## All points",
        "",
        table.to_markdown(index=False, floatfmt=".4g"),
        "",
    ]
    path = out / "summary.md"
    path.write_text("\n".join(text))
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep_dirs", nargs="+", type=Path, help="sweep folders (or results.parquet files)")
    parser.add_argument("--out", type=Path, help="output folder (default reports/<first sweep's name>)")
    parser.add_argument(
        "--format", choices=FORMATS, default="png", help="figure format (pdf, svg: vector, text as text)"
    )
    parser.add_argument("--dpi", type=int, default=130, help="resolution of png figures")
    args = parser.parse_args(argv)
    if args.dpi <= 0:
        parser.error(f"--dpi={args.dpi}: must be a positive integer")
    OUTPUT.update(format=args.format, dpi=args.dpi)
    data = load(args.sweep_dirs)
    out = args.out or ROOT / "reports" / data.sweep.iloc[0]
    out.mkdir(parents=True, exist_ok=True)
    written = figures(data[(data.control_mode == "model") & ~paper_mode(data)], out)
    reproduced = data[(data.control_mode == "model") & paper_mode(data)]
    if reproduced.amplitude.nunique() > 3:  # a sensitivity study run in paper mode too: its figures beside
        written += figures(reproduced, out, PAPER_MODE_SUFFIX)
    tuning_figure(data, out, written)
    schedule_figures(data, out, written)
    closed_loop_figures(data, out, written)
    # figures of single runs, made beforehand by pipelines.motion_figures and pipelines.impact_phase
    singles = [*out.glob("*.png"), *out.glob(f"*.{args.format}")]
    written += sorted({p for p in singles if p.stem in PAPER_FIGURE and p not in written})
    path = summary(data, written, out)
    print(f"{len(written)} figures and {path} written to {out}")


if __name__ == "__main__":
    main()
