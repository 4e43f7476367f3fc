"""A sweep's folder: rows and traces as Parquet datasets written in batches, one merged table.

::

    data/sweeps/<name>/
        results.parquet                   the merged table, one row per point
        rows/part-<tag>.parquet           the rows of one batch of points, as a worker wrote them
        traces/<kind>/part-<tag>.parquet  one dataset per trace kind, keyed by the column ``point``
        recordings/<job>.rrd              rerun recordings (record=rerun), one per point
        .hydra/, multirun.yaml            the sweep's config, once for the sweep
        corrupt/                          files that did not read back whole, moved aside
        .claims/                          the points being computed (a small file each, while it runs)

A batch writes its trace files first and its rows file last, each under a temporary name and
then renamed: a rows file on disk means its traces are complete. A trace of one point reads as
``pd.read_parquet(sweep / "traces" / kind, filters=[("point", "==", key)])``. Merging keeps the
newest row of each point and rewrites (or removes) the batch files whose rows were replaced, so
that each point's traces are there once, from the code that made its row.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import socket
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from atpid.files import atomic
from pipelines.engine.lifecycle import pause, pid_alive
from pipelines.engine.provenance import code_revision, package_version, source_hash
from pipelines.engine.schema import RENAMED, SCHEMA, column_metadata, column_units, columns, typed
from pipelines.engine.text import one_line

log = logging.getLogger("atpid.sweep")

ROWS, TRACES, RECORDINGS, CORRUPT, CLAIMS = "rows", "traces", "recordings", "corrupt", ".claims"
MISSING_JOB = "(no job row)"  # the job column of a point whose job left no row


def code() -> dict[str, str]:
    """What identifies the code that computes a row."""
    return {"source_hash": source_hash(), "revision": code_revision(), "atpid_version": package_version()}


def part_name(tag: str) -> str:
    return f"part-{tag}.parquet"


def write_batch(
    root: Path, tag: str, rows: list[dict], traces: Mapping[str, list[tuple[str, pd.DataFrame]]]
) -> list[str]:
    """One batch: a file per trace kind (each point's frame, keyed by its ``point`` in the
    first column), then the rows file, which lists the kinds written. A trace kind that cannot
    be written (a full disk) is named in its rows' ``trace_error``; those rows are then not
    done, and a re-run computes them again. Returns the kinds that could not be written."""
    meta = code()
    written, errors = [], []
    for kind, frames in sorted(traces.items()):
        frame = pd.concat([f for _, f in frames], ignore_index=True)
        frame.insert(0, "point", np.repeat([key for key, _ in frames], [len(f) for _, f in frames]))
        try:
            write_table(frame, root / TRACES / kind / part_name(tag), {"trace": kind, **meta}, kind)
            written.append(kind)
        except OSError as exc:
            errors.append(kind)
            log.error(f"trace {kind} of batch {tag} not written: {exc}")
    if errors:
        for row in rows:
            lost = [k for k in errors if k in row["traces"]]
            row["trace_error"] = f"not written: {', '.join(lost)}" if lost else row.get("trace_error")
    pause("batch_write")  # the traces written, the rows not yet
    finished = pd.Timestamp.now(tz="UTC")  # a row's own code and time, if it has them (a migrated row), win
    # built as objects, then typed column by column: a missing integer does not make a float column
    frame = typed(pd.DataFrame([{**meta, "finished": finished, **row} for row in rows], dtype=object))
    write_table(frame, root / ROWS / part_name(tag), {"traces": json.dumps(written), **meta})
    return errors


@dataclasses.dataclass
class Stored:
    """The rows a sweep folder holds: the newest of each point (``rows``, indexed by ``point``,
    with the batch ``tag`` it came from), every row read (``all``), what was unreadable, and each
    batch's rows-file metadata by tag (``meta``: a rewrite keeps it)."""

    rows: pd.DataFrame
    all: pd.DataFrame
    corrupt: list[str]
    meta: dict[str, dict[str, str]]


def _quarantine(root: Path, tag: str) -> None:
    """Move a batch's files out of the datasets into ``corrupt/`` (its points are recomputed)."""
    for path in [root / ROWS / part_name(tag), *(root / TRACES).glob(f"*/{part_name(tag)}")]:
        if path.exists():
            target = root / CORRUPT / path.relative_to(root)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(path, target)


