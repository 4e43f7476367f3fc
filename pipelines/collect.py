"""Merge a sweep's job results into one table: ``python -m pipelines.collect data/sweeps/NAME``.

Run automatically at the end of every multirun (the ``MergeResults`` callback); run it by hand
after an interrupted sweep, or re-run the sweep (points already done are skipped).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from .results import merge

log = logging.getLogger(__name__)


def report_merged(sweep_dir: Path) -> None:
    out = merge(sweep_dir)
    if out is None:
        log.warning(f"no job results under {sweep_dir}")
        return
    log.info(f"results: {out}  (pandas.read_parquet('{out}'))")


class MergeResults(Callback):
    """Hydra callback: merge the results table when a multirun ends."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        report_merged(Path(config.hydra.sweep.dir))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("sweep_dir", type=Path)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if not args.sweep_dir.is_dir():
        parser.error(f"sweep_dir={str(args.sweep_dir)!r}: no such folder")
    report_merged(args.sweep_dir)


if __name__ == "__main__":
    main()
