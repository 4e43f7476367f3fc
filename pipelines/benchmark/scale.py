"""Section "scale": what a sweep costs beside the cost of its points' own computation.

Whole commands in processes of their own (``python -m pipelines.sweep ... -m``), each into a
fresh folder, with the kernels' cache warm: the 1000-point map A x mu at the defaults, its
resume, maps of 1000 to 10^4 points over A x mu x g, the user's three-point sweep on one and
two workers, submitit's local executor against joblib, ``make paper``'s studies, and the sweeper
this one replaced (the previous revision's, where git has it) on the same points.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pipelines.benchmark import REPORT, section, table

REPLACED = "767a4f0"  # the revision before the batched sweeper (a Hydra job and 11 files per point)
MAP = [
    "amplitude=" + ",".join(f"{0.005 + 0.0025 * i:.4f}" for i in range(40)),
    "grain_mass=" + ",".join(f"{0.05 + 0.0125 * i:.4f}" for i in range(25)),
    "plant.max_height=40",
]
GRAVITIES = "gravity=0,1.62,3.71,9.81"


def design(n_amplitudes: int) -> list[str]:
    """A x mu x g: ``n_amplitudes`` log-spaced amplitudes, 25 masses, 4 gravities."""
    amplitudes = ",".join(f"{a:.5g}" for a in np.geomspace(0.005, 0.1, n_amplitudes))
    return [f"amplitude={amplitudes}", MAP[1], GRAVITIES, "plant.max_height=40"]


class Run:
    """A whole command: wall time, the peak RSS of its main process (sampled), its table."""

    def __init__(self, args: list[str], cwd: Path, env: dict | None = None, module: str = "pipelines.sweep"):
        import psutil

        start = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, **(env or {})},
        )
        peak, done = [0], threading.Event()

        def sample() -> None:
            me = psutil.Process(proc.pid)
            while not done.wait(0.2):
                try:
                    peak[0] = max(peak[0], me.memory_info().rss)
                except psutil.Error:
                    return

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        self.output, _ = proc.communicate()
        done.set()
        sampler.join()
        self.wall = time.perf_counter() - start
        self.rss_mb = peak[0] / 2**20
        self.code = proc.returncode
        if self.code != 0:
            raise RuntimeError(f"{' '.join(args)[:200]} exited {self.code}: {self.output[-2000:]}")


def folder_size(folder: Path) -> tuple[int, float]:
    files = [p for p in folder.rglob("*") if p.is_file()]
    return len(files), sum(p.stat().st_size for p in files) / 1e6


def sweep_of(cwd: Path, name: str, args: list[str], env: dict | None = None) -> tuple[Run, pd.DataFrame, int, float]:
    run = Run([*args, f"name={name}", "-m"], cwd, env)
    out = cwd / "data" / "sweeps" / name
    files, mb = folder_size(out)
    return run, pd.read_parquet(out / "results.parquet"), files, mb


def say(line: str) -> str:
    """A result as soon as it is measured (a long section that fails later keeps it in the log)."""
    print(line, flush=True)
    return line


def outside(run: Run, rows: pd.DataFrame, workers: int = 2) -> float:
    """The share of the wall time outside the points' own computation (their wall_s shared
    over the workers)."""
    return 1 - float(rows.wall_s.sum()) / workers / run.wall


@contextlib.contextmanager
def revision(rev: str, tmp: Path):
    """An earlier revision's checkout (a git worktree in ``tmp``) and the environment that runs
    its commands: (folder, env), or None without git or that revision. Removed after."""
    root = REPORT.parents[1]
    old = tmp / f"rev-{rev}"
    made = subprocess.run(["git", "worktree", "add", "--detach", str(old), rev], cwd=root, capture_output=True)
    if made.returncode != 0:
        yield None
        return
    # its configs as its own package (the installed one maps pipelines.conf to this checkout's conf/)
    (old / "pipelines" / "conf").symlink_to(Path("..") / "conf")
    try:
        yield old, {"PYTHONPATH": str(old), "NUMBA_CACHE_DIR": str(tmp / f"numba-{rev}")}
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=root, capture_output=True)


def replaced_sweeper(tmp: Path, points: list[str]) -> Run | None:
    """The previous revision's sweeper on the same points, from a git worktree of it (None
    without git or that revision)."""
    with revision(REPLACED, tmp) as checkout:
        if checkout is None:
            return None
        old, env = checkout
        try:
            Run(["control_mode=closed", "sim.duration=0.5"], old, env)  # its one-off compile, not timed
            return Run([*points, "hydra.sweep.dir=" + str(tmp / "replaced-out"), "-m"], old, env)
        except RuntimeError:  # its launcher plugins are not installed (they are no longer dependencies)
            return None


@section("scale")
def bench_scale(args) -> str:
    lines, rows = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        Run(["control_mode=closed", "sim.duration=0.5", "name=warm"], tmp)  # the kernels' cache, warm

        # the 1000-point map, and its resume
        run, table_, files, mb = sweep_of(tmp, "map", MAP)
        again, resumed, _, _ = sweep_of(tmp, "map", MAP)
        same = table_.drop(columns="finished").equals(resumed.drop(columns="finished"))
        rows.append(["1000-point map A x mu", f"{run.wall:.1f}", f"{1e3 * run.wall / len(table_):.1f}"])
        map_line = (
            f"**The 1000-point map** (`{MAP[0][:30]}...` 40 amplitudes x 25 masses, `plant.max_height=40`, "
            f"defaults: model mode, each point's decision and its 15 s closed loop): **{run.wall:.1f} s** wall on "
            f"two workers; {files} files, {mb:.0f} MB; the points' own computation (their `wall_s`, "
            f"{table_.wall_s.sum():.1f} s in all, shared over two workers) leaves "
            f"**{100 * outside(run, table_):.1f} %** of the wall time to the rest (start-up, checking, writing, "
            f"merging); peak RSS of the main process {run.rss_mb:.0f} MB. Resumed when finished: "
            f"**{again.wall:.1f} s**, the same table: {same}."
        )
        say(map_line)

        # linear cost over A x mu x g
        sizes = [(10, "1k"), (30, "3k")] + ([] if args.quick else [(100, "10k")])
        scale_rows = []
        for n, label in sizes:
            run_n, t, files_n, mb_n = sweep_of(tmp, f"design_{label}", design(n))
            scale_rows.append(
                [
                    f"{len(t):,}",
                    f"{run_n.wall:.1f}",
                    f"{1e3 * run_n.wall / len(t):.1f}",
                    f"{1e3 * t.wall_s.sum() / len(t) / 2:.1f}",
                    f"{100 * outside(run_n, t):.1f}",
                    f"{run_n.rss_mb:.0f}",
                    files_n,
                    f"{mb_n:.0f}",
                ]
            )
            say(" | ".join(map(str, scale_rows[-1])))

        # the user's command on one and two workers, interleaved
        user = ["grain_mass=0.1,0.2,0.3"]
        walls = {1: [], 2: []}
        for r in range(1 if args.quick else 5):
            for n in (1, 2):
                walls[n].append(Run([*user, f"hydra.launcher.n_jobs={n}", f"name=user_{n}_{r}", "-m"], tmp).wall)
        w1, w2 = statistics.median(walls[1]), statistics.median(walls[2])
        say(f"user's command: {w1:.2f} s on one worker, {w2:.2f} s on two")

        # submitit's local executor against joblib, on the 1000-point map
        local, t_local, _, _ = sweep_of(tmp, "map_local", [*MAP, "hydra/launcher=local"])
        same_local = t_local.drop(columns=["finished", "wall_s", "compute_s", "loop_compute_s", "max_compute_s"])
        same_local = same_local.equals(
            table_.drop(columns=["finished", "wall_s", "compute_s", "loop_compute_s", "max_compute_s"])
        )

        say(f"submitit local: {local.wall:.1f} s, same table: {same_local}")
        # make paper's studies, from scratch (the single-run figures and the report included)
        paper = Run(["--out", str(tmp / "reports" / "paper")], tmp, module="pipelines.studies.paper")

        say(f"make paper: {paper.wall:.1f} s")
        # the sweeper this one replaced, on 200 of the map's points
        subset = [MAP[0].split(",", 1)[0] + "," + ",".join(MAP[0].split("=")[1].split(",")[1:8]), MAP[1], MAP[2]]
        now, t_now, _, _ = sweep_of(tmp, "subset", subset)
        before = None if args.quick else replaced_sweeper(tmp, subset)

    lines.append(map_line)
    lines.append(
        "\n**Linear cost** over A x mu x g (log-spaced amplitudes 0.005-0.1 m, 25 masses 0.05-0.35, "
        "g = 0, 1.62, 3.71, 9.81 m/s², defaults):\n\n"
        + table(
            [
                "points",
                "wall s",
                "ms per point",
                "computation ms per point (two workers)",
                "outside computation %",
                "peak RSS of the main process MB",
                "files",
                "MB",
            ],
            scale_rows,
        )
    )
    lines.append(
        f"\n**The user's `grain_mass=0.1,0.2,0.3 -m`** (whole command, median of {len(walls[1])}): "
        f"{w1:.2f} s on one worker, {w2:.2f} s on two: two are **{w1 / w2:.2f}x** one (the sweep judges on its "
        "first point that starting workers would cost more than its work, and stays in its own process)."
    )
    lines.append(
        f"\n**submitit's local executor** (`hydra/launcher=local`, the cluster's path in batches of "
        f"{len(t_local) // (os.cpu_count() or 1)} points per task) on the 1000-point map: {local.wall:.1f} s, "
        f"**{local.wall / run.wall:.2f}x** joblib's; the same table but for the timing columns: {same_local}."
    )
    lines.append(
        f"\n**`make paper`** (`python -m pipelines.studies.paper`, every study from scratch, warm cache): "
        f"{paper.wall:.1f} s."
    )
    if before is not None:
        lines.append(
            f"\n**Against the sweeper it replaced** ({REPLACED}: Hydra's per-point composition and launch, a job "
            f"folder of 11 files per point), on {len(t_now)} points of the map: {before.wall:.1f} s against "
            f"{now.wall:.1f} s, **{before.wall / now.wall:.1f}x** faster."
        )
    elif not args.quick:
        lines.append(
            f"\n**Against the sweeper it replaced** ({REPLACED}): not measured in this run. Its checkout "
            "could not run a sweep: it needs git and its Hydra launcher plugins (hydra-joblib-launcher, "
            "hydra-submitit-launcher), which are no longer dependencies and so not installed."
        )
    return "## Sweep scale (issue: sweeps at the speed of the engine)\n\n" + "\n".join(lines) + "\n"
