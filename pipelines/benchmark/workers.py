"""Section "sweep": the small sweeps on one and two workers, and the machine's own two-core ceiling."""

from __future__ import annotations

import multiprocessing
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

import atpid
from pipelines.benchmark import section, table

# --- sweeps on two cores -----------------------------------------------------------------

SWEEP_POINTS = ["grain_mass=0.1,0.2,0.3", "amplitude=0.01,0.02,0.05,0.09"]  # 12 points
SWEEP_SIZES = {  # label -> (extra overrides, repeats): the long jobs are repeated less, for time
    "default jobs (15 s closed loop per point)": ([], 3),
    "long jobs (10 min closed loop per point)": (["control.duration=600"], 2),
}


def _sweep(n_jobs: int, out: Path, extra: list[str]) -> tuple[float, float, float]:
    """Whole-command wall time, the span of the batches' writes, and the sum of the points'
    own wall times (which grows when two workers slow each other down)."""
    start = time.perf_counter()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pipelines.sweep",
            *SWEEP_POINTS,
            *extra,
            f"hydra.launcher.n_jobs={n_jobs}",
            f"name={out.name}",
            "control.compute_delay=0.02",
            "-m",
        ],
        cwd=out.parent,
        check=True,
        capture_output=True,
    )
    wall = time.perf_counter() - start

    rows = pd.read_parquet(out.parent / "data" / "sweeps" / out.name / "results.parquet")
    end = pd.to_datetime(rows.finished)
    begin = end - pd.to_timedelta(rows.wall_s, unit="s")
    return wall, (end.max() - begin.min()).total_seconds(), float(rows.wall_s.sum())


def _busy(_=None) -> float:
    plant = atpid.Plant()
    start = time.perf_counter()
    for _ in range(300):
        atpid.simulate(plant, 0.02, 0.3922, 5.0)
    return time.perf_counter() - start


def machine_ceiling() -> float:
    """Speed-up of two identical CPU-bound processes over running them one after the other:
    what two cores give on this machine at this moment."""

    _busy()
    with multiprocessing.get_context("fork").Pool(2) as pool:
        pool.map(_busy, [0, 0])
        ratios = []
        for _ in range(3):
            start = time.perf_counter()
            _busy(), _busy()
            serial = time.perf_counter() - start
            start = time.perf_counter()
            pool.map(_busy, [0, 0])
            ratios.append(serial / (time.perf_counter() - start))
    return statistics.median(ratios)


@section("sweep")
def bench_sweep(args) -> str:

    ceiling_before = machine_ceiling()
    rows, speedups = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for label, (extra, repeats) in SWEEP_SIZES.items():
            repeats = 1 if args.quick else repeats
            runs = {1: [], 2: []}
            for r in range(repeats):
                for n in (1, 2):  # interleaved, so that load on the shared machine hits both alike
                    runs[n].append(_sweep(n, Path(tmp) / f"w{len(rows)}n{n}r{r}", extra))
            wall, busy = ({n: statistics.median(m[i] for m in v) for n, v in runs.items()} for i in (0, 2))
            for n in (1, 2):
                rows.append([label, n, f"{wall[n]:.2f}", f"{busy[n]:.2f}", repeats])
            outside = wall[1] - busy[1]  # Python and Hydra start-up, checking, writing, merging
            speedups.append(
                f"{label}: whole command **{wall[1] / wall[2]:.2f}×**; the points' own computation took "
                f"{100 * (busy[2] / busy[1] - 1):+.1f} % in all with two workers; at most "
                f"{wall[1] / (outside + busy[1] / 2):.2f}× were possible "
                f"(its {outside:.1f} s outside the points stay serial)"
            )
    return (
        "## Sweeps on both cores (issue: Hydra sweeps)\n\n"
        f"The 12-point sweep `{' '.join(SWEEP_POINTS)}` (control_mode=model: the decision, then the closed loop "
        "that applies it and its closed-damper reference, per point) with `hydra.launcher.n_jobs` 1 and 2. With 1 "
        "the points run in the sweep's own process; with 2 the sweep computes the first point itself and starts "
        "the two worker processes only where the rest of the work outweighs their start-up (~3 s): the 15 s "
        "points stay in the sweep's process, the 10 min ones go to the workers. The whole command includes "
        "starting Python and Hydra, checking every point, writing and merging.\n\n"
        + table(["sweep", "workers", "median wall s", "sum of the points' wall_s", "repeats"], rows)
        + "\n\nSpeed-up with 2 workers:\n\n"
        + "\n".join(f"- {s}" for s in speedups)
        + "\n- the machine's own ceiling, two identical CPU-bound processes against one after the other: "
        + f"{ceiling_before:.2f}× before the sweeps, {machine_ceiling():.2f}× after (the host is shared)\n"
    )
