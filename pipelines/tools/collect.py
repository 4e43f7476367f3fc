"""Merge a sweep's rows into one table: ``python -m pipelines.tools.collect data/sweeps/NAME``.

A sweep merges by itself when its points are done; run this by hand after an interrupted
sweep, or to see what a sweep still running elsewhere has written (points already done are
skipped when the sweep is re-run). ``--migrate`` converts a folder of the old layout (a folder
per point) to the batched one. Exit code 0: the table holds every row the folder has; 3: it
does not (a batch was corrupt and was moved aside; each is named); 2: bad input.

``--list`` answers "what have I run?": each sweep under ``data/sweeps/`` (or the folder
given) with its points done of all, failed and stale rows, the code that computed them, its
size and its last change. It reads the merged tables and writes nothing.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import pandas as pd

from pipelines.engine.exits import COMPLETE, INCOMPLETE, BadArgument, guarded
from pipelines.engine.provenance import source_hash
from pipelines.engine.store import MERGED, CorruptFile, merge, migrate, old_layout, read_table

log = logging.getLogger("atpid.collect")


SWEEPS = Path("data") / "sweeps"


def listing(root: Path) -> pd.DataFrame:
    """One row per sweep folder under ``root``: points, done, failed, stale, the code that
    computed them (``source_hash``, '(this code)' where it is the installed code's), size and
    last change. Read-only: a folder without a merged table says so."""

    here = source_hash()
    rows = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        files = [f for f in folder.rglob("*") if f.is_file()]
        entry = {
            "sweep": folder.name,
            "size_mb": round(sum(f.stat().st_size for f in files) / 1e6, 2),
            "changed": pd.Timestamp(max((f.stat().st_mtime for f in files), default=folder.stat().st_mtime), unit="s")
            .tz_localize("UTC")
            .floor("s"),
        }
        empty = {"points": None, "done": None, "failed": None, "stale": None}
        if not (folder / MERGED).is_file():
            rows.append({**entry, **empty, "code": "no merged table (atpid-collect it)"})
            continue
        try:
            table = read_table(folder / MERGED)
        except CorruptFile:
            rows.append({**entry, **empty, "code": "unreadable table (atpid-collect it)"})
            continue
        stale = table["stale"].fillna(False).astype(bool) if "stale" in table else pd.Series(False, index=table.index)
        ok = table.status == "ok"
        codes = sorted(set(table.get("source_hash", pd.Series(dtype=str)).dropna()))
        code = ", ".join(c[:8] + (" (this code)" if c == here else "") for c in codes) or "unknown"
        rows.append(
            {
                **entry,
                "points": len(table),
                "done": int((ok & ~stale).sum()),
                "failed": int((table.status == "failed").sum()),
                "stale": int(stale.sum()),
                "code": code,
            }
        )
    columns = ["sweep", "points", "done", "failed", "stale", "code", "size_mb", "changed"]
    return pd.DataFrame(rows, columns=columns)


@guarded
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep_dir", type=Path, nargs="?", help="a sweep's folder (with --list: the sweeps' root)")
    parser.add_argument("--migrate", action="store_true", help="convert a folder of the old layout first")
    parser.add_argument("--list", action="store_true", help="list the sweeps under data/sweeps/ and what they hold")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.list:
        root = args.sweep_dir or SWEEPS
        if not root.is_dir():
            raise BadArgument(f"sweep_dir={str(root)!r}: no such folder (sweeps go to {SWEEPS}/)")
        table = listing(root)
        print(table.to_string(index=False) if len(table) else f"no sweeps under {root}")
        return COMPLETE
    if args.sweep_dir is None:
        raise BadArgument("sweep_dir: give a sweep's folder (data/sweeps/<name>), or --list")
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
