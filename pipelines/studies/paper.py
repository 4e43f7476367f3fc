"""The paper's studies at full size, their single-run figures and the report, in one process:
``python -m pipelines.studies.paper`` (``make paper``) -> ``reports/paper/``.

One process runs every study through the same sweeper (``pipelines.engine.run.sweep``), so that the
start-up (imports, the kernels' cache, Hydra) is paid once and the worker processes are kept
from one study to the next, instead of twelve commands paying it twelve times.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from pipelines import report
from pipelines.engine import executors
from pipelines.engine.run import sweep
from pipelines.studies import impact_phase, motion_figures

EXPERIMENTS = [
    "paper_cases",
    "paper_mode",
    "amplitude_sensitivity",
    "mass_sensitivity",
    "gravity_sensitivity",
    "measured_cases",
    "schedule",
    "schedule_learned",
    "robustness_sensor",
    "robustness_model",
]
PAPER_MODE = ["amplitude_sensitivity", "mass_sensitivity", "gravity_sensitivity"]  # and their paper-mode twins
# (sweep name, overrides): every study, then the sensitivity studies with the paper's tuning and measure
STUDIES = [(e, [f"+experiment={e}"]) for e in EXPERIMENTS] + [
    (f"{e}_paper_mode", [f"+experiment={e}", "tuning=paper", "objective=paper"]) for e in PAPER_MODE
]
# beyond the paper, with --design-map: 2,560 decisions over (A, mu, g), ~4 min on two cores
DESIGN_MAP = ("design_map", ["+experiment=design_map"])

log = logging.getLogger("atpid.paper")


def run_studies(studies: list[tuple[str, list[str]]]) -> int:
    """Every study into ``data/sweeps/<name>/``; the first non-zero exit code."""
    executors.KEEP_WORKERS = True
    try:
        for name, overrides in studies:
            log.info(f"study {name}")
            code = sweep([*overrides, f"name={name}"])
            if code:
                log.error(f"study {name} ended with exit code {code}")
                return code
    finally:
        executors.KEEP_WORKERS = False
        executors.shutdown_workers()
    return 0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("reports/paper"))
    parser.add_argument(
        "--design-map", action="store_true", help="the design map too (beyond the paper; its figures in the report)"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    studies = STUDIES + ([DESIGN_MAP] if args.design_map else [])
    code = run_studies(studies)
    if code:
        sys.exit(code)
    motion_figures.main(["--out", str(args.out)])
    impact_phase.main(["--out", str(args.out)])
    report.main([str(Path("data/sweeps") / name) for name, _ in studies] + ["--out", str(args.out)])


if __name__ == "__main__":
    main()
