"""Figures and a summary from sweep tables.

    python -m pipelines.report data/sweeps/NAME                 # -> reports/NAME/
    python -m pipelines.report data/sweeps/A data/sweeps/B --out reports/paper

Each figure is drawn when its axes vary in the data; ``summary.md`` holds the tables and
the paper's reference numbers (SPEC §9) beside ours.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from .results import MERGED, source_hash  # noqa: E402

ROOT = Path.cwd()  # outputs go under the folder the command runs in, never into the installed package


def load(sweep_dirs: list[Path]) -> pd.DataFrame:
    frames = []
    for d in sweep_dirs:
        path = d / MERGED if d.is_dir() else d
        if not path.exists():
            raise SystemExit(f"sweep_dir={str(d)!r}: no {MERGED} there (run python -m pipelines.collect {d})")
        frame = pd.read_parquet(path)
        frame["sweep"] = path.parent.name
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def _series_label(grain_mass: float, gravity: float, vary_g: bool) -> str:
    label = f"μ = {grain_mass:g}"
    return label + (f", g = {gravity:g} m/s²" if vary_g else "")


def _save(fig, out: Path, name: str, written: list[Path]) -> None:
    fig.tight_layout()
    path = out / f"{name}.png"
    fig.savefig(path, dpi=130)
    plt.close(fig)
    written.append(path)


def figures(model: pd.DataFrame, out: Path) -> list[Path]:
    """The sensitivity figures of the paper's Sec. 4 from the model-based rows (one per point:
    several studies share points, e.g. the robustness study's, and agree on them)."""
    written: list[Path] = []
    ok = model[model.h_opt.notna()].drop_duplicates(["amplitude", "grain_mass", "gravity"], keep="last")
    vary_g = ok.gravity.nunique() > 1
    groups = list(ok.groupby(["grain_mass", "gravity"]))
    if ok.amplitude.nunique() > 1:
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        for (mu, g), d in groups:
            d = d.sort_values("amplitude")
            ax.plot(d.amplitude, d.h_opt, "o-", label=_series_label(mu, g, vary_g))
        ax.set(
            xscale="log",
            yscale="log",
            xlabel="excitation amplitude A (m)",
            ylabel="optimal height h_opt (m)",
            title="Optimal ATPID height against amplitude (Figs. 27a-29a)",
        )
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        _save(fig, out, "optimal_height_vs_amplitude", written)

        fig, axes = plt.subplots(1, 2, figsize=(12.5, 4.4), sharey=True)
        for ax, col, title in (
            (axes[0], "error_pct", "h_PCA (loop)"),
            (axes[1], "error_pred_pct", "h_pred (Eq. 15)"),
        ):
            for (mu, g), d in groups:
                d = d.sort_values("amplitude")
                ax.plot(d.amplitude, d[col], "o-", label=_series_label(mu, g, vary_g))
            ax.set(xscale="log", xlabel="excitation amplitude A (m)", title=f"error of {title}")
            ax.grid(True, which="both", alpha=0.3)
        axes[0].set_ylabel("|h - h_opt| / h_opt (%)")
        axes[1].legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))  # outside: no data hidden
        fig.suptitle("PCA error against amplitude (Figs. 27b-29b)")
        _save(fig, out, "pca_error_vs_amplitude", written)
    if ok.grain_mass.nunique() > 1:
        for col, ylabel, name, title in (
            (
                "h_opt",
                "optimal height h_opt (m)",
                "optimal_height_vs_grain_mass",
                "Optimal height against μ (Fig. 30)",
            ),
            (
                "efficiency_pct",
                "efficiency d (%)",
                "efficiency_vs_grain_mass",
                "Damping efficiency against μ (Fig. 31)",
            ),
        ):
            fig, ax = plt.subplots(figsize=(7.6, 4.6))
            lines = [
                (key, d.sort_values("grain_mass")) for key, d in ok.groupby(["amplitude", "gravity"]) if len(d) > 1
            ]
            several_g = len({g for (_, g), _ in lines}) > 1
            colours = plt.cm.viridis(np.linspace(0, 0.9, len(lines)))  # ordered by amplitude
            for ((a, g), d), colour in zip(lines, colours, strict=True):
                label = f"A = {a:g} m" + (f", g = {g:g}" if several_g else "")
                ax.plot(d.grain_mass, d[col], "o-", color=colour, label=label)
            ax.set(xlabel="grain mass μ (fraction of the whole mass)", ylabel=ylabel, title=title)
            if col == "h_opt":
                ax.set_yscale("log")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
            _save(fig, out, name, written)
    return written


def _nearest(frame: pd.DataFrame, **where) -> pd.Series | None:
    sel = np.ones(len(frame), bool)
    for key, value in where.items():
        sel &= np.isclose(frame[key].to_numpy(float), value)
    rows = frame[sel]
    return None if rows.empty else rows.iloc[0]


def paper_mode(data: pd.DataFrame) -> pd.Series:
    """Rows searched with the paper's precise tuning (``tuning=paper``), not the default search."""
    return data["search"].eq("paper").fillna(False) if "search" in data else pd.Series(False, index=data.index)


def reference_table(data: pd.DataFrame) -> str:
    """The paper's numbers (SPEC §9) beside ours, where the data has the point: the default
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

    # case 2 as SPEC §9 reads Sec. 3.5, then Sec. 3.5's cases 2 and 3 with the grain masses that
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
        outcomes = data.loop_outcome.value_counts().to_dict()
        counts.append("Loop outcomes (model-based rows): " + ", ".join(f"{k} {v}" for k, v in outcomes.items()) + ".")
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
        *[f"![{p.stem}]({p.name})" for p in written],
        "",
        "## Closed-loop runs",
        "",
        "Reduction of the steady amplitude against the closed damper under the same excitation (last "
        "segment, and the worst segment), adaptation delay, settling time, moves, final height.",
        "",
        *closed_loop_tables(data),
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
    args = parser.parse_args(argv)
    data = load(args.sweep_dirs)
    out = args.out or ROOT / "reports" / data.sweep.iloc[0]
    out.mkdir(parents=True, exist_ok=True)
    written = figures(data[(data.control_mode == "model") & ~paper_mode(data)], out)
    path = summary(data, written, out)
    print(f"{len(written)} figures and {path} written to {out}")


if __name__ == "__main__":
    main()
