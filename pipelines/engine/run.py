"""A whole sweep: its points checked (``pipelines.engine.plan``), those not done computed in
chunks on the launcher's executor, merged into ``data/sweeps/<name>/results.parquet``
(``pipelines.engine.store``), and judged by its exit code (``pipelines.engine.exits``).

Hydra's sweeper plugin (``hydra_plugins.atpid_sweeper``) calls ``multirun`` with the config
Hydra composed; ``sweep`` does the same from Python.
"""

from __future__ import annotations

import errno
import logging
import os
import re
import socket
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from atpid.operating_point import RecordSettings
from pipelines.engine.arguments import check_arguments, hydra_reason
from pipelines.engine.cluster import TasksLost
from pipelines.engine.config import check_name
from pipelines.engine.executors import kill_workers
from pipelines.engine.exits import BAD_INPUT, COMPLETE, FAILED_ROWS, HELD, INCOMPLETE, counted, fault_line, one_line
from pipelines.engine.launchers import dispatcher
from pipelines.engine.lifecycle import INTERRUPTED, Terminated, cleaning_up, exit_code, pause, terminable
from pipelines.engine.live_view import SweepView
from pipelines.engine.plan import BadInput, Planner, multirun_config
from pipelines.engine.point import PlannedPoint
from pipelines.engine.progress import Progress
from pipelines.engine.store import (
    MISSING_JOB,
    CorruptFile,
    claimed,
    done_points,
    load,
    merge,
    old_layout,
    release_stale_claims,
    remove_stale_temporaries,
    up_to_date,
)
from pipelines.engine.warmup import compile_kernels
from pipelines.engine.worker import SWEEP_PID, landing

log = logging.getLogger("atpid.sweep")

RETRIES = 1  # a worker killed once (the OOM killer, a signal) costs its points one more run, not the sweep


def _save_configs(root: Path, master: DictConfig, arguments: Sequence[str]) -> None:
    """The sweep's config, once for the sweep: ``multirun.yaml`` and ``.hydra/`` (the job config
    less the swept values, Hydra's config, the overrides). A file that already says the same
    is left as it is (a re-run of a finished sweep writes nothing)."""
    job = OmegaConf.masked_copy(master, [k for k in master if k != "hydra"])
    files = {
        root / "multirun.yaml": master,
        root / ".hydra" / "config.yaml": job,
        root / ".hydra" / "hydra.yaml": master.hydra,
        root / ".hydra" / "overrides.yaml": OmegaConf.create(list(arguments)),
    }
    for path, config in files.items():
        text = OmegaConf.to_yaml(config)
        if not path.is_file() or path.read_text() != text:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)


def multirun(master: DictConfig, loader, params: Sequence[str], arguments: Sequence[str]) -> int:
    """The whole sweep: check every point, compute those not done, merge; the exit code.

    Ctrl-C or SIGTERM at any moment stops it within seconds: the workers are killed (a
    cluster's tasks cancelled), what is done is merged, and it exits 130 (143 for SIGTERM);
    a second signal during that clean-up ends it at once (``pipelines.engine.lifecycle``)."""
    started = time.perf_counter()
    with terminable():
        try:
            return _multirun(master, loader, params, arguments, started)
        except (KeyboardInterrupt, Terminated) as exc:  # before any work: nothing to keep
            print(f"interrupted ({signal_name(exc)}) before any point was computed", file=sys.stderr)
            return exit_code(exc)


def _multirun(master: DictConfig, loader, params: Sequence[str], arguments: Sequence[str], started: float) -> int:
    try:
        check_name(master.name)  # before anything is created
        planner = Planner(master, loader)
        points = planner.points(params, arguments)
        launcher = dispatcher(master.hydra.launcher)
        root = planner.dir
        if old_layout(root):
            raise BadInput(old_layout(root))
    except (BadInput, ValueError) as exc:
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return BAD_INPUT
    sweep = Sweep(root, master, points, list(arguments), launcher, started, planner.varying)
    try:
        return sweep.run()
    except (KeyboardInterrupt, Terminated) as exc:
        return sweep.stopped(exc)
    except CorruptFile as exc:  # a file that does not read back whole, outside the batches
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return INCOMPLETE
    except OSError as exc:
        print(f"error: {_unwritable(exc, root) if exc.errno in UNWRITABLE else fault_line(exc)}", file=sys.stderr)
        return INCOMPLETE


UNWRITABLE = (errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT)


