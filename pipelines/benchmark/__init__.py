"""Benchmarks: atpid against its baselines, side by side in one process.

    python -m pipelines.benchmark                 # every section
    python -m pipelines.benchmark --only integrator

One module per section (``integrator``, ``contact``, ``compile``, ``pca``, ``search``,
``workers`` (section ``sweep``), ``closed_loop``, ``scale``, ``checking``, ``predictor``, ``maps``,
``lifecycle``); each prints its table and replaces its own block in
``reports/benchmark.md``. Times are medians of repeated runs after warm-up; this machine is
shared, so read ratios.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import re
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np
import scipy

from pipelines.engine.provenance import code_revision, source_hash

REPORT = Path(__file__).resolve().parents[2] / "reports" / "benchmark.md"
SECTIONS: dict[str, Callable[[argparse.Namespace], str]] = {}


def section(name: str):
    def register(fn):
        SECTIONS[name] = fn
        return fn

    return register


def median_time(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def table(header: list[str], rows: list[list[object]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def machine() -> str:

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (
        f"{dt.date.today().isoformat()}, {cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}, numba {numba.__version__}"
    )


def write_section(name: str, body: str) -> None:
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    text = REPORT.read_text() if REPORT.exists() else "# Benchmarks\n\nWritten by `python -m pipelines.benchmark`.\n"
    begin, end = f"<!-- section: {name} -->", f"<!-- end: {name} -->"

    code = f"code {source_hash()} (git {code_revision()})"
    block = f"{begin}\n_Measured {machine()}; {code}._\n\n{body.strip()}\n{end}"
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    text = pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    REPORT.write_text(text)
