"""Train a height predictor on a design map: ``python -m pipelines.studies.train_predictor data/sweeps/<map>``.

The map is a sweep of decisions over (A, mu, g) for one plant (``+experiment=design_map``,
or the same over another plant's ``plant.*``). The predictor is fitted on its ``h_opt``, then
judged on ``--heldout`` points drawn at random in its domain and labelled by dense scans
(``atpid.learned.labels.dense_label``; cached in ``<map>/heldout.parquet``, reused while the code,
the count and the seed are the same). The file records the plant, the domain, the map's code,
and that held-out error. Use it with ``atpid.HeightPredictor.load(path)``, then
``predictor.predict(A, mu, g)`` or ``atpid.optimise_height(plant, A, settings, predictor=...)``
with ``pca.start="learned"``.

Exit code 0: written; 2: bad input (a folder that is not a one-plant map, a bad argument);
3: a fault (a corrupt table or config, an unwritable ``--out``): one line naming the file,
and nothing already written is lost (the labels are cached as they are made; the predictor
file is renamed into place whole). Ctrl-C: 130.
"""

from __future__ import annotations

import argparse
import errno
import io
import logging
import os
from pathlib import Path

import pandas as pd
from joblib import Parallel, delayed
from joblib.externals.loky import get_reusable_executor
from omegaconf import OmegaConf

import atpid
from atpid.files import write_atomically
from atpid.learned.labels import dense_label, evaluate, heldout_points
from atpid.learned.predictor import AXES, KINDS, HeightPredictor
from pipelines.engine.executors import kill_workers
from pipelines.engine.exits import BadArgument, guarded
from pipelines.engine.provenance import source_hash
from pipelines.engine.store import MERGED, CorruptFile, read_table, this_code_rows

log = logging.getLogger("atpid.train_predictor")

HELDOUT = 200  # held-out points by default (each a dense scan of ~130 CM runs)
HELDOUT_MAX = 20_000  # more is a mistake: ~2 h of dense scans on two cores
LABEL_S = 0.57  # one dense label's cost on one core here, measured: the design map's 2,560 in 12 min on two
SEED = 2026
LABELS = "heldout.parquet"
MAP_LABELS = "map_labels.parquet"  # --labels dense: every node's dense scan


def read_map(sweep_dir: Path):
    """The map's table and its plant; ``ValueError`` when the folder is not a one-plant map
    of decisions at the resonance."""

    table_path, config_path = sweep_dir / MERGED, sweep_dir / ".hydra" / "config.yaml"
    if not table_path.is_file() or not config_path.is_file():
        raise ValueError(f"sweep_dir={str(sweep_dir)!r}: no {MERGED} and .hydra/config.yaml there (a finished sweep)")
    table = read_table(table_path)
    try:
        config = OmegaConf.to_container(OmegaConf.load(config_path), resolve=False)
        if not isinstance(config, dict) or not isinstance(config.get("plant"), dict):
            raise ValueError("no plant section")
    except Exception as exc:  # noqa: BLE001 (yaml and omegaconf each have their own errors)
        raise CorruptFile(
            config_path, f"not the sweep's config ({type(exc).__name__}: {' '.join(str(exc).split())[:120]})"
        ) from None
    given = _given(table)
    # the plant's keys, the frequency and the start, as the rows set them
    values = {k: v for k, v in given.items() if (k.startswith("plant.") and k != "plant.max_height") or k in PLANT_LIKE}
    for key, seen in sorted(values.items()):
        if len(seen) > 1:  # one value for the whole map is that plant's (its config says it)
            raise ValueError(
                f"{key}: the map sweeps it ({', '.join(sorted(seen))}); a predictor is fitted for one plant at its "
                "resonance"
            )
    if config.get("frequency") is not None:
        raise ValueError(f"frequency={config['frequency']!r}: the predictor is for the closed-damper resonance")
    modes = set(table.control_mode)
    if not modes <= {"decision", "model"}:
        raise ValueError(f"control_mode: the map has {sorted(modes)}, a predictor trains on decision or model rows")
    if "start" in table and (table.start.dropna() != "pca").any():
        raise ValueError("pca.start: the map has learned-start rows; train on the PCA's own decisions")
    table, left_out = this_code_rows(table)
    if left_out:
        log.info(f"{sweep_dir}: {left_out} rows of other code versions left out (the predictor trains on this code's)")
    nodes = table[table.status == "ok"].groupby(["amplitude", "grain_mass", "gravity"]).size()
    if (nodes > 1).any() and "source_hash" in table and table.source_hash.nunique() > 1:
        codes = ", ".join(sorted(table.source_hash.unique()))
        raise ValueError(
            f"the map holds rows of {table.source_hash.nunique()} code versions ({codes}) and none of this code's: "
            "sweep it again with this code, or train on a map swept by one code (a fresh name=)"
        )
    if (nodes > 1).any():
        (a, mu, g), n = next((k, v) for k, v in nodes.items() if v > 1)
        swept = sorted(k for k in given if k not in ("amplitude", "grain_mass", "gravity"))
        raise ValueError(
            f"the map has {n} decisions at amplitude={a:g}, grain_mass={mu:g}, gravity={g:g} (it sweeps "
            f"{', '.join(swept) or 'another key'}); train on a map with one decision per node"
        )
    return table, atpid.Plant(**{k: float(v) for k, v in config["plant"].items()})


