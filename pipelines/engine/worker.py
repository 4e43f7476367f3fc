"""What a worker does with a chunk of a sweep's points: computes them one after the other
(``compute``: the run, its recording, its row) and writes them as one batch
(``pipelines.engine.store``), more often in a long chunk (every ``FLUSH_POINTS`` points or
``FLUSH_S`` s), so that a killed task loses little; each point done is told to the sweep's
process (``Tally``).
"""

from __future__ import annotations

import ctypes
import json
import logging
import math
import os
import shutil
import signal
import socket
import threading
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from atpid.operating_point import PointResult, run_point
from pipelines.engine.lifecycle import pid_alive
from pipelines.engine.point import PlannedPoint
from pipelines.engine.provenance import UNKEYED
from pipelines.engine.store import CLAIM_REFRESH_S, RECORDINGS, Claim, write_batch, written
from pipelines.engine.text import one_line
from pipelines.engine.warmup import compile_kernels

log = logging.getLogger("atpid.sweep")

SWEEP_PID = "ATPID_SWEEP_PID"
FLUSH_POINTS = 256  # a worker writes a batch after this many points ...
FLUSH_S = 120.0  # ... or after this long, whichever comes first
WATCH_S = 0.5


class Recording:
    """A point's rerun recording: streamed in live mode, else written at the end.

    A recording never costs the point its result: a live viewer that cannot be reached or
    drops the connection ends the streaming (the file is then written at the end), and a file
    that cannot be written is reported in the row's ``recording_error`` beside the kept result.
    """

    def __init__(self, point, plant, path: Path):
        self.settings = point.record
        self.path = path
        self.live = None
        self.error: str | None = None
        if self.settings.mode == "live":
            try:
                from atpid.recording import LiveRecorder

                path.parent.mkdir(parents=True, exist_ok=True)
                self.live = LiveRecorder(plant, self.path, self.settings)
            except Exception as exc:  # noqa: BLE001 (whatever the viewer or the sink raised)
                self.fail("live streaming", exc)

    def fail(self, what: str, exc: Exception) -> None:
        message = f"{what}: {type(exc).__name__}: {one_line(exc)}"
        self.error = self.error or message
        log.warning(f"recording: {message}; the result is kept")

    def on_tick(self, t, segment, commands) -> None:
        if self.live is None:
            return
        try:
            self.live.on_tick(t, segment, commands)
        except Exception as exc:  # noqa: BLE001
            self.fail("live streaming", exc)
            self.live = None  # the file is written whole at the end instead

    def finish(self, result: PointResult) -> None:
        from atpid.recording import record

        if result.trajectory is None:
            return
        try:
            if self.live is not None:
                self.live.close(result.trajectory, result.events)
            else:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                settings = replace(self.settings, mode="file")
                record(result.trajectory, self.path, settings=settings, commands=result.events)
            result.row["recording"] = str(self.path)
        except Exception as exc:  # noqa: BLE001 (a full disk, a folder in the file's place, memory)
            self.fail("recording file", exc)
        result.row["recording_error"] = self.error


Tick = Callable[[float, object, list], None]


def compute(point: PlannedPoint, root: Path, on_tick: Tick | None = None) -> PointResult:
    """One point: its run (and recording), its row with the point's key, name and overrides."""
    spec = point.spec
    path = root / RECORDINGS / f"{point.job}_{point.key[:8]}.rrd"  # the key: one file per point, whatever the sweep
    recording = Recording(spec, point.plant, path) if spec.record.rerun else None
    hooks = [h for h in (on_tick, recording.on_tick if recording and recording.live else None) if h]

    def tick(t, segment, commands):
        for hook in hooks:
            hook(t, segment, commands)

    result = run_point(spec, plant=point.plant, on_tick=tick if hooks else None)
    if recording is not None:
        recording.finish(result)
    result.row = {
        "job": point.job,
        "point": point.key,
        **point.parameters,
        **result.row,
        "overrides": [o for o in point.overrides if o.split("=", 1)[0].lstrip("+~") not in UNKEYED],
        "traces": sorted(result.traces),
    }
    return result


