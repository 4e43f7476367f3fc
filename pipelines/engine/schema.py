"""The tables' columns: every column's unit and meaning (``SCHEMA``), written into each
Parquet file's metadata, and one dtype per kind of column (``typed``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd

from atpid.decision.pca import LoopOutcome

ROLES = ("parameter", "outcome", "measurement", "record", "provenance", "trace")


@dataclass(frozen=True)
class Column:
    """One column of the tables: its unit ("" for none) and meaning; its role, which places it
    in a row (``ROLES``); ``timing``: measured on the wall clock, so it varies run to run;
    ``shown``: in the report's table of rows."""

    unit: str
    meaning: str
    role: str
    timing: bool = False
    shown: bool = False


# Every column of the tables a sweep writes, once: its unit ("" for none), its meaning, its role
# and whether it is measured on the wall clock. SCHEMA (each Parquet file's metadata, key
# atpid.columns, and each Arrow field's), the merged table's column order, the timing columns
# that differ run to run, and the report's table of rows all derive from it; README, "Tables".
COLUMNS: dict[str, Column] = {
    # the point: what identifies it, leading every row in this order (the swept overrides follow)
    "job": Column("", "the point's name, from its overrides (its recording is recordings/<job>.rrd)", "parameter"),
    "point": Column(
        "", "the point's key: a hash of its resolved config (the resume key; the traces' key column)", "parameter"
    ),
    "amplitude": Column("m", "base excitation amplitude A", "parameter", shown=True),
    "grain_mass": Column("", "grain mass as a fraction mu of the whole mass", "parameter", shown=True),
    "gravity": Column("m/s^2", "gravitational acceleration g", "parameter", shown=True),
    "control_mode": Column("", "closed | fixed | measured | model | search", "parameter", shown=True),
    "height": Column("m", "container height of a fixed run (null in other modes)", "parameter"),
    "frequency": Column("Hz", "excitation frequency used (the closed-damper resonance unless set)", "parameter"),
    "at_resonance": Column(
        "",
        "frequency within 2 % of the closed-damper resonance; away from it the efficiency and reduction "
        "compare with an off-resonance closed damper and say little",
        "parameter",
    ),
    "case": Column("", "the paper's case the point comes from (+case=...)", "parameter"),
    # its outcome
    "status": Column(
        "",
        "ok: the run finished and its measurements are finite and physical (whether the optimality "
        "criteria held is criteria_met's and criteria_at_h_opt's to say); failed: not, and message says why",
        "outcome",
        shown=True,
    ),
    "message": Column(
        "", "why a row failed, or why its criteria were not met; null on a row whose criteria were met", "outcome"
    ),
    # measurements, in this order: the model-based decision (atpid.optimise_height), then open and
    # closed loops
    "a_pred": Column("m", "Simplified Model amplitude, Eq. (23)", "measurement"),
    "h_pred": Column("m", "Eq. (15) height, clamped to [2r, max_height]", "measurement", shown=True),
    "h_pred_clamped": Column("", "whether the clamp changed h_pred", "measurement"),
    "start": Column(
        "", "pca.start: where the search started, pca (the loop) | learned (the height predictor)", "measurement"
    ),
    "h_start": Column(
        "m",
        "height the search starts from: the PCA loop's, or the predictor's (start = learned)",
        "measurement",
        shown=True,
    ),
    "h_opt": Column("m", "height chosen by the search", "measurement", shown=True),
    "x_ud": Column("m", "closed-damper steady amplitude", "measurement", shown=True),
    "x_od": Column("m", "steady response at h_opt, by the row's measure", "measurement", shown=True),
    "x_od_error": Column("m", "standard error of x_od (robust measure; null for the paper's)", "measurement"),
    "x_pca": Column("m", "two-period amplitude of the loop run that met the criteria", "measurement"),
    "measure": Column("", "the measure that judged every height of the row", "measurement"),
    "search": Column("", "tuning.method: cliff | paper; cliff (learned start) after the predictor", "measurement"),
    "loop_outcome": Column(
        "", "how the model-based loop ended: " + " | ".join(o.value for o in LoopOutcome), "measurement", shown=True
    ),
    "criteria_met": Column(
        "", "the optimality criteria Eqs. (1)-(5) held (loop run, or an open-loop run)", "measurement"
    ),
    "failed_criteria": Column("", "criteria failed in the loop's last run (an open loop's: in its run)", "measurement"),
    "criteria_at_h_opt": Column(
        "", "Eqs. (1)-(5) hold in h_opt's own run from the common start", "measurement", shown=True
    ),
    "failed_at_h_opt": Column("", "criteria failed there", "measurement"),
    "pca_iterations": Column("", "CM runs of the loop", "measurement"),
    "tuning_iterations": Column("", "search steps after h_PCA", "measurement"),
    "cm_runs": Column("", "Complex Model runs of the decision, loop and search", "measurement", shown=True),
    "simulated_s": Column("s", "simulated time of those runs", "measurement"),
    "efficiency_pct": Column("%", "damping efficiency (x_ud - x_od) / x_ud", "measurement", shown=True),
    "error_pct": Column(
        "%",
        "the start's error |h_start - h_opt| / h_opt: the PCA error, or the predictor's (start = learned)",
        "measurement",
        shown=True,
    ),
    "error_pred_pct": Column("%", "error of Eq. (15), |h_pred - h_opt| / h_opt", "measurement", shown=True),
    "steady_amplitude": Column(
        "m", "last two periods' half peak-to-peak of the run (last segment)", "measurement", shown=True
    ),
    "closed_amplitude": Column("m", "the same for the closed damper under the same excitation", "measurement"),
    "reduction_pct": Column("%", "1 - steady_amplitude / closed-damper amplitude", "measurement", shown=True),
    "min_segment_reduction_pct": Column("%", "worst reduction over the excitation segments", "measurement"),
    "impacts": Column("", "impacts in an open-loop run", "measurement"),
    "energy_residual": Column("", "relative residual of the energy balance", "measurement"),
    "max_delay_s": Column(
        "s", "longest adaptation delay: excitation change to ceiling in place", "measurement", shown=True
    ),
    "max_detection_s": Column("s", "longest detection delay of an excitation change", "measurement"),
    "settle_s": Column(
        "s", "longest time to settle within control.settle_band of the final amplitude", "measurement", shown=True
    ),
    "moves": Column("", "ceiling moves commanded", "measurement"),
    "final_height": Column("m", "container height at the end", "measurement"),
    "max_compute_s": Column(
        "s", "longest measured compute time of a decision (wall clock)", "measurement", timing=True
    ),
    "max_decision_delay_s": Column("s", "longest simulated delay of a decision (control.compute_delay)", "measurement"),
    "loop_compute_s": Column("s", "wall-clock time of the closed-loop simulation", "measurement", timing=True),
    # how the row was made, after the measurements in this order
    "overrides": Column("", "the overrides that made the point", "record"),
    "traces": Column("", "the trace kinds the point has (traces/<kind>/, rows with its point key)", "record"),
    "recording": Column("", "path of the job's rerun recording", "record"),
    "recording_error": Column(
        "", "why the job's recording could not be made (the result is kept); null when it was", "record"
    ),
    "trace_error": Column("", "traces that could not be written (the row is kept); null when all were", "record"),
    "wall_s": Column("s", "wall-clock time of the job (measured; varies run to run)", "record", timing=True),
    "compute_s": Column(
        "s", "wall-clock time of the decision or run (measured; varies run to run)", "record", timing=True
    ),
    # provenance, last
    "stale": Column("", "row computed by other code than the merging one (kept by resume=reuse_stale)", "provenance"),
    "source_hash": Column(
        "", "hash of the code that computed the row (resume key; see pipelines.engine.provenance)", "provenance"
    ),
    "revision": Column(
        "", "git revision of that code, -dirty with uncommitted edits; unknown without git", "provenance"
    ),
    "atpid_version": Column("", "installed atpid version", "provenance"),
    "finished": Column("UTC", "when the job wrote its row", "provenance", timing=True),
    # the traces' own columns
    "t": Column("s", "time", "trace"),
    "t0": Column("s", "start time of a loop run", "trace"),
    "t_apply": Column("s", "when a commanded move starts", "trace"),
    "t_reached": Column("s", "when it ends", "trace"),
    "t_start": Column("s", "start of an excitation segment", "trace"),
    "delay_s": Column("s", "simulated delay between decision and move", "trace"),
    "reason": Column("", "why a command was given", "trace"),
    "iteration": Column("", "loop iteration or search candidate number", "trace"),
    "stage": Column("", "cliff search stage: bracket | edge | plateau", "trace"),
    "kept": Column("", "the candidate the search chose", "trace"),
    "step": Column("m", "paper tuning step", "trace"),
    "failed": Column("", "criteria failed in that loop run", "trace"),
    "x_s": Column("m", "beam tip (container floor), absolute", "trace"),
    "v_s": Column("m/s", "beam tip velocity", "trace"),
    "x_g": Column("m", "grain's lowest point, absolute", "trace"),
    "v_g": Column("m/s", "grain velocity", "trace"),
    "grain_centre": Column("m", "grain centre", "trace"),
    "ceiling": Column("m", "ceiling x_s + h", "trace"),
    "h": Column("m", "container height", "trace"),
    "excitation": Column("m", "base motion u", "trace"),
    "excitation_amplitude": Column("m", "excitation amplitude in force", "trace"),
    "detection_delay_s": Column("s", "time from an excitation change to its detection", "trace"),
    "adaptation_delay_s": Column("s", "time from an excitation change to the ceiling in place", "trace"),
}
SCHEMA: dict[str, tuple[str, str]] = {name: (c.unit, c.meaning) for name, c in COLUMNS.items()}
# Columns renamed since an earlier release (old name -> new): a table written before is read
# under the new names (the README's notes for upgraders say when each changed).
RENAMED = {"h_pca": "h_start"}
TIMING = [name for name, c in COLUMNS.items() if c.timing]  # what two runs of a sweep differ in
SHOWN = [name for name, c in COLUMNS.items() if c.shown]  # the report's table of rows


