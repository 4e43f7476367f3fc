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

import json
import logging
import math
import os
import shutil
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from atpid.operating_point import PointResult, run_point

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
) -> list[Done]:
    """Compute a chunk of points and write them in batches; the points another live process
    has claimed are left to it (status ``claimed``). ``progress``: a folder (``Tally``) or a
    callable told of each point done (a list of ``landing``s). ``until``: stop before the next
    point once it says so (the points not begun have no report)."""
    from .warmup import compile_kernels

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
            if len(rows) >= FLUSH_POINTS or time.perf_counter() - since > FLUSH_S:
                flush()
        flush()
    except KeyboardInterrupt:  # Ctrl-C: the points computed are kept, then the sweep stops
        flush()
        raise
    finally:
        stop.set()
        for claim in held:  # a chunk that raised: its points are not done, and not held either
            claim.release()
    return reports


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
    return os.getpid()


@dataclass
class Pool:
    """joblib's worker processes (loky) on this machine, a chunk at a time each.

    The first point runs here, and its time decides: a sweep whose work is shorter than a
    worker's start-up (``WORKER_START_S``) stays in this process, so that it is not slower on
    two workers than on one. Otherwise this process goes on computing points while the
    workers start, then hands them the rest in chunks (``guided``)."""

    n_jobs: int
    points_per_chunk: int | None = None
    always: bool = False  # fan out whatever the first point's time (hydra.launcher.fan_out=always)

    @property
    def name(self) -> str:
        return f"{self.n_jobs} worker processes"

    def chunks(self, points: Sequence[Point]) -> list[list[Point]]:
        return chunked(points, self.points_per_chunk) if self.points_per_chunk else guided(points, self.n_jobs)

    def run(self, root: Path, points: Sequence[Point], progress: Progress) -> Iterator[list[Done]]:
        todo = list(points)
        if not todo:
            return
        # fanning out whatever the first point's time: the workers start while it runs
        executor = _pool(self.n_jobs) if self.always else None
        warm = self._start(executor) if executor is not None else None
        try:
            start = time.perf_counter()
            yield run_chunk(root, todo[:1], progress.landed, progress.tick)
            per_point, todo = time.perf_counter() - start, todo[1:]
            if not self.always and not worth_workers(len(todo), per_point, self.n_jobs):
                if todo:
                    log.info(f"{len(todo)} more points of ~{per_point:.2f} s: faster here than on worker processes")
                yield from Serial(self.points_per_chunk).run(root, todo, progress)
                return
            executor = executor or _pool(self.n_jobs)
            warm = warm or self._start(executor)
            yield from self._fan_out(executor, warm, root, todo, progress, per_point < WORKER_START_S / 2)
        finally:
            if executor is not None and not KEEP_WORKERS:
                shutdown_workers()

    def _start(self, executor) -> list:
        """Start the workers (each made ready by ``_warm``), with Ctrl-C ignored meanwhile: they
        inherit that from birth, so that a Ctrl-C at any moment is this process's alone (it stops
        them and merges)."""
        main = threading.current_thread() is threading.main_thread()  # only it may set handlers
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            return [executor.submit(_warm) for _ in range(self.n_jobs)]
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)

    def _fan_out(
        self, executor, warm: list, root, todo: list[Point], progress: Progress, meanwhile: bool
    ) -> Iterator[list[Done]]:
        """The chunks to the workers; ``meanwhile``, this process computes points while they start
        (where a point is shorter than their start-up, else it would keep them waiting)."""
        from concurrent.futures import as_completed

        if meanwhile:  # one batch of however many points this process computes meanwhile
            started = lambda: all(f.done() for f in warm)  # noqa: E731
            reports = run_chunk(root, todo, progress.landed, progress.tick, until=started)
            todo = todo[len(reports) :]
            yield reports
        for f in warm:
            f.result()  # a worker that could not start says so here
        if not todo:
            return
        tally = root / TALLY / str(os.getpid())
        shutil.rmtree(tally, ignore_errors=True)
        tally.mkdir(parents=True)
        follow = threading.Thread(target=progress.follow, args=(tally,), name="progress", daemon=True)
        follow.start()
        futures = [executor.submit(run_chunk, root, chunk, tally) for chunk in self.chunks(todo)]
        try:
            for future in as_completed(futures):
                yield future.result()
        except BaseException:
            for future in futures:
                future.cancel()
            # killed, and waited for: until a killed worker is reaped its pid still answers, and
            # the sweep's release of dead processes' claims would keep the claims it held
            executor.shutdown(wait=True, kill_workers=True)
            raise
        finally:
            progress.stop_following()
            follow.join(timeout=5)
            shutil.rmtree(tally, ignore_errors=True)


