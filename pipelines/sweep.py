"""One job = one operating point; with -m, a sweep of them.

    python -m pipelines.sweep grain_mass=0.1,0.2,0.3 -m
    python -m pipelines.sweep +experiment=amplitude_sensitivity -m
    python -m pipelines.sweep control_mode=fixed height=0.39        # a single run

A sweep's points are composed and checked up front (``pipelines.engine.plan``), computed in chunks per
worker process (``pipelines.execute``) and written as Parquet datasets in batches, then merged
into ``data/sweeps/<name>/results.parquet`` (``pipelines.engine.store``). A re-run into the same folder
skips the points done. Exit codes: 0 the table holds every point, each ok; 2 bad input
(nothing ran); 3 some point has no row (each is named; a re-run computes them); 4 another live
sweep still holds some points; 5 the table is whole but some rows failed (their causes,
grouped); 130 interrupted by Ctrl-C, 143 by SIGTERM (what was done is merged; a second signal
during that clean-up stops it at once, losing nothing written).
"""

from __future__ import annotations

import errno
import functools
import logging
import os
import socket
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from pipelines.engine.cluster import TasksLost
from pipelines.engine.config import register
from pipelines.engine.executors import kill_workers
from pipelines.engine.exits import BAD_INPUT, COMPLETE, FAILED_ROWS, INCOMPLETE, counted
from pipelines.engine.launchers import dispatcher
from pipelines.engine.lifecycle import INTERRUPTED, Terminated, cleaning_up, exit_code, pause, terminable
from pipelines.engine.plan import BadInput, Planner, single_point
from pipelines.engine.point import Point
from pipelines.engine.progress import Progress
from pipelines.engine.store import (
    MISSING_JOB,
    claimed,
    done,
    load,
    merge,
    old_layout,
    release_stale_claims,
    remove_stale_temporaries,
    up_to_date,
)
from pipelines.engine.worker import SWEEP_PID, landing, run_chunk

if TYPE_CHECKING:
    from pipelines.engine.live_view import SweepView

log = logging.getLogger("atpid.sweep")

HELD = 4  # beside the contract's 0, 2 and 3 (pipelines.engine.exits)
# Hydra's keys that would move what a sweep writes out of data/sweeps/<name>/ (or data/runs/<name>/)
OUTPUT_KEYS = ("hydra.sweep.", "hydra.run.", "hydra.output_subdir", "hydra.runtime.", "hydra.job.chdir")
RETRIES = 1  # a worker killed once (the OOM killer, a signal) costs its points one more run, not the sweep

register()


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


def _compile() -> None:
    from pipelines.engine.warmup import compile_kernels

    compile_kernels()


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
            print(f"interrupted ({_signal_name(exc)}) before any point was computed", file=sys.stderr)
            return exit_code(exc)


