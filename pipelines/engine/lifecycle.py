"""How a sweep ends early: Ctrl-C, SIGTERM, a second signal, and the test hook that pauses it.

A sweep's process turns SIGTERM into ``Terminated`` (a ``BaseException``, as Ctrl-C's
``KeyboardInterrupt`` is), so that both take the same way out: the workers are stopped, what is
done is merged, and the exit code says which signal it was (``exit_code``). While that clean-up
runs (``cleaning_up``), a second Ctrl-C or SIGTERM ends the process at once, after killing the
workers it names: every file a sweep writes is written under a temporary name and renamed, so
an exit at any moment loses nothing that was written, and the next run removes the temporaries.

``ATPID_PAUSE_AT=<moment>[,<moment>...]`` makes a process stop once at each named moment of a
sweep's life (``MOMENTS``), say ``atpid: paused at <moment>`` on stderr and sleep there
(``ATPID_PAUSE_S`` seconds, 60 by default), so that a test can signal it at exactly that moment.
A cluster's task has one moment of its own, ``task_point``: its first point computed, that
point's row not yet written (sbatch passes the sweep's environment on to its tasks).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator

INTERRUPTED, TERMINATED = 130, 143  # 128 + SIGINT, 128 + SIGTERM: what a shell reports for them

# the moments of a sweep that ATPID_PAUSE_AT can name, in the order a sweep meets them
MOMENTS = ("compile", "first_point", "workers_start", "workers_compute", "batch_write", "merge", "cleanup")
PAUSE_AT, PAUSE_S = "ATPID_PAUSE_AT", "ATPID_PAUSE_S"


class Terminated(BaseException):
    """SIGTERM, raised where the process is, as Ctrl-C raises ``KeyboardInterrupt``."""


class TimeLimit(Terminated):
    """A cluster task's warning that its time limit is near (SLURM's ``--signal``, SIGUSR2)."""


def raise_time_limit(signum, frame) -> None:
    """A SIGUSR2 handler for a cluster task: raise ``TimeLimit`` where the task is."""
    raise TimeLimit()


def exit_code(exc: BaseException) -> int:
    return TERMINATED if isinstance(exc, Terminated) else INTERRUPTED


def raise_terminated(signum, frame) -> None:
    """A SIGTERM handler: raise ``Terminated`` where the process is."""
    raise Terminated()


@contextlib.contextmanager
def terminable() -> Iterator[None]:
    """SIGTERM raises ``Terminated`` inside the block (in the main thread; elsewhere, a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def cleaning_up(code: int, kill: Callable[[], None] = lambda: None) -> Iterator[None]:
    """A clean-up that a second Ctrl-C or SIGTERM cuts short: ``kill()`` (the workers), then an
    exit with ``code`` at once."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def now(signum, frame) -> None:
        try:
            kill()
        finally:
            print("stopped at once (a second signal); what was written is kept: re-run to resume", file=sys.stderr)
            sys.stderr.flush()
            os._exit(code)

    previous = {s: signal.signal(s, now) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


_paused: set[str] = set()


def pause(moment: str) -> None:
    """The test hook: stop here once if ``ATPID_PAUSE_AT`` names this moment."""
    if moment not in os.environ.get(PAUSE_AT, "").split(",") or moment in _paused:
        return
    _paused.add(moment)
    print(f"atpid: paused at {moment} (pid {os.getpid()})", file=sys.stderr, flush=True)
    deadline = time.monotonic() + float(os.environ.get(PAUSE_S, "60"))
    while time.monotonic() < deadline:
        time.sleep(0.05)


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid runs: a zombie (dead, its parent has not reaped it yet)
    does not."""
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):  # gone, or no pid at all (a garbage claim)
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):  # no /proc (not Linux), or gone meanwhile
        return True
