"""Where a sweep's chunks run:

- ``Serial``: in the sweep's own process (``hydra/launcher=basic``, or a sweep whose whole
  work is shorter than starting workers would take);
- ``Pool``: joblib's worker processes on this machine (``hydra/launcher=cores``, the default);
- ``Cluster`` (``pipelines.engine.cluster``): submitit, one task per ``points_per_task``
  points (``hydra/launcher=slurm``, or ``local``: submitit's local executor).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import queue
import shutil
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from multiprocessing import resource_tracker as stdlib_tracker
from pathlib import Path

from joblib.externals.loky import get_reusable_executor, process_executor
from joblib.externals.loky.backend import resource_tracker as loky_tracker

from atpid.model.complex import JOB_MEMORY
from pipelines.engine.exits import counted
from pipelines.engine.lifecycle import pause
from pipelines.engine.point import PlannedPoint
from pipelines.engine.progress import Progress
from pipelines.engine.warmup import compile_kernels
from pipelines.engine.worker import FLUSH_POINTS, Done, fresh_tally, run_chunk, watch_sweep

log = logging.getLogger("atpid.sweep")
WORKER_START_S = 3.0  # measured start-up of a worker process (imports, the kernels' cache)


# --- where the chunks run ------------------------------------------------------------------


def chunked(points: Sequence[PlannedPoint], size: int) -> list[list[PlannedPoint]]:
    return [list(points[i : i + size]) for i in range(0, len(points), size)]


@dataclass
class Serial:
    """Every chunk in this process, one after the other."""

    points_per_chunk: int | None = None
    name = "this process"

    def run(self, root: Path, points: Sequence[PlannedPoint], progress: Progress) -> Iterator[list[Done]]:
        for chunk in chunked(points, self.points_per_chunk or FLUSH_POINTS):
            yield run_chunk(root, chunk, progress.landed, progress.tick)


def guided(points: Sequence[PlannedPoint], workers: int) -> list[list[PlannedPoint]]:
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


def _work(root: Path, chunk: list[PlannedPoint], tally: Path) -> list[Done]:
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
        self.chunks: list[list[PlannedPoint]] = []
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

    def give(self, chunks: list[list[PlannedPoint]], limit: int | None = None) -> None:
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

    def chunks(self, points: Sequence[PlannedPoint]) -> list[list[PlannedPoint]]:
        return chunked(points, self.points_per_chunk) if self.points_per_chunk else guided(points, self.n_jobs)

    def run(self, root: Path, points: Sequence[PlannedPoint], progress: Progress) -> Iterator[list[Done]]:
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


KEEP_WORKERS = False  # a batch of sweeps in one process (pipelines.studies.paper) keeps its workers between them
_executor = None


def _pool(n_jobs: int):
    """joblib's reusable loky executor with ``n_jobs`` workers (started on first use)."""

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
