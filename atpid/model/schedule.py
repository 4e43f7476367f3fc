"""The ceiling's motion: a height held, or moved by the motor's ramp, Eqs. (36)-(38)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from atpid.model.plant import Plant
from atpid.settings import require_positive


@dataclass(frozen=True)
class HeightSchedule:
    """Container height over time: an initial height and ceiling moves, Eqs. (36)-(38).

    Each move ``(t1, h_new, duration)`` ramps the height linearly (psi from 0 at t1 to 1 at
    t1 + duration) from wherever it is at t1 to ``h_new``. Decision: a move takes a
    fixed time, as the paper's motor does, not a fixed speed.

    Parameters
    ----------
    initial : float
        The height at the run's start (m).
    moves : tuple of (t1, h_new, duration)
        The ceiling's moves, in time order (``then`` adds one).
    """

    initial: float
    moves: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        # a height is a number of metres: not a bool (True is not 1 m), not a string
        require_positive("height", self.initial, unit="m")
        for t1, h_new, duration in self.moves:
            require_positive("height move time", t1, allow_zero=True, unit="s")
            require_positive("height move target", h_new, unit="m")
            require_positive("height move duration", duration, allow_zero=True, unit="s")

    @classmethod
    def constant(cls, height: float) -> HeightSchedule:
        return cls(float(height))

    def window(self, t0: float) -> HeightSchedule:
        """The same h(t) from t0 on, without the moves that ended before (a chained run's share)."""
        if not self.moves:  # a still ceiling: the same schedule
            return self
        if self._breakpoints[0][-1] <= t0:  # every move over: the ceiling where the last one left it
            return self._settled
        moves = []
        for t1, h_new, duration in self.moves:
            if t1 + duration <= t0:
                continue
            if t1 < t0:  # under way at t0: the rest of the ramp, at the same speed
                t1, duration = t0, t1 + duration - t0
            moves.append((t1, h_new, duration))
        return HeightSchedule(float(self.at(t0)), tuple(moves))

    def then(self, t1: float, height: float, duration: float) -> HeightSchedule:
        """This schedule with one more move appended (moves must not overlap)."""
        return HeightSchedule(self.initial, self.moves + ((float(t1), float(height), float(duration)),))

    def breakpoints(self) -> tuple[np.ndarray, np.ndarray]:
        """Times and heights of the piecewise-linear h(t)."""
        return self._breakpoints

    @functools.cached_property
    def _settled(self) -> HeightSchedule:  # one object for every tick after the last move
        return HeightSchedule(float(self._breakpoints[1][-1]))

    @functools.cached_property
    def _breakpoints(self) -> tuple[np.ndarray, np.ndarray]:  # a frozen schedule: computed once
        times = [-np.inf]
        heights = [self.initial]
        for t1, h_new, duration in self.moves:
            if t1 < times[-1]:
                raise ValueError(f"height move at t={t1!r} starts before the previous one ends")
            h_old = heights[-1]
            times += [t1, t1 + duration]
            heights += [h_old, h_new]
        bt = np.array(times[1:] or [0.0])
        bh = np.array(heights[1:] or [self.initial])
        return bt, bh

    def at(self, t: np.ndarray | float) -> np.ndarray:
        """Height h(t) in m."""
        if not self.moves and isinstance(t, float):  # np.interp's answer, without its cost: a tick asks often
            return np.float64(self.initial)
        bt, bh = self.breakpoints()
        return np.interp(t, bt, bh)

    def rate(self, t: np.ndarray | float) -> np.ndarray:
        """Ceiling speed relative to the floor, dh/dt in m/s."""
        if not self.moves and isinstance(t, float):  # a still ceiling, asked at each tick
            return np.float64(0.0)
        t = np.asarray(t, dtype=float)
        rate = np.zeros_like(t)
        for t1, h_new, duration in self.moves:
            h_old = float(self.at(t1))
            inside = (t >= t1) & (t < t1 + duration)
            rate = np.where(inside, (h_new - h_old) / duration, rate)
        return rate

    def validate(self, plant: Plant) -> None:
        heights = [self.initial] + [m[1] for m in self.moves]
        for h in heights:
            if not (math.isfinite(h) and plant.closed_height <= h <= plant.max_height):
                raise ValueError(
                    f"height={h!r}: must lie in [2r, max_height] = [{plant.closed_height:g}, {plant.max_height:g}] m"
                )
        for t1, _, duration in self.moves:
            if not (math.isfinite(t1) and math.isfinite(duration) and duration > 0):
                raise ValueError(f"height move at t={t1!r}: duration={duration!r} must be > 0")
