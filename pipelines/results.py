"""Writing job results and merging a sweep's results into one Parquet table."""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from atpid.predictive_control import LoopOutcome

RESULT = "result.parquet"
MERGED = "results.parquet"


@functools.cache
def code_revision() -> str:
    """The git revision of the code that ran (with '-dirty' for uncommitted changes); asked once
    per process."""
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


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
    "source_hash": ("", "hash of the code that computed the row (resume key; see pipelines.results)"),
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


# The code that computes a row: the library, and the pipeline modules that build and store it.
# (report, benchmark, collect and demo only read rows.)
ROW_SOURCES = (
    "atpid",
    "pipelines.sweep",
    "pipelines.config",
    "pipelines.plan",
    "pipelines.point",
    "pipelines.execute",
    "pipelines.store",
    "pipelines.results",
    "pipelines.warmup",
)


@functools.cache
def package_version() -> str:
    """The installed atpid's version (its metadata), 'unknown' when it runs uninstalled."""
    try:
        return importlib.metadata.version("atpid")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


@functools.cache
def source_hash() -> str:
    """Hash of the Python sources that compute a row (``ROW_SOURCES``), read from the files
    that this process imports: an uncommitted edit changes it as a commit does, and an
    installed package has one without git."""
    digest = hashlib.sha256()
    for name in ROW_SOURCES:
        origin = Path(importlib.util.find_spec(name).origin)
        files = sorted(origin.parent.rglob("*.py")) if origin.name == "__init__.py" else [origin]
        for path in files:
            digest.update(f"{name}/{path.relative_to(origin.parent)}\0".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


# How a point is watched, not what it computes nor what its recording holds: no part of its key.
RECORD_UNKEYED = ("mode", "sweep_view", "connect_url")
# overrides that change no result (nor the point's key, nor its columns)
UNKEYED = ("name", "resume", "figures", *(f"record.{k}" for k in RECORD_UNKEYED))


def config_hash(config) -> str:
    """Hash of the resolved job config (plain data or a DictConfig), less what does not change
    the result: the point's key."""
    if not isinstance(config, dict):
        from omegaconf import OmegaConf

        config = OmegaConf.to_container(config, resolve=True)
    unkeyed = {"hydra", *(k for k in UNKEYED if "." not in k)}
    data = {k: v for k, v in config.items() if k not in unkeyed}
    if "record" in data:
        data["record"] = {k: v for k, v in data["record"].items() if k not in RECORD_UNKEYED}
    pca = data.get("pca", {})
    if "predictor" in pca:  # the file's contents key the point, not its path (None: keys as before)
        path = pca["predictor"]
        data["pca"] = {k: v for k, v in pca.items() if k != "predictor"}
    else:
        path = None
    if pca.get("start") == "learned":  # the predictor's file decides too
        from atpid.predictor import file_digest, shipped_digest

        data["predictor"] = shipped_digest() if path is None else file_digest(path)
    return hashlib.sha256(dumps(data).encode()).hexdigest()[:16]


def write_table(
    frame: pd.DataFrame, path: Path, metadata: dict[str, str] | None = None, trace: str | None = None
) -> None:
    """Write Parquet atomically (a temporary name, then rename), with string metadata and each
    column's unit and meaning: on its own Arrow field (``unit``, ``description``:
    ``schema.field("h_opt").metadata``) and, all together, in the file's ``atpid.columns``
    (``trace`` names the trace table, if it is one)."""
    table = pa.Table.from_pandas(frame, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    items = {**(metadata or {}), "columns": column_metadata(frame, trace)}
    meta.update({f"atpid.{k}".encode(): str(v).encode() for k, v in items.items()})
    units = column_units(table.schema.names, trace)
    fields = [
        f.with_metadata({b"unit": units[f.name][0].encode(), b"description": units[f.name][1].encode()})
        for f in table.schema
    ]
    table = pa.Table.from_arrays(table.columns, schema=pa.schema(fields, metadata=meta))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_metadata(path: Path) -> dict[str, str]:
    meta = pq.read_schema(path).metadata or {}
    return {k.decode()[6:]: v.decode() for k, v in meta.items() if k.startswith(b"atpid.")}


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


class CorruptFile(Exception):
    """A job file that cannot be read back whole; the message names it and says why."""

    def __init__(self, path: Path, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


def read_table(path: Path) -> pd.DataFrame:
    """A Parquet file read whole, or ``CorruptFile`` naming it (truncated, garbage, missing)."""
    try:
        return pq.read_table(path).to_pandas()
    except (OSError, pa.ArrowException) as exc:  # ArrowInvalid is a ValueError too: caught here, not as bad input
        raise CorruptFile(Path(path), " ".join(str(exc).split()) or type(exc).__name__) from None


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid runs: a zombie (dead, its parent has not reaped it yet)
    does not."""
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):  # gone, or no pid at all (a garbage claim)
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):  # no /proc (not Linux), or gone meanwhile
        return True


def summary_line(row: dict) -> str:
    fields = [
        f"{k}={row[k]:.4g}"
        for k in ("h_opt", "efficiency_pct", "steady_amplitude", "reduction_pct")
        if k in row and isinstance(row[k], float)
    ]
    return " ".join(fields)


def dumps(data) -> str:
    return json.dumps(data, sort_keys=True, default=str)