def _check_file(path: Path) -> None:
    """A Parquet file whose footer reads back (a truncated or garbage file has none)."""
    try:
        pq.read_metadata(path)
    except (OSError, ValueError) as exc:
        raise CorruptFile.of(path, exc) from None


def _listing(root: Path) -> list[Path]:
    return sorted((root / ROWS).glob("part-*.parquet"))


LOAD_TRIES = 4  # listings read before one is taken as it stands (batches landing all the while)


def load(root: Path) -> Stored:
    """Every batch's rows, after checking that the rows file and each trace file it lists read
    back; a batch that does not is moved to ``corrupt/`` and named in ``corrupt``.

    Another sweep into the same folder may merge meanwhile, and its merge compacts batches
    away (their rows replaced by a newer batch's) or rewrites them: a listing is read again
    until it holds still while it is read, so that no row replaced in a file read is missing
    from the view (the batch that replaced it is there, in the next listing)."""
    corrupt: list[str] = []  # each moved aside once, whichever listing found it
    for _ in range(LOAD_TRIES):
        listed = _listing(root)
        frames, metas, moved, vanished = _read_batches(root, listed)
        corrupt += moved
        if not vanished and _listing(root) == listed:
            break
    every, newest = _newest(frames, ["point", "finished", "tag"])
    return Stored(newest.set_index("point", drop=False), every, corrupt, metas)


