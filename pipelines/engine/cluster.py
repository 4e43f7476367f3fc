"""A sweep's chunks as a scheduler's tasks: SLURM through submitit, or submitit's local executor.

One job array per sweep, one task per ``points_per_task`` points. Each task computes its points
and writes them in batches into the sweep's folder, as a worker does (``run_task``); the sweep's
process only follows them. What it does at each turn of a task's life:

- **states** come from ``squeue -t all`` (SLURM) or from the local processes, never from
  ``sacct``: accounting is off on most small clusters, and where it is off the sweep says so
  once. A task has ended when it shows an end state (COMPLETED, TIMEOUT, ...) or has left the
  queue, and has stayed so without its result for ``lost_after_s`` (60 s by default): a requeue
  passes through states, and on a busy controller moments, in which the task is neither
  running nor pending, and SLURM may show a requeued task as FAILED for several seconds before
  it is PENDING again;
- **a task that ends without its result** (cancelled, past its time limit, its node lost) is
  named with its cause and its points, the others run on, and the sweep exits with code 3: a
  re-run of the same command submits only the points without a row. Tasks are not resubmitted
  by the sweep itself: a cancel is a person's decision, and a time limit would be met again;
- **a requeued task** (pre-emption, ``scontrol requeue``) runs again and skips the points it
  had already written, so nothing is lost and no row is written twice;
- **Ctrl-C or SIGTERM of the sweep's process** cancels the sweep's tasks (``scancel`` of its
  array), merges what they wrote and exits 130 (143). To leave the tasks running instead,
  end the process without a signal it can catch (a closed login session, ``kill -9``): the
  tasks go on and write their batches, and ``atpid-collect`` or a re-run merges them;
- **progress**: points done of all, and the tasks pending, running and failed.
"""

from __future__ import annotations

import logging
import math
import os
import re
import shutil
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from pipelines.engine.executors import chunked
from pipelines.engine.exits import counted
from pipelines.engine.lifecycle import TimeLimit, pause, raise_terminated, raise_time_limit
from pipelines.engine.point import PlannedPoint
from pipelines.engine.progress import Progress
from pipelines.engine.store import ROWS
from pipelines.engine.worker import Done, Tally, fresh_tally, run_chunk

log = logging.getLogger("atpid.sweep")

POLL_S = 1.0
CANCEL_WAIT_S = 15.0  # how long a Ctrl-C'd sweep waits for its cancelled tasks to write what they computed
# how long a task must stay out of the queue, or in an end state, without a result before the
# sweep calls it lost (``hydra.launcher.lost_after_s``): a result file on a shared folder may show
# a moment after its task left, and a requeued task comes back, after showing an end state for
# a while (FAILED for over 5 s, seen on a single-node cluster)
LOST_AFTER_S = 60.0
LOCAL_LOST_AFTER_S = 5.0  # the local executor's: no requeue, and its result file is on this machine
# SLURM's end states (squeue's %T): a task in one of them runs no more unless it is requeued
END_STATES = {
    "BOOT_FAIL": "its node failed to boot",
    "CANCELLED": "cancelled",
    "COMPLETED": "ended without a result",
    "DEADLINE": "past its deadline",
    "FAILED": "failed without a result",
    "NODE_FAIL": "its node was lost",
    "OUT_OF_MEMORY": "out of memory",
    "PREEMPTED": "pre-empted",
    "TIMEOUT": "past its time limit",
}
# what SLURM writes in a task's error stream when it ends one, and what the sweep then says
# (the last such line counts: a requeued task's stream keeps the first run's)
SLURM_CAUSES = {"DUE TO TIME LIMIT": "past its time limit", "DUE TO PREEMPTION": "pre-empted", "CANCELLED": "cancelled"}


QUALIFIED = re.compile(r"^[\w.]+[.](\w+): ")  # "pipelines.engine.cluster.TaskStopped: ..." -> "TaskStopped: ..."


class TasksLost(Exception):
    """Some tasks ended without their result; the message names each, its cause and its points."""


def written_since(root: Path, since: float) -> set[str]:
    """The points with a row in ``root`` written at or after ``since`` (seconds since the epoch)."""
    out: set[str] = set()
    cutoff = pd.Timestamp(since, unit="s", tz="UTC")
    for path in (root / ROWS).glob("part-*.parquet"):
        try:
            table = pq.read_table(path, columns=["point", "finished"]).to_pandas()
        except (OSError, ValueError, KeyError):
            continue  # unreadable: the sweep's merge names it; its points are computed again
        out.update(table.point[pd.to_datetime(table.finished, utc=True) >= cutoff])
    return out


class TaskStopped(RuntimeError):
    """A task stopped at its time limit, after writing the rows it had computed."""


