"""Precise tuning of the ceiling height (Sec. 3.6) and the classical baselines it replaces.

All three search the same objective: the steady amplitude (SPEC §5) of a Complex Model run
of fixed length from a fixed start, as a function of the height.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from joblib import Parallel, delayed
from scipy.optimize import minimize_scalar

from .settings import require_positive


@dataclass(frozen=True)
class TuningSettings:
    """The paper's tuning rule (the ``tuning`` config group).

    step_fraction : first step, as a fraction of h_PCA (paper: 10 %).
    turn_divisor : after the n-th turn the step is ``step_fraction h_PCA / (turn_divisor n)``
        (paper: 1.5).
    tolerance : stop when successive amplitudes differ by less than this fraction (paper: 1 %).
    max_iterations : candidate heights evaluated at most (each one CM run).
    """

    step_fraction: float = 0.1
    turn_divisor: float = 1.5
    tolerance: float = 0.01
    max_iterations: int = 12

    def __post_init__(self) -> None:
        for name in ("step_fraction", "turn_divisor", "tolerance"):
            require_positive(f"tuning.{name}", getattr(self, name))
        require_positive("tuning.max_iterations", self.max_iterations, integer=True)


@dataclass(frozen=True)
class SearchResult:
    """Best height found, its amplitude, and every evaluated candidate in order."""

    height: float
    amplitude: float
    candidates: pd.DataFrame  # iteration, height, amplitude, kept (the best so far), step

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
    """The paper's search around h_PCA (Sec. 3.6, SPEC §7 step 4).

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
    if not (math.isfinite(h_start) and h_start > 0):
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
    frame = pd.DataFrame(rows, columns=["iteration", "height", "amplitude", "kept", "step"])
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
            "amplitude": amps,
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
    frame = pd.DataFrame(rows, columns=["iteration", "height", "amplitude", "kept", "step"])
    best = int(frame.amplitude.idxmin())
    frame.loc[best, "kept"] = True
    return SearchResult(float(frame.height[best]), float(frame.amplitude[best]), frame)
