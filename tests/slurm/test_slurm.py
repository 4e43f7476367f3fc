"""A sweep's whole life on a real SLURM scheduler (``make slurm-check``, which starts a
single-node cluster on this host with ``tests/slurm/cluster.sh`` and stops it after).

Every case runs the user's command (``python -m pipelines.sweep hydra/launcher=slurm ... -m``)
in a process of its own, against the cluster that ``SLURM_CONF`` names; the only tier of the
suite that reaches a real scheduler (``-m slurm``; plain ``make test`` deselects it).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pandas.testing as pdt
import pytest

from pipelines.engine import schema
from pipelines.engine.lifecycle import PAUSE_AT, PAUSE_S
from tests.conftest import start_command

pytestmark = pytest.mark.slurm

# timing, and the git revision (a provenance column: "-dirty" while the working tree has edits)
TIMING = [*schema.TIMING, "revision"]  # and the git revision, which turns -dirty when a file is edited meanwhile
# the 1000-point map (40 amplitudes x 25 masses) of height decisions at the suite's small
# settings, ~0.06 s a point (the benchmark times the same map at the defaults, closed loops too)
SMALL = ["control_mode=decision", "pca.cm_duration=2.0", "pca.max_iterations=2", "tuning.max_iterations=2"]
MAP = [
    "amplitude=" + ",".join(f"{0.005 + 0.0025 * i:.4f}" for i in range(40)),
    "grain_mass=" + ",".join(f"{0.05 + 0.0125 * i:.4f}" for i in range(25)),
    "plant.max_height=40",
    *SMALL,
]
SLURM = ["hydra/launcher=slurm", "hydra.launcher.partition=debug"]
# four points of ~2.5 s each on this machine (2400 s simulated), for the cases that act on a
# running task: (e) checks that both tasks ran when it acted; (c) and (f) stop their tasks with
# the test hook (TASK_PAUSE) and act then
LONG = ["grain_mass=0.1,0.15,0.2,0.25", "control.duration=2400", "control.compute_delay=0.02"]


# the tasks stop once after their first point for 15 s (ATPID_PAUSE_AT, the test hook; sbatch
# passes the sweep's environment on to them), so that a test acts on a running task on a machine
# of any speed
TASK_PAUSE = {PAUSE_AT: "task_point", PAUSE_S: "15"}


def command(*args: str) -> list[str]:
    return [sys.executable, "-m", "pipelines.sweep", *args, "-m"]


def run(cwd: Path, *args: str, timeout: float = 240, env: dict | None = None) -> subprocess.CompletedProcess:
    """The command to its end; ``env``: variables added to this process's (sbatch passes them on
    to the tasks)."""
    environ = {**os.environ, **env} if env else None
    proc = subprocess.run(command(*args), cwd=cwd, capture_output=True, text=True, timeout=timeout, env=environ)
    proc.output = proc.stdout + proc.stderr
    return proc


def start(cwd: Path, *args: str, env: dict | None = None) -> subprocess.Popen:
    return start_command(command(*args), cwd, {**os.environ, **env} if env else None)


def squeue() -> dict[str, str]:
    """Every task in the queue: ``<array>_<index>`` -> state."""
    out = subprocess.run(["squeue", "-h", "-r", "-o", "%i|%T"], capture_output=True, text=True, check=True).stdout
    return dict(line.split("|", 1) for line in out.split())


def wait_for(condition, timeout: float = 120.0, every: float = 0.2):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"not within {timeout:.0f} s: {getattr(condition, '__doc__', None) or condition}")


def rows_written(folder: Path) -> list[str]:
    """The point of every row in the folder's batches (a point written twice counts twice)."""
    return [key for path in sorted((folder / "rows").glob("part-*.parquet")) for key in pd.read_parquet(path).point]


def paused(out: Path) -> int:
    """How many of a sweep's task runs have stopped at the test hook's moment (ATPID_PAUSE_AT=
    task_point: a point computed, its row not yet written), from the tasks' logs."""
    logs = out.glob(".submitit/*/*_log.err")
    return sum(p.read_text(errors="replace").count("atpid: paused at task_point") for p in logs)


def comparable(frame: pd.DataFrame) -> pd.DataFrame:
    keep = [c for c in frame.columns if c not in TIMING]
    return frame[keep].sort_values(["job", "point"]).reset_index(drop=True)


def table(cwd: Path, name: str) -> pd.DataFrame:
    return pd.read_parquet(cwd / "data" / "sweeps" / name / "results.parquet")


