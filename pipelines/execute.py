"""Running a sweep's points: in batches per worker process, written as batches.

A worker takes a chunk of points, computes them one after the other and writes them as one
batch (``pipelines.store``), more often in a long chunk (every ``FLUSH_POINTS`` points or
``FLUSH_S`` s), so that a killed task loses little. Where the chunks run:

- ``Serial``: in the sweep's own process (``hydra/launcher=basic``, or a sweep whose whole
  work is shorter than starting workers would take);
- ``Pool``: joblib's worker processes on this machine (``hydra/launcher=cores``, the default);
- ``Cluster``: submitit, one task per ``points_per_task`` points (``hydra/launcher=slurm``, or
  ``local``: submitit's local executor, the same path without a cluster).
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import logging
import math
import os
import queue
import shutil
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass, replace
from multiprocessing import resource_tracker as stdlib_tracker
from pathlib import Path

import numpy as np
from joblib.externals.loky import process_executor
from joblib.externals.loky.backend import resource_tracker as loky_tracker

from atpid.complex_model import JOB_MEMORY
from atpid.operating_point import PointResult, run_point

from .cli import counted
from .lifecycle import pause
from .point import Point
from .results import UNKEYED, pid_alive, summary_line
from .store import CLAIM_REFRESH_S, RECORDINGS, Claim, write_batch

log = logging.getLogger("atpid.sweep")

SWEEP_PID = "ATPID_SWEEP_PID"
FLUSH_POINTS = 256  # a worker writes a batch after this many points ...
FLUSH_S = 120.0  # ... or after this long, whichever comes first
WORKER_START_S = 3.0  # measured start-up of a worker process (imports, the kernels' cache)
WATCH_S = 0.5


class Recording:
    """A point's rerun recording: streamed in live mode, else written at the end.

    A recording never costs the point its result: a live viewer that cannot be reached or
    drops the connection ends the streaming (the file is then written at the end), and a file
    that cannot be written is reported in the row's ``recording_error`` beside the kept result.
    """

    def __init__(self, point, path: Path):
        self.settings = point.record
        self.path = path
        self.live = None
        self.error: str | None = None
        if self.settings.mode == "live":
            try:
                from atpid.recording import LiveRecorder  # rerun is a heavy import: only for recorded points

                path.parent.mkdir(parents=True, exist_ok=True)
                self.live = LiveRecorder(point.build_plant(), self.path, self.settings)
            except Exception as exc:  # noqa: BLE001 (whatever the viewer or the sink raised)
                self.fail("live streaming", exc)

    def fail(self, what: str, exc: Exception) -> None:
        message = f"{what}: {type(exc).__name__}: {' '.join(str(exc).split())}"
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


def compute(point: Point, root: Path, on_tick: Tick | None = None) -> PointResult:
    """One point: its run (and recording), its row with the point's key, name and overrides."""
    spec = point.spec
    path = root / RECORDINGS / f"{point.job}_{point.key[:8]}.rrd"  # the key: one file per point, whatever the sweep
    recording = Recording(spec, path) if spec.record.rerun else None
    hooks = [h for h in (on_tick, recording.on_tick if recording and recording.live else None) if h]

    def tick(t, segment, commands):
        for hook in hooks:
            hook(t, segment, commands)

    result = run_point(spec, on_tick=tick if hooks else None)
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


def landing(point: Point, row: dict) -> dict:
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


