"""Precise tuning of the ceiling height (Sec. 3.6) and the classical baselines it replaces.

All three search the same objective: the steady amplitude of a Complex Model run
of fixed length from a fixed start, as a function of the height.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from joblib import Parallel, delayed
from scipy.optimize import minimize_scalar

from atpid.ranges import check_fields, warn_ignored
from atpid.settings import is_number

METHODS = ("cliff", "paper")
# The keys each method does not read (set away from their defaults, they are warned about).
IGNORED = {"cliff": ("turn_divisor",), "paper": ("height_tolerance", "probes", "probe_ratio")}


@dataclass(frozen=True)
class TuningSettings:
    """The height search after the PCA loop (the ``tuning`` config group).

    Parameters
    ----------
    method : ``cliff`` (default): bracket from h_PCA, locate the cliff edge where the regular
        branch ends, probe the plateau above it (``cliff_search``); ``paper``: the paper's
        precise tuning (Sec. 3.6, ``precise_tuning``), kept to reproduce its numbers.
    step_fraction : first step, as a fraction of h_PCA (paper: 10 %); the cliff search
        brackets with heights in the ratio 1 + step_fraction.
    turn_divisor : paper: after the n-th turn the step is ``step_fraction h_PCA / (turn_divisor n)``
        (paper: 1.5).
    tolerance : paper: stop when successive amplitudes differ by less than this fraction
        (1 %); cliff: a plateau height must beat the edge by this fraction to be taken.
    height_tolerance : cliff: the edge is located to this fraction of the height.
    probes, probe_ratio : cliff: heights probed above the edge, up to ``probe_ratio`` times it.
    max_iterations : candidate heights evaluated at most (each one CM run).
    """

    method: str = "cliff"
    step_fraction: float = 0.1
    turn_divisor: float = 1.5
    tolerance: float = 0.01
    height_tolerance: float = 0.005
    probes: int = 3
    probe_ratio: float = 2.0
    max_iterations: int = 24

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"tuning.method={self.method!r}: must be one of {', '.join(METHODS)}")
        check_fields(self, "tuning")
        warn_ignored(self, "tuning", f"tuning.method={self.method}", IGNORED[self.method])

    @classmethod
    def paper(cls, **kw) -> TuningSettings:
        """The paper's precise tuning with its own limits (``tuning=paper`` on the command line)."""
        return cls(**{"method": "paper", "max_iterations": 12, **kw})


@dataclass(frozen=True)
class SearchResult:
    """Best height found, its response amplitude, and every evaluated candidate in order."""

    height: float
    response_amplitude: float
    candidates: pd.DataFrame  # iteration, height, response_amplitude, kept; step (paper) or stage (cliff)

    @property
    def evaluations(self) -> int:
        return len(self.candidates)


def precise_tuning(
    objective: Callable[[float], float],
    h_start: float,
    *,
    settings: TuningSettings = TuningSettings(),
    bounds: tuple[float, float] = (0.0, math.inf),
    start_amplitude: float | None = None,
) -> SearchResult:
    """The paper's search around h_PCA (Sec. 3.6).

    Step down by ``step_fraction h_start`` while the amplitude falls; on a rise turn round
    with the step ``step_fraction h_start / (turn_divisor n_s)``, n_s counting the turns, always
    from the best height so far. Stop when two successive amplitudes differ by less than
    ``tolerance`` or after ``max_iterations`` candidates.

    Parameters
    ----------
    objective : callable
        Height (m) -> steady amplitude (m).
    h_start : float
        Starting height (m), h_PCA.
    bounds : (float, float)
        Heights are clamped to this interval (m).
    start_amplitude : float, optional
        The objective at ``h_start`` if already known (saves one evaluation).
    """
    if not (is_number(h_start) and h_start > 0):
        raise ValueError(f"h_start={h_start!r}: must be a finite height > 0")
    rows = []
    best_h = h_start
    best_amp = objective(h_start) if start_amplitude is None else start_amplitude
    rows.append((0, h_start, best_amp, True, 0.0))
    direction = -1.0
    turns = 0
    step = settings.step_fraction * h_start
    previous = best_amp
    for iteration in range(1, settings.max_iterations + 1):
        candidate = float(np.clip(best_h + direction * step, *bounds))
        if candidate == best_h:  # at a bound: nothing to gain this way
            turns += 1
            direction = -direction
            step = settings.step_fraction * h_start / (settings.turn_divisor * turns)
            continue
        amp = objective(candidate)
        kept = amp < best_amp
        rows.append((iteration, candidate, amp, kept, direction * step))
        if kept:
            best_h, best_amp = candidate, amp
        else:  # worse: turn round with a smaller step
            turns += 1
            direction = -direction
            step = settings.step_fraction * h_start / (settings.turn_divisor * turns)
        if abs(amp - previous) < settings.tolerance * previous:
            break
        previous = amp
    frame = pd.DataFrame(rows, columns=["iteration", "height", "response_amplitude", "kept", "step"])
    return SearchResult(best_h, best_amp, frame)


