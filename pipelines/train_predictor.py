"""Train a height predictor on a design map: ``python -m pipelines.train_predictor data/sweeps/<map>``.

The map is a sweep of decisions over (A, mu, g) for one plant (``+experiment=design_map``,
or the same over another plant's ``plant.*``). The predictor is fitted on its ``h_opt``, then
judged on ``--heldout`` points drawn at random in its domain and labelled by dense scans
(``atpid.predictor.dense_label``; cached in ``<map>/heldout.parquet``, reused while the code,
the count and the seed are the same). The file records the plant, the domain, the map's code,
and that held-out error. Use it with ``atpid.HeightPredictor.load(path)``, then
``predictor.predict(A, mu, g)`` or ``atpid.optimise_height(plant, A, settings, predictor=...)``
with ``pca.start="learned"``.

Exit code 0: written; 2: bad input (a folder that is not a one-plant map).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import pandas as pd
from omegaconf import OmegaConf

log = logging.getLogger("atpid.train_predictor")

HELDOUT = 200  # held-out points by default (each a dense scan of ~130 CM runs)
SEED = 2026
LABELS = "heldout.parquet"


def read_map(sweep_dir: Path):
    """The map's table and its plant; ``ValueError`` when the folder is not a one-plant map
    of decisions at the resonance."""
    import atpid
    from pipelines.results import MERGED, read_table

    table_path, config_path = sweep_dir / MERGED, sweep_dir / ".hydra" / "config.yaml"
    if not table_path.is_file() or not config_path.is_file():
        raise ValueError(f"sweep_dir={str(sweep_dir)!r}: no {MERGED} and .hydra/config.yaml there (a finished sweep)")
    table = read_table(table_path)
    config = OmegaConf.to_container(OmegaConf.load(config_path), resolve=False)
    values: dict[str, set[str]] = {}  # the plant's keys, the frequency and the start, as the rows set them
    for overrides in table.get("overrides", pd.Series([], dtype=object)):
        for o in [] if overrides is None else list(overrides):
            key, _, value = str(o).lstrip("+").partition("=")
            if (key.startswith("plant.") and key != "plant.max_height") or key in ("frequency", "pca.start"):
                values.setdefault(key, set()).add(value)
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
    return table, atpid.Plant(**{k: float(v) for k, v in config["plant"].items()})


def labels(sweep_dir: Path, predictor, plant, count: int, seed: int, n_jobs: int = 2) -> pd.DataFrame:
    """The held-out points' dense-scan labels, computed once per code, count and seed."""
    from joblib import Parallel, delayed

    from atpid.predictor import dense_label, heldout_points
    from pipelines.results import source_hash

    path = sweep_dir / LABELS
    code = source_hash()
    if path.is_file():
        cached = pd.read_parquet(path)
        if len(cached) == count and cached.attrs.get("seed") == str(seed) and cached.attrs.get("source") == code:
            return cached
    points = heldout_points(predictor.domain, count, seed)
    log.info(f"labelling {count} held-out points by dense scans on {n_jobs} cores ...")
    jobs = (
        delayed(dense_label)(plant.replace(grain_mass=m, gravity=g), a)
        for a, m, g in zip(points.amplitude, points.grain_mass, points.gravity, strict=True)
    )
    try:
        frame = pd.DataFrame(Parallel(n_jobs=n_jobs)(jobs))
    finally:  # joblib keeps its worker processes for the next call: none comes
        from joblib.externals.loky import get_reusable_executor

        get_reusable_executor().shutdown(wait=True)
    frame.attrs.update(seed=str(seed), source=code)
    frame.to_parquet(path)
    return frame


def train(sweep_dir: Path, kind: str, count: int, seed: int, n_jobs: int = 2):
    """Fit, label the held-out points, evaluate: the predictor with its held-out record."""
    from atpid.predictor import HeightPredictor, evaluate

    table, plant = read_map(sweep_dir)
    source = str(table.source_hash.iloc[0]) if "source_hash" in table else ""
    predictor = HeightPredictor.fit(table, plant, kind=kind, source=source)
    if count:
        held = labels(sweep_dir, predictor, plant, count, seed, n_jobs)
        predictor.heldout = evaluate(predictor, held, plant, n_jobs=n_jobs)
    return predictor


def main(argv: list[str] | None = None) -> None:
    from atpid.predictor import KINDS

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep_dir", type=Path, help="the design map's folder, data/sweeps/<map>")
    parser.add_argument("--kind", default="interpolation", choices=KINDS, help="the model (default: interpolation)")
    parser.add_argument("--heldout", type=int, default=HELDOUT, help=f"held-out points (default {HELDOUT}; 0: none)")
    parser.add_argument("--seed", type=int, default=SEED, help="seed of the held-out points")
    parser.add_argument("--out", type=Path, help="the predictor file (default: <map>/predictor.npz)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.heldout < 0:
        parser.error(f"--heldout={args.heldout}: must be >= 0")
    try:
        predictor = train(args.sweep_dir, args.kind, args.heldout, args.seed)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    out = predictor.save(args.out or args.sweep_dir / "predictor.npz")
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