def _unwritable(exc: OSError, root: Path) -> str:
    where = exc.filename or root
    if exc.errno == errno.ENOSPC or exc.errno == errno.EDQUOT:
        return f"no space left on the device ({where}); free some, then re-run to resume"
    return (
        f"cannot write into the sweep's folder ({where}: {exc.strerror}); make it writable, or sweep into another name="
    )


def signal_name(exc: BaseException) -> str:
    return "SIGTERM" if isinstance(exc, Terminated) else "Ctrl-C"


class Sweep:
    """One sweep's run into its folder: its points not done computed, merged, judged."""

    def __init__(
        self, root, master, points: list[PlannedPoint], arguments, launcher, started: float, varying: set[str]
    ):
        self.root, self.master, self.points, self.arguments = root, master, points, arguments
        self.launcher, self.started, self.varying = launcher, started, varying
        self.view: SweepView | None = None
        self.progress: Progress | None = None

    def run(self) -> int:
        root, points, launcher = self.root, self.points, self.launcher
        _save_configs(root, self.master, self.arguments)
        # the workers on this machine watch this process (pipelines.engine.worker.watch_sweep); a cluster's do not
        os.environ[SWEEP_PID] = f"{os.getpid()}@{socket.gethostname()}"
        pause("compile")
        compile_kernels()
        remove_stale_temporaries(root)
        stored = load(root)
        for problem in stored.corrupt:
            log.error(f"corrupt batch moved to corrupt/, its points are recomputed: {problem}")
        policy = points[0].config["resume"]
        rows = stored.rows
        standing = done_points(rows, policy)
        todo = [p for p in points if p.key not in standing]
        kept = len(points) - len(todo)
        setup = time.perf_counter() - self.started
        log.info(
            f"{counted(len(points), 'point')}: {kept:,} done already (resume={policy}), {len(todo):,} to compute "
            f"on {launcher.name} ({setup:.1f} s to check and load)"
        )
        failure = None
        self.view = view = open_view(root, points, self.varying, self.master.record)
        if view is not None:  # the points done before: the map starts where it stood
            computing = {p.key for p in todo}
            view([landing(p, rows.loc[p.key].to_dict()) for p in points if p.key not in computing])
        with Progress(len(todo)) as progress:
            self.progress = progress
            if view is not None:
                progress.listeners.append(view)
            for attempt in range(1 + RETRIES):
                try:
                    _compute(root, todo, launcher, progress)
                    failure = None
                    break
                except OSError as exc:
                    if exc.errno != errno.ENOSPC:
                        raise
                    failure = f"no space left on the device ({exc.filename or root})"
                    print(f"error: {failure}; free some, then re-run to resume", file=sys.stderr)
                    break
                except TasksLost as exc:  # a cluster's tasks: a re-run submits their points, not this sweep
                    failure = one_line(exc)
                    break
                except Exception as exc:  # a chunk raised, or the launcher lost a worker (and its chunks with it)
                    failure = f"{type(exc).__name__}: {one_line(exc)}"
                    again = "; running the points without a row once more" if attempt < RETRIES else ""
                    log.error(f"the sweep did not finish: {failure}{again}")
                    have = load(root).rows
                    todo = [p for p in todo if p.key not in have.index or have.loc[p.key].status != "ok"]
        self._close_view()
        expected = {p.key: {"job": p.job, **p.parameters} for p in points}
        pause("merge")
        merged = up_to_date(root, stored, expected) if not todo else None
        if merged is None:
            merged = merge(root, expected, cause=failure)
            release_stale_claims(root)
        return verdict(root, merged, points, False, failure)

    def _close_view(self) -> None:
        view, self.view = self.view, None
        if view is not None:
            view.close()

    def stopped(self, exc: BaseException) -> int:
        """Ctrl-C or SIGTERM: the workers are gone (their launcher killed them on the way out);
        what is done is merged; a second signal meanwhile ends the process at once."""
        code = exit_code(exc)
        with cleaning_up(code, kill_workers):
            pause("cleanup")
            kill_workers()  # whatever the launcher left (a Ctrl-C between its steps)
            self._close_view()
            merged = merge(self.root)
            release_stale_claims(self.root)
            return verdict(self.root, merged, self.points, True, None, signal_name(exc), code)