PLANT_LIKE = ("frequency", "pca.start")  # one value for a whole map, as the plant's keys


def _given(table: pd.DataFrame) -> dict[str, set[str]]:
    """Each key the rows' overrides set, with the values they set it to."""
    given: dict[str, set[str]] = {}
    for overrides in table.get("overrides", pd.Series([], dtype=object)):
        for o in [] if overrides is None else list(overrides):
            key, _, value = str(o).lstrip("+~").partition("=")
            given.setdefault(key, set()).add(value)
    return given


def labels(sweep_dir: Path, predictor, plant, count: int, seed: int, n_jobs: int = 2) -> pd.DataFrame:
    """The held-out points' dense-scan labels, computed once per code, count and seed."""
    points = heldout_points(predictor.domain, count, seed)
    return dense_labels(sweep_dir / LABELS, points, plant, f"{count} held-out points", {"seed": str(seed)}, n_jobs)


def dense_labels(path: Path, points: pd.DataFrame, plant, what: str, key: dict[str, str], n_jobs: int) -> pd.DataFrame:
    """Dense-scan labels of ``points`` (amplitude, grain_mass, gravity), cached in ``path``
    and reused while the code and ``key`` are the same."""
    code = source_hash()
    cached = _cached(path)
    if cached is not None and len(cached) == len(points) and cached.attrs.get("source") == code:
        if all(cached.attrs.get(k) == v for k, v in key.items()):
            return cached
    minutes = len(points) * LABEL_S / max(n_jobs, 1) / 60
    log.info(f"labelling {what} by dense scans on {n_jobs} cores: about {minutes:.1f} min ...")
    jobs = (
        delayed(dense_label)(plant.replace(grain_mass=m, gravity=g), a)
        for a, m, g in zip(points.amplitude, points.grain_mass, points.gravity, strict=True)
    )
    try:
        frame = pd.DataFrame(Parallel(n_jobs=n_jobs)(jobs))
    except BaseException:  # Ctrl-C, SIGTERM: the workers go at once, leaving nothing behind
        kill_workers(get_reusable_executor())
        raise
    get_reusable_executor().shutdown(wait=True)  # joblib keeps its workers for a next call: none comes
    frame.attrs.update(source=code, **key)
    buffer = io.BytesIO()
    frame.to_parquet(buffer)
    write_atomically(path, buffer.getvalue())
    return frame


def map_labels(sweep_dir: Path, table: pd.DataFrame, plant, n_jobs: int = 2) -> pd.DataFrame:
    """The map's nodes labelled by dense scans in place of its decisions: a table to fit on
    (``h_opt`` is the dense scan's best height)."""
    nodes = table[table.status == "ok"][list(AXES)].drop_duplicates().sort_values(list(AXES)).reset_index(drop=True)
    frame = dense_labels(sweep_dir / MAP_LABELS, nodes, plant, f"the map's {len(nodes):,} nodes", {}, n_jobs)
    return frame.assign(h_opt=frame.h_dense, status="ok")


