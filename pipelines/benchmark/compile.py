"""Section "compile": the one-off compile of the kernels against a load of their cache."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile

from pipelines.benchmark import section, table


@section("compile")
def bench_compile(args) -> str:
    """The one-off compile, from an empty numba cache, against a cache load (fresh processes)."""

    code = "import time, atpid; t = time.perf_counter(); atpid.compile_kernels(); print(time.perf_counter() - t)"
    cold, warm = [], []
    for _ in range(3):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            for times in (cold, warm):  # the first process compiles, the second loads its cache
                out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
                times.append(float(out.stdout))
    return (
        "## The one-off compile (issue: results a researcher can rely on)\n\n"
        "`atpid.compile_kernels()` in a fresh process with an empty numba cache (`NUMBA_CACHE_DIR`), then "
        "in a second fresh process that loads what the first cached; three of each.\n\n"
        + table(
            ["", "median s", "min s", "max s"],
            [
                ["compile (empty cache)", f"{statistics.median(cold):.1f}", f"{min(cold):.1f}", f"{max(cold):.1f}"],
                ["load (cache warm)", f"{statistics.median(warm):.2f}", f"{min(warm):.2f}", f"{max(warm):.2f}"],
            ],
        )
        + "\n\nA sweep compiles once in its main process, after validation and before the workers start; "
        "the workers load the cache. No timing column includes either.\n"
    )