def run_task(root: Path, points: list[PlannedPoint], tally: Path, submitted: float, flush_s: float) -> list[Done]:
    """One task: its points, less those a previous run of the same task wrote (a requeue).

    SIGTERM (what SLURM sends at a cancel, a requeue, a pre-emption or the time limit,
    ``KillWait`` seconds before SIGKILL) and SIGUSR2 (submitit's warning, ``signal_delay_s``
    before the time limit) stop it after writing the rows it has computed: neither is a
    point's failure. submitit's own handlers would ignore the first and turn the second into
    an error inside whatever point is running."""
    signal.signal(signal.SIGTERM, raise_terminated)
    signal.signal(signal.SIGUSR2, raise_time_limit)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    skip = written_since(root, submitted) & {p.key for p in points}
    if skip:
        log.info(f"run again (requeued?): {len(skip)} of its {len(points)} points have their rows already")
    tallied = Tally(tally)

    def report(landed: list[dict]) -> None:
        tallied(landed)
        pause("task_point")  # the test hook's moment: a point computed, its row not yet written

    try:
        return run_chunk(root, points, report, watch=False, skip=skip, flush_s=flush_s)
    except TimeLimit:
        written = written_since(root, submitted) & {p.key for p in points}
        raise TaskStopped(
            f"stopped at its time limit (hydra.launcher.timeout_min): {len(written)} of its "
            f"{counted(len(points), 'point')} have their rows"
        ) from None


@dataclass
class TaskState:
    """What the sweep knows of one task: its last state in the queue, and how it ended."""

    job: object
    points: list[PlannedPoint]
    state: str = "PENDING"
    ended: bool = False
    cause: str | None = None  # why it ended without its result, else None
    gone_since: float | None = None  # when it was first seen out of the queue or in an end state
    end_state: str | None = None  # the end state squeue showed for it since then, if any


@dataclass
class Cluster:
    """submitit's executor: SLURM (``kind="slurm"``) or its local executor (``"local"``), one
    task per ``points_per_task`` points."""

    kind: str
    folder: str
    points_per_task: int | None
    parameters: dict
    flush_s: float = 60.0  # a task writes its rows at least this often: what a killed task can lose
    lost_after_s: float = LOST_AFTER_S  # out of the queue or in an end state this long, without a result: lost
    poll_s: float = POLL_S
    tasks: list[TaskState] = field(default_factory=list)
    clock: Callable[[], float] = time.monotonic  # what lost_after_s is counted on

    @property
    def name(self) -> str:
        return f"submitit ({self.kind})"

    def task_size(self, n: int) -> int:
        return self.points_per_task or max(1, math.ceil(n / (os.cpu_count() or 1)))

    def run(self, root: Path, points: Sequence[PlannedPoint], progress: Progress) -> Iterator[list[Done]]:
        import submitit

        executor = submitit.AutoExecutor(folder=self.folder, cluster=self.kind)
        executor.update_parameters(**self.parameters)
        chunks = chunked(points, self.task_size(len(points)))
        tally = fresh_tally(root)
        submitted = time.time()
        n = len(chunks)
        jobs = executor.map_array(run_task, [root] * n, chunks, [tally] * n, [submitted] * n, [self.flush_s] * n)
        self.tasks = [TaskState(job, chunk) for job, chunk in zip(jobs, chunks, strict=True)]
        array = str(jobs[0].job_id).split("_")[0]
        log.info(
            f"submitted {counted(n, 'task')} of up to {len(chunks[0])} points"
            + (f" (job array {array})" if self.kind == "slurm" else "")
            + f"; submitit's logs: {self.folder}"
        )
        queue = SlurmQueue(array) if self.kind == "slurm" else None
        follow = threading.Thread(target=progress.follow, args=(tally, 1.0), name="progress", daemon=True)
        follow.start()
        try:
            while not all(t.ended for t in self.tasks):
                states = queue.states() if queue is not None else {}
                for task in self.tasks if states is not None else ():  # None: squeue did not answer
                    if not task.ended:
                        reports = self._update(task, states, local=queue is None)
                        if reports is not None:
                            yield reports
                progress.set_status(self.status())
                if not all(t.ended for t in self.tasks):
                    time.sleep(self.poll_s)
        except BaseException:
            self.cancel(queue, array)
            raise
        finally:
            progress.stop_following()
            follow.join(timeout=5)
            shutil.rmtree(tally, ignore_errors=True)
        lost = [t for t in self.tasks if t.cause is not None]
        if lost:
            what = [f"task {t.job.job_id} {t.cause} ({counted(len(t.points), 'point')})" for t in lost]
            raise TasksLost("; ".join(what))

    def _update(self, task: TaskState, states: dict[str, str], local: bool) -> list[Done] | None:
        """Take in a task's state; its reports once it ended with them.

        A task out of the queue (or in an end state) ends at once when its result is there,
        and otherwise only once it has stayed out for ``lost_after_s``: the state it comes back in
        (a requeue: PENDING) counts as if it had never left."""
        job_id = str(task.job.job_id)
        if local:  # the local executor: its processes are this machine's
            state = None if task.job.done() else "RUNNING"
        else:
            state = states.get(job_id)
        if state is not None and state not in END_STATES:
            task.state, task.gone_since, task.end_state = state, None, None
            return None
        now = self.clock()
        result = task.job.paths.result_pickle
        if task.gone_since is None:
            task.gone_since = now
            if state in END_STATES and state != "COMPLETED" and not result.exists():
                log.info(
                    f"task {job_id}: {state} without a result; called lost after {self.lost_after_s:g} s "
                    "unless it is requeued meanwhile (hydra.launcher.lost_after_s)"
                )
        task.end_state = state or task.end_state  # squeue keeps an ended task for MinJobAge only
        if not result.exists() and now - task.gone_since < self.lost_after_s:
            return None
        task.ended = True
        outcome = self._outcome(task, task.end_state)
        if isinstance(outcome, list):
            task.state = "COMPLETED"
            return outcome
        task.state, task.cause = "FAILED", outcome
        log.error(f"task {job_id}: {outcome}; its points without a row are computed by a re-run")
        return None

    def _outcome(self, task: TaskState, state: str | None) -> list[Done] | str:
        """A finished task's reports, or why it has none (``state``: the end state squeue
        showed, None when it was only seen out of the queue)."""
        from submitit.core.utils import pickle_load

        path = task.job.paths.result_pickle
        if path.exists():
            try:
                kind, value = pickle_load(path)
            except Exception as exc:  # noqa: BLE001 (a result file cut short)
                return f"left an unreadable result ({type(exc).__name__})"
            if kind == "success":
                return value
            last = [line.strip() for line in str(value).strip().splitlines() if line.strip()]
            cause = QUALIFIED.sub(r"\1: ", last[-1]) if last else "no cause given"
            return f"failed: {cause}"
        return END_STATES[state] if state is not None else self._cause(task)

    def _cause(self, task: TaskState) -> str:
        """Why a task left the queue without a result, from the last line SLURM wrote of it in
        its error stream."""
        try:
            text = Path(task.job.paths.stderr).read_text(errors="replace")
        except OSError:
            text = ""
        said = [line for line in text.splitlines() if any(marker in line for marker in SLURM_CAUSES)]
        if said:
            return next(cause for marker, cause in SLURM_CAUSES.items() if marker in said[-1])
        return f"ended without a result (last seen {task.state}; its log: {task.job.paths.stderr})"

    def status(self) -> str:
        counts = {"pending": 0, "running": 0, "failed": 0}
        for task in self.tasks:
            if task.cause is not None:
                counts["failed"] += 1
            elif not task.ended:
                counts["running" if task.state in ("RUNNING", "COMPLETING") else "pending"] += 1
        return "tasks: " + ", ".join(f"{v} {k}" for k, v in counts.items())

    def cancel(self, queue: SlurmQueue | None, array: str) -> None:
        """Cancel the tasks that have not ended (the whole array at once on SLURM)."""
        left = [t for t in self.tasks if not t.ended]
        if not left:
            return
        if queue is not None:
            queue.cancel()
            queue.wait_empty(CANCEL_WAIT_S)  # they write what they computed first (SIGTERM, then KillWait)
        else:
            for task in left:
                task.job.cancel(check=False)
        log.error(
            f"cancelled the sweep's {counted(len(left), 'unfinished task')}"
            + (f" (scancel {array})" if queue is not None else "")
            + "; what they wrote is kept"
        )