def _cached(path: Path) -> pd.DataFrame | None:
    """The cached labels, or None when there are none or they cannot be read (made again)."""
    if not path.is_file():
        return None
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # noqa: BLE001 (pyarrow has many ways to say "corrupt")
        log.warning(f"{path}: unreadable ({type(exc).__name__}), the held-out labels are made again")
        return None


def train(sweep_dir: Path, kind: str, count: int, seed: int, n_jobs: int = 2, dense: bool = False):
    """Fit (on the map's decisions, or ``dense``: on every node's dense scan), label the
    held-out points, evaluate: the predictor with its held-out record."""

    table, plant = read_map(sweep_dir)
    source = str(table.source_hash.iloc[0]) if "source_hash" in table else ""
    fit_on = map_labels(sweep_dir, table, plant, n_jobs) if dense else table
    predictor = HeightPredictor.fit(fit_on, plant, kind=kind, source=source)
    if count:
        held = labels(sweep_dir, predictor, plant, count, seed, n_jobs)
        predictor.heldout = evaluate(predictor, held, plant, n_jobs=n_jobs)
    return predictor


def check_out(out: Path) -> None:
    """Refuse an ``--out`` that cannot take the file, before any work: a folder or a device
    (bad input), or a folder that cannot be written (a fault)."""
    if out.is_dir():
        raise BadArgument(f"--out={str(out)!r}: a folder; give the predictor file's path (e.g. {out}/predictor.npz)")
    if out.exists() and not out.is_file():
        raise BadArgument(f"--out={str(out)!r}: not a regular file")
    folder = next((p for p in out.absolute().parents if p.exists()), Path("/"))
    if not folder.is_dir():
        raise BadArgument(f"--out={str(out)!r}: {folder} is a file, not a folder")
    if not os.access(folder, os.W_OK):
        raise OSError(errno.EACCES, "cannot be written", str(folder))


@guarded
def main(argv: list[str] | None = None) -> None:

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep_dir", type=Path, help="the design map's folder, data/sweeps/<map>")
    parser.add_argument("--kind", default="pchip", choices=KINDS, help="the model (default: pchip)")
    parser.add_argument(
        "--heldout", type=int, default=HELDOUT, help=f"held-out points, 0 to {HELDOUT_MAX:,} (default {HELDOUT})"
    )
    parser.add_argument("--seed", type=int, default=SEED, help="seed of the held-out points")
    parser.add_argument(
        "--labels",
        default="decisions",
        choices=("decisions", "dense"),
        help="fit on the map's decisions (default) or on a dense scan of every node (~0.6 s a node on a core)",
    )
    parser.add_argument("--out", type=Path, help="the predictor file (default: <map>/predictor.npz)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if not 0 <= args.heldout <= HELDOUT_MAX:
        raise BadArgument(f"--heldout={args.heldout}: must be in [0, {HELDOUT_MAX:,}] (each point is a dense scan)")
    if not args.sweep_dir.is_dir():
        raise BadArgument(f"sweep_dir={str(args.sweep_dir)!r}: no such folder")
    out = args.out or args.sweep_dir / "predictor.npz"
    check_out(out)
    if args.labels == "dense":
        log.info("--labels dense: every node of the map is labelled by a dense scan (cached in the map's folder)")
    predictor = train(args.sweep_dir, args.kind, args.heldout, args.seed, dense=args.labels == "dense")
    out = predictor.save(out)
    size = out.stat().st_size / 1024
    log.info(f"predictor ({predictor.kind}) written to {out} ({size:.0f} kB), domain {predictor.domain}")
    if predictor.heldout is not None:
        s = predictor.recorded
        log.info(
            f"held-out ({s['points']} points, dense scans): median error {s['median_error_pct']:.2f} %, "
            f"95th percentile {s['p95_error_pct']:.2f} %, robust response within 3 % of the best at "
            f"{100 * s['within_3pct_response']:.0f} % of the points"
        )


if __name__ == "__main__":
    main()
