"""One job = one operating point; with -m, a sweep of them.

    python -m pipelines.sweep grain_mass=0.1,0.2,0.3 -m
    python -m pipelines.sweep +experiment=amplitude_sensitivity -m
    python -m pipelines.sweep control_mode=fixed height=0.39        # a single run

The command line: its overrides are checked as they are parsed (``pipelines.engine.arguments``),
then Hydra composes the config once. A sweep (``-m``) goes to atpid's sweeper, which hands it to
the engine (``pipelines.engine.run``: every point checked, those not done computed in chunks,
merged into ``data/sweeps/<name>/results.parquet``). A single run is checked by ``CheckRun``
before Hydra makes its folder, then computed here into ``data/runs/<name>/``. Exit codes
(``pipelines.engine.exits``): 0 the table holds every point, each ok; 2 bad input (nothing
ran); 3 some point has no row (each is named; a re-run computes them); 4 another live sweep
still holds some points; 5 the table is whole but some rows failed (their causes, grouped);
130 interrupted by Ctrl-C, 143 by SIGTERM (what was done is merged; a second signal during
that clean-up stops it at once, losing nothing written).
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import HydraException
from hydra.experimental.callback import Callback
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

from pipelines.engine.arguments import check_arguments, hydra_reason
from pipelines.engine.config import register, unread
from pipelines.engine.exits import BAD_INPUT, one_line
from pipelines.engine.lifecycle import Terminated, exit_code, terminable
from pipelines.engine.plan import single_point
from pipelines.engine.point import PlannedPoint
from pipelines.engine.progress import Progress
from pipelines.engine.run import signal_name, verdict
from pipelines.engine.store import done_points, load, merge
from pipelines.engine.warmup import compile_kernels
from pipelines.engine.worker import run_chunk

log = logging.getLogger("atpid.sweep")

register()

_checked: list[PlannedPoint] = []  # the single run's point, as CheckRun checked it


class CheckRun(Callback):
    """Hydra's callback before a single run's folder is made (``hydra.callbacks`` in
    ``conf/config.yaml``): the run's point built and checked from the composed config, so that
    bad input leaves nothing behind; ``main`` then runs this very point. A refusal is said in
    one line and ends the process (Hydra would turn an exception here into a warning)."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        try:
            _checked[:] = [checked_run(config)]
        except ValueError as exc:
            print(f"error: {one_line(exc)}", file=sys.stderr)
            sys.exit(BAD_INPUT)


def checked_run(config: DictConfig) -> PlannedPoint:
    """A single run's point from Hydra's composed config (``hydra`` node included), checked."""
    params = config.hydra.sweeper.get("params")
    if params:
        given = " ".join(o for o in config.hydra.overrides.task if "experiment" in o)
        raise ValueError(
            f"{given}: the experiment is a sweep (over {', '.join(params)}); run it with -m, or set its keys "
            "yourself for a single run"
        )
    overrides = list(config.hydra.overrides.task)
    return single_point(config, overrides, list(config.hydra.job.config.override_dirname.exclude_keys))


@hydra.main(config_path="pkg://pipelines.conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """A single run: the one point, computed here into ``data/runs/<name>/`` (the same layout
    as a sweep's folder). A sweep (``-m``) does not come here: the sweeper runs its points."""
    hydra_cfg = HydraConfig.get()
    root = Path(hydra_cfg.runtime.output_dir)
    if root.is_relative_to(Path.cwd()):
        root = root.relative_to(Path.cwd())
    point = _checked.pop() if _checked else single_point(cfg, list(hydra_cfg.overrides.task), [])
    for warning in unread(point.spec, single=True):
        log.warning(warning)
    with terminable():
        try:
            compile_kernels()
            stored = load(root)
            if point.key in done_points(stored.rows, point.config["resume"]):
                log.info(f"{point.job}: done already, skipped")
            else:
                with Progress(1) as progress:
                    run_chunk(root, [point], progress.landed, progress.tick)
        except (KeyboardInterrupt, Terminated) as exc:
            log.error(f"interrupted ({signal_name(exc)}): {point.job} has no row; re-run the same command")
            sys.exit(exit_code(exc))
    merged = merge(root, {point.key: {"job": point.job, **point.parameters}})
    row = merged.rows.iloc[0]
    log.info(f"{point.job}: {row.status} {row.message if isinstance(row.message, str) else ''}".strip())
    log.info(f"output: {root} (the row: {merged.path}, traces: {root / 'traces'})")
    sys.exit(verdict(root, merged, [point], False, None))


def cli() -> None:
    """``atpid-sweep`` and ``python -m pipelines.sweep``: Hydra's command line, with input it
    cannot parse or compose reported in one line and exit code 2, as atpid's own checks are."""
    # Hydra's parser takes its flags before the overrides only ("a -m b" is "unrecognized
    # arguments: b"): -m goes first, wherever it was written
    flags = [a for a in sys.argv[1:] if a in ("-m", "--multirun")]
    sys.argv[1:] = flags + [a for a in sys.argv[1:] if a not in flags]
    problem = check_arguments(sys.argv[1:])
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        sys.exit(BAD_INPUT)
    # Hydra then raises what it cannot compose, in place of printing it in several lines (one
    # who set HYDRA_FULL_ERROR=1 gets Hydra's traceback, as asked)
    debugging = os.environ.get("HYDRA_FULL_ERROR") == "1"
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        main()
    except (HydraException, OmegaConfBaseException, OverflowError) as exc:  # OverflowError: past a float
        if debugging:
            raise
        print(f"error: {hydra_reason(exc)}", file=sys.stderr)
        sys.exit(BAD_INPUT)


if __name__ == "__main__":
    cli()
