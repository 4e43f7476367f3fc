"""Section "checking": how fast a sweep's points are composed and checked before anything runs,
against the same planner checking every point in full (no point derived from the one before,
no validation memoised)."""

from __future__ import annotations

import contextlib
import statistics
import time
from unittest import mock

from pipelines.benchmark import section, table
from pipelines.engine import plan
from pipelines.engine.config import checked_point
from pipelines.engine.plan import BadInput, Planner, multirun_config

# the sweeps a user checks before a long study: Monte Carlo over the laser's noise seed (the
# shape the planner checks once per distinct value), and a product of two physical axes, whose
# every point is a combination of its own; plus one too large, refused
SEEDS = ["sensor.seed=range(0,200000)", "control_mode=decision"]
AS_TYPED = ["amplitude=range(0.001,0.101,0.001)", "sensor.seed=range(0,1999)"]  # 100 x 1999, as typed
PRODUCT = ["amplitude=range(0.01,0.05,0.0002)", "grain_mass=range(0.1,0.6,0.001)", "control_mode=decision"]
TOO_LARGE = ["amplitude=range(0.001,0.101,0.0005)", "sensor.seed=range(0,1001)"]  # 200 x 1001 = 200,200


def _plan(overrides: list[str], *, in_full: bool = False) -> tuple[float, list]:
    """Seconds to compose and check every point (the planner's own pass, Hydra set up before);
    ``in_full``: each point validated by itself, as before checks went per distinct value."""
    with contextlib.ExitStack() as stack:
        if in_full:
            stack.enter_context(mock.patch.object(plan, "derived_point", lambda *args: None))
            stack.enter_context(
                mock.patch.object(plan, "checked_point", lambda cfg, validated=None: checked_point(cfg))
            )
        master, loader, params, task = stack.enter_context(multirun_config(overrides))
        planner = Planner(master, loader)
        start = time.perf_counter()
        points = planner.points(params, task)
        return time.perf_counter() - start, points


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
    repeats = 3
    rows = []
    for overrides in (SEEDS, AS_TYPED, PRODUCT):
        runs = [_plan(overrides) for _ in range(repeats)]
        seconds = statistics.median(s for s, _ in runs)
        in_full, points = _plan(overrides, in_full=True)
        assert [p.key for p in points] == [p.key for p in runs[0][1]]  # the same points, keyed alike
        rate = len(points) / seconds
        rows.append(
            [
                f"`{' '.join(overrides)}`",
                f"{len(points):,}",
                f"{seconds:.1f}",
                f"**{rate:,.0f}**",
                f"{in_full:.1f}",
                f"{len(points) / in_full:,.0f}",
                f"**{in_full / seconds:.1f}x**",
            ]
        )
    refused, message = _refused(TOO_LARGE)
    return (
        "## Checking a sweep before it runs (issue: reliability round 4)\n\n"
        "Every point composed, checked and keyed by the planner (`Planner.points`, after Hydra's set-up, "
        f"median of {repeats}), against the same planner validating every point by itself (no point derived "
        "from the one before, no validation memoised: how points were checked before), once; same process, "
        "the same points and keys.\n\n"
        + table(["sweep", "points", "s", "points/s", "in full s", "in full points/s", "ratio"], rows)
        + "\n\nA seed sweep is validated once for everything but the seed, and each seed by its own check "
        "(`CHECKED_ALONE`); the second is 100 amplitudes (a floating range, as typed) of 1,999 seeds each; the "
        "product's points each combine an amplitude and a mass of their own, so each is validated, once.\n\n"
        f"`{' '.join(TOO_LARGE)}` (200,200 points) is refused in {refused * 1000:.0f} ms, "
        f'before anything is composed: "{message}".\n'
    )
