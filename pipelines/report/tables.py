"""The report's tables: the paper's numbers beside ours, the closed loops, all points, and
which code computed them; ``summary.md`` puts them together with the figures."""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipelines.engine.provenance import source_hash
from pipelines.engine.schema import SHOWN
from pipelines.report.closed_loops import controller_table
from pipelines.report.load import DECIDING, nearest, paper_mode, tagged, untagged
from pipelines.report.reference import CASES, PAPER_FIGURE, PAPER_NUMBERS
from pipelines.report.studies import PAPER_MODE_SUFFIX

ROOT = Path.cwd()  # outputs go under the folder the command runs in, never into the installed package
REFERENCE = "reference.json"  # the reference table as data, beside summary.md


@dataclass(frozen=True)
class Ours:
    """atpid's side of a reference row: as the table shows it, and the number compared with
    the paper's (None where the row shows several)."""

    text: str
    value: float | None = None


def model_loops(data: pd.DataFrame, tag: str) -> pd.DataFrame:
    """The model-based closed loops of the sweeps that feed the figures ``tag``."""
    rows = tagged(data, tag)
    return rows[rows.control_mode == "model"] if "reduction_pct" in rows else rows[:0]


def reference_values(data: pd.DataFrame) -> dict[str, Ours]:
    """atpid's values for the paper's numbers (``reference.PAPER_NUMBERS``) that the data has
    points for: the default search and robust measure, and the paper's tuning and measure
    where a sweep ran them; a design map's rows (beyond the paper) are not among them."""
    data = untagged(data, "design_map")
    # rows with a decision of their own (a model-mode closed loop under a schedule has none)
    decided = data.control_mode.isin(DECIDING) & (data["h_opt"].notna() if "h_opt" in data else False)
    model = data[decided & ~paper_mode(data)]
    reproduced = data[decided & paper_mode(data)]
    out: dict[str, Ours] = {}

    def at(frame, case):
        amplitude, mu = CASES[case]
        return nearest(frame, amplitude=amplitude, grain_mass=mu, gravity=9.81)

    c1 = at(model, "case_1")
    if c1 is not None:
        out["case_1.a_pred"] = Ours(f"{c1.a_pred:.4f} m", c1.a_pred)
        out["case_1.h_pred"] = Ours(f"{c1.h_pred:.4f} m", c1.h_pred)
        out["case_1.x_ud"] = Ours(f"{c1.x_ud:.4f} m", c1.x_ud)
        out["case_1.h_opt"] = Ours(f"h_PCA {c1.h_start:.4f} m, h_opt {c1.h_opt:.4f} m", c1.h_opt)
        out["case_1.efficiency"] = Ours(f"{c1.efficiency_pct:.1f} %", c1.efficiency_pct)
    stand = nearest(model, amplitude=0.01, grain_mass=0.2, gravity=9.81)
    if stand is not None:  # the stand's Fig. 10: "approximately 0.4 m" with the damper closed
        out["stand.x_ud"] = Ours(f"{stand.x_ud:.4f} m", stand.x_ud)
    # case 2 as the paper's Sec. 3.5 gives it, then Sec. 3.5's cases 2 and 3 with the grain masses that
    # Sec. 2.2 gives them (conf/case/case_2_sec2.yaml); then case 1 and those two in paper mode
    for case in ("case_2", "case_2_sec2", "case_3_sec2"):
        row = at(model, case)
        if row is not None:
            out[f"{case}.h_opt"] = Ours(f"h_PCA {row.h_start:.4f} m, h_opt {row.h_opt:.4f} m", row.h_opt)
    for case in ("case_1", "case_2_sec2", "case_3_sec2"):
        row = at(reproduced, case)
        if row is not None:
            out[f"paper_mode.{case}.h_opt"] = Ours(f"h_opt {row.h_opt:.4f} m, d {row.efficiency_pct:.1f} %", row.h_opt)
    heavy = nearest(model, amplitude=0.09, grain_mass=0.3, gravity=9.81)
    if heavy is not None:
        out["heavy.efficiency"] = Ours(f"{heavy.efficiency_pct:.1f} %", heavy.efficiency_pct)
    g = model[np.isclose(model.gravity, 9.81) & np.isclose(model.grain_mass, 0.1)]
    small, large = g[g.amplitude <= 0.01], g[g.amplitude >= 0.3]
    if len(g) > 2 and len(small) and len(large):
        out["error.small_amplitude"] = Ours(f"{small.error_pct.min():.1f}-{small.error_pct.max():.1f} %")
        out["error.large_amplitude"] = Ours(f"median {large.error_pct.median():.1f} %", large.error_pct.median())
    g0 = model[np.isclose(model.gravity, 0.0)]
    if len(g0):
        median = g0.error_pct.median()
        out["error.no_gravity"] = Ours(f"median {median:.1f} %, max {g0.error_pct.max():.1f} %", median)
    if "reduction_pct" in data and "case" in data:
        cases = data.case.astype("string").str.startswith("stand").fillna(False)
        stands = data[(data.control_mode == "measured") & cases]
        if len(stands):
            text = ", ".join(f"{r:.0f} %" for r in stands.sort_values("case").reduction_pct)
            out["stand.reduction"] = Ours(text)
    sched = model_loops(data, "schedule")
    if len(sched):
        row = sched.iloc[0]
        out["schedule.worst_reduction"] = Ours(f"{row.min_segment_reduction_pct:.0f} %", row.min_segment_reduction_pct)
        out["schedule.delay"] = Ours(
            f"{row.max_delay_s:.2f} s ({row.max_decision_delay_s:g} s compute, `control.compute_delay`)",
            row.max_delay_s,
        )
    return {key: out[key] for key in PAPER_NUMBERS if key in out}  # the table's order


