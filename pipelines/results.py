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

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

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


def write_table(frame: pd.DataFrame, path: Path, metadata: dict[str, str] | None = None) -> None:
    """Write Parquet atomically (a temporary name, then rename), with string metadata."""
    table = pa.Table.from_pandas(frame, preserve_index=False)
    if metadata:
        meta = dict(table.schema.metadata or {})
        meta.update({f"atpid.{k}".encode(): str(v).encode() for k, v in metadata.items()})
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


def merge(sweep_dir: Path) -> Path | None:
    """Merge every job's row under ``sweep_dir`` into ``sweep_dir/results.parquet``.

    One row per point (the newest, by config hash); parameters as typed columns; the code
    revision and the sweep's config in the file's metadata.
    """
    sweep_dir = Path(sweep_dir)
    rows = []
    for path in sorted(sweep_dir.glob(f"**/{RESULT}")):
        frame = pd.read_parquet(path)
        frame["job"] = str(path.parent.relative_to(sweep_dir))
        rows.append(frame)
    if not rows:
        return None
    merged = pd.concat(rows, ignore_index=True)
    merged = merged.sort_values("finished").drop_duplicates("config_hash", keep="last")
    # a row computed by other code than the merging one (kept by resume=reuse_stale) says so
    merged["stale"] = merged.get("source_hash", pd.Series(index=merged.index, dtype=object)) != source_hash()
    merged = _typed(merged.sort_values("job").reset_index(drop=True))
    config = sweep_dir / "multirun.yaml"
    metadata = {"revision": code_revision(), "source_hash": source_hash(), "points": str(len(merged))}
    if config.exists():
        metadata["config"] = config.read_text()
    out = sweep_dir / MERGED
    write_table(merged, out, metadata)
    return out


def summary_line(row: dict) -> str:
    fields = [
        f"{k}={row[k]:.4g}"
        for k in ("h_opt", "efficiency_pct", "steady_amplitude", "reduction_pct")
        if k in row and isinstance(row[k], float)
    ]
    return " ".join(fields)


def dumps(data) -> str:
    return json.dumps(data, sort_keys=True, default=str)
