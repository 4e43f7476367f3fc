"""Section "lifecycle": the sweep's launchers side by side on the same points, whole commands.

- The 1000-point map at the defaults (40 amplitudes x 25 masses, each point a decision and a
  15 s closed loop) on joblib's two workers, submitit's local executor and a real single-node
  SLURM cluster on this host (``tests/slurm/cluster.sh``, started here and stopped after; the
  SLURM row is left out, with the reason, where the daemons cannot start).
- Four long closed loops (``control.duration=3000``, ~15 s a point here) on one worker, on two
  with the workers started while the first point runs (the default), and on two started at once
  (``fan_out=always``): that no core waits for the first point, and that no worker is replaced
  (loky's "A worker stopped while some jobs were given" is counted in every run's output).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import tempfile
from pathlib import Path

import pandas as pd

from pipelines.benchmark import REPORT, section, table
from pipelines.benchmark.scale import MAP, Run, say
from pipelines.engine import schema

# timing, and the git revision (provenance: "-dirty" while the working tree has edits)
TIMING = [*schema.TIMING, "revision"]
CLUSTER = REPORT.parents[1] / "tests" / "slurm" / "cluster.sh"
LONG = ["grain_mass=0.1,0.15,0.2,0.25", "control.duration=3000", "control.compute_delay=0.02"]
REPLACED = "A worker stopped while some jobs were given"


def same(a, b) -> str:
    """'True' where the tables agree but for the timing columns, else what differs: the
    columns only one has, and per column the rows whose values differ (NaN equal to NaN)."""
    order = ["job", "point"]
    a, b = (t.sort_values(order).reset_index(drop=True) for t in (a, b))
    only = sorted(set(a.columns) ^ set(b.columns))
    if len(a) != len(b) or not a.point.equals(b.point):
        return f"False: other points ({len(a)} against {len(b)} rows)"
    differ = []
    for column in (c for c in a.columns if c in b.columns and c not in TIMING):
        # by repr: a float's is exact, and NaN, None and pd.NA each read the same on both sides
        rows = sum(repr(x) != repr(y) for x, y in zip(a[column].astype(object), b[column].astype(object), strict=True))
        if rows:
            differ.append(f"{column} ({rows} rows)")
    if not only and not differ:
        return "True"
    return "False: " + "; ".join([*(f"only in one: {c}" for c in only), *differ])


def start_cluster(folder: Path) -> tuple[dict | None, str]:
    """A single-node SLURM cluster for this section: (the environment that reaches it, or None; why)."""
    proc = subprocess.run(["bash", str(CLUSTER), "start", str(folder)], capture_output=True, text=True)
    if proc.returncode != 0:
        return None, " ".join((proc.stderr or proc.stdout).split())[-300:]
    return {"SLURM_CONF": str(folder / "slurm.conf")}, proc.stdout.strip()


@section("lifecycle")
def bench_lifecycle(args) -> str:

    repeats = 1
    lines = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        Run(["control_mode=closed", "sim.duration=0.5", "name=warm"], tmp)  # the kernels' cache, warm

        def timed(name: str, extra: list[str], env: dict | None = None) -> tuple[float, pd.DataFrame]:
            run = Run([*MAP, *extra, f"name={name}", "-m"], tmp, env)
            return run.wall, pd.read_parquet(tmp / "data" / "sweeps" / name / "results.parquet")

        joblib_s, reference = timed("joblib", [])
        say(f"1000-point map, joblib: {joblib_s:.1f} s")
        local_s, local = timed("local", ["hydra/launcher=local", "hydra.launcher.points_per_task=125"])
        say(f"1000-point map, submitit local: {local_s:.1f} s")
        rows = [
            ["joblib, 2 worker processes (`hydra/launcher=cores`)", f"{joblib_s:.1f}", "1.00", "(reference)"],
            [
                "submitit's local executor, 8 tasks of 125 (`hydra/launcher=local`)",
                f"{local_s:.1f}",
                f"{local_s / joblib_s:.2f}",
                same(reference, local),
            ],
        ]
        env, said = start_cluster(tmp / "slurm")
        if env is None:
            rows.append(["SLURM, 8 array tasks of 125", "-", "-", f"not measured: {said}"])
        else:
            try:
                slurm_args = ["hydra/launcher=slurm", "hydra.launcher.points_per_task=125"]
                slurm_s, slurm = timed("slurm", slurm_args, {**os.environ, **env})
                say(f"1000-point map, SLURM: {slurm_s:.1f} s")
                rows.append(
                    [
                        "SLURM (single node, this host), 8 array tasks of 125 (`hydra/launcher=slurm`)",
                        f"{slurm_s:.1f}",
                        f"{slurm_s / joblib_s:.2f}",
                        same(reference, slurm),
                    ]
                )
            finally:
                subprocess.run(["bash", str(CLUSTER), "stop", str(tmp / "slurm")], capture_output=True)
        lines.append(
            "**The 1000-point map at the defaults** (40 amplitudes x 25 masses, `plant.max_height=40`: a decision "
            "and a 15 s closed loop per point), whole commands, one run each:\n\n"
            + table(["launcher", "wall s", "x joblib", "same table (timing columns aside)"], rows)
        )

        walls: dict[str, list[float]] = {"one": [], "two": [], "always": []}
        replaced = 0
        for r in range(repeats):
            for label, extra in (
                ("one", ["hydra.launcher.n_jobs=1"]),
                ("two", []),
                ("always", ["hydra.launcher.fan_out=always"]),
            ):
                run = Run([*LONG, *extra, f"name=long_{label}_{r}", "-m"], tmp)
                walls[label].append(run.wall)
                replaced += run.output.count(REPLACED)
                say(f"4 long closed loops, {label}: {walls[label][-1]:.1f} s")
        one, two, always = (statistics.median(walls[k]) for k in ("one", "two", "always"))
        lines.append(
            f"\n**Four long closed loops** (`{' '.join(LONG)}`), whole commands, one run each "
            "(a run is about a minute):\n\n"
            + table(
                ["launcher", "wall s", "x one worker"],
                [
                    ["one worker (`hydra.launcher.n_jobs=1`)", f"{one:.1f}", "1.00"],
                    [
                        "two, the workers started while the first point runs (the default)",
                        f"{two:.1f}",
                        f"{two / one:.2f}",
                    ],
                    ["two, started at once (`hydra.launcher.fan_out=always`)", f"{always:.1f}", f"{always / one:.2f}"],
                ],
            )
            + "\n\nThe best two cores can do is 0.50x (two points each, no start-up). Workers replaced by loky "
            f'(its warning "{REPLACED}...") in these {3 * repeats} runs: {replaced}.'
        )
    return "## Lifecycle: the launchers side by side (issue: a sweep's whole life on a real scheduler)\n\n" + "\n".join(
        lines
    )
