"""Merge a sweep's rows into one table: ``python -m pipelines.collect data/sweeps/NAME``.

A sweep merges by itself when its points are done; run this by hand after an interrupted
sweep, or to see what a sweep still running elsewhere has written (points already done are
skipped when the sweep is re-run). ``--migrate`` converts a folder of the old layout (a folder
per point) to the batched one. Exit code 0: the table holds every row the folder has; 3: it
does not (a batch was corrupt and was moved aside; each is named); 2: bad input.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from .cli import COMPLETE, INCOMPLETE, BadArgument, guarded
from .store import merge, migrate, old_layout

log = logging.getLogger("atpid.collect")


@guarded
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--migrate", action="store_true", help="convert a folder of the old layout first")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if not args.sweep_dir.is_dir():
        raise BadArgument(f"sweep_dir={str(args.sweep_dir)!r}: no such folder")
    aside: list[str] = []
    if old_layout(args.sweep_dir):
        if not args.migrate:
            raise BadArgument(old_layout(args.sweep_dir))
        migrated, aside = migrate(args.sweep_dir)
        for problem in aside:
            log.error(f"not migrated, moved aside (its point is recomputed by the next run): {problem}")
        log.info(f"migrated {migrated} points to the batched layout")
    merged = merge(args.sweep_dir)
    for problem in merged.corrupt:
        log.error(f"corrupt batch moved to corrupt/ (the next run of the sweep recomputes it): {problem}")
    if merged.path is None:
        log.error(f"nothing to merge under {args.sweep_dir}: no point has a row yet")
        return INCOMPLETE
    log.info(f"results: {merged.path}  (pandas.read_parquet('{merged.path}'), {len(merged.rows)} rows)")
    return INCOMPLETE if merged.corrupt or aside else COMPLETE


if __name__ == "__main__":
    main()
