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
from collections.abc import Mapping
from pathlib import Path

import pandas as pd

from .results import MISSING_JOB, merge, missing_rows

log = logging.getLogger("atpid.collect")

INCOMPLETE = 3  # exit code of a sweep or a merge whose table lacks points


def report_merged(sweep_dir: Path, expected: Mapping[str, dict] | None = None, cause: str | None = None) -> bool:
    """Merge, say where the table is and what is missing from it; True when it is complete.

    ``expected`` maps the config hashes of the points the sweep asked for to their parameters
    (None: whatever the folder holds counts, unless a file was corrupt). A point without a row
    (its worker died, its job raised) gets a ``failed`` row in the merged table with ``cause``,
    and none on disk in its folder, so that a re-run of the sweep computes it."""
    merged = merge(sweep_dir, missing_rows(expected or {}, cause))
    for problem in merged.corrupt:
        log.error(f"corrupt job file, moved aside (the next run recomputes it): {problem}")
    if merged.path is None:
        log.error(f"no job results under {sweep_dir}")
        return False
    missing = int((merged.rows.get("job", pd.Series(dtype=object)) == MISSING_JOB).sum())
    if missing:
        log.error(
            f"{missing} of {len(expected)} points have no job row ({cause or 'no cause known'}); "
            f"they are failed rows in {merged.path}: re-run the sweep to compute them"
        )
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
