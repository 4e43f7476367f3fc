"""Reading sweeps for the report: their tables, their points' traces, and which figures each
sweep feeds (the ``figures`` tag of its config)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from atpid.operating_point import ControlMode
from pipelines.engine.config import DEFAULT_FIGURES
from pipelines.engine.exits import BadArgument
from pipelines.engine.store import MERGED, CorruptFile, read_table, read_trace, this_code_rows

# the control modes whose rows hold a model-based decision (h_opt, efficiency, the loop's outcome)
DECIDING = tuple(mode.value for mode in ControlMode if mode.decides)


def figure_tags(sweep_dir: Path) -> tuple[str, ...]:
    """The figures a sweep feeds: its config's ``figures`` (an experiment's YAML sets them),
    the default ones for a sweep whose config is not beside its table."""
    config = sweep_dir / ".hydra" / "config.yaml"
    if not config.is_file():
        return DEFAULT_FIGURES
    try:
        tags = OmegaConf.load(config).get("figures", DEFAULT_FIGURES)
    except Exception:  # noqa: BLE001 (a config that cannot be read: the figures every sweep feeds)
        return DEFAULT_FIGURES
    return tuple(tags)


def load(sweep_dirs: list[Path]) -> pd.DataFrame:
    """The sweeps' tables in one frame, with each row's ``sweep``, ``sweep_dir`` and the
    ``figures`` its sweep feeds (comma-separated)."""
    frames = []
    for d in sweep_dirs:
        path = d / MERGED if d.is_dir() else d
        if not d.exists():
            raise BadArgument(f"sweep_dir={str(d)!r}: no such folder (a sweep's is data/sweeps/<name>)")
        if not path.exists():
            raise BadArgument(f"sweep_dir={str(d)!r}: no {MERGED} there (run python -m pipelines.tools.collect {d})")
        try:
            frame = read_table(path)
        except CorruptFile as exc:
            raise CorruptFile(path, f"{exc.reason} (re-merge: python -m pipelines.tools.collect {d})") from None
        frame = _this_code(frame, path.parent)
        frame["sweep"] = path.parent.name
        frame["sweep_dir"] = str(path.parent)
        frame["figures"] = ",".join(figure_tags(path.parent))
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def _this_code(frame: pd.DataFrame, sweep_dir: Path) -> pd.DataFrame:
    """The report is of this code's rows (``store.this_code_rows``); a note names the rest."""
    frame, left_out = this_code_rows(frame)
    if left_out:
        print(
            f"note: {sweep_dir}: {left_out} rows of other code versions left out (the report is of this code's)",
            file=sys.stderr,
        )
    return frame


def tagged(data: pd.DataFrame, tag: str) -> pd.DataFrame:
    """The rows of the sweeps that feed the figures ``tag``."""
    if "figures" not in data:
        return data if tag in DEFAULT_FIGURES else data.iloc[:0]
    return data[data.figures.str.split(",").apply(lambda tags: tag in tags)]


def untagged(data: pd.DataFrame, tag: str) -> pd.DataFrame:
    """The rows of the sweeps that do not feed the figures ``tag``."""
    return data[~data.index.isin(tagged(data, tag).index)]


def trace(row: pd.Series, name: str) -> pd.DataFrame | None:
    """A point's trace table (``traces/<name>/``, its rows of the point), None when it has none."""
    try:
        return read_trace(Path(row.sweep_dir), name, row.point)
    except CorruptFile as exc:
        print(f"warning: figure drawn without a trace that cannot be read: {exc}", file=sys.stderr)
        return None


def nearest(data: pd.DataFrame, **where) -> pd.Series | None:
    """The first row with these values (floats compared with a tolerance)."""
    sel = np.ones(len(data), bool)
    for key, value in where.items():
        column = data[key]
        sel &= np.isclose(column.to_numpy(float), value) if isinstance(value, float) else (column == value).to_numpy()
    rows = data[sel]
    return None if rows.empty else rows.iloc[0]


def paper_mode(data: pd.DataFrame) -> pd.Series:
    """Rows searched with the paper's precise tuning (``tuning=paper``), not the default search."""
    return data["search"].eq("paper").fillna(False) if "search" in data else pd.Series(False, index=data.index)