def columns(role: str) -> list[str]:
    """The columns of a role, in their declared order."""
    assert role in ROLES, role
    return [name for name, c in COLUMNS.items() if c.role == role]


# Where a trace uses a name for something else than the row does.
TRACE_SCHEMA: dict[str, dict[str, tuple[str, str]]] = {
    "tuning_candidates": {"response_amplitude": ("m", "steady response at the candidate height, by the row's measure")},
    "pca_iterations": {"response_amplitude": ("m", "two-period amplitude at the end of the loop run")},
    "segments": {"settle_s": ("s", "time from the segment's start to settle")},
}


def column_units(columns, trace: str | None = None) -> dict[str, tuple[str, str]]:
    """{column: (unit, meaning)} for the columns (a swept override, or not documented)."""
    schema = {**SCHEMA, **TRACE_SCHEMA.get(trace, {})}
    return {c: schema.get(c, ("", "a swept config override" if "." in c else "not documented")) for c in columns}


def column_metadata(frame: pd.DataFrame, trace: str | None = None) -> str:
    """JSON {column: {unit, description}} for the frame's columns (unknown ones say so)."""
    known = column_units(frame.columns, trace)
    return json.dumps({c: {"unit": u, "description": d} for c, (u, d) in known.items()}, ensure_ascii=False)