class SlurmQueue:
    """A job array's task states from ``squeue`` (accounting is not needed)."""

    def __init__(self, array: str):
        self.array = array
        self.failing = False
        if not self._accounting():
            log.info("SLURM accounting is off on this cluster: the tasks' states come from squeue")

    def _accounting(self) -> bool:
        try:
            return subprocess.run(["sacct", "-n", "-j", self.array], capture_output=True, timeout=30).returncode == 0
        except (OSError, subprocess.TimeoutExpired):
            return False

    def states(self) -> dict[str, str] | None:
        """``<array>_<index>`` -> state, for the tasks still in the queue (pending ones too);
        None when squeue does not answer (said once; asked again at the next poll)."""
        try:
            proc = subprocess.run(
                ["squeue", "-h", "-r", "-t", "all", "-j", self.array, "-o", "%i|%T"],
                capture_output=True,
                text=True,
                timeout=60,
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            proc = subprocess.CompletedProcess([], 1, "", str(exc))
        if proc.returncode != 0:
            if "Invalid job id" in proc.stderr:  # the whole array has left the queue
                return {}
            if not self.failing:
                log.warning(f"squeue did not answer ({' '.join(proc.stderr.split())}); asking again")
            self.failing = True
            return None
        self.failing = False
        out = {}
        for line in proc.stdout.splitlines():
            job, _, state = line.strip().partition("|")
            out[job] = state
        return out

    def cancel(self) -> None:
        subprocess.run(["scancel", self.array], capture_output=True, timeout=60)

    def wait_empty(self, seconds: float) -> None:
        """Until every task of the array has ended (left the queue or in an end state), or ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            states = self.states()
            if states is not None and all(state in END_STATES for state in states.values()):
                return
            time.sleep(0.5)
