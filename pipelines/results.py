"""Writing job results and merging a sweep's results into one Parquet table."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.metadata
import importlib.util
import json
import os
import subprocess
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from omegaconf import DictConfig, ListConfig, OmegaConf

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
    "case": ("", "the paper's case the point comes from (+case=...)"),
    "status": ("", "ok: a result was found and verified; failed: not (see message)"),
    "message": ("", "why a row failed or how the loop ended; null when there is nothing to say"),
    "job": ("", "the job's folder under the sweep folder"),
    "config_hash": ("", "hash of the job's resolved config (resume key)"),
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
    "h_pca": ("m", "height the PCA loop hands to the search"),
    "h_opt": ("m", "height chosen by the search"),
    "x_ud": ("m", "closed-damper steady amplitude"),
    "x_od": ("m", "steady response at h_opt, by the row's measure"),
    "x_od_error": ("m", "standard error of x_od (robust measure; null for the paper's)"),
    "x_pca": ("m", "two-period amplitude of the loop run that met the criteria"),
    "measure": ("", "the measure that judged every height of the row"),
    "search": ("", "tuning.method: cliff | paper"),
    "loop_outcome": ("", "criteria_met | fixed_point | iteration_limit | no_cycle_end | clamped_closed | run_failed"),
    "criteria_met": ("", "the optimality criteria Eqs. (1)-(5) held (loop run, or an open-loop run)"),
    "failed_criteria": ("", "criteria failed in the loop's last run"),
    "criteria_at_h_opt": ("", "Eqs. (1)-(5) hold in h_opt's own run from the common start"),
    "failed_at_h_opt": ("", "criteria failed there"),
    "pca_iterations": ("", "CM runs of the loop"),
    "tuning_iterations": ("", "search steps after h_PCA"),
    "cm_runs": ("", "Complex Model runs of the decision, loop and search"),
    "simulated_s": ("s", "simulated time of those runs"),
    "compute_s": ("s", "wall-clock time of the decision or run (measured; varies run to run)"),
    "efficiency_pct": ("%", "damping efficiency (x_ud - x_od) / x_ud"),
    "error_pct": ("%", "PCA error |h_pca - h_opt| / h_opt"),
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
    "tuning_candidates": {"amplitude": ("m", "steady response at the candidate height, by the row's measure")},
    "pca_iterations": {"amplitude": ("m", "two-period amplitude at the end of the loop run")},
    "segments": {"settle_s": ("s", "time from the segment's start to settle")},
}


def column_metadata(frame: pd.DataFrame, trace: str | None = None) -> str:
    """JSON {column: {unit, description}} for the frame's columns (unknown ones say so)."""
    schema = {**SCHEMA, **TRACE_SCHEMA.get(trace, {})}
    known = {c: schema.get(c, ("", "a swept config override" if "." in c else "not documented")) for c in frame.columns}
    return json.dumps({c: {"unit": u, "description": d} for c, (u, d) in known.items()}, ensure_ascii=False)


# The code that computes a row: the library, and the pipeline modules that build and store it.
# (report, benchmark, collect and demo only read rows.)
ROW_SOURCES = ("atpid", "pipelines.sweep", "pipelines.config", "pipelines.results", "pipelines.warmup")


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


def config_hash(cfg) -> str:
    """Hash of the resolved job config, less what does not change the result."""
    data = OmegaConf.to_container(cfg, resolve=True)
    for key in ("name", "resume"):
        data.pop(key, None)
    data.get("record", {}).pop("mode", None)
    return hashlib.sha256(dumps(data).encode()).hexdigest()[:16]


def swept_columns(cfg: DictConfig, overrides: list[str]) -> dict[str, object]:
    """The job's overrides as columns, typed by the config (``sensor.noise_std`` -> 0.002)."""
    columns = {}
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        if key in ("name", "experiment", "resume") or key.startswith("hydra"):
            continue
        value = OmegaConf.select(cfg, key, default=item.split("=", 1)[1])
        if isinstance(value, (DictConfig, ListConfig)):  # a group choice (+case=case_1) or a list: as typed
            value = item.split("=", 1)[1]
        columns[key] = value.name if hasattr(value, "name") and not isinstance(value, str) else value
    return columns


def write_table(
    frame: pd.DataFrame, path: Path, metadata: dict[str, str] | None = None, trace: str | None = None
) -> None:
    """Write Parquet atomically (a temporary name, then rename), with string metadata and each
    column's unit and meaning (``atpid.columns``; ``trace`` names the trace table, if it is one)."""
    table = pa.Table.from_pandas(frame, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    items = {**(metadata or {}), "columns": column_metadata(frame, trace)}
    meta.update({f"atpid.{k}".encode(): str(v).encode() for k, v in items.items()})
    table = table.replace_schema_metadata(meta)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_metadata(path: Path) -> dict[str, str]:
    meta = pq.read_schema(path).metadata or {}
    return {k.decode()[6:]: v.decode() for k, v in meta.items() if k.startswith(b"atpid.")}


def _typed(frame: pd.DataFrame) -> pd.DataFrame:
    """Nullable dtypes, so that failed rows (missing values) keep every column typed."""
    out = frame.copy()
    for col in out.columns:
        values = out[col].dropna()
        if not len(values):
            continue
        if all(isinstance(v, bool) for v in values):
            out[col] = out[col].astype("boolean")
        elif all(isinstance(v, str) for v in values):
            out[col] = out[col].astype("string")
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in values):
            out[col] = out[col].astype("Int64")
    return out


