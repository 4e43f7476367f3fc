"""Hydra sweeper plugin of atpid (Hydra finds sweepers only in the hydra_plugins package).

Hydra's basic sweeper, with every point's values checked before the first job starts.

Why a private import: Hydra 1.3 exposes the sweeper interface (``hydra.plugins.sweeper.Sweeper``)
but not its basic implementation, which expands the override grammar (ranges, choices, globs)
into batches. Subclassing ``BasicSweeper`` from ``hydra._internal`` keeps that expansion
Hydra's own; re-implementing it on the public interface would copy ~150 lines of Hydra. The
risk is bounded by the pin ``hydra-core>=1.3.2,<1.4`` in pyproject.toml, and
``tests/pipelines/test_sweep.py`` exercises the sweeper on every run.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

log = logging.getLogger("atpid.sweep")
SWEEP_PID = "ATPID_SWEEP_PID"
RETRIES = 1  # a worker killed once (the OOM killer, a signal) costs its points one more run, not the sweep


class ValidatingSweeper(BasicSweeper):
    # Exit codes: 0 the table holds every point; 2 bad input (nothing ran); 3 the table lacks
    # points (a job died or a file was corrupt; re-running the sweep resumes).
    """Checks every point of the sweep, as composed config and against atpid's range checks,
    so that a bad value anywhere stops the sweep before any simulation.

    This replaces Hydra's own check, which composes each point from scratch (~0.1 s a point):
    points that differ from an already composed one only in plain ``key=value`` overrides are
    checked by setting those values on a copy of it, where the typed schema still rejects
    unknown keys and wrong types. Config-group choices, additions and deletions are composed.
    """

    def sweep(self, arguments: list[str]) -> Any:
        """Hydra's sweep, then the merge, always, and an exit code that says whether the table
        is complete. A job that raised, or a worker that died (joblib then stops every job in
        flight), does not lose the other rows: the sweep runs once more, skipping the points
        done, and whatever still has no row is a ``failed`` row naming the cause."""
        from pipelines.collect import INCOMPLETE, report_merged

        self.expected: dict[str, dict] = {}  # config hash -> the point's parameters
        # the workers on this machine watch it (pipelines.sweep.watch_sweep); a cluster's do not
        os.environ[SWEEP_PID] = f"{os.getpid()}@{socket.gethostname()}"
        returns, failure = None, None
        for attempt in range(1 + RETRIES):
            self.batch_index = 0  # Hydra's batch cursor: a retry walks the points again
            try:
                returns, failure = super().sweep(arguments), None
                break
            except Exception as exc:  # a job raised, or the launcher lost a worker (and its jobs with it)
                failure = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
                again = "; running the points without a row once more" if attempt < RETRIES else ""
                log.error(f"the sweep did not finish: {failure}{again}")
        complete = report_merged(Path(self.config.hydra.sweep.dir), self.expected, cause=failure)
        if failure is not None or not complete:
            sys.exit(INCOMPLETE)
        return returns

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        """Bad input or a missing launcher backend: one line on stderr and exit 2, before any
        job, as a single run does (Hydra would print its traceback and exit 1)."""
        try:
            self._check_launcher()
            self._check_points(batch)
        except (HydraException, OmegaConfBaseException, ValueError) as exc:
            print(f"error: {' '.join(str(exc).split()) or type(exc).__name__}", file=sys.stderr)
            sys.exit(2)
        # every point is valid: compile once here, before the launcher fans the jobs out
        from pipelines.warmup import compile_kernels

        compile_kernels()

    def _check_launcher(self) -> None:
        launcher = self.config.hydra.launcher
        if "SlurmLauncher" in str(launcher.get("_target_", "")) and shutil.which("srun") is None:
            raise ValueError(
                "hydra/launcher=slurm: no SLURM on this machine (srun not found); run from a cluster's "
                "login node, or use hydra/launcher=local (the same path on this machine)"
            )
        n_jobs = launcher.get("n_jobs")
        if n_jobs is not None and (not isinstance(n_jobs, int) or n_jobs == 0 or n_jobs < -1):
            raise ValueError(f"hydra.launcher.n_jobs={n_jobs!r}: must be a positive integer (or -1: every core)")

    def _check_points(self, batch: Sequence[Sequence[str]]) -> None:
        from pipelines.config import to_point
        from pipelines.results import config_hash, swept_columns

        loader = self.hydra_context.config_loader
        parser = OverridesParser.create(config_loader=loader)
        composed = {}  # structural overrides and plain keys -> a composed point
        for overrides in batch:
            parsed = parser.parse_overrides(list(overrides))
            plain = [
                o
                for o in parsed
                if not (o.is_add() or o.is_delete() or o.is_force_add() or "/" in o.key_or_group)
                and not loader.repository.group_exists(o.key_or_group)
            ]
            structural = tuple(o.input_line for o in parsed if o not in plain)
            key = (structural, tuple(o.key_or_group for o in plain))
            where = f"invalid sweep point [{' '.join(overrides)}]"
            if key not in composed:
                try:
                    composed[key] = cfg = loader.load_sweep_config(
                        master_config=self.config, sweep_overrides=list(overrides)
                    )
                except (HydraException, OmegaConfBaseException) as exc:
                    raise HydraException(f"{where}: {exc}") from None
            else:
                cfg = composed[key].copy()
                for o in plain:
                    try:
                        OmegaConf.update(cfg, o.key_or_group, o.value(), merge=False)
                    except OmegaConfBaseException as exc:
                        raise HydraException(f"{where}: {o.key_or_group}={o.value()!r}: {exc}") from None
            try:
                point = to_point(cfg)
            except ValueError as exc:
                raise HydraException(f"{where}: {exc}") from None
            job = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
            # the point's row, as its job will key it; its parameters, for a row if the job dies
            self.expected[config_hash(job)] = {
                **swept_columns(job, list(overrides)),
                **point.parameters(point.validate()),
            }
