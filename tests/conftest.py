import os
import signal
import subprocess
import time
import uuid

import psutil
import pytest

import atpid


def ctrl_c_reaches_it() -> None:
    """``preexec_fn`` for a child that a test stops with SIGINT: SIGINT at its default, as in a
    terminal. A suite run in the background (``make test &``, a CI job's shell) starts with
    SIGINT ignored, its children inherit that, and Python then turns no Ctrl-C into a
    ``KeyboardInterrupt``: the test's Ctrl-C would never arrive."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_command(argv: list[str], cwd, env: dict | None = None) -> subprocess.Popen:
    """The user's command as a terminal starts it: a process group of its own (a Ctrl-C to
    the group reaches its workers too), SIGINT at its default; stdout and stderr as one text
    stream."""
    return subprocess.Popen(
        argv,
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        preexec_fn=ctrl_c_reaches_it,
    )


# Every process the suite starts inherits this mark, so that one left running (re-parented to
# init after its parent died, say) can still be told apart from the rest of the machine.
MARK = "ATPID_TEST_SESSION"


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """numba's compile (or its cache's load) once per session, before any test: its seconds are
    not billed to whichever test happens to run first."""
    atpid.compile_kernels()


@pytest.fixture(scope="session", autouse=True)
def no_process_outlives_the_suite():
    os.environ[MARK] = token = uuid.uuid4().hex
    yield
    me = os.getpid()

    def leaked() -> list[psutil.Process]:
        found = []
        for proc in psutil.process_iter():
            try:
                # the resource trackers of multiprocessing and loky, which sweeps run in this
                # process start, live as long as this process and end with it
                tracker = proc.ppid() == me and "resource_tracker" in " ".join(proc.cmdline())
                if proc.pid != me and proc.environ().get(MARK) == token and not tracker:
                    found.append(proc)
            except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess, FileNotFoundError):
                continue
        return found

    deadline = time.time() + 10  # workers of a finished sweep may take a moment to exit
    while (left := leaked()) and time.time() < deadline:
        time.sleep(0.2)
    described = []
    for proc in left:
        try:
            described.append(f"{proc.pid} {' '.join(proc.cmdline()[:3])}")
            proc.kill()  # leave nothing behind, then say so
        except (psutil.Error, FileNotFoundError):  # ended meanwhile
            continue
    assert not described, "processes outlived the test suite: " + "; ".join(described)


# The scheduler's commands that the suite shadows, so that no test reaches a real SLURM on a
# machine that has one (a test that asks for hydra/launcher=slurm meets this one-line refusal);
# make slurm-check sets ATPID_REAL_SLURM=1 for the tier that is made for the real scheduler.
SCHEDULER = ("sbatch", "srun", "squeue", "scancel", "sacct", "sinfo", "scontrol")
NO_SCHEDULER = "the test suite reaches no real scheduler (make slurm-check does)"


@pytest.fixture(scope="session", autouse=True)
def no_real_scheduler(tmp_path_factory):
    if os.environ.get("ATPID_REAL_SLURM") == "1":
        yield
        return
    shadow = tmp_path_factory.mktemp("no-scheduler")
    for name in SCHEDULER:
        path = shadow / name
        path.write_text(f"#!/bin/sh\necho '{name}: {NO_SCHEDULER}' >&2\nexit 1\n")
        path.chmod(0o755)
    previous = os.environ["PATH"]
    os.environ["PATH"] = f"{shadow}{os.pathsep}{previous}"
    yield
    os.environ["PATH"] = previous


@pytest.fixture(scope="session")
def paper_plant():
    return atpid.Plant(grain_mass=0.1)


@pytest.fixture(scope="session")
def tight():
    """Tolerances for trajectory-level comparisons."""
    return atpid.SolverSettings(rtol=1e-8, atol=1e-11)