class CorruptFile(Exception):
    """A job file that cannot be read back whole; the message names it and says why."""

    def __init__(self, path: Path, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path = path


def read_table(path: Path) -> pd.DataFrame:
    """A Parquet file read whole, or ``CorruptFile`` naming it (truncated, garbage, missing)."""
    try:
        return pq.read_table(path).to_pandas()
    except (OSError, pa.ArrowException) as exc:  # ArrowInvalid is a ValueError too: caught here, not as bad input
        raise CorruptFile(Path(path), " ".join(str(exc).split()) or type(exc).__name__) from None


def set_aside(path: Path) -> Path:
    """Move a corrupt file out of the way (``NAME.corrupt``), so that the next run recomputes it."""
    target = path.with_name(path.name + ".corrupt")
    os.replace(path, target)
    return target


def check_job(job_dir: Path) -> pd.DataFrame:
    """The job's row, after checking that it and every file it lists read back whole: each trace
    (named in the row file's metadata) and the recording. Raises ``CorruptFile`` otherwise."""
    path = job_dir / RESULT
    row = read_table(path)
    traces = json.loads(read_metadata(path).get("traces", "[]"))
    for name in traces:
        read_table(job_dir / "traces" / f"{name}.parquet")
    recording = row["recording"].iloc[0] if "recording" in row and pd.notna(row["recording"].iloc[0]) else None
    if recording is not None:
        rrd = job_dir / "recording.rrd"
        if not rrd.is_file() or rrd.stat().st_size == 0:
            raise CorruptFile(rrd, "missing or empty recording")
    return row


@dataclasses.dataclass
class Merged:
    """What a merge found: the table's path (None without rows), its rows, and the files that
    could not be read (moved aside, named)."""

    path: Path | None
    rows: pd.DataFrame
    corrupt: list[str]


MISSING_JOB = "(no job row)"  # the job column of a point whose job left no row


def missing_rows(expected: dict[str, dict], cause: str | None) -> Callable[[pd.DataFrame], pd.DataFrame]:
    """For ``merge``: failed rows for the expected points the jobs' rows lack."""

    def rows(have: pd.DataFrame) -> pd.DataFrame:
        known = set(have.config_hash) if "config_hash" in have else set()
        lacking = [(h, p) for h, p in expected.items() if h not in known]
        message = f"the job left no row: {cause}" if cause else "the job left no row"
        return pd.DataFrame(
            [{**p, "status": "failed", "message": message, "config_hash": h, "job": MISSING_JOB} for h, p in lacking]
        )

    return rows


def merge(sweep_dir: Path, add: Callable[[pd.DataFrame], pd.DataFrame] | None = None) -> Merged:
    """Merge every job's row under ``sweep_dir`` into ``sweep_dir/results.parquet``.

    One row per point (the newest, by config hash); parameters as typed columns; the code
    revision and the sweep's config in the file's metadata. A job whose files do not read back
    whole is left out, named in ``corrupt`` and its row moved aside, so that a re-run of the
    sweep recomputes it.
    """
    sweep_dir = Path(sweep_dir)
    rows, corrupt = [], []
    for path in sorted(sweep_dir.glob(f"**/{RESULT}")):
        try:
            frame = check_job(path.parent)
        except CorruptFile as exc:
            corrupt.append(str(exc))
            set_aside(path)
            continue
        frame["job"] = str(path.parent.relative_to(sweep_dir))
        rows.append(frame)
    merged = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame({"config_hash": [], "finished": []})
    merged = merged.sort_values("finished").drop_duplicates("config_hash", keep="last")
    if add is not None:  # rows for points without a job row (``missing_rows``)
        merged = pd.concat([frame for frame in (merged, add(merged)) if len(frame)], ignore_index=True)
    if merged.empty:
        return Merged(None, merged, corrupt)
    # a row computed by other code than the merging one (kept by resume=reuse_stale) says so
    computed = merged.get("source_hash", pd.Series(index=merged.index, dtype=object))
    merged["stale"] = (computed != source_hash()) & (merged.job != MISSING_JOB)
    merged = _typed(merged.sort_values("job").reset_index(drop=True))
    config = sweep_dir / "multirun.yaml"
    metadata = {"revision": code_revision(), "source_hash": source_hash(), "points": str(len(merged))}
    if config.exists():
        metadata["config"] = config.read_text()
    out = sweep_dir / MERGED
    write_table(merged, out, metadata)
    return Merged(out, merged, corrupt)


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Delete the ``.NAME.PID.tmp`` files under ``folder`` whose writer is no longer alive (a
    kill during ``write_table``); returns them."""
    removed = []
    for tmp in Path(folder).glob("**/.*.tmp"):
        try:
            pid = int(tmp.name.rsplit(".", 2)[-2])
        except (ValueError, IndexError):
            continue
        if not pid_alive(pid):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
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
