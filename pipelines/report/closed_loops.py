"""The closed loops' figures: each run's beam and height against time, in pages, and the
controllers side by side."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipelines.report.load import nearest, tagged, trace
from pipelines.report.style import AXIS_LABEL, log_if_wide, save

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
        closed_row = nearest(same, control_mode="closed")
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
    save(fig, out, name, written, layout=False)


FIGURE_FROM = 5  # points along the axis from which the controllers are drawn; fewer: a table


def controller_sweeps(data: pd.DataFrame) -> list[tuple[str, pd.DataFrame, str | None]]:
    """The sweeps over two or more controllers: (name, their closed-loop rows, the axis that
    varies most, or None for the paper's cases or nothing but the controller)."""
    if "reduction_pct" not in data:  # no closed loop among the sweeps (decision-only rows, say)
        return []
    runs = data[data.control_mode.isin(["measured", "model", "search"]) & data.reduction_pct.notna()]
    out = []
    for sweep, d in runs.groupby("sweep"):
        if d.control_mode.nunique() < 2:
            continue
        varying = [k for k in ("amplitude", "grain_mass", "gravity") if d[k].nunique() > 1]
        cases = "case" in d and d["case"].notna().all() and d["case"].nunique() > 1
        out.append((sweep, d, max(varying, key=lambda k: d[k].nunique()) if varying and not cases else None))
    return out


def case_label(row: pd.Series) -> str:
    """A point as a reader of the paper names it: its case (if any), A and mu."""
    case = f"{row['case']}: " if isinstance(row.get("case"), str) else ""
    return f"{case}A = {row.amplitude:g} m, μ = {row.grain_mass:g}"


def settled(row: pd.Series) -> tuple[float, bool]:
    """The settling time (s) and whether the run settled at all: a run that never settled, or
    settled only in the last tenth of its segment, is censored at its segment's end."""
    segments, series = trace(row, "segments"), trace(row, "time_series")
    value = float(row.settle_s)
    end = float(series.t.max()) if series is not None and len(series) else math.nan
    if segments is None or not len(segments) or not math.isfinite(end):
        return value, math.isfinite(value)
    starts = segments.t_start.to_numpy(float)
    lengths = np.diff(np.r_[starts, end])
    if not math.isfinite(value):
        return float(lengths.max()), False
    k = int(np.nanargmax(segments.settle_s.to_numpy(float))) if "settle_s" in segments else len(lengths) - 1
    return (float(lengths[k]), False) if value >= 0.9 * lengths[k] else (value, True)


def controller_table(data: pd.DataFrame) -> str:
    """The controllers side by side as tables (summary.md): reduction, settling time, moves."""
    parts = []
    for sweep, d, _ in controller_sweeps(data):
        lines = [
            f"**{sweep}**",
            "",
            "| point | controller | reduction (%) | settling time (s) | moves |",
            "|---|---|---|---|---|",
        ]
        for _, row in d.sort_values(["amplitude", "grain_mass", "control_mode"]).iterrows():
            time, ok = settled(row)
            when = f"{time:.2f}" if ok else f"did not settle (> {time:.1f})"
            lines.append(
                f"| {case_label(row)} | {row.control_mode} | {row.reduction_pct:.1f} | {when} | {int(row.moves)} |"
            )
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


def controller_figure(data: pd.DataFrame, out: Path, written: list[Path]) -> None:
    """For each sweep over two or more controllers with at least ``FIGURE_FROM`` points along
    its axis: reduction (on 0-100 %), settling time (a run that did not settle drawn open at
    its segment's end) and moves against the axis, one series per controller. Fewer points are
    the summary's table (``controller_table``)."""
    sweeps = controller_sweeps(data)
    for sweep, d, axis in sweeps:
        if axis is None or d[axis].nunique() < FIGURE_FROM:
            continue
        fig, axes = plt.subplots(1, 3, figsize=(11, 3.6))
        censored_seen = False
        for (mode, rows), marker in zip(d.groupby("control_mode"), "osd^", strict=False):
            rows = rows.sort_values(axis)
            xs = rows[axis].to_numpy(float)
            line = axes[0].plot(xs, rows.reduction_pct.to_numpy(float), marker + "-", label=mode, ms=6)[0]
            times = [settled(r) for _, r in rows.iterrows()]
            t = np.array([v for v, _ in times])
            ok = np.array([k for _, k in times])
            axes[1].plot(xs, np.where(ok, t, np.nan), marker + "-", color=line.get_color(), ms=6)
            if (~ok).any():
                censored_seen = True
                axes[1].plot(xs[~ok], t[~ok], marker, mfc="none", color=line.get_color(), ms=8)
            axes[2].plot(xs, rows.moves.to_numpy(float), marker + "-", color=line.get_color(), ms=6)
        axes[0].set_ylim(0, 100)
        axes[2].set_ylim(bottom=0)
        axes[1].set_ylim(bottom=0)
        for ax, label in zip(
            axes, ("reduction against the closed damper (%)", "settling time (s)", "moves"), strict=True
        ):
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            ax.set_xlabel(AXIS_LABEL[axis])
            log_if_wide(ax, d[axis], axis="x")
        if censored_seen:
            axes[1].plot([], [], "o", mfc="none", color="0.3", label="did not settle (at the segment's end)")
            axes[1].legend(fontsize=7, loc="upper left")
        axes[0].legend(title="controller", fontsize=8)
        fig.suptitle(f"The controllers side by side: {sweep}")
        name = "controller_comparison" + (f"_{sweep}" if len(sweeps) > 1 else "")
        save(fig, out, name, written)


MAX_RUNS = 60  # closed loops drawn one by one (ten pages); more are drawn as an even selection


def closed_loop_figures(data: pd.DataFrame, out: Path, written: list[Path]) -> None:
    """The stand's cases (sweeps tagged ``stand_responses``), every other closed loop of the
    sweeps tagged ``closed_loops`` one by one (an even selection of ``MAX_RUNS`` where there
    are more, the figure says which), and the controllers side by side (``controllers``)."""
    stand = tagged(data, "stand_responses")
    stand = stand[stand.control_mode.isin(["measured", "closed"])]
    if len(stand):
        response_figure(
            stand.sort_values("case"),
            out,
            written,
            "fig09-12_stand_responses",
            "The stand's cases, measured-response PCA against the closed damper (Sec. 2.2, Figs. 9-12)",
        )
    runs = tagged(data, "closed_loops")
    runs = runs[runs.reduction_pct.notna() & (runs.control_mode != "closed")] if "reduction_pct" in runs else runs[:0]
    runs = runs.sort_values(["control_mode", "grain_mass", "amplitude"])
    title = "Closed-loop runs: the beam and the ceiling height against time"
    if len(runs) > MAX_RUNS:
        picked = np.unique(np.linspace(0, len(runs) - 1, MAX_RUNS).round().astype(int))
        title += f" ({len(picked)} of the {len(runs)} runs, evenly spread by controller, μ and A)"
        runs = runs.iloc[picked]
    if len(runs):
        response_figure(runs, out, written, "closed_loop_responses", title)
    controller_figure(tagged(data, "controllers"), out, written)
