"""The tables' columns: every column's unit and meaning (``SCHEMA``), written into each
Parquet file's metadata, and one dtype per kind of column (``typed``).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from atpid.decision.pca import LoopOutcome

# Every column of the tables a sweep writes: its unit ("" for none) and meaning. Written into each
# Parquet file's metadata (key atpid.columns, JSON) for the columns it has; README, "Tables".
SCHEMA: dict[str, tuple[str, str]] = {
    # parameters and bookkeeping
    "amplitude": ("m", "base excitation amplitude A"),
    "grain_mass": ("", "grain mass as a fraction mu of the whole mass"),
    "gravity": ("m/s^2", "gravitational acceleration g"),
    "control_mode": ("", "closed | fixed | measured | model | search"),
    "height": ("m", "container height of a fixed run (null in other modes)"),
    "frequency": ("Hz", "excitation frequency used (the closed-damper resonance unless set)"),
    "at_resonance": (
        "",
        "frequency within 2 % of the closed-damper resonance; away from it the efficiency and reduction "
        "compare with an off-resonance closed damper and say little",
    ),
    "case": ("", "the paper's case the point comes from (+case=...)"),
    "status": (
        "",
        "ok: the run finished and its measurements are finite and physical (whether the optimality "
        "criteria held is criteria_met's and criteria_at_h_opt's to say); failed: not, and message says why",
    ),
    "message": ("", "why a row failed, or why its criteria were not met; null on a row whose criteria were met"),
    "job": ("", "the point's name, from its overrides (its recording is recordings/<job>.rrd)"),
    "point": ("", "the point's key: a hash of its resolved config (the resume key; the traces' key column)"),
    "overrides": ("", "the overrides that made the point"),
    "traces": ("", "the trace kinds the point has (traces/<kind>/, rows with its point key)"),
    "source_hash": ("", "hash of the code that computed the row (resume key; see pipelines.engine.provenance)"),
    "revision": ("", "git revision of that code, -dirty with uncommitted edits; unknown without git"),
    "atpid_version": ("", "installed atpid version"),
    "finished": ("UTC", "when the job wrote its row"),
    "stale": ("", "row computed by other code than the merging one (kept by resume=reuse_stale)"),
    "recording": ("", "path of the job's rerun recording"),
    "wall_s": ("s", "wall-clock time of the job (measured; varies run to run)"),
    "recording_error": ("", "why the job's recording could not be made (the result is kept); null when it was"),
    "trace_error": ("", "traces that could not be written (the row is kept); null when all were"),
    # model-based PCA (atpid.optimise_height)
    "a_pred": ("m", "Simplified Model amplitude, Eq. (23)"),
    "h_pred": ("m", "Eq. (15) height, clamped to [2r, max_height]"),
    "h_pred_clamped": ("", "whether the clamp changed h_pred"),
    "start": ("", "pca.start: where the search started, pca (the loop) | learned (the height predictor)"),
    "h_pca": ("m", "height the search starts from: the PCA loop's, or the predictor's (start = learned)"),
    "h_opt": ("m", "height chosen by the search"),
    "x_ud": ("m", "closed-damper steady amplitude"),
    "x_od": ("m", "steady response at h_opt, by the row's measure"),
    "x_od_error": ("m", "standard error of x_od (robust measure; null for the paper's)"),
    "x_pca": ("m", "two-period amplitude of the loop run that met the criteria"),
    "measure": ("", "the measure that judged every height of the row"),
    "search": ("", "tuning.method: cliff | paper; cliff (learned start) after the predictor"),
    "loop_outcome": ("", "how the model-based loop ended: " + " | ".join(o.value for o in LoopOutcome)),
    "criteria_met": ("", "the optimality criteria Eqs. (1)-(5) held (loop run, or an open-loop run)"),
    "failed_criteria": ("", "criteria failed in the loop's last run (an open loop's: in its run)"),
    "criteria_at_h_opt": ("", "Eqs. (1)-(5) hold in h_opt's own run from the common start"),
    "failed_at_h_opt": ("", "criteria failed there"),
    "pca_iterations": ("", "CM runs of the loop"),
    "tuning_iterations": ("", "search steps after h_PCA"),
    "cm_runs": ("", "Complex Model runs of the decision, loop and search"),
    "simulated_s": ("s", "simulated time of those runs"),
    "compute_s": ("s", "wall-clock time of the decision or run (measured; varies run to run)"),
    "efficiency_pct": ("%", "damping efficiency (x_ud - x_od) / x_ud"),
    "error_pct": ("%", "PCA error |h_pca - h_opt| / h_opt (the predictor's error with start = learned)"),
    "error_pred_pct": ("%", "error of Eq. (15), |h_pred - h_opt| / h_opt"),
    # open and closed loops
    "steady_amplitude": ("m", "last two periods' half peak-to-peak of the run (last segment)"),
    "closed_amplitude": ("m", "the same for the closed damper under the same excitation"),
    "reduction_pct": ("%", "1 - steady_amplitude / closed-damper amplitude"),
    "min_segment_reduction_pct": ("%", "worst reduction over the excitation segments"),
    "impacts": ("", "impacts in an open-loop run"),
    "energy_residual": ("", "relative residual of the energy balance"),
    "max_delay_s": ("s", "longest adaptation delay: excitation change to ceiling in place"),
    "max_detection_s": ("s", "longest detection delay of an excitation change"),
    "settle_s": ("s", "longest time to settle within control.settle_band of the final amplitude"),
    "moves": ("", "ceiling moves commanded"),
    "final_height": ("m", "container height at the end"),
    "max_compute_s": ("s", "longest measured compute time of a decision (wall clock)"),
    "max_decision_delay_s": ("s", "longest simulated delay of a decision (control.compute_delay)"),
    "loop_compute_s": ("s", "wall-clock time of the closed-loop simulation"),
    # traces
    "t": ("s", "time"),
    "t0": ("s", "start time of a loop run"),
    "t_apply": ("s", "when a commanded move starts"),
    "t_reached": ("s", "when it ends"),
    "t_start": ("s", "start of an excitation segment"),
    "delay_s": ("s", "simulated delay between decision and move"),
    "reason": ("", "why a command was given"),
    "iteration": ("", "loop iteration or search candidate number"),
    "stage": ("", "cliff search stage: bracket | edge | plateau"),
    "kept": ("", "the candidate the search chose"),
    "step": ("m", "paper tuning step"),
    "failed": ("", "criteria failed in that loop run"),
    "x_s": ("m", "beam tip (container floor), absolute"),
    "v_s": ("m/s", "beam tip velocity"),
    "x_g": ("m", "grain's lowest point, absolute"),
    "v_g": ("m/s", "grain velocity"),
    "grain_centre": ("m", "grain centre"),
    "ceiling": ("m", "ceiling x_s + h"),
    "h": ("m", "container height"),
    "excitation": ("m", "base motion u"),
    "excitation_amplitude": ("m", "excitation amplitude in force"),
    "detection_delay_s": ("s", "time from an excitation change to its detection"),
    "adaptation_delay_s": ("s", "time from an excitation change to the ceiling in place"),
}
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
