"""The closed loops' figures: each run's beam and height against time, in pages, and the
controllers side by side."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .load import nearest, tagged, trace
from .style import AXIS_LABEL, log_if_wide, save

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


def controller_figure(data: pd.DataFrame, out: Path, written: list[Path]) -> None:
    """For each sweep over two or more controllers: reduction, settling time and moves against
    the sweep's axis (the parameter that varies most, else its cases), one series per controller."""
    if "reduction_pct" not in data:  # no closed loop among the sweeps (decision-only rows, say)
        return
    runs = data[data.control_mode.isin(["measured", "model", "search"]) & data.reduction_pct.notna()]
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
                ax.set_xlabel(AXIS_LABEL[axis])
                log_if_wide(ax, d[axis], axis="x")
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
