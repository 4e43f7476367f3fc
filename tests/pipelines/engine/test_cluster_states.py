"""How the sweep reads its SLURM tasks' lives from squeue, in this process: a fake clock and a
fake job stand for the scheduler, so every turn (a requeue's gap, a result file that shows
late, a task that is really gone) happens at a chosen moment. The real scheduler's cases are
in tests/slurm."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
from submitit.core.utils import cloudpickle_dump

from pipelines.engine.cluster import LOST_AFTER_S, Cluster, TaskState

REQUEUED = "slurmstepd: *** JOB 7 ON vm CANCELLED AT 2026-12-17T21:11:31 DUE TO JOB REQUEUE ***\n"


@dataclass
class Paths:
    result_pickle: Path
    stderr: Path


@dataclass
class Job:
    job_id: str
    paths: Paths


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def follow(tmp_path):
    """A cluster of one task, and a function that hands it one squeue answer ``after`` seconds."""
    clock = Clock()
    cluster = Cluster("slurm", str(tmp_path), None, {}, clock=clock)
    job = Job("7_0", Paths(tmp_path / "7_0_result.pkl", tmp_path / "7_0.err"))
    task = TaskState(job, points=[])

    def poll(state: str | None, after: float = 1.0):
        clock.now += after
        return cluster._update(task, {} if state is None else {"7_0": state}, local=False)

    return task, job, poll


def test_a_requeued_task_that_leaves_the_queue_for_a_moment_is_followed_on(follow):
    task, job, poll = follow
    job.paths.stderr.write_text(REQUEUED)
    poll("RUNNING")
    poll(None)  # between the requeue and its return to the queue
    poll("REQUEUED")
    poll("CANCELLED", after=LOST_AFTER_S / 2)  # an end state for a moment, then back
    poll("PENDING", after=LOST_AFTER_S / 2)
    poll(None, after=LOST_AFTER_S / 2)
    poll("RUNNING", after=LOST_AFTER_S / 2)
    assert not task.ended and task.state == "RUNNING" and task.cause is None


def test_a_requeued_task_shown_failed_for_seconds_first_is_followed_on(follow):
    """SLURM may show a requeued task as FAILED for over 5 s (seen on a single-node cluster),
    then PENDING: the sweep waits ``lost_after_s`` before it calls a task lost."""
    task, job, poll = follow
    job.paths.stderr.write_text(REQUEUED)
    poll("RUNNING")
    for _ in range(20):
        assert poll("FAILED", after=1.0) is None
    poll(None, after=10.0)  # past MinJobAge: out of the queue
    poll("PENDING", after=10.0)
    poll("RUNNING")
    assert not task.ended and task.cause is None and task.end_state is None


def test_a_task_gone_with_its_result_ends_at_once_with_its_reports(follow):
    task, job, poll = follow
    poll("RUNNING")
    cloudpickle_dump(("success", ["report"]), job.paths.result_pickle)
    assert poll(None, after=0.0) == ["report"] and task.ended and task.cause is None


def test_a_result_that_shows_late_on_a_shared_folder_is_taken(follow):
    task, job, poll = follow
    poll("RUNNING")
    poll(None)
    cloudpickle_dump(("success", ["report"]), job.paths.result_pickle)
    assert poll(None, after=LOST_AFTER_S / 2) == ["report"] and task.cause is None


@pytest.mark.parametrize(
    ("last_state", "stderr", "cause"),
    [
        ("TIMEOUT", "", "past its time limit"),
        ("NODE_FAIL", "", "its node was lost"),
        ("OUT_OF_MEMORY", "", "out of memory"),
        # gone from the queue: the last line SLURM wrote says why (the first run's line stays)
        (None, REQUEUED + "*** JOB 7 CANCELLED AT t1 DUE TO TIME LIMIT ***\n", "past its time limit"),
        (None, "*** JOB 7 ON vm CANCELLED AT t0 ***\n", "cancelled"),
        (None, "", "ended without a result (last seen RUNNING"),
    ],
)
def test_a_task_out_of_the_queue_without_a_result_for_the_grace_is_lost_with_its_cause(
    follow, last_state, stderr, cause
):
    task, job, poll = follow
    job.paths.stderr.write_text(stderr)
    poll("RUNNING")
    poll(last_state)
    poll(last_state, after=LOST_AFTER_S * 0.9)
    assert not task.ended
    assert poll(last_state, after=LOST_AFTER_S * 0.2) is None
    assert task.ended and task.state == "FAILED" and task.cause.startswith(cause)


def test_an_end_state_seen_before_the_task_left_the_queue_names_the_cause(follow):
    """A task cancelled as it started writes no line of it (no step yet); squeue showed
    CANCELLED for MinJobAge, then nothing."""
    task, job, poll = follow
    job.paths.stderr.write_text("srun: error: Unable to create step for job 7: Job/step already completing\n")
    poll("PENDING")
    poll("CANCELLED")
    poll(None)
    poll(None, after=LOST_AFTER_S)
    assert task.ended and task.cause == "cancelled"


def test_a_failed_task_is_named_with_the_last_line_of_its_error(follow):
    task, job, poll = follow
    poll("RUNNING")
    error = "Traceback (most recent call last):\n  ...\npipelines.engine.cluster.TaskStopped: stopped at its time limit"
    cloudpickle_dump(("error", error), job.paths.result_pickle)
    poll("FAILED")
    assert task.cause == "failed: TaskStopped: stopped at its time limit"


@pytest.mark.parametrize(("minutes", "warning"), [(1, 15), (2, 30), (6, 90), (60, 90)])
def test_slurm_warns_a_task_a_quarter_of_its_limit_ahead_at_most_90_s(minutes, warning):
    """submitit's own 90 s would arrive at once under a one-minute limit, and kill the task
    before it can take the warning (SIGUSR2's default action); a setting of the user's wins."""
    from omegaconf import OmegaConf

    from pipelines.engine.launchers import SlurmLauncher, dispatcher

    cluster = dispatcher(OmegaConf.structured(SlurmLauncher(timeout_min=minutes, submitit_folder="f")))  # a stub sbatch
    assert cluster.parameters["slurm_signal_delay_s"] == warning
    own = OmegaConf.structured(
        SlurmLauncher(timeout_min=minutes, submitit_folder="f", additional_parameters={"signal_delay_s": 120})
    )
    assert dispatcher(own).parameters["slurm_signal_delay_s"] == 120


@pytest.mark.parametrize(("key", "value"), [("lost_after_s", -1.0), ("lost_after_s", 0.0), ("flush_s", -5.0)])
def test_a_launcher_time_that_is_not_a_positive_number_of_seconds_is_refused_by_name(key, value):
    from omegaconf import OmegaConf

    from pipelines.engine.launchers import SlurmLauncher, dispatcher

    launcher = OmegaConf.structured(SlurmLauncher(submitit_folder="f"))  # a stub sbatch
    OmegaConf.update(launcher, key, value, force_add=True)
    with pytest.raises(ValueError, match=rf"^hydra\.launcher\.{key}={value!r}: must be a positive number of seconds"):
        dispatcher(launcher)


def test_the_grace_for_a_lost_task_is_the_launchers_setting():
    from omegaconf import OmegaConf

    from pipelines.engine.launchers import LocalLauncher, SlurmLauncher, dispatcher

    assert dispatcher(OmegaConf.structured(SlurmLauncher(submitit_folder="f"))).lost_after_s == LOST_AFTER_S
    launcher = OmegaConf.structured(SlurmLauncher(submitit_folder="f", lost_after_s=5))
    assert dispatcher(launcher).lost_after_s == 5.0
    # submitit's local executor: no requeue, its result file on this machine
    assert dispatcher(OmegaConf.structured(LocalLauncher(submitit_folder="f"))).lost_after_s == 5.0
