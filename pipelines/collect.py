"""Merge a sweep's job results into one table: ``python -m pipelines.collect data/sweeps/NAME``.

A multirun merges by itself when its jobs are done (the sweeper, ``hydra_plugins.atpid_sweeper``);
run this by hand after an interrupted sweep, or re-run the sweep (points already done are
skipped). Exit code 0: the table holds every point; 3: it does not (a job file was corrupt and
was moved aside, or points are missing; each is named); 2: bad input.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Collection
from pathlib import Path

from .results import merge

log = logging.getLogger("atpid.collect")

INCOMPLETE = 3  # exit code of a sweep or a merge whose table lacks points


def report_merged(sweep_dir: Path, expected: Collection[str] = ()) -> bool:
    """Merge, say where the table is and what is missing from it; True when it is complete.

    ``expected`` are the config hashes of the points the sweep asked for (empty: whatever the
    folder holds counts as complete, unless a file was corrupt)."""
    merged = merge(sweep_dir)
    for problem in merged.corrupt:
        log.error(f"corrupt job file, moved aside (the next run recomputes it): {problem}")
    if merged.path is None:
        log.error(f"no job results under {sweep_dir}")
        return False
    have = set(merged.rows.config_hash)
    missing = [h for h in expected if h not in have]
    if missing:
        log.error(f"{len(missing)} of {len(expected)} points have no row in {merged.path} (re-run the sweep to resume)")
    log.info(f"results: {merged.path}  (pandas.read_parquet('{merged.path}'))")
    return not merged.corrupt and not missing


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep_dir", type=Path)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if not args.sweep_dir.is_dir():
        parser.error(f"sweep_dir={str(args.sweep_dir)!r}: no such folder")
    sys.exit(0 if report_merged(args.sweep_dir) else INCOMPLETE)


if __name__ == "__main__":
    main()