_GOLDEN = 0.3819660112501051  # 2 - the golden ratio


class _Evaluations:
    """Each height evaluated once, in order, with the search stage that asked for it."""

    def __init__(self, objective: Callable[[float], float], bounds: tuple[float, float], budget: int):
        self.objective, self.bounds, self.budget = objective, bounds, budget
        self.values: dict[float, float] = {}
        self.rows: list[tuple] = []

    @property
    def exhausted(self) -> bool:
        return len(self.rows) >= self.budget

    def __call__(self, h: float, stage: str) -> float:
        h = float(np.clip(h, *self.bounds))
        if h not in self.values:
            if self.exhausted:
                return math.inf
            amp = self.objective(h)
            self.values[h] = amp
            self.rows.append((len(self.rows), h, amp, False, stage))  # kept: set once the search ends
        return self.values[h]

    def best(self) -> tuple[float, float]:
        h = min(self.values, key=self.values.get)
        return h, self.values[h]


def _bracket(f: _Evaluations, h0: float, ratio: float, margin: float = 0.0) -> tuple[float, float, float]:
    """(lo, mid, hi) with f(mid) below both ends: walk from h0 in the falling direction. With
    ``margin`` the walk goes up only where the first step up falls by more than that fraction:
    on the plateau above a cliff the response is flat to a fraction of a percent, and the
    edge lies below."""
    lo, hi = f.bounds
    up, down = min(h0 * ratio, hi), max(h0 / ratio, lo)
    if f(up, "bracket") < (1 - margin) * f(h0, "bracket"):
        a, b = h0, up
        while b < hi and not f.exhausted:
            c = min(b * ratio, hi)
            if f(c, "bracket") >= f(b, "bracket"):
                return a, b, c
            a, b = b, c
        return a, b, b
    if f(down, "bracket") < f(h0, "bracket"):
        b, c = down, h0
        while b > lo and not f.exhausted:
            a = max(b / ratio, lo)
            if f(a, "bracket") >= f(b, "bracket"):
                return a, b, c
            b, c = a, b
        return b, b, c
    return down, h0, up


def _golden(f: _Evaluations, a: float, b: float, c: float, tolerance: float, stage: str) -> None:
    """Shrink the bracket (a, b, c), f(b) lowest, by golden sections to ``tolerance`` of b.
    On a falling branch that ends at a cliff the lowest point converges to the edge."""
    while c - a > tolerance * b and not f.exhausted:
        if c - b > b - a:
            x = b + _GOLDEN * (c - b)
            if f(x, stage) < f(b, stage):
                a, b = b, x
            else:
                c = x
        else:
            x = b - _GOLDEN * (b - a)
            if f(x, stage) < f(b, stage):
                b, c = x, b
            else:
                a = x