def _newest(frames: list[pd.DataFrame], empty: list[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every row of ``frames`` and the newest row of each point among them (by ``finished``;
    on a tie, the later in ``frames``); ``empty``: the columns when there are no rows."""
    frames = [f for f in frames if len(f)]
    every = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame({c: [] for c in empty})
    return every, every.sort_values("finished", kind="stable").drop_duplicates("point", keep="last")


def _read_batches(
    root: Path, listed: list[Path]
) -> tuple[list[pd.DataFrame], dict[str, dict[str, str]], list[str], bool]:
    """The rows of the listed batches (each with its ``tag``) and their metadata by tag, the
    corrupt ones named and moved aside, and whether some batch vanished while it was read
    (compacted by another merge)."""
    frames, metas, corrupt, vanished = [], {}, [], False
    for path in listed:
        tag = path.stem[len("part-") :]
        try:
            frame, meta = read_with_metadata(path)
            for kind in json.loads(meta.get("traces", "[]")):
                _check_file(root / TRACES / kind / part_name(tag))
        except CorruptFile as exc:
            if not path.exists():  # removed meanwhile (a rows file goes before its traces): not corrupt
                vanished = True
                continue
            corrupt.append(str(exc))
            _quarantine(root, tag)
            continue
        frames.append(frame.assign(tag=tag))
        metas[tag] = meta
    return frames, metas, corrupt, vanished


def _writer_alive(tag: str) -> bool:
    """Whether the process that writes batch ``tag`` (``<pid>x<n>``) may still be writing it."""
    pid = tag.split("x", 1)[0]
    return pid.isdigit() and int(pid) != os.getpid() and pid_alive(int(pid))


def compact(root: Path, stored: Stored) -> bool:
    """Rewrite the batches some of whose rows a newer row replaced (keep the rest), remove those
    left with none, and remove trace files whose batch has no rows file (a worker died between
    the two writes) once their writer is gone."""
    newest = stored.rows.tag.to_dict() if len(stored.rows) else {}
    changed = False
    for tag, rows in stored.all.groupby("tag", sort=True) if len(stored.all) else []:
        keep = rows.point.map(newest).eq(tag).to_numpy()
        if keep.all():
            continue
        changed = True
        files = [root / ROWS / part_name(tag), *sorted((root / TRACES).glob(f"*/{part_name(tag)}"))]
        if not keep.any():
            for path in files:
                path.unlink(missing_ok=True)
            continue
        try:
            _rewrite(files, rows[keep], stored.meta[tag])
        except CorruptFile:
            if files[0].exists():
                raise
            # another sweep's merge compacted it away meanwhile (it knew the same newer rows)
    batches = {p.stem[len("part-") :] for p in _listing(root)}
    for path in (root / TRACES).glob("*/part-*.parquet"):
        tag = path.stem[len("part-") :]
        if tag not in batches and not _writer_alive(tag):
            path.unlink(missing_ok=True)
    return changed


def _rewrite(files: list[Path], kept: pd.DataFrame, meta: dict[str, str]) -> None:
    """A batch's files (rows first) with only the ``kept`` rows and their points' traces; its
    rows file keeps ``meta``, the metadata it was read with."""
    points = set(kept.point)
    for path in files[1:]:  # traces first, rows last, as a batch is written
        frame, trace_meta = read_with_metadata(path)
        write_table(frame[frame.point.isin(points)], path, trace_meta, trace_meta.get("trace"))
    if not files[0].exists():  # compacted away by another merge meanwhile: not put back
        raise CorruptFile(files[0], "removed while it was rewritten")
    write_table(kept.drop(columns="tag"), files[0], meta)


def done_points(rows: pd.DataFrame, policy: str) -> set[str]:
    """The points whose stored row may stand in for computing them again (``rows``: the newest
    of each point): not failed, its traces and recording written, and computed by this code
    (``resume=same_code``) or by any code (``resume=reuse_stale``; the merged table marks those
    ``stale``). ``never`` keeps none."""
    if policy == "never" or rows.empty:
        return set()

    def column(name: str) -> pd.Series:
        return rows[name] if name in rows else pd.Series(None, index=rows.index, dtype=object)

    kept = column("status").eq("ok").fillna(False).astype(bool) & column("trace_error").isna()
    kept &= ~(column("recording_error").notna() & column("recording").isna())
    if policy != "reuse_stale":
        kept &= column("source_hash").eq(source_hash()).fillna(False).astype(bool)
    return set(rows.point[kept])


DONE_COLUMNS = ("point", "finished", "status", "trace_error", "recording_error", "recording", "source_hash")


class Written:
    """The newest row of each point in a sweep folder, as batches land: each rows file read
    once (the columns ``done_points`` asks for), again only when it is rewritten. A worker that
    has just claimed a point asks whether the point got its row meanwhile: another sweep into
    the same name computed it after this one planned, and released its claim once the row was
    written. One per folder and process (``written``): a worker reads a file once a sweep."""

    def __init__(self, root: Path):
        self.root, self.listed = Path(root), None
        self.files: dict[Path, tuple[int, pd.DataFrame]] = {}  # path -> (mtime, its rows)
        self.kept: dict[str, set[str]] = {}  # policy -> done_points of the newest rows

    def done(self, key: str, policy: str) -> bool:
        """Whether ``key`` has a row that may stand in for computing it (``never``: none)."""
        if policy == "never":
            return False
        try:
            listed = (self.root / ROWS).stat().st_mtime_ns  # a file added, renamed or removed changes it
        except FileNotFoundError:
            return False  # no batch yet
        if listed != self.listed:
            self.listed, self.kept = listed, {}
            self._read()
        if policy not in self.kept:
            _, newest = _newest([f for _, f in self.files.values()], ["point", "finished"])
            self.kept[policy] = done_points(newest, policy)
        return key in self.kept[policy]

    def _read(self) -> None:
        files = {}
        for path in _listing(self.root):
            try:
                stamp = path.stat().st_mtime_ns
                known = self.files.get(path)
                if known is None or known[0] != stamp:
                    with pq.ParquetFile(path) as file:
                        names = [c for c in DONE_COLUMNS if c in file.schema_arrow.names]
                        known = (stamp, file.read(columns=names).to_pandas())
            except (OSError, pa.ArrowException):
                continue  # compacted away, or corrupt: the merge sees to it; its points are computed
            files[path] = known
        self.files = files


_written: dict[Path, Written] = {}


def written(root: Path) -> Written:
    """This process's ``Written`` of a sweep folder."""
    root = Path(root).resolve()
    if root not in _written:
        _written[root] = Written(root)
    return _written[root]


# Column order of the merged table: identity, parameters, outcome, measurements, provenance.
LEADING, OUTCOME = columns("parameter"), columns("outcome")
TRAILING, PROVENANCE = columns("record"), columns("provenance")


def _ordered(frame: pd.DataFrame) -> pd.DataFrame:
    """A stable column order, whatever the sweep: known leading columns, then the swept ones,
    status and message, the measurements in the schema's order, then provenance."""

    cols = list(frame.columns)
    lead = [c for c in LEADING if c in cols] + sorted(c for c in cols if "." in c)
    lead += [c for c in OUTCOME if c in cols]
    tail = [c for c in TRAILING + PROVENANCE if c in cols]
    order = {name: i for i, name in enumerate(SCHEMA)}
    middle = sorted((c for c in cols if c not in lead and c not in tail), key=lambda c: (order.get(c, len(order)), c))
    return frame[lead + middle + tail]


@dataclasses.dataclass
class Merged:
    """What a merge found: the table's path (None without rows), its rows, and the files that
    could not be read (moved aside, named)."""

    path: Path | None
    rows: pd.DataFrame
    corrupt: list[str]


def missing_rows(expected: Mapping[str, dict], have: Iterable[str], cause: str | None) -> pd.DataFrame:
    """Failed rows for the expected points without a row (in the merged table only, not on
    disk, so that a re-run computes them)."""
    known = set(have)
    message = f"the job left no row: {cause}" if cause else "the job left no row"
    lacking = [(key, params) for key, params in expected.items() if key not in known]
    return pd.DataFrame(
        [
            {**params, "point": key, "status": "failed", "message": message, "job": MISSING_JOB}
            for key, params in lacking
        ]
    )


def merge(
    root: Path,
    expected: Mapping[str, dict] | None = None,
    cause: str | None = None,
    config_text: str | None = None,
    loaded: Stored | None = None,
) -> Merged:
    """Merge a sweep folder's rows into ``results.parquet``: the newest row of each point,
    parameters as typed columns, the batches compacted; the code and the sweep's config in the
    file's metadata. ``expected`` (point key -> parameters) adds a failed row for each point
    without one."""
    root = Path(root)
    stored = loaded or load(root)
    if compact(root, stored):
        stored = load(root)  # the columns of the rows kept, not of those replaced
    rows = stored.rows.drop(columns="tag").reset_index(drop=True)
    if expected:
        extra = missing_rows(expected, rows.point, cause)
        rows = pd.concat([f for f in (rows, extra) if len(f)], ignore_index=True)
    if rows.empty:
        return Merged(None, rows, stored.corrupt)
    computed = rows.get("source_hash", pd.Series(index=rows.index, dtype=object))
    rows["stale"] = (computed != source_hash()) & (rows.job != MISSING_JOB)
    rows = _ordered(typed(rows.sort_values(["job", "point"], kind="stable").reset_index(drop=True)))
    metadata = {"revision": code_revision(), "source_hash": source_hash(), "points": str(len(rows))}
    config = root / "multirun.yaml"
    if config_text is not None:
        metadata["config"] = config_text
    elif config.exists():
        metadata["config"] = config.read_text()
    out = root / MERGED
    write_table(rows, out, metadata)
    return Merged(out, rows, stored.corrupt)


def up_to_date(root: Path, stored: Stored, expected: Mapping[str, dict]) -> Merged | None:
    """The merged table as it stands, where a merge would write nothing new: it holds exactly
    the rows the batches hold (no batch newer than it, none to compact) and every expected point.
    None where a merge is needed."""
    out = Path(root) / MERGED
    batches = _listing(Path(root))
    if not out.is_file() or not batches or stored.corrupt or len(stored.all) != len(stored.rows):
        return None
    try:
        if max(p.stat().st_mtime for p in batches) > out.stat().st_mtime:
            return None
    except FileNotFoundError:  # another sweep's merge is at work in this folder: merge anew
        return None
    try:
        rows = read_table(out)
    except CorruptFile:
        return None
    if set(rows.point) != set(stored.rows.index) or not set(expected) <= set(rows.point):
        return None
    if (rows.get("source_hash", pd.Series(dtype=object)) != source_hash()).ne(rows.get("stale", False)).any():
        return None  # the stale marks are another code's
    return Merged(out, rows, [])


def read_trace(root: Path, kind: str, point: str) -> pd.DataFrame | None:
    """One point's trace of one kind (without its ``point`` column), None when it has none."""
    folder = Path(root) / TRACES / kind
    if not folder.is_dir():
        return None
    try:
        frame = pq.read_table(folder, filters=[("point", "==", point)]).to_pandas()
    except (OSError, ValueError) as exc:
        raise CorruptFile.of(folder, exc) from None
    return frame.drop(columns="point").reset_index(drop=True) if len(frame) else None


# --- the layout before batches ---------------------------------------------------------------

OLD_ROW = "result.parquet"  # a folder per point: <job>/result.parquet, <job>/traces/<kind>.parquet


def old_layout(root: Path) -> str | None:
    """Why ``root`` is a sweep folder of the old layout (a folder per point), else None."""
    if any(Path(root).glob(f"*/{OLD_ROW}")):
        return (
            f"{root} holds a sweep in the old layout (a folder per point); convert it with "
            f"python -m pipelines.tools.collect --migrate {root}, or sweep into a new name"
        )
    return None


def migrate(root: Path) -> tuple[int, list[str]]:
    """Convert a folder of the old layout: every point's row and traces into one batch (their
    keys kept, so resume still knows them), recordings into ``recordings/``; the old folders
    are removed once the batch is written. A point folder that cannot be read whole (a row or
    trace that is corrupt, a row without its key) is moved to ``corrupt/`` as it is, with
    what could be read: never deleted, and its point is recomputed. Returns the points
    migrated and, for each folder moved aside, why."""

    rows, traces, folders, aside = [], {}, [], []
    for path in sorted(Path(root).glob(f"*/{OLD_ROW}")):
        job = path.parent
        try:
            row = read_table(path).iloc[0].to_dict()
            kinds = {p.stem: read_table(p) for p in sorted((job / "traces").glob("*.parquet"))}
            if not isinstance(row.get("config_hash"), str):
                raise CorruptFile(path, "a row without its config_hash (its point's key)")
        except (CorruptFile, IndexError) as exc:
            target = Path(root) / CORRUPT / job.name
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(job, target)
            aside.append(f"{job.name}: {exc} -> {target}")
            continue
        key = row.pop("config_hash")
        row.update(point=key, job=job.name, traces=sorted(kinds))
        rrd = job / "recording.rrd"
        if rrd.is_file():
            target = Path(root) / RECORDINGS / f"{job.name}.rrd"
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(rrd, target)
            row["recording"] = str(target)
        rows.append(row)
        for kind, frame in kinds.items():
            traces.setdefault(kind, []).append((key, frame))
        folders.append(job)
    if rows:
        write_batch(Path(root), f"{os.getpid()}x00000-migrated", rows, traces)
    for job in folders:  # only those whose every file is now in the batch
        shutil.rmtree(job, ignore_errors=True)
    return len(rows), aside


# --- claims ---------------------------------------------------------------------------------


def _start_time(pid: int) -> str:
    """The process's start time (clock ticks since boot; Linux), '' where it cannot be read: a
    claim names its process by pid and start time, so a reused pid is not mistaken for it."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return ""


CLAIM_STALE_S = 300.0  # a claim from another machine, not refreshed for this long, is stale
CLAIM_REFRESH_S = 60.0  # how often a worker refreshes the claims it holds


def _holder_alive(path: Path) -> int | None:
    """The pid of the live process that a claim file names, else None. On this machine: its
    pid is alive and started when the claim says; from another machine (a cluster node, which
    this one cannot ask): its holder refreshed it within ``CLAIM_STALE_S``."""
    try:
        text, age = path.read_text(), time.time() - path.stat().st_mtime
    except OSError:
        return None
    pid, started, host = ([*text.split(" "), "", ""])[:3]
    if not pid.isdigit():
        return None
    if host and host != socket.gethostname():
        return int(pid) if age < CLAIM_STALE_S else None
    if int(pid) == os.getpid() or not pid_alive(int(pid)):
        return None
    return int(pid) if not started or _start_time(int(pid)) == started else None


class Claim:
    """A point claimed by one process while it computes (``.claims/<point>`` holds its pid,
    start time and host), so that two sweeps into one folder do not compute it twice. A claim
    whose process is gone, or whose pid now belongs to another process, is taken over."""

    def __init__(self, root: Path, key: str):
        self.path = root / CLAIMS / key

    def take(self) -> int | None:
        """Claim the point: None when taken, else the pid of the live process that holds it."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        me = f"{os.getpid()} {_start_time(os.getpid())} {socket.gethostname()}"
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                holder = _holder_alive(self.path)
                if holder is not None:
                    return holder
                self.path.unlink(missing_ok=True)  # stale: its process is gone
                continue
            with os.fdopen(fd, "w") as f:
                f.write(me)
            return None
        return None

    def refresh(self) -> None:
        try:
            os.utime(self.path)
        except OSError:
            pass

    def release(self) -> None:
        self.path.unlink(missing_ok=True)


def claimed(root: Path, keys: Iterable[str]) -> dict[str, int]:
    """The points among ``keys`` that a live process other than this one holds (key -> pid)."""
    out = {}
    for key in keys:
        holder = _holder_alive(root / CLAIMS / key)
        if holder is not None:
            out[key] = holder
    return out


def release_stale_claims(root: Path) -> None:
    """Remove the claims whose process is gone (a worker killed mid-chunk)."""
    for path in (Path(root) / CLAIMS).glob("*"):
        if _holder_alive(path) is None:
            path.unlink(missing_ok=True)


def remove_stale_temporaries(root: Path) -> list[Path]:
    """Delete the ``.NAME.PID.tmp`` files under ``root`` whose writer is no longer alive (a
    kill during ``write_table``); returns them."""
    removed = []
    for tmp in Path(root).glob("**/.*.tmp"):
        try:
            pid = int(tmp.name.rsplit(".", 2)[-2])
        except (ValueError, IndexError):
            continue
        if not pid_alive(pid):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


MERGED = "results.parquet"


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
    with atomic(path) as tmp:
        pq.write_table(table, tmp)


def _atpid_metadata(schema: pa.Schema) -> dict[str, str]:
    """A Parquet schema's atpid metadata, ``atpid.`` stripped from its keys."""
    meta = schema.metadata or {}
    return {k.decode()[6:]: v.decode() for k, v in meta.items() if k.startswith(b"atpid.")}


class CorruptFile(Exception):
    """A job file that cannot be read back whole; the message names it and says why."""

    def __init__(self, path: Path, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason

    @classmethod
    def of(cls, path: Path, exc: Exception) -> CorruptFile:
        """The file that ``exc`` (pyarrow's or the system's) failed to read, with its reason on one line."""
        return cls(Path(path), one_line(exc) or type(exc).__name__)


def this_code_rows(frame: pd.DataFrame) -> tuple[pd.DataFrame, int]:
    """The rows this code computed, and how many of other code versions were left out.

    A folder swept again after a change of the code that changed its points' keys (a new
    setting) holds the rows of both codes side by side; its readers (the report, the predictor's
    training) take this code's. A table of one code, or with none of this code's rows, is
    returned whole: there is nothing to choose by."""
    if "source_hash" not in frame or frame.source_hash.nunique() < 2:
        return frame, 0
    mine = frame.source_hash == source_hash()
    if not mine.any():
        return frame, 0
    return frame[mine].reset_index(drop=True), int((~mine).sum())


def read_table(path: Path) -> pd.DataFrame:
    """A Parquet file read whole, or ``CorruptFile`` naming it (truncated, garbage, missing);
    columns of an earlier release under their new names (``RENAMED``)."""
    return read_with_metadata(path)[0]


def read_with_metadata(path: Path) -> tuple[pd.DataFrame, dict[str, str]]:
    """``read_table`` of one file, and its atpid metadata (``atpid.`` stripped), from one read."""
    try:
        table = pq.read_table(path)
        frame = table.to_pandas()
    except (OSError, pa.ArrowException) as exc:  # ArrowInvalid is a ValueError too: caught here, not as bad input
        raise CorruptFile.of(path, exc) from None
    renamed = frame.rename(columns={old: new for old, new in RENAMED.items() if old in frame and new not in frame})
    return renamed, _atpid_metadata(table.schema)