def watch_sweep() -> None:
    """In a worker process: exit when the sweep's main process is gone (SIGKILL or SIGTERM of
    it leaves the workers orphaned, and they would go on computing and writing)."""
    global _watching
    pid, _, host = os.environ.get(SWEEP_PID, "0@").partition("@")
    pid = int(pid or 0)
    # a chunk in the sweep's own process, or on another machine (a cluster node), has no parent to watch
    if _watching or pid in (0, os.getpid()) or host != socket.gethostname():
        return
    _watching = True

    def watch() -> None:
        while pid_alive(pid):
            time.sleep(WATCH_S)
        os._exit(1)  # at once: the main process, and whoever would merge, is gone

    threading.Thread(target=watch, name="watch-sweep", daemon=True).start()
    # Ctrl-C is the sweep's to handle: it stops the workers and merges what is done
    signal.signal(signal.SIGINT, signal.SIG_IGN)


_watching = False
_batches = 0


def _tag() -> str:
    """A batch's tag: the writing process and a counter (``<pid>x<n>``), unique in a folder."""
    global _batches
    _batches += 1
    return f"{os.getpid()}x{_batches:05d}-{time.time_ns() % 10**9:09d}"


TALLY = ".progress"  # <sweep>/.progress/<sweep pid>/<host>-<worker pid>: a JSON line per point done

# What the sweep's process hears of a point done (its progress and its live view): the
# parameters, the status and these measures.
LANDED = ("h_opt", "efficiency_pct", "error_pct", "reduction_pct", "steady_amplitude")


def landing(point: PlannedPoint, row: dict) -> dict:
    """A point done, as plain JSON data: key, name, status, its parameters and ``LANDED``."""
    out: dict[str, object] = {"point": point.key, "job": point.job, "status": str(row["status"])}
    for key, value in {**point.parameters, **{m: row.get(m) for m in LANDED}}.items():
        if isinstance(value, (bool, np.bool_)):
            out[key] = bool(value)
        elif isinstance(value, (int, float, np.integer, np.floating)):
            out[key] = float(value) if math.isfinite(value) else None
        elif isinstance(value, str):
            out[key] = value
    return out


def fresh_tally(root: Path) -> Path:
    """This sweep process's empty folder of the workers' tallies (``TALLY``)."""
    tally = root / TALLY / str(os.getpid())
    shutil.rmtree(tally, ignore_errors=True)
    tally.mkdir(parents=True)
    return tally


class Tally:
    """A worker's points done, as JSON lines appended to a file of its own that the sweep's
    process reads (no channel to keep open, and it works across a cluster's shared folder)."""

    def __init__(self, folder: Path):
        self.path = folder / f"{socket.gethostname()}-{os.getpid()}"

    def __call__(self, landed: list[dict]) -> None:
        if landed:
            with open(self.path, "a") as f:
                f.write("".join(json.dumps(x) + "\n" for x in landed))


@dataclass
class Done:
    """What a worker reports of a point: its key, name, status and a one-line summary."""

    key: str
    job: str
    status: str
    line: str