def reference_table(data: pd.DataFrame) -> str:
    """The paper's numbers beside ours, as a markdown table."""
    lines = ["| quantity | paper | atpid |", "|---|---|---|"]
    for key, ours in reference_values(data).items():
        lines.append(f"| {PAPER_NUMBERS[key].quantity} | {PAPER_NUMBERS[key].paper} | {ours.text} |")
    return "\n".join(lines)


def reference_json(data: pd.DataFrame) -> str:
    """The same as data: {key: {quantity, paper, atpid, value}} (``value`` null where none)."""
    rows = {
        key: {
            "quantity": PAPER_NUMBERS[key].quantity,
            "paper": PAPER_NUMBERS[key].paper,
            "atpid": ours.text,
            "value": None if ours.value is None or not math.isfinite(ours.value) else float(ours.value),
        }
        for key, ours in reference_values(data).items()
    }
    return json.dumps(rows, indent=1, ensure_ascii=False) + "\n"


def counterpart(stem: str) -> str:
    """A figure's paper counterpart, and whether it shows the paper's tuning and measure."""
    stem = re.sub(r"_p\d+$", "", stem)  # a further page of a paginated figure
    stem = re.sub(r"^(controller_comparison)_.+$", r"\1", stem)  # one per sweep
    base = stem.removesuffix(PAPER_MODE_SUFFIX)
    text = PAPER_FIGURE.get(base, "no counterpart")
    return text + (", with the paper's tuning and measure" if base != stem else "")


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


# the report's table of rows: the schema's shown columns (cm_runs, not wall-clock costs: those are in
# reports/benchmark.md)
COLUMNS = ["sweep", *SHOWN]


def provenance(data: pd.DataFrame) -> str:
    """Which code computed the rows (source hash and git revision of each, see pipelines.engine.provenance)."""
    if "source_hash" not in data:
        return "Rows from code of unknown source (tables written before rows recorded their source hash)."
    codes = data.groupby(["source_hash", "revision"], dropna=False).size()
    made = "; ".join(f"source `{h}` (revision `{r}`): {n} rows" for (h, r), n in codes.items())
    current = "the current code" if set(data.source_hash) == {source_hash()} else f"not the current `{source_hash()}`"
    return f"Computed by {made}; that is {current}."


def learned_section(data: pd.DataFrame) -> list[str]:
    """Beyond the paper: the design maps' counts, and the schedule's model-based closed loop in
    learned mode beside the PCA mode."""
    lines = []
    maps = tagged(data, "design_map")
    for sweep, d in maps.groupby("sweep"):
        outcomes = ", ".join(f"{k} {v}" for k, v in d.loop_outcome.value_counts().items())
        gravities = ", ".join(f"{g:g}" for g in sorted(set(d.gravity)))
        lines.append(
            f"- Design map `{sweep}`: {len(d)} decisions over A {d.amplitude.min():g}-{d.amplitude.max():g} m, "
            f"μ {d.grain_mass.min():g}-{d.grain_mass.max():g}, g = {gravities}"
            f" m/s²; {int((d.status == 'ok').sum())} ok; loop outcomes: {outcomes}. Median PCA error "
            f"{d.error_pct.median():.1f} %, median efficiency {d.efficiency_pct.median():.1f} %. Its rows are in "
            f"`data/sweeps/{sweep}/results.parquet` (not listed under All points)."
        )
    rows = []
    for tag in ("schedule", "schedule_learned"):
        for _, r in model_loops(data, tag).iterrows():
            rows.append(
                f"| {r.sweep} | {'learned' if tag == 'schedule_learned' else 'pca'} | "
                f"{r.min_segment_reduction_pct:.1f} | {r.max_delay_s:.2f} | "
                f"{r.max_decision_delay_s:g} |"
            )
    if len(rows) > 1:
        lines += [
            "",
            "The schedule (Figs. 25-26) under the model-based controller, its decisions started from the PCA loop "
            "and from the height predictor (`+experiment=schedule_learned`; compute delay in simulated time, "
            '`control.compute_delay`; measured costs in reports/benchmark.md, section "predictor"):',
            "",
            "| sweep | start | worst segment reduction % | longest adaptation delay s | decision delay s |",
            "|---|---|---|---|---|",
            *rows,
        ]
    return ["## Beyond the paper: design maps and the learned height", "", *lines, ""] if lines else []


def controllers_section(data: pd.DataFrame) -> list[str]:
    """The controllers side by side, as tables (a figure too where a sweep has five points or
    more along its axis)."""
    table = controller_table(data)
    return ["## The controllers side by side", "", table, ""] if table else []


def summary(data: pd.DataFrame, written: list[Path], out: Path) -> Path:
    """``summary.md`` (and the reference table as ``reference.json``) in ``out``."""
    cols = [c for c in COLUMNS if c in data.columns]
    listed = untagged(data, "design_map")  # a map's thousands of rows stay in its table
    table = listed[cols].sort_values(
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
        *controllers_section(data),
        *learned_section(data),
        "## All points",
        "",
        table.to_markdown(index=False, floatfmt=".4g"),
        "",
    ]
    path = out / "summary.md"
    path.write_text("\n".join(text))
    (out / REFERENCE).write_text(reference_json(data))
    return path