KEEP_WORKERS = False  # a batch of sweeps in one process (pipelines.paper) keeps its workers between them
_executor = None


def _pool(n_jobs: int):
    """joblib's reusable loky executor with ``n_jobs`` workers (started on first use)."""
    from joblib.externals.loky import get_reusable_executor

    global _executor
    # each worker watches the sweep from its start, before any task reaches it: killed while
    # its workers start, the sweep would otherwise leave them waiting for tasks that never come
    _executor = get_reusable_executor(max_workers=n_jobs, initializer=watch_sweep)
    return _executor


def shutdown_workers() -> None:
    """Stop the worker processes this process started, if any."""
    global _executor
    if _executor is not None:
        _executor.shutdown(wait=True, kill_workers=True)
        _executor = None


@dataclass
class Cluster:
    """submitit's executor: SLURM (``kind="slurm"``) or its local executor (``"local"``), one
    task per ``points_per_task`` points."""

    kind: str
    folder: str
    points_per_task: int | None
    parameters: dict

    @property
    def name(self) -> str:
        return f"submitit ({self.kind})"

    def task_size(self, n: int) -> int:
        return self.points_per_task or max(1, math.ceil(n / (os.cpu_count() or 1)))

    def run(self, root: Path, points: Sequence[Point], progress: Progress) -> Iterator[list[Done]]:
        import submitit

        executor = submitit.AutoExecutor(folder=self.folder, cluster=self.kind)
        executor.update_parameters(**self.parameters)
        chunks = chunked(points, self.task_size(len(points)))
        tally = root / TALLY / str(os.getpid())
        shutil.rmtree(tally, ignore_errors=True)
        tally.mkdir(parents=True)
        jobs = executor.map_array(run_chunk, [root] * len(chunks), chunks, [tally] * len(chunks))
        log.info(f"submitted {len(jobs)} tasks of up to {len(chunks[0])} points (submitit logs: {self.folder})")
        follow = threading.Thread(target=progress.follow, args=(tally, 1.0), name="progress", daemon=True)
        follow.start()
        pending = dict(enumerate(jobs))
        try:
            while pending:
                for i, job in list(pending.items()):
                    if job.done():
                        del pending[i]
                        yield job.result()  # raises what the task raised
                time.sleep(0.5)
        except BaseException:
            for job in pending.values():
                job.cancel(check=False)
            raise
        finally:
            progress.stop_following()
            follow.join(timeout=5)
            shutil.rmtree(tally, ignore_errors=True)


SUBMITIT_KEYS = {"timeout_min", "mem_gb", "cpus_per_task", "tasks_per_node", "nodes", "gpus_per_node", "name"}