def open_view(root: Path, points: list[PlannedPoint], varying: set[str], record) -> SweepView | None:
    """The sweep's live view (``pipelines.engine.live_view``) where ``record.sweep_view`` or
    ``record.mode=live`` asks for it; None otherwise, or when it cannot be opened (said once:
    the sweep goes on without it)."""
    if not (record.sweep_view or record.mode == "live"):
        return None
    try:
        return SweepView(root, points, varying, RecordSettings(**OmegaConf.to_container(record, resolve=True)))
    except Exception as exc:  # noqa: BLE001 (a view never costs the sweep its points)
        log.warning(f"sweep view: could not be opened ({type(exc).__name__}: {exc}); the sweep goes on without it")
        return None


def _compute(root: Path, todo: list[PlannedPoint], launcher, progress: Progress) -> None:
    for reports in launcher.run(root, todo, progress):
        _say(reports)


def _say(reports) -> None:
    for r in reports:
        log.debug(f"{r.job}: {r.line}")


def verdict(
    root: Path,
    merged,
    points: list[PlannedPoint],
    interrupted: bool,
    failure: str | None,
    signal_name: str = "Ctrl-C",
    code: int = INTERRUPTED,
) -> int:
    for problem in merged.corrupt:
        log.error(f"corrupt batch moved to corrupt/ (the next run recomputes it): {problem}")
    if merged.path is None:
        if interrupted:
            log.error(f"interrupted ({signal_name}): no point has a row yet; re-run the same command to compute them")
            return code
        log.error(f"nothing to merge under {root}: no point has a row yet")
        return INCOMPLETE
    rows = merged.rows
    have = rows[rows.job != MISSING_JOB]
    log.info(f"results: {merged.path}  (pandas.read_parquet('{merged.path}'))")
    if interrupted:
        mine = have.point.isin({p.key for p in points}).sum()
        log.error(
            f"interrupted ({signal_name}): {mine:,} of {counted(len(points), 'point')} have a row in {merged.path}; "
            "re-run the same command to compute the rest"
        )
        return code
    missing = rows[rows.job == MISSING_JOB]
    held = claimed(root, missing.point)
    if held:
        log.error(
            f"{len(held)} points are still being computed by another sweep into this folder "
            f"(pid {', '.join(map(str, sorted(set(held.values()))))}); run pipelines.tools.collect {root} when it ends"
        )
        return HELD
    lacking = []
    if "trace_error" in have:
        lacking.append((have.trace_error.notna(), "traces could not be written (trace_error)"))
    if "recording_error" in have:  # every recording failed: no recording column at all
        written = have["recording"].notna() if "recording" in have else False
        lacking.append((have.recording_error.notna() & ~written, "recordings could not be written"))
    for bad, what in lacking:
        if bad.any():
            log.error(f"{int(bad.sum())} points' {what}: they are not done; re-run to write them")
    if any(bad.any() for bad, _ in lacking):
        return INCOMPLETE
    if len(missing):
        log.error(
            f"{len(missing)} of {len(points)} points have no job row ({failure or 'no cause known'}); "
            f"they are failed rows in {merged.path}: re-run the sweep to compute them"
        )
        return INCOMPLETE
    mine = have[have.point.isin({p.key for p in points})]
    failed = mine[mine.status == "failed"]
    if len(failed):
        log.error(
            f"{len(failed):,} of {counted(len(mine), 'row')} failed (status 'failed', the cause in 'message'): "
            f"{grouped_causes(failed.message)}"
        )
        return FAILED_ROWS
    return COMPLETE


def grouped_causes(messages, shown: int = 4) -> str:
    """The failed rows' causes, grouped (their numbers aside), most frequent first."""
    groups: dict[str, list[str]] = {}
    for message in messages:
        text = str(message) if isinstance(message, str) else "no message"
        groups.setdefault(re.sub(r"[-+]?\d[\d.eE+-]*", "#", text), []).append(text)
    ranked = sorted(groups.values(), key=len, reverse=True)
    parts = [f"{len(g)} x {g[0][:160]}" for g in ranked[:shown]]
    if len(ranked) > shown:
        parts.append(f"{len(ranked) - shown} more causes")
    return "; ".join(parts)


def sweep(overrides: Sequence[str]) -> int:
    """A sweep from Python, in this process, as ``python -m pipelines.sweep OVERRIDES -m``
    would run it; returns its exit code. (It initialises Hydra's global state itself, so it is
    not called from inside another ``hydra.initialize``.)"""
    problem = check_arguments([*overrides, "-m"])
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return BAD_INPUT
    try:
        with multirun_config(overrides) as (master, loader, params, task):
            return multirun(master, loader, params, task)
    except (HydraException, OmegaConfBaseException) as exc:  # what Hydra cannot compose
        print(f"error: {hydra_reason(exc)}", file=sys.stderr)
        return BAD_INPUT