def run_chunk(
    root: Path,
    points: Sequence[Point],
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
    from .warmup import compile_kernels

    if watch:
        watch_sweep()
    compile_kernels()  # a cache load: the sweep compiled before fanning out
    report = Tally(progress) if isinstance(progress, Path) else progress
    held: list[Claim] = []
    rows, traces, reports = [], {}, []
    since = time.perf_counter()
    stop = threading.Event()

    def refresh() -> None:  # a claim from a cluster node counts as live while it is refreshed
        while not stop.wait(CLAIM_REFRESH_S):
            for claim in list(held):
                claim.refresh()

    threading.Thread(target=refresh, name="claims", daemon=True).start()

    def flush() -> None:
        nonlocal rows, traces, since
        if rows:
            write_batch(root, _tag(), rows, traces)
        for claim in held:
            claim.release()
        held.clear()
        rows, traces, since = [], {}, time.perf_counter()

    try:
        for point in points:
            if until is not None and reports and until():
                break
            if point.key in skip:
                reports.append(Done(point.key, point.job, "written", "its row was written before, kept"))
                continue
            claim = Claim(root, point.key)
            holder = claim.take()
            if holder is not None:
                reports.append(Done(point.key, point.job, "claimed", f"being computed by pid {holder}, left to it"))
                continue
            held.append(claim)
            result = compute(point, root, on_tick)
            row = result.row
            rows.append(row)
            for kind, frame in result.traces.items():
                traces.setdefault(kind, []).append((point.key, frame))
            line = f"{row['status']} {summary_line(row)} ({row['wall_s']:.2f} s) {row.get('message') or ''}".strip()
            reports.append(Done(point.key, point.job, str(row["status"]), line))
            if row["status"] != "ok":
                log.warning(f"{point.job}: {line}")
            if report:
                report([landing(point, row)])
            if len(rows) >= FLUSH_POINTS or time.perf_counter() - since > flush_s:
                flush()
        flush()
    except BaseException:  # Ctrl-C, SIGTERM, a time limit: the points computed are kept, then it stops
        flush()
        raise
    finally:
        stop.set()
        for claim in held:  # a chunk that raised: its points are not done, and not held either
            claim.release()
        trim_memory()
    return reports


def trim_memory() -> None:
    """Hand the heap that a chunk freed back to the system (glibc keeps it otherwise): a worker
    that ran a long closed loop would look, to loky's leak check, as if it leaked."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


# --- where the chunks run ------------------------------------------------------------------


def chunked(points: Sequence[Point], size: int) -> list[list[Point]]:
    return [list(points[i : i + size]) for i in range(0, len(points), size)]


@dataclass
class Serial:
    """Every chunk in this process, one after the other."""

    points_per_chunk: int | None = None
    name = "this process"

    def run(self, root: Path, points: Sequence[Point], progress: Progress) -> Iterator[list[Done]]:
        for chunk in chunked(points, self.points_per_chunk or FLUSH_POINTS):
            yield run_chunk(root, chunk, progress.landed, progress.tick)


def guided(points: Sequence[Point], workers: int) -> list[list[Point]]:
    """Chunks that shrink as the sweep nears its end (a quarter of the rest per worker, at
    most ``FLUSH_POINTS``), so that the workers finish together without a file per point."""
    out, i, n = [], 0, len(points)
    smallest = max(1, n // 400)
    while i < n:
        size = max(smallest, min(FLUSH_POINTS, math.ceil((n - i) / (4 * workers))))
        out.append(list(points[i : i + size]))
        i += size
    return out


def _warm() -> int:
    """A worker made ready: atpid imported, the kernels loaded from the cache, and watching the
    sweep's process."""
    from .warmup import compile_kernels

    watch_sweep()
    compile_kernels()
    pause("workers_start")
    return os.getpid()


@contextlib.contextmanager
def children_ignore_sigint() -> Iterator[None]:
    """SIGINT blocked in this thread while it starts worker processes: they inherit the mask,
    so a Ctrl-C at the terminal (which reaches the whole process group) stays pending in them
    until their first act ignores it; it is the sweep's alone. In this process the signal is
    not lost: the other threads, and this one after the block, still take it. Both resource
    trackers are started first: starting one unblocks SIGINT in the thread that starts it."""
    stdlib_tracker.ensure_running()
    loky_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _work(root: Path, chunk: list[Point], tally: Path) -> list[Done]:
    """A worker's chunk."""
    pause("workers_compute")
    return run_chunk(root, chunk, tally)


class Workers:
    """The pool's workers at work on a sweep's chunks: started from any thread (SIGINT ignored
    while they start, so that they ignore it from birth: a Ctrl-C is the sweep's to handle), fed one chunk
    per free worker (``limit``: fewer while this process computes a point itself), their reports
    collected here, and killed outright when the sweep stops early."""

    def __init__(self, n_jobs: int, root: Path, progress: Progress):
        self.n_jobs, self.root, self.progress = n_jobs, root, progress
        self.executor = None
        self.warm: list = []
        self.started = threading.Event()
        self.lock = threading.Condition()
        self.chunks: list[list[Point]] = []
        self.submitted = 0
        self.running = 0
        self.limit = n_jobs
        self.finished: queue.Queue = queue.Queue()
        self.tally: Path | None = None
        self.follow: threading.Thread | None = None
        self.feeder: threading.Thread | None = None
        self.closed = False

    def start(self) -> None:
        """Start the workers (once); returns at once, they get ready on their own."""
        with self.lock:
            if self.executor is not None or self.closed:
                return
            with children_ignore_sigint():
                self.executor = _pool(self.n_jobs)
                self.warm = [self.executor.submit(_warm) for _ in range(self.n_jobs)]
            self.started.set()

    def ready(self) -> bool:
        return self.executor is not None and all(f.done() for f in self.warm)

    def give(self, chunks: list[list[Point]], limit: int | None = None) -> None:
        """Hand these chunks to the workers, at most ``limit`` at a time (all of them by default)."""
        self.start()
        with self.lock:  # threads made and started under the lock: close() sees none half-made
            if self.closed:
                return
            self.chunks.extend(chunks)
            self.limit = self.n_jobs if limit is None else limit
            self.lock.notify_all()
            if self.tally is None:
                self.tally = fresh_tally(self.root)
                self.follow = threading.Thread(target=self.progress.follow, args=(self.tally,), daemon=True)
                self.follow.start()
            if self.feeder is None or not self.feeder.is_alive():  # a feeder ends once it has fed all it had
                self.feeder = threading.Thread(target=self._feed, name="feeder", daemon=True)
                self.feeder.start()

    def unlimit(self) -> None:
        with self.lock:
            self.limit = self.n_jobs
            self.lock.notify_all()

    def _feed(self) -> None:
        while True:
            with self.lock:
                while self.chunks and self.running >= self.limit:
                    self.lock.wait(0.5)
                if not self.chunks:
                    return
                chunk = self.chunks.pop(0)
                self.running += 1
                self.submitted += 1
            try:
                future = self.executor.submit(_work, self.root, chunk, self.tally)
            except Exception as exc:  # noqa: BLE001 (a broken pool: said where the reports are read)
                self.finished.put(exc)
                return
            future.add_done_callback(self._done)

    def _done(self, future) -> None:
        with self.lock:
            self.running -= 1
            self.lock.notify_all()
        self.finished.put(future)

    def reports(self) -> Iterator[list[Done]]:
        """Each chunk's reports as it finishes, until every chunk given has finished."""
        for f in self.warm:
            f.result()  # a worker that could not start says so here
        received = 0
        while True:
            with self.lock:
                if received == self.submitted and not self.chunks:
                    return
            try:
                item = self.finished.get(timeout=0.2)
            except queue.Empty:
                continue
            if isinstance(item, Exception):
                raise item
            received += 1
            yield item.result()

    def close(self, killed: bool) -> None:
        """Stop following the workers; ``killed``, kill them and wait until they are reaped
        (until then a killed worker's pid still answers, and its claims would look held)."""
        with self.lock:  # after this, nothing starts or submits (the early start's thread included)
            self.closed = True
            self.chunks.clear()
            self.lock.notify_all()
        if killed and self.executor is not None:
            kill_workers()
        self.progress.stop_following()
        if self.follow is not None and self.follow.ident is not None:  # (a Ctrl-C may land mid-give)
            self.follow.join(timeout=5)
        if self.tally is not None:
            shutil.rmtree(self.tally, ignore_errors=True)


@dataclass
class Pool:
    """joblib's worker processes (loky) on this machine, a chunk at a time each.

    The first point runs here, and its time decides. A sweep whose work is shorter than a
    worker's start-up (``WORKER_START_S``) stays in this process, so that it is not slower on
    two workers than on one. A first point that runs longer than that starts the workers while
    it runs, and they take the rest at once (one worker fewer until it ends), so that no core
    waits for it. Otherwise this process goes on computing points while the workers start,
    then hands them the rest in chunks (``guided``)."""

    n_jobs: int
    points_per_chunk: int | None = None
    always: bool = False  # fan out whatever the first point's time (hydra.launcher.fan_out=always)

    @property
    def name(self) -> str:
        return f"up to {self.n_jobs} worker processes"

    def chunks(self, points: Sequence[Point]) -> list[list[Point]]:
        return chunked(points, self.points_per_chunk) if self.points_per_chunk else guided(points, self.n_jobs)

    def run(self, root: Path, points: Sequence[Point], progress: Progress) -> Iterator[list[Done]]:
        first, rest = list(points[:1]), list(points[1:])
        if not first:
            return
        workers = Workers(self.n_jobs, root, progress)

        def early() -> None:  # the first point outlasts a worker's start-up: the rest go to workers now
            workers.give(self.chunks(rest), limit=self.n_jobs - 1)

        timer = threading.Timer(0.0 if self.always else WORKER_START_S, early) if rest else None
        if timer is not None:
            timer.daemon = True
            timer.start()
        killed = True
        try:
            start = time.perf_counter()
            pause("first_point")
            yield run_chunk(root, first, progress.landed, progress.tick)
            per_point = time.perf_counter() - start
            if timer is not None:
                timer.cancel()
                timer.join()
            if workers.started.is_set():
                workers.unlimit()  # this process is done with its point: every worker may take a chunk
            elif not worth_workers(len(rest), per_point, self.n_jobs):
                if rest:
                    log.info(
                        f"{counted(len(rest), 'more point')} of ~{per_point:.2f} s: computed here, "
                        "where starting workers would cost more than they save"
                    )
                yield from Serial(self.points_per_chunk).run(root, rest, progress)
                killed = False
                return
            else:
                workers.start()
                if per_point < WORKER_START_S / 2:  # computing here while they start: one batch
                    reports = run_chunk(root, rest, progress.landed, progress.tick, until=workers.ready)
                    rest = rest[len(reports) :]
                    yield reports
                if rest:
                    workers.give(self.chunks(rest))
            yield from workers.reports()
            killed = False
        finally:
            if timer is not None:
                timer.cancel()
            workers.close(killed)
            if not killed and not KEEP_WORKERS:
                shutdown_workers()


KEEP_WORKERS = False  # a batch of sweeps in one process (pipelines.paper) keeps its workers between them
_executor = None


def _pool(n_jobs: int):
    """joblib's reusable loky executor with ``n_jobs`` workers (started on first use)."""
    from joblib.externals.loky import get_reusable_executor

    global _executor
    # each worker watches the sweep from its start, before any task reaches it: killed while
    # its workers start, the sweep would otherwise leave them waiting for tasks that never come
    _executor = get_reusable_executor(max_workers=n_jobs, initializer=_worker_setup)
    return _executor


def _worker_setup() -> None:
    """A worker's first act: watch the sweep's process, and let loky's leak check allow what one
    job may hold (``JOB_MEMORY``, checked up front for every run) rather than its 300 MB."""
    watch_sweep()
    process_executor._MAX_MEMORY_LEAK_SIZE = max(process_executor._MAX_MEMORY_LEAK_SIZE, JOB_MEMORY)


def shutdown_workers() -> None:
    """Stop the worker processes this process started, if any."""
    global _executor
    if _executor is not None:
        _executor.shutdown(wait=True)
        _executor = None


def kill_workers(executor=None) -> None:
    """Kill the worker processes outright and reap them (a sweep that stops early; ``executor``:
    another loky executor than the sweep's). loky's own ``shutdown(kill_workers=True)`` with
    chunks in flight can leave its manager thread raising on futures it cancelled, and the
    sweep waiting on it."""
    global _executor
    if executor is None:
        executor, _executor = _executor, None
    if executor is None:
        return
    processes = list(getattr(executor, "_processes", {}).values())
    for process in processes:
        try:
            os.kill(process.pid, signal.SIGKILL)
        except (OSError, TypeError):  # gone already, or never started
            pass
    for process in processes:
        process.join(timeout=5)
    try:
        executor.shutdown(wait=False)
    except Exception:  # noqa: BLE001 (a broken pool: its workers are gone already)
        pass


def worth_workers(n_left: int, seconds_per_point: float, n_jobs: int) -> bool:
    """Whether workers pay off for the rest of a sweep: with ``n_jobs`` workers it takes their
    start-up plus its work shared; alone, its work. Measured on its first point."""
    if n_jobs < 2 or n_left < 2:
        return False
    work = n_left * seconds_per_point
    return WORKER_START_S + work / min(n_jobs, n_left) < work


# --- progress ------------------------------------------------------------------------------


def _columns(stream) -> int:
    """The terminal's width, 0 where it cannot be known."""
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (OSError, ValueError, AttributeError):
        return 0


class Progress:
    """One bar for the whole sweep on a terminal (k/N, rate, ETA); elsewhere, and on a terminal
    of unknown size, a line every ``every`` seconds with the same, so that a long point is never
    silent for longer. Interrupted, the bar goes: the line after it says how many rows were kept."""

    def __init__(self, total: int, label: str = "points", every: float = 5.0, stream=None):
        self.total, self.label, self.every = total, label, every
        self.stream = stream or sys.stderr
        self.done = 0
        self.detail = ""
        self.status = ""  # what the launcher says of its tasks (a cluster's: pending, running, failed)
        self.start = time.perf_counter()
        self.lock = threading.Lock()
        self.bar = None
        self.stop = threading.Event()
        self.following = threading.Event()
        self.thread = None
        self.listeners: list[Callable[[list[dict]], None]] = []  # told of every point done (the live view)

    def __enter__(self) -> Progress:
        if self.total == 0:
            return self
        if self.stream.isatty() and _columns(self.stream) > 0:  # a terminal of unknown size gets the lines
            from tqdm import tqdm
            from tqdm.contrib.logging import logging_redirect_tqdm

            self.bar = tqdm(total=self.total, unit="pt", desc="sweep", file=self.stream, dynamic_ncols=True)
            self.redirect = logging_redirect_tqdm()  # a log line goes above the bar, not through it
            self.redirect.__enter__()
        else:
            self.thread = threading.Thread(target=self._heartbeat, name="heartbeat", daemon=True)
            self.thread.start()
        return self

    def __exit__(self, kind, *exc) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join(timeout=1)
        if self.bar is not None:
            self.redirect.__exit__(None, None, None)
            if kind is not None and not issubclass(kind, Exception):  # Ctrl-C: the count kept is said below
                self.bar.leave = False
            self.bar.close()

    def advance(self, n: int = 1) -> None:
        with self.lock:
            self.done += n
            self.detail = ""
            if self.bar is not None:
                self.bar.update(n)

    def landed(self, points: list[dict]) -> None:
        """Points done (``landing``s): counted, and passed on to the listeners."""
        self.advance(len(points))
        for listener in self.listeners:
            listener(points)

    def set_status(self, status: str) -> None:
        """What the launcher says of its tasks, on the bar and in every progress line."""
        with self.lock:
            self.status = status
            if self.bar is not None:
                self.bar.set_postfix_str(status, refresh=True)

    def tick(self, t: float, segment, commands) -> None:
        """A closed loop in this process says how far it is (simulated time)."""
        self.detail = f"the current point at {t:.0f} s simulated"

    def follow(self, tally: Path, every: float = 0.25) -> None:
        """Take in what the workers tally in ``tally`` (a JSON line per point), until told to stop."""
        self.following.clear()
        read: dict[Path, int] = {}  # bytes of whole lines taken in, per worker's file
        while True:
            stopping = self.following.wait(every)
            for path in sorted(p for p in tally.glob("*") if p.is_file()):
                with open(path, "rb") as f:
                    f.seek(read.get(path, 0))
                    text = f.read()
                whole = text[: text.rfind(b"\n") + 1]  # a line being written is taken next time
                if whole:
                    read[path] = read.get(path, 0) + len(whole)
                    self.landed([json.loads(line) for line in whole.splitlines()])
            if stopping:
                return

    def stop_following(self) -> None:
        self.following.set()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else math.nan
        eta = f"ETA {_clock(left)}" if math.isfinite(left) else "ETA unknown"
        detail = "".join(f"; {d}" for d in (self.status, self.detail) if d)
        return f"{self.done:,}/{self.total:,} {self.label}, {rate:.1f}/s, {_clock(elapsed)} elapsed, {eta}{detail}"

    def _heartbeat(self) -> None:
        while not self.stop.wait(self.every):
            print(self.line(), file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"
