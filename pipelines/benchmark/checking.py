"""Section "checking": how fast a sweep's points are composed and checked before anything runs,
against checking each point alone (every point validated, keyed and built in full)."""

from __future__ import annotations

import statistics
import time

from pipelines.benchmark import section, table
from pipelines.engine.config import checked_point
from pipelines.engine.plan import BadInput, Planner, multirun_config
from pipelines.engine.provenance import config_hash

# the sweeps a user checks before a long study: Monte Carlo over the laser's noise seed (the
# shape the planner checks once per distinct value), and a product of two physical axes, whose
# every point is a combination of its own; plus one too large, refused
SEEDS = ["sensor.seed=range(0,200000)", "control_mode=decision"]
PRODUCT = ["amplitude=range(0.01,0.05,0.0002)", "grain_mass=range(0.1,0.6,0.001)", "control_mode=decision"]
TOO_LARGE = ["amplitude=range(0.001,0.101,0.001)", "sensor.seed=range(0,1999)"]  # 101 x 1999 = 201,899


def _plan(overrides: list[str]) -> tuple[float, list]:
    """Seconds to compose and check every point (the planner's own pass, Hydra set up before)."""
    with multirun_config(overrides) as (master, loader, params, task):
        planner = Planner(master, loader)
        start = time.perf_counter()
        points = planner.points(params, task)
        return time.perf_counter() - start, points


def _alone(points: list, n: int) -> float:
    """Seconds a point to check ``n`` of them alone: each one's config validated and keyed in full."""
    start = time.perf_counter()
    for p in points[:n]:
        checked_point(p.config)
        config_hash(p.config)
    return (time.perf_counter() - start) / n


def _refused(overrides: list[str]) -> tuple[float, str]:
    with multirun_config(overrides) as (master, loader, params, task):
        start = time.perf_counter()
        try:
            Planner(master, loader).points(params, task)
        except BadInput as exc:
            return time.perf_counter() - start, str(exc)
    raise AssertionError(f"{overrides} was not refused")


@section("checking")
def bench_checking(args) -> str:
    repeats = 3 if args.quick else 5
    rows = []
    for label, overrides in (("seeds", SEEDS), ("A x mu", PRODUCT)):
        runs = [_plan(overrides) for _ in range(repeats)]
        seconds = statistics.median(s for s, _ in runs)
        points = runs[0][1]
        alone = statistics.median(_alone(points, 5000) for _ in range(3))
        rate = len(points) / seconds
        rows.append(
            [
                f"`{' '.join(overrides)}`",
                f"{len(points):,}",
                f"{seconds:.1f}",
                f"**{rate:,.0f}**",
                f"{1 / alone:,.0f}",
                f"**{rate * alone:.1f}x**",
            ]
        )
    refused, message = _refused(TOO_LARGE)
    return (
        "## Checking a sweep before it runs (issue: reliability round 4)\n\n"
        "Every point composed, checked and keyed by the planner (`Planner.points`, after Hydra's set-up, "
        f"median of {repeats}), against checking each point alone: its config validated in full "
        "(`checked_point` without the planner's memo) and keyed (`config_hash`), on 5,000 of its points, "
        "median of 3; same process, same points.\n\n"
        + table(["sweep", "points", "s", "points/s", "alone points/s", "ratio"], rows)
        + "\n\nThe seed sweep is checked once for everything but the seed, and each seed by its own check "
        "(`CHECKED_ALONE`); the product's points each combine an amplitude and a mass of their own, so each "
        "is validated, once.\n\n"
        f"`{' '.join(TOO_LARGE)}` (201,899 points as Hydra enumerates them) is refused in {refused * 1000:.0f} ms, "
        f'before anything is composed: "{message}".\n'
    )
