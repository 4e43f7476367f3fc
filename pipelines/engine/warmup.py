"""The integrator's one-off compile, done once before any job and shown while it runs.

numba compiles the kernels on first use after an install or a change of ``atpid/_kernel.py``
(~15 s on this project's two cores) and caches them on disk; every later process, a sweep's
workers included, only loads them (~0.3 s). Doing it here, before the jobs are fanned out,
keeps two workers from compiling the same kernels at once and keeps the compile out of every
timing column.
"""

from __future__ import annotations

import logging
import pickle
import threading
import time
from pathlib import Path

import numba

import atpid

# what numba raises on a cache file that is cut short or garbage (it does not check them itself)
CACHE_ERRORS = (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, ImportError, OSError)

log = logging.getLogger("atpid.compile")

QUIET_S = 2.0  # a cache load stays silent; anything longer is announced
HEARTBEAT_S = 5.0


def compile_kernels() -> float:
    """Compile or load the kernels (once per process), with a heartbeat while it takes; returns s."""
    done = threading.Event()
    start = time.perf_counter()

    def heartbeat() -> None:
        if done.wait(QUIET_S):
            return
        log.info("numba: compiling the integrator's kernels, a one-off (about 15 s; later runs load the cache)")
        while not done.wait(HEARTBEAT_S):
            log.info(f"numba: still compiling ({time.perf_counter() - start:.0f} s)")

    thread = threading.Thread(target=heartbeat, name="compile-heartbeat", daemon=True)
    thread.start()
    try:
        try:
            atpid.compile_kernels()
        except CACHE_ERRORS as exc:  # a cache file cut short or overwritten: rebuild it
            removed = clear_cache()
            log.warning(
                f"numba: the kernels' cache is unreadable ({type(exc).__name__}); removed {removed} files, recompiling"
            )
            atpid.compile_kernels()
    finally:
        done.set()
        thread.join()
    elapsed = time.perf_counter() - start
    if elapsed > QUIET_S:
        log.info(f"numba: kernels ready in {elapsed:.1f} s (cached)")
    return elapsed


def clear_cache() -> int:
    """Remove numba's cache files of atpid's kernels (``NUMBA_CACHE_DIR`` or ``__pycache__``)."""

    folders = [Path(atpid.__file__).parent / "__pycache__"]
    if numba.config.CACHE_DIR:
        folders.append(Path(numba.config.CACHE_DIR))
    removed = 0
    for folder in folders:
        for path in folder.rglob("*_kernel*.nb[ic]") if folder.exists() else []:
            path.unlink(missing_ok=True)
            removed += 1
    return removed