def _multirun(master: DictConfig, loader, params: Sequence[str], arguments: Sequence[str], started: float) -> int:
    try:
        from pipelines.engine.config import check_name

        check_name(master.name)  # before anything is created
        planner = Planner(master, loader)
        points = planner.points(params, arguments)
        launcher = dispatcher(master.hydra.launcher, len(points))
        root = planner.dir
        if old_layout(root):
            raise BadInput(old_layout(root))
    except (BadInput, ValueError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return BAD_INPUT
    sweep = Sweep(root, master, points, list(arguments), launcher, started, planner.varying)
    try:
        return sweep.run()
    except (KeyboardInterrupt, Terminated) as exc:
        return sweep.stopped(exc)
    except OSError as exc:
        if exc.errno not in UNWRITABLE:
            raise
        print(f"error: {_unwritable(exc, root)}", file=sys.stderr)
        return INCOMPLETE


UNWRITABLE = (errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT)


def _unwritable(exc: OSError, root: Path) -> str:
    where = exc.filename or root
    if exc.errno == errno.ENOSPC or exc.errno == errno.EDQUOT:
        return f"no space left on the device ({where}); free some, then re-run to resume"
    return (
        f"cannot write into the sweep's folder ({where}: {exc.strerror}); make it writable, or sweep into another name="
    )


def _signal_name(exc: BaseException) -> str:
    return "SIGTERM" if isinstance(exc, Terminated) else "Ctrl-C"


class Sweep:
    """One sweep's run into its folder: its points not done computed, merged, judged."""

    def __init__(self, root, master, points: list[Point], arguments, launcher, started: float, varying: set[str]):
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
        _compile()
        remove_stale_temporaries(root)
        stored = load(root)
        for problem in stored.corrupt:
            log.error(f"corrupt batch moved to corrupt/, its points are recomputed: {problem}")
        policy = points[0].config["resume"]
        rows = stored.rows
        todo = [p for p in points if p.key not in rows.index or not done(rows.loc[p.key], policy)]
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
                    failure = " ".join(str(exc).split())
                    break
                except Exception as exc:  # a chunk raised, or the launcher lost a worker (and its chunks with it)
                    failure = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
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
        return _verdict(root, merged, points, False, failure)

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
            return _verdict(self.root, merged, self.points, True, None, _signal_name(exc), code)


def open_view(root: Path, points: list[Point], varying: set[str], record) -> SweepView | None:
    """The sweep's live view (``pipelines.engine.live_view``) where ``record.sweep_view`` or
    ``record.mode=live`` asks for it; None otherwise, or when it cannot be opened (said once:
    the sweep goes on without it)."""
    if not (record.sweep_view or record.mode == "live"):
        return None
    from atpid.operating_point import RecordSettings
    from pipelines.engine.live_view import SweepView

    try:
        return SweepView(root, points, varying, RecordSettings(**OmegaConf.to_container(record, resolve=True)))
    except Exception as exc:  # noqa: BLE001 (a view never costs the sweep its points)
        log.warning(f"sweep view: could not be opened ({type(exc).__name__}: {exc}); the sweep goes on without it")
        return None


def _compute(root: Path, todo: list[Point], launcher, progress: Progress) -> None:
    for reports in launcher.run(root, todo, progress):
        _say(reports)


def _say(reports) -> None:
    for r in reports:
        log.debug(f"{r.job}: {r.line}")


def _verdict(
    root: Path,
    merged,
    points: list[Point],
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
    import re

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
    from pipelines.engine.plan import multirun_config

    problem = composition_error([*overrides, "-m"])
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return BAD_INPUT
    with multirun_config(overrides) as (master, loader, params, task):
        return multirun(master, loader, params, task)


# --- a single run (no -m) ---------------------------------------------------------------------


@hydra.main(config_path="pkg://pipelines.conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """A single run: the one point, computed here into ``data/runs/<name>/`` (the same layout
    as a sweep's folder). A sweep (``-m``) does not come here: the sweeper runs its points."""
    hydra_cfg = HydraConfig.get()
    root = Path(hydra_cfg.runtime.output_dir)
    if root.is_relative_to(Path.cwd()):
        root = root.relative_to(Path.cwd())
    try:
        point = single_point(
            cfg, list(hydra_cfg.overrides.task), list(hydra_cfg.job.config.override_dirname.exclude_keys)
        )
    except ValueError as exc:  # bad input: a clear message and a non-zero exit, no traceback
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        sys.exit(BAD_INPUT)
    from pipelines.engine.config import unread

    for warning in unread(point.spec, single=True):
        log.warning(warning)
    with terminable():
        try:
            _compile()
            stored = load(root)
            if point.key in stored.rows.index and done(stored.rows.loc[point.key], point.config["resume"]):
                log.info(f"{point.job}: done already, skipped")
            else:
                with Progress(1) as progress:
                    run_chunk(root, [point], progress.landed, progress.tick)
        except (KeyboardInterrupt, Terminated) as exc:
            log.error(f"interrupted ({_signal_name(exc)}): {point.job} has no row; re-run the same command")
            sys.exit(exit_code(exc))
    merged = merge(root, {point.key: {"job": point.job, **point.parameters}})
    row = merged.rows.iloc[0]
    log.info(f"{point.job}: {row.status} {row.message if isinstance(row.message, str) else ''}".strip())
    log.info(f"output: {root} (the row: {merged.path}, traces: {root / 'traces'})")
    sys.exit(_verdict(root, merged, [point], False, None))


def composition_error(argv: list[str]) -> str | None:
    """One line for input that Hydra itself cannot parse or compose (a grammar error, an
    unknown key, a wrong type, a missing option, a sweep without ``-m``), found before Hydra
    starts: Hydra would print a few lines and exit 1 where atpid's own checks print one and
    exit 2. None when it composes (or when the arguments ask Hydra for something else: --help,
    --cfg, completion). Hydra's own reason is kept."""
    from hydra import compose, initialize_config_module
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    if any(a.startswith("-") and a not in ("-m", "--multirun") for a in argv):
        return None
    multirun = any(a in ("-m", "--multirun") for a in argv)
    try:
        parsed = OverridesParser.create().parse_overrides([a for a in argv if not a.startswith("-")])
    except HydraException:
        return grammar_error([a for a in argv if not a.startswith("-")])
    first, name, seen = [], None, {}
    for o in parsed:
        key = o.key_or_group
        if key in seen:
            return f"{key}: given twice ({seen[key]} and {o.input_line}); give each key once"
        seen[key] = o.input_line
        if key.startswith(OUTPUT_KEYS):
            return (
                f"{o.input_line}: Hydra's output folders are atpid's to choose (data/sweeps/<name>/, "
                "data/runs/<name>/ under the current folder); set name= instead"
            )
        if key == "experiment" and o.is_sweep_override():
            return (
                f"{o.input_line}: each experiment is a sweep of its own, with its own points and name; "
                "run them one at a time (+experiment=NAME -m)"
            )
        if o.is_delete() and not o.is_hydra_override() and not _is_group(key):
            return f"{o.input_line}: atpid reads every key of its config; give {key}=VALUE instead of deleting it"
        if o.key_or_group == "name" and not o.is_sweep_override():
            name = o.value()
        if not o.is_sweep_override():
            first.append(o.input_line)
            continue
        if not multirun:
            return f"{o.input_line}: a sweep over {o.key_or_group} needs -m (--multirun)"
        try:
            value = next(o.sweep_string_iterator())
        except (HydraException, StopIteration):
            return None  # a glob over groups: the sweeper expands it with the config loader
        prefix = "~" if o.is_delete() else "++" if o.is_force_add() else "+" if o.is_add() else ""
        first.append(f"{prefix}{o.key_or_group}={value}")
    if name is not None:
        from pipelines.engine.config import check_name

        try:
            check_name(name)  # before Hydra creates any folder
        except ValueError as exc:
            return str(exc)
    try:
        with initialize_config_module("pipelines.conf", version_base="1.3"):
            cfg = compose("config", overrides=first, return_hydra_config=not multirun)
    except (HydraException, OmegaConfBaseException) as exc:
        return hydra_reason(exc, first)
    if not multirun and cfg.hydra.sweeper.get("params"):
        swept = ", ".join(cfg.hydra.sweeper.params)
        return (
            f"{' '.join(o for o in first if 'experiment' in o)}: the experiment is a sweep (over {swept}); run it "
            "with -m, or set its keys yourself for a single run"
        )
    if not multirun:
        cfg = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
    if not multirun:  # a single run's values, before Hydra makes its folder (a sweep checks its own)
        from pipelines.engine.config import to_point

        try:
            to_point(cfg)
        except ValueError as exc:
            return " ".join(str(exc).split())
    return None


def grammar_error(arguments: list[str]) -> str:
    """The first override that Hydra's grammar refuses, named, with Hydra's reason."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    parser = OverridesParser.create()
    for argument in arguments:
        try:
            parser.parse_overrides([argument])
        except HydraException as exc:
            reason = " ".join(str(exc).split()).split(" See https://")[0]
            return f"{argument}: not in Hydra's override grammar ({reason})"
    return "the overrides are not in Hydra's override grammar"


@functools.cache
def _known_keys() -> tuple[str, ...]:
    """Every dotted key of the composed default config, Hydra's own included."""
    from hydra import compose, initialize_config_module

    with initialize_config_module("pipelines.conf", version_base="1.3"):
        cfg = compose("config", return_hydra_config=True)
    keys: list[str] = []

    def walk(node, prefix):
        for k, v in node.items():
            key = f"{prefix}{k}"
            keys.append(key)
            if isinstance(v, dict):
                walk(v, f"{key}.")

    walk(OmegaConf.to_container(cfg, resolve=False), "")
    return tuple(keys)


def _is_group(key: str) -> bool:
    return key in ("experiment", "case") or "/" in key or key in ("plant", "pca", "hydra/launcher")


def unknown_key(key: str) -> str:
    """'plant.stifness: no such key (did you mean plant.stiffness?); plant has: ...'."""
    import difflib

    known = _known_keys()
    parent = key.rpartition(".")[0]
    depth = key.count(".")
    near = difflib.get_close_matches(key, [k for k in known if k.count(".") == depth], n=3, cutoff=0.6)
    siblings = sorted(
        k
        for k in known
        if k.rpartition(".")[0] == parent
        and not k.startswith("hydra.")
        or (parent.startswith("hydra") and k.rpartition(".")[0] == parent)
    )
    hint = f" (did you mean {' or '.join(near)}?)" if near else ""
    where = f"{parent} has" if parent else "the top level has"
    listed = ", ".join(k.rpartition(".")[2] for k in siblings[:40])
    return f"{key}: no such key{hint}; {where}: {listed} (python -m pipelines.sweep --help lists every key)"


def hydra_reason(exc: BaseException, overrides: list[str]) -> str:
    """Hydra's refusal of a composition as one line that keeps its reason: the override and
    the conversion that failed, or for an unknown key the near matches and its section's keys."""
    cause = exc.__cause__ or exc.__context__
    text = str(exc)
    if text.startswith("Could not override '") or text.startswith("Could not append to config."):
        key = text.split("'")[1] if "'" in text else ""
        if key:
            return unknown_key(key)
    if cause is not None and text.startswith("Error merging override"):
        given = text.removeprefix("Error merging override").strip()
        reason = str(cause).splitlines()[0].strip()
        if "converted to Integer" in reason:
            reason += " (needs an integer)"
        return f"{given}: {reason}"
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    keep = [line for line in lines if not line.startswith(("full_key:", "object_type=", "reference_type="))]
    return " ".join(keep).split(" Config search path:")[0] or type(exc).__name__


def cli() -> None:
    """``atpid-sweep`` and ``python -m pipelines.sweep``: Hydra's command line, with input it
    cannot compose reported in one line and exit code 2, as atpid's own checks do."""
    problem = composition_error(sys.argv[1:])
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        sys.exit(BAD_INPUT)
    main()


if __name__ == "__main__":
    cli()