@pytest.fixture(scope="module", autouse=True)
def cluster():
    """The cluster must answer: this tier never passes without one."""
    proc = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.split(), (
        f"no SLURM cluster answers (SLURM_CONF={os.environ.get('SLURM_CONF')}): make slurm-check starts one; "
        f"{proc.stderr.strip()}"
    )
    yield
    subprocess.run(["scancel", "--user", os.environ.get("USER", "root")], capture_output=True)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("slurm")


@pytest.fixture(scope="module")
def reference(folder) -> pd.DataFrame:
    """The 1000-point map on joblib's two workers."""
    proc = run(folder, *MAP, "name=joblib")
    assert proc.returncode == 0, proc.output[-3000:]
    return comparable(table(folder, "joblib"))


def test_a_the_map_on_slurm_is_joblibs_table_g_accounting_said_once_h_progress(folder, reference):
    """(a) 8 array tasks of 125 points give joblib's table, timing columns aside; (g) with
    accounting off, one line says the states come from squeue, and no sacct warning repeats;
    (h) the progress lines show points done of all and the tasks pending, running and failed."""
    proc = run(folder, *MAP, *SLURM, "hydra.launcher.points_per_task=125", "name=slurm")
    assert proc.returncode == 0, proc.output[-3000:]
    assert "submitted 8 tasks of up to 125 points" in proc.output
    pdt.assert_frame_equal(reference, comparable(table(folder, "slurm")), check_exact=True)
    assert proc.output.count("the tasks' states come from squeue") == 1
    assert "sacct" not in proc.output and "Bypassing" not in proc.output
    progress = [line for line in proc.output.splitlines() if "/1,000 points" in line and "tasks:" in line]
    assert progress, proc.output[-3000:]
    counts = [line.split("tasks: ")[1].strip() for line in progress]
    assert any(not c.startswith("0 pending, 0 running") for c in counts), counts  # seen while they ran
    assert all(c.endswith(", 0 failed") for c in counts), counts


def test_b_a_cancelled_task_is_named_and_a_rerun_submits_only_its_points(folder, reference):
    """(b) scancel of one running task: the sweep names it and its points, exits 3; the same
    command again submits only the points without a row, and the table is (a)'s."""
    # a cancelled task leaves no result: the sweep calls it lost after lost_after_s (60 s by
    # default, for a requeue that shows an end state first; test_c)
    args = [*MAP, *SLURM, "hydra.launcher.points_per_task=125", "hydra.launcher.lost_after_s=10", "name=cancel"]
    sweep = start(folder, *args)
    running = wait_for(lambda: [t for t, s in squeue().items() if s == "RUNNING"], 120)
    victim = sorted(running)[-1]
    subprocess.run(["scancel", victim], check=True)
    output, _ = sweep.communicate(timeout=240)
    assert sweep.returncode == 3, output[-3000:]
    assert f"task {victim} cancelled (125 points)" in output
    assert "re-run the sweep to compute them" in output and "Traceback" not in output
    lost = table(folder, "cancel").query("status == 'failed'")
    assert 0 < len(lost) <= 125 and lost.message.str.contains(f"task {victim} cancelled").all()
    again = run(folder, *args)
    assert again.returncode == 0, again.output[-3000:]
    assert f"{1000 - len(lost):,} done already (resume=same_code), {len(lost):,} to compute" in again.output
    assert "submitted 1 task" in again.output
    pdt.assert_frame_equal(reference, comparable(table(folder, "cancel")), check_exact=True)


def test_c_a_requeued_task_loses_nothing_and_writes_no_row_twice(folder):
    """(c) scontrol requeue of a running task (as a pre-emption does): it writes what it had
    computed on SIGTERM, runs again, skips those points, and every point has one row."""
    # the task stops after its first point (the test hook), on a machine of any speed; run again,
    # it stops after its first point left for 15 s, then goes on
    sweep = start(folder, *LONG, *SLURM, "hydra.launcher.flush_s=1", "name=requeue", env=TASK_PAUSE)
    out = folder / "data" / "sweeps" / "requeue"
    wait_for(lambda: paused(out) == 1, 120)
    (task,) = squeue()
    assert not list(out.glob("rows/part-*.parquet"))  # its point's row: written on the requeue's SIGTERM
    subprocess.run(["scontrol", "requeue", task], check=True)
    # SLURM holds a requeued job back for a while (BeginTime): here it may start again at once
    wait_for(lambda: squeue().get(task) == "PENDING", 60)
    subprocess.run(["scontrol", "update", f"JobId={task}", "StartTime=now"], check=True)
    output, _ = sweep.communicate(timeout=240)
    assert sweep.returncode == 0, output[-3000:]
    written = rows_written(out)
    assert len(written) == 4 and len(set(written)) == 4, written  # each point once
    assert (table(folder, "requeue").status == "ok").all()
    logs = "".join(p.read_text() for p in out.glob(".submitit/*/*_log.err"))
    assert "have their rows already" in logs, logs[-3000:]


