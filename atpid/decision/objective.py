"""How a ceiling height is judged: the response measures of a run and the objective every
height search minimises.

The measures read the beam's turning points on the continuous (dense-output) solution, so
that no sampling rate enters a response:

- ``steady_amplitude``: half the peak-to-peak over a run's last periods (the paper's
  Sec. 3.6 measure, two periods);
- ``mean_amplitude``: the mean per-period amplitude over a settled window and its standard
  error (the robust measure, the default);
- ``amplitude_between``, ``amplitude_envelope``: the same on a time interval, or per period.

``Objective`` is the steady response of a Complex Model run from one common start as a
function of the height (m -> m): it counts its runs and keeps the best one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from atpid.model.complex import Chain, SolverSettings
from atpid.model.plant import Plant
from atpid.model.trajectory import Trajectory
from atpid.ranges import check_fields, warn_ignored
from atpid.settings import is_number


def amplitude_between(run: Trajectory, t_from: float, t_to: float) -> float:
    """Half the peak-to-peak of x_s over [t_from, t_to] (m): its turning points and the ends."""
    _, xr = run.beam_extrema(t_from, t_to)
    ends = run.at(np.array([t_from, t_to]))[:, 0]
    values = np.concatenate([xr, ends])
    return 0.5 * float(values.max() - values.min())


STEADY_PERIODS = 2.0  # the periods a steady amplitude is measured over, by default (Sec. 3.6)


def steady_amplitude(run: Trajectory, periods: float = STEADY_PERIODS) -> float:
    """Half the peak-to-peak of x_s over the run's last ``periods`` vibration periods (m),
    Sec. 3.6's measure.

    Parameters
    ----------
    run : Trajectory
        A Complex Model run (``atpid.simulate``).
    periods : float
        Vibration periods at the run's end, > 0 and within the run.
    """
    if not (is_number(periods) and periods > 0):
        raise ValueError(f"periods={periods!r}: must be a number of periods > 0")
    t_from = run.t_end - periods * run.period
    if t_from < run.t0:
        raise ValueError(f"periods={periods!r}: the run is shorter than {periods} periods")
    return amplitude_between(run, t_from, run.t_end)


def mean_amplitude(run: Trajectory, periods: int) -> tuple[float, float]:
    """Mean of the per-period half peak-to-peak amplitudes of x_s over the run's last
    ``periods`` whole periods, and its standard error (m): the robust steady response. The
    standard error is the spread of the per-period values over sqrt(periods), 0 for a
    periodic motion.

    Parameters
    ----------
    run : Trajectory
        A Complex Model run (``atpid.simulate``).
    periods : int
        Whole vibration periods at the run's end, >= 1 and within the run.
    """
    if not (isinstance(periods, (int, np.integer)) and not isinstance(periods, bool) and periods >= 1):
        raise ValueError(f"periods={periods!r}: must be a whole number of periods >= 1")
    edges = run.t_end - run.period * np.arange(periods, -1, -1)
    if edges[0] < run.t0 - 1e-9 * run.period:
        raise ValueError(f"periods={periods!r}: the run is shorter than {periods} periods")
    window = run.period_amplitudes(edges)
    error = float(np.std(window, ddof=1) / math.sqrt(periods)) if periods > 1 else math.nan
    return float(np.mean(window)), error


def amplitude_envelope(run: Trajectory) -> pd.DataFrame:
    """Per vibration period: time and half peak-to-peak of x_s (m)."""
    starts = np.arange(run.t0, run.t_end - run.period + 1e-12, run.period)
    ends = starts + run.period
    tr, xr = run.beam_extrema()
    # each period's turning points: tr[lo:hi], the times in [start, end)
    lo, hi = np.searchsorted(tr, starts), np.searchsorted(tr, ends)
    keep = np.flatnonzero(hi - lo >= 2)
    if not len(keep):
        return pd.DataFrame({"t": np.empty(0), "response_amplitude": np.empty(0)})
    bounds = np.column_stack([lo[keep], hi[keep]]).ravel()  # reduceat's even entries: [lo, hi)
    padded = np.append(xr, 0.0)  # hi may be len(xr)
    top, bottom = np.maximum.reduceat(padded, bounds)[::2], np.minimum.reduceat(padded, bounds)[::2]
    return pd.DataFrame({"t": ends[keep], "response_amplitude": 0.5 * (top - bottom)})


MEASURES = ("robust", "paper")


@dataclass(frozen=True)
class ObjectiveSettings:
    """How a height is judged: the steady response of a CM run from the common start (the
    ``objective`` config group).

    Parameters
    ----------
    measure : ``robust`` (default): the mean of the per-period half peak-to-peak amplitudes
        over ``window_periods`` periods after ``transient_periods``; ``paper``: the half
        peak-to-peak over the last ``pca.amplitude_periods`` (2) periods of a
        ``pca.cm_duration`` (5 s) run, Sec. 3.6, kept to reproduce the paper's numbers.
    transient_periods, window_periods : the robust measure's run, in vibration periods.
        The window is long enough that the measure's spread under 1e-6 perturbations of the
        start state is 0 on the regular branch and at most ~3 % (relative standard deviation)
        where the motion is intermittent; the paper's two periods spread by 5-11 % there
        (reports/benchmark.md).
    """

    measure: str = "robust"
    transient_periods: int = 10
    window_periods: int = 40

    def __post_init__(self) -> None:
        if self.measure not in MEASURES:
            raise ValueError(f"objective.measure={self.measure!r}: must be one of {', '.join(MEASURES)}")
        check_fields(self, "objective")
        if self.measure == "paper":  # the paper's measure: pca.amplitude_periods of a pca.cm_duration run
            warn_ignored(self, "objective", "objective.measure=paper", ("transient_periods", "window_periods"))


class Objective:
    """The steady response of a CM run from one fixed start, by height (m -> m).

    Every run starts from ``state`` at ``t0`` (the common start: the analytic first cycle's
    end, ``atpid.decision.optimise.tuning_objective``) and is judged by ``settings``; the
    paper's measure runs ``paper_duration`` s and takes the last ``paper_periods`` periods.
    The objective counts every run of a decision (``runs``, ``simulated_s``; ``count`` books
    the loop's too) and keeps the best judged height (``best``: height, value, its standard
    error, the run), so that the chosen height's run can be checked.
    """

    def __init__(
        self,
        plant: Plant,
        amplitude: float,
        frequency: float,
        state: np.ndarray,
        t0: float,
        settings: ObjectiveSettings = ObjectiveSettings(),
        solver: SolverSettings | None = None,
        *,
        paper_duration: float = 5.0,
        paper_periods: float = 2.0,
    ):
        self.state, self.t0 = state, t0
        self.amplitude = amplitude
        self.chain = Chain(plant, frequency, solver)  # every run from this start: checked once
        self.settings = settings
        if settings.measure == "paper":
            self.duration, self.periods = paper_duration, paper_periods
        else:
            self.periods = settings.window_periods
            self.duration = (settings.transient_periods + settings.window_periods + 1e-9) / frequency
        self.t_end = t0 + self.duration
        self.runs, self.simulated_s = 0, 0.0
        self.best: tuple[float, float, float, Trajectory] | None = None

    @property
    def label(self) -> str:
        """Which measure a number uses, as the tables say it."""
        s = self.settings
        if s.measure == "paper":
            return f"paper: half peak-to-peak, last {self.periods:g} periods of {self.duration:g} s"
        return f"robust: mean per-period amplitude, periods {s.transient_periods}-{s.transient_periods + self.periods}"

    def run(self, height: float, duration: float | None = None) -> Trajectory:
        """The CM run at ``height`` from the common start; ``duration`` overrides the run length."""
        t_end = self.t_end if duration is None else self.t0 + duration
        return self.count(self.chain.run(self.amplitude, height, self.state, self.t0, t_end))

    def count(self, run: Trajectory) -> Trajectory:
        """Book a CM run of this decision (one of the loop's, or of the search's)."""
        self.runs += 1
        self.simulated_s += run.t_end - run.t0
        return run

    def value(self, run: Trajectory) -> tuple[float, float]:
        """A run's value by ``settings`` and its standard error (NaN for the paper's measure);
        inf for a run the integrator stopped."""
        if not run.ok:
            return math.inf, math.nan
        if self.settings.measure == "paper":
            return steady_amplitude(run, self.periods), math.nan
        return mean_amplitude(run, self.periods)

    def judge(self, height: float) -> tuple[float, float, Trajectory]:
        """The measure at ``height``, its standard error (NaN for the paper's) and the run."""
        run = self.run(height)
        value, error = self.value(run)
        if self.best is None or value < self.best[1]:
            self.best = (height, value, error, run)
        return value, error, run

    def __call__(self, height: float) -> float:
        return self.judge(height)[0]
