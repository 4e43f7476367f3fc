"""Section "maps": whole sweep commands under this code's integrator against the code before
the closed-form flight (``integrator.BEFORE``, from a git worktree of it): the 1000-point map
A x mu at the defaults and the 2,560-point design map, each a fresh sweep (``resume=never``)
in a process of its own, the two codes alternated, the kernels' caches warm."""

from __future__ import annotations

import shutil
import statistics
import tempfile
from pathlib import Path

from pipelines.benchmark import REPORT, section, table
from pipelines.benchmark.integrator import BEFORE
from pipelines.benchmark.scale import MAP, Run, revision, say

COMMANDS = {
    "the 1000-point map (A x mu, model mode: decision and 15 s closed loop)": [*MAP, "name=bench_map"],
    "the design map (2,560 decisions over A x mu x g)": ["+experiment=design_map", "name=bench_design_map"],
}


@section("maps")
def bench_maps(args) -> str:
    repeats = 1 if args.quick else 3
    rows = []
    with tempfile.TemporaryDirectory() as tmp, revision(BEFORE, Path(tmp)) as checkout:
        if checkout is None:
            return f"## Whole maps against the integrator before\n\nNo git checkout of {BEFORE} here: not measured.\n"
        old, env = checkout
        here = REPORT.parents[1]
        codes = {"this code": (here, None), f"code at {BEFORE}": (old, env)}
        for cwd, e in codes.values():
            Run(["control_mode=closed", "sim.duration=0.5", "name=bench_warm"], cwd, e)  # compiles, not timed
        for label, command in COMMANDS.items():
            walls: dict[str, list[float]] = {name: [] for name in codes}
            for _ in range(repeats):
                for name, (cwd, e) in codes.items():
                    walls[name].append(Run([*command, "resume=never", "-m"], cwd, e).wall)
            now, before = (statistics.median(walls[name]) for name in codes)
            rows.append([label, f"{now:.1f}", f"{before:.1f}", f"**{before / now:.2f}x**"])
            say(f"{label}: {now:.1f} s against {before:.1f} s")
        for name in ("bench_warm", *(c[-1].removeprefix("name=") for c in COMMANDS.values())):
            shutil.rmtree(here / "data" / "sweeps" / name, ignore_errors=True)  # this checkout's; the other goes
    return (
        "## Whole maps against the integrator before (issue: free flight in closed form)\n\n"
        f"Each a whole `python -m pipelines.sweep ... resume=never -m` on two workers, median of {repeats}, this "
        f"code (closed-form flight, the default) and the code at {BEFORE} (Dormand-Prince everywhere) alternated, "
        "each in its own checkout with its kernels compiled first:\n\n"
        + table(["command", "this code s", f"at {BEFORE} s", "before / now"], rows)
        + "\n"
    )