def test_d_a_task_past_its_time_limit_is_named_and_a_rerun_completes(folder):
    """(d) A task that runs into its time limit (submitit's SIGUSR2, then SLURM's) writes what
    it computed and is named with its cause; the sweep exits 3; a re-run with a longer limit
    computes only the rest."""
    # the task stops after its first point (the test hook ATPID_PAUSE_AT=task_point, its row not
    # yet written) until the limit's warning comes, 30 s before its two-minute limit or up to a
    # minute earlier (SLURM's event resolution): one of eight points is written, on a machine of
    # any speed. Under a one-minute limit the warning was due at the start, and once killed the
    # task before Python could take it.
    points = ["grain_mass=" + ",".join(f"{0.05 + 0.05 * i:.2f}" for i in range(8)), "control.duration=600"]
    args = [*points, LONG[2], *SLURM, "hydra.launcher.flush_s=1", "name=limit"]
    paused = {PAUSE_AT: "task_point", PAUSE_S: "600"}
    proc = run(folder, *args, "hydra.launcher.timeout_min=2", env=paused)
    assert proc.returncode == 3, proc.output[-3000:]
    assert "stopped at its time limit" in proc.output and "Traceback" not in proc.output
    assert "1 of its 8 points have their rows" in proc.output, proc.output[-3000:]
    first = table(folder, "limit")
    done = int((first.status == "ok").sum())
    assert done == 1 and (first.status == "failed").sum() == 7
    again = run(folder, *args, "hydra.launcher.timeout_min=10", "hydra.launcher.points_per_task=1")
    assert again.returncode == 0, again.output[-3000:]
    assert f"{done} done already (resume=same_code), {8 - done} to compute" in again.output
    assert (table(folder, "limit").status == "ok").all()


def test_e_tasks_outlive_a_killed_sweep_and_collect_merges_them(folder):
    """(e) kill -9 of the submitting process: its tasks finish and write their batches;
    atpid-collect merges them, and a re-run computes nothing."""
    args = [*LONG, *SLURM, "hydra.launcher.points_per_task=2", "name=orphans"]
    sweep = start(folder, *args)
    wait_for(lambda: sum(s == "RUNNING" for s in squeue().values()) == 2, 120)
    os.kill(sweep.pid, signal.SIGKILL)
    sweep.communicate(timeout=30)
    wait_for(lambda: not squeue(), 180, every=1.0)
    out = folder / "data" / "sweeps" / "orphans"
    collect = subprocess.run(
        [sys.executable, "-m", "pipelines.tools.collect", str(out)], capture_output=True, text=True
    )
    assert collect.returncode == 0, collect.stderr[-3000:]
    merged = table(folder, "orphans")
    assert len(merged) == 4 and (merged.status == "ok").all()
    again = run(folder, *args)
    assert again.returncode == 0 and "4 done already (resume=same_code), 0 to compute" in again.output


def test_f_ctrl_c_cancels_the_sweeps_tasks_and_keeps_what_they_wrote(folder):
    """(f) Ctrl-C of the submitting process cancels its job array (scancel), merges what the
    tasks wrote before they stopped, exits 130; a re-run completes the table."""
    args = [*LONG, *SLURM, "hydra.launcher.points_per_task=2", "hydra.launcher.flush_s=1", "name=ctrl_c"]
    sweep = start(folder, *args, env=TASK_PAUSE)  # each task stops after its first point (the test hook)
    out = folder / "data" / "sweeps" / "ctrl_c"
    wait_for(lambda: paused(out) >= 1, 120)
    assert sweep.poll() is None, sweep.communicate()[0][-3000:]
    os.killpg(sweep.pid, signal.SIGINT)
    output, _ = sweep.communicate(timeout=60)
    assert sweep.returncode == 130, output[-3000:]
    assert "cancelled the sweep's" in output and "scancel" in output and "Traceback" not in output
    assert not squeue()
    kept = table(folder, "ctrl_c")
    assert 1 <= len(kept) <= 2 and (kept.status == "ok").all()  # the first point of each task at most
    again = run(folder, *args)
    assert again.returncode == 0 and f"{len(kept)} done already" in again.output, again.output[-3000:]