class Batch:
    """The rows and traces of a chunk's points done since its last write, and the claims on the
    points it computes (refreshed in a thread of its own while it lives, so that a claim from a
    cluster node counts as live)."""

    def __init__(self, root: Path):
        self.root = root
        self.held: list[Claim] = []
        self.rows: list[dict] = []
        self.traces: dict[str, list] = {}
        self.since = time.perf_counter()
        self.stop = threading.Event()
        threading.Thread(target=self._refresh, name="claims", daemon=True).start()

    def _refresh(self) -> None:
        while not self.stop.wait(CLAIM_REFRESH_S):
            for claim in list(self.held):
                claim.refresh()

    def claim(self, key: str) -> int | None:
        """Take the point's claim; the pid of the live process that holds it instead, if any."""
        claim = Claim(self.root, key)
        holder = claim.take()
        if holder is None:
            self.held.append(claim)
        return holder

    def unclaim(self, key: str) -> None:
        """Give up the claim on a point this batch will not compute."""
        for claim in [c for c in self.held if c.path.name == key]:
            self.held.remove(claim)
            claim.release()

    def add(self, key: str, result: PointResult) -> dict:
        self.rows.append(result.row)
        for kind, frame in result.traces.items():
            self.traces.setdefault(kind, []).append((key, frame))
        return result.row

    def age(self) -> float:
        return time.perf_counter() - self.since

    def flush(self) -> None:
        """Write the rows and traces held as one batch, and release their claims."""
        if self.rows:
            write_batch(self.root, _tag(), self.rows, self.traces)
        self.close_claims()
        self.rows, self.traces, self.since = [], {}, time.perf_counter()

    def close_claims(self) -> None:
        for claim in self.held:
            claim.release()
        self.held.clear()

    def close(self) -> None:
        self.stop.set()
        self.close_claims()


def run_chunk(
    root: Path,
    points: Sequence[PlannedPoint],
    progress=None,
    on_tick: Tick | None = None,
    until: Callable[[], bool] | None = None,
    watch: bool = True,
    skip: Collection[str] = (),
    flush_s: float = FLUSH_S,
) -> list[Done]:
    """Compute a chunk of points and write them in batches; the points another live process
    has claimed are left to it (status ``claimed``). ``progress``: a folder (``Tally``) or a
    callable told of each point done (a list of ``landing``s). ``until``: stop before the next
    point once it says so (the points not begun have no report). ``watch``: exit when the
    sweep's process is gone (a worker on this machine; a cluster's task lives on its own).
    ``skip``: points that already have their row (a task run again after a requeue).
    ``flush_s``: the longest time between two batches.
    However the chunk ends, the rows computed are written first: a Ctrl-C, a SIGTERM or a
    task's time limit costs only the point it was computing."""

    if watch:
        watch_sweep()
    compile_kernels()  # a cache load: the sweep compiled before fanning out
    report = Tally(progress) if isinstance(progress, Path) else progress
    batch, reports, landed = Batch(root), [], written(root)
    try:
        for point in points:
            if until is not None and reports and until():
                break
            if point.key in skip:
                reports.append(Done(point.key, point.job, "written", "its row was written before, kept"))
                continue
            holder = batch.claim(point.key)
            if holder is not None:
                reports.append(Done(point.key, point.job, "claimed", f"being computed by pid {holder}, left to it"))
                continue
            if landed.done(point.key, point.config["resume"]):  # by another sweep, since this one planned
                batch.unclaim(point.key)
                reports.append(Done(point.key, point.job, "written", "its row was written meanwhile, kept"))
                continue
            result = compute(point, root, on_tick)
            row = batch.add(point.key, result)
            line = f"{row['status']} {summary_line(row)} ({row['wall_s']:.2f} s) {row.get('message') or ''}".strip()
            reports.append(Done(point.key, point.job, str(row["status"]), line))
            if row["status"] != "ok":
                log.warning(f"{point.job}: {line}")
            if report:
                report([landing(point, row)])
            if len(batch.rows) >= FLUSH_POINTS or batch.age() > flush_s:
                batch.flush()
        batch.flush()
    except BaseException:  # Ctrl-C, SIGTERM, a time limit: the points computed are kept, then it stops
        batch.flush()
        raise
    finally:
        batch.close()  # a chunk that raised: its points are not done, and not held either
        trim_memory()
    return reports


def trim_memory() -> None:
    """Hand the heap that a chunk freed back to the system (glibc keeps it otherwise): a worker
    that ran a long closed loop would look, to loky's leak check, as if it leaked."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


def summary_line(row: dict) -> str:
    fields = [
        f"{k}={row[k]:.4g}"
        for k in ("h_opt", "efficiency_pct", "steady_amplitude", "reduction_pct")
        if k in row and isinstance(row[k], float)
    ]
    return " ".join(fields)