def typed(frame: pd.DataFrame) -> pd.DataFrame:
    """One dtype per kind of column, whatever the sweep: nullable booleans, integers and
    strings (failed rows, with missing values, keep every column typed); a column of nothing
    but nulls is a float column where it has a unit (a physical quantity), else a string
    column (Arrow would call it type null)."""
    out = frame.copy()
    for col in out.columns:
        dtype = out[col].dtype
        if pd.api.types.is_bool_dtype(dtype):
            out[col] = out[col].astype("boolean")
        elif pd.api.types.is_integer_dtype(dtype):
            out[col] = out[col].astype("Int64")
        elif pd.api.types.is_string_dtype(dtype) and not pd.api.types.is_object_dtype(dtype):
            out[col] = out[col].astype("string")
        if not pd.api.types.is_object_dtype(dtype):
            continue
        values = out[col].dropna()
        if not len(values):
            unit = SCHEMA.get(col, ("", ""))[0]
            out[col] = pd.to_numeric(out[col], errors="coerce") if unit else out[col].astype("string")
        elif all(isinstance(v, (bool, np.bool_)) for v in values):
            out[col] = out[col].astype("boolean")
        elif all(isinstance(v, str) for v in values):
            out[col] = out[col].astype("string")
        elif all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in values):
            out[col] = out[col].astype("Int64")
        elif all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in values):
            out[col] = pd.to_numeric(out[col], errors="coerce").astype("float64")
        elif all(isinstance(v, pd.Timestamp) for v in values):
            out[col] = pd.to_datetime(out[col], utc=True)
    return out