def dispatcher(launcher, n_points: int) -> Serial | Pool | Cluster:
    """Where the chunks run, from the ``hydra.launcher`` config (ValueError names a bad key)."""
    target = str(launcher.get("_target_", ""))
    kind = launcher.get("kind", "basic" if "BasicLauncher" in target else None)
    if kind == "basic":
        return Serial()
    if kind == "joblib":
        n_jobs = launcher.get("n_jobs")
        if not isinstance(n_jobs, int) or isinstance(n_jobs, bool) or n_jobs == 0 or n_jobs < -1:
            raise ValueError(f"hydra.launcher.n_jobs={n_jobs!r}: must be a positive integer (or -1: every core)")
        cores = os.cpu_count() or 1
        if n_jobs == -1:
            n_jobs = cores
        elif n_jobs > cores:
            log.warning(f"hydra.launcher.n_jobs={n_jobs}: this machine has {cores} cores; using {cores}")
            n_jobs = cores
        per_chunk = launcher.get("points_per_chunk")
        _check_count("hydra.launcher.points_per_chunk", per_chunk)
        if n_jobs == 1:
            return Serial(per_chunk)
        fan_out = launcher.get("fan_out", "auto")
        if fan_out not in ("auto", "always"):
            raise ValueError(f"hydra.launcher.fan_out={fan_out!r}: must be auto or always")
        return Pool(n_jobs, per_chunk, fan_out == "always")
    if kind in ("submitit_local", "submitit_slurm"):
        cluster = kind.removeprefix("submitit_")
        if cluster == "slurm" and shutil.which("srun") is None:
            raise ValueError(
                "hydra/launcher=slurm: no SLURM on this machine (srun not found); run from a cluster's "
                "login node, or use hydra/launcher=local (the same path on this machine)"
            )
        per_task = launcher.get("points_per_task")
        _check_count("hydra.launcher.points_per_task", per_task)
        params = {}
        for key, value in launcher.items():
            if key in ("_target_", "kind", "points_per_task", "submitit_folder") or value is None:
                continue
            params[key if key in SUBMITIT_KEYS or cluster == "local" else f"slurm_{key}"] = value
        if cluster == "local":
            params = {k: v for k, v in params.items() if k in SUBMITIT_KEYS}
        return Cluster(cluster, str(launcher.submitit_folder), per_task, params)
    raise ValueError(
        f"hydra.launcher: {target or kind!r} is not a launcher atpid's sweeper runs (cores, local, slurm, basic)"
    )


def _check_count(key: str, value) -> None:
    if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
        raise ValueError(f"{key}={value!r}: must be a positive integer (or null: sized by the sweep)")


def worth_workers(n_left: int, seconds_per_point: float, n_jobs: int) -> bool:
    """Whether workers pay off for the rest of a sweep: with ``n_jobs`` workers it takes their
    start-up plus its work shared; alone, its work. Measured on its first point."""
    if n_jobs < 2 or n_left < 2:
        return False
    work = n_left * seconds_per_point
    return WORKER_START_S + work / min(n_jobs, n_left) < work


# --- progress ------------------------------------------------------------------------------


class Progress:
    """One bar for the whole sweep on a terminal (k/N, rate, ETA); elsewhere, a line every
    ``every`` seconds with the same, so that a long point is never silent for longer."""

    def __init__(self, total: int, label: str = "points", every: float = 5.0, stream=None):
        self.total, self.label, self.every = total, label, every
        self.stream = stream or sys.stderr
        self.done = 0
        self.detail = ""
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
        if self.stream.isatty():
            from tqdm import tqdm
            from tqdm.contrib.logging import logging_redirect_tqdm

            self.bar = tqdm(total=self.total, unit="pt", desc="sweep", file=self.stream, dynamic_ncols=True)
            self.redirect = logging_redirect_tqdm()  # a log line goes above the bar, not through it
            self.redirect.__enter__()
        else:
            self.thread = threading.Thread(target=self._heartbeat, name="heartbeat", daemon=True)
            self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join(timeout=1)
        if self.bar is not None:
            self.redirect.__exit__(None, None, None)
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
        detail = f"; {self.detail}" if self.detail else ""
        return f"{self.done:,}/{self.total:,} {self.label}, {rate:.1f}/s, {_clock(elapsed)} elapsed, {eta}{detail}"

    def _heartbeat(self) -> None:
        while not self.stop.wait(self.every):
            print(self.line(), file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"