def cliff_search(
    objective: Callable[[float], float],
    h_start: float,
    *,
    settings: TuningSettings = TuningSettings(),
    bounds: tuple[float, float] = (0.0, math.inf),
    climb_margin: float = 0.0,
    candidates: Sequence[float] = (),
) -> SearchResult:
    """A height search that knows the landscape's shape (the default tuning).

    On the regular branch (one ceiling impact per period) the response falls as the height
    grows, up to a cliff where regular impacts stop; above it the motion is intermittent, or
    the grain rides the floor, on a plateau that is usually higher and occasionally lower.
    So: bracket from ``h_start`` in steps of the ratio ``1 + step_fraction`` in the falling
    direction; shrink the bracket by golden sections until it is ``height_tolerance`` of the
    height wide, which on a falling branch closes on the cliff edge; then probe the plateau
    at ``probes`` heights up to ``probe_ratio`` times the edge and, where one beats the edge
    by more than ``tolerance``, refine between its neighbours. Every value is the robust
    measure of the objective, so no lucky window decides.

    Parameters
    ----------
    objective : callable
        Height (m) -> steady response (m).
    h_start : float
        Starting height (m), h_PCA.
    bounds : (float, float)
        Heights are clamped to this interval (m).
    climb_margin : float
        The bracket walks up only where its first step up falls by more than this fraction
        (0: any fall; a learned start, close to the edge, uses ``tolerance``).
    candidates : sequence of float
        Heights (m) judged first beside ``h_start``, one evaluation each beyond
        ``max_iterations`` (a learned start's where it is unsure, stage ``unsure``). The
        bracket of ``h_start`` is searched, and where a candidate's one value beats it, the
        best candidate's bracket too, with ``max_iterations`` of its own: on a cliff one value
        at the start need not be its bracket's best.
    """
    if not (is_number(h_start) and h_start > 0):
        raise ValueError(f"h_start={h_start!r}: must be a finite height > 0")
    f = _Evaluations(objective, bounds, settings.max_iterations + len(candidates))
    ratio = 1 + settings.step_fraction
    start = float(np.clip(h_start, *bounds))
    starts = [start]
    if candidates:
        f(start, "unsure")
        for h in candidates:
            f(h, "unsure")
        best, _ = f.best()
        if best != start:
            starts.append(best)
    for k, h0 in enumerate(starts):
        if k:  # the second bracket's own budget; its start is judged already
            f.budget = len(f.rows) + settings.max_iterations - 1
        _golden(f, *_bracket(f, h0, ratio, climb_margin), settings.height_tolerance, "edge")
    edge, edge_amp = f.best()
    if settings.probes:
        probes = [edge * settings.probe_ratio ** (k / settings.probes) for k in range(settings.probes + 1)]
        for h in probes[1:]:
            f(h, "plateau")
        values = [f(h, "plateau") for h in probes]
        k = int(np.argmin(values))
        if k > 0 and values[k] < (1 - settings.tolerance) * edge_amp:
            step = settings.probe_ratio ** (1 / settings.probes)
            hi = probes[k + 1] if k + 1 < len(probes) else min(probes[k] * step, bounds[1])
            _golden(f, probes[k - 1], probes[k], hi, 4 * settings.height_tolerance, "plateau")
    best_h, best_amp = f.best()
    rows = [(i, h, amp, h == best_h, stage) for i, h, amp, _, stage in f.rows]
    frame = pd.DataFrame(rows, columns=["iteration", "height", "response_amplitude", "kept", "stage"])
    return SearchResult(best_h, best_amp, frame)


def _evaluate_all(objective: Callable[[float], float], heights: np.ndarray, n_jobs: int) -> np.ndarray:
    if n_jobs == 1:
        return np.array([objective(h) for h in heights])
    # the integrator releases the GIL, so threads run it in parallel without pickling
    return np.array(Parallel(n_jobs=n_jobs, prefer="threads")(delayed(objective)(h) for h in heights))


def brute_force_scan(
    objective: Callable[[float], float],
    heights: np.ndarray,
    *,
    n_jobs: int = 1,
) -> SearchResult:
    """The classical approach (the paper's Fig. 2): evaluate every height of a grid.

    ``n_jobs`` fans the grid out over cores; keep 1 inside a job that a parallel launcher runs.
    """
    heights = np.asarray(heights, float)
    amps = _evaluate_all(objective, heights, n_jobs)
    best = int(np.argmin(amps))
    frame = pd.DataFrame(
        {
            "iteration": np.arange(len(heights)),
            "height": heights,
            "response_amplitude": amps,
            "kept": False,
            "step": np.nan,
        }
    )
    frame.loc[best, "kept"] = True
    return SearchResult(float(heights[best]), float(amps[best]), frame)


def bounded_minimum(
    objective: Callable[[float], float],
    bounds: tuple[float, float],
    *,
    xatol: float,
    max_evaluations: int = 60,
) -> SearchResult:
    """scipy's bounded Brent minimiser on the same objective."""
    rows = []

    def recorded(h: float) -> float:
        amp = objective(float(h))
        rows.append((len(rows), float(h), amp, False, np.nan))
        return amp

    minimize_scalar(recorded, bounds=bounds, method="bounded", options={"xatol": xatol, "maxiter": max_evaluations})
    frame = pd.DataFrame(rows, columns=["iteration", "height", "response_amplitude", "kept", "step"])
    best = int(frame.response_amplitude.idxmin())
    frame.loc[best, "kept"] = True
    return SearchResult(float(frame.height[best]), float(frame.response_amplitude[best]), frame)
