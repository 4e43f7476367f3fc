"""Optimality criteria of the grain's motion, Eqs. (1)-(5).

A Complex Model run meets them when, in every vibration period after a transient:
(1)/(2) at each impact the grain and the wall it hits move in opposite directions;
(3) each impact falls where |v_s| is at its maximum or falling: between ``phase_before``
    periods before and ``phase_after`` periods after a zero crossing of x_s - x_eq (Decision);
(4) there is at least one impact;
(5) no contact lasts ``gamma`` periods or longer (no sticking).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from atpid.model import _kernel as K
from atpid.model.trajectory import Trajectory, wall_velocity
from atpid.settings import require_instance, require_positive

CRITERIA = {
    "opposite_directions": "Eqs. (1)-(2): grain and wall move in opposite directions at impact",
    "impact_phase": "Eq. (3): impact near the beam's maximum velocity or while it falls",
    "impact_every_period": "Eq. (4): at least one impact in every period",
    "no_sticking": "Eq. (5): contact shorter than gamma T",
}


@dataclass(frozen=True)
class CriteriaResult:
    """Outcome per checked period; ``met`` when every period passes every criterion.

    ``columns`` holds the per-period arrays (``period``, ``t_start``, ``impacts`` and one
    boolean per criterion); ``periods`` is them as a DataFrame, built when first asked for: a
    decision reads only the verdict, and the frame cost more than the check itself."""

    columns: dict[str, np.ndarray]
    start: str = "the run given"  # which run was judged, from which start

    @functools.cached_property
    def periods(self) -> pd.DataFrame:
        """One row per checked period: its start, its impacts, and each criterion's verdict."""
        return pd.DataFrame(self.columns)

    @property
    def met(self) -> bool:
        return bool(len(self.columns["period"])) and not self.failed

    @property
    def failed(self) -> list[str]:
        """Names of the criteria that failed in at least one period."""
        if not len(self.columns["period"]):
            return ["impact_every_period"]
        return [name for name in CRITERIA if not self.columns[name].all()]

    def summary(self) -> str:
        """One line: which run, over how many periods, and the verdict."""
        verdict = "met" if self.met else "failed: " + ", ".join(self.failed)
        return f"Eqs. (1)-(5) over {len(self.columns['period'])} periods of {self.start}: {verdict}"

    def __repr__(self) -> str:
        return f"CriteriaResult({self.summary()})"


def check_impacts(
    impacts: pd.DataFrame,
    zero_crossings: np.ndarray,
    period: float,
    t_from: float,
    t_to: float,
    *,
    phase_before: float = 0.05,
    phase_after: float = 0.25,
    gamma: float = 0.1,
) -> CriteriaResult:
    """Evaluate Eqs. (1)-(5) on an impact table over the periods in [t_from, t_to].

    Parameters
    ----------
    impacts : DataFrame
        Columns ``t, wall ('floor'|'ceiling'), wall_velocity, grain_velocity, duration`` (s, m/s);
        a NaN duration is a contact still under way at ``t_to``.
    zero_crossings : array
        Times (s) at which x_s - x_eq crosses zero.
    period : float
        Vibration period T in s.
    """
    return _check(
        impacts["t"].to_numpy(float),
        (impacts["wall"] == "floor").to_numpy(),
        impacts["wall_velocity"].to_numpy(float),
        impacts["grain_velocity"].to_numpy(float),
        impacts["duration"].to_numpy(float),
        zero_crossings,
        period,
        t_from,
        t_to,
        phase_before,
        phase_after,
        gamma,
    )


def _check(t, floor, v_wall, v_grain, duration, zero_crossings, period, t_from, t_to, phase_before, phase_after, gamma):
    """``check_impacts`` on the impact table's columns as arrays."""
    if not (period > 0 and math.isfinite(period)):
        raise ValueError(f"period={period!r}: must be > 0")
    for name, value in (("phase_before", phase_before), ("phase_after", phase_after), ("gamma", gamma)):
        require_positive(f"pca.{name}", value)
    n = max(int(math.floor((t_to - t_from) / period + 1e-9)), 0)
    duration = np.where(np.isnan(duration), t_to - t, duration)  # still touching at the end
    # Eqs. (1)-(2): the floor rises into a falling grain; the ceiling falls onto a rising one.
    opposite = np.where(floor, (v_wall > 0) & (v_grain < 0), (v_wall < 0) & (v_grain > 0))
    # Eq. (3): signed distance to the nearest zero crossing of the beam's displacement.
    zc = np.sort(np.asarray(zero_crossings, float))
    if len(zc):
        idx = np.clip(np.searchsorted(zc, t), 1, len(zc)) - 1
        after = t - zc[idx]  # time since the previous crossing
        nxt = np.minimum(idx + 1, len(zc) - 1)
        before = zc[nxt] - t  # time to the next crossing
        in_phase = ((after >= 0) & (after <= phase_after * period)) | (
            (before >= 0) & (before <= phase_before * period)
        )
    else:
        in_phase = np.zeros(len(t), bool)
    short = duration < gamma * period
    # the period of each impact: [t_from + k T, t_from + (k + 1) T), those outside the n periods dropped
    edges = t_from + np.arange(n + 1) * period
    k = np.searchsorted(edges, t, side="right") - 1
    inside = (k >= 0) & (k < n) & (t < edges[-1])
    k = k[inside]

    def every(ok):  # per period: no impact in it fails the criterion
        return np.bincount(k, weights=~ok[inside], minlength=n) == 0

    count = np.bincount(k, minlength=n)
    return CriteriaResult(
        {
            "period": np.arange(n),
            "t_start": edges[:-1],
            "impacts": count,
            "opposite_directions": every(opposite),
            "impact_phase": every(in_phase),
            "impact_every_period": count > 0,
            "no_sticking": every(short),
        }
    )


def beam_zero_crossings(run: Trajectory) -> np.ndarray:
    """Times at which x_s crosses the beam's static equilibrium (Decision: the Simplified Model's origin)."""
    x = run.knots_y[:, 0] - run.plant.beam_equilibrium
    t = run.knots_t
    i = np.nonzero((np.sign(x[:-1]) != np.sign(x[1:])) & (t[1:] > t[:-1]))[0]
    frac = x[i] / (x[i] - x[i + 1])
    return t[i] + frac * (t[i + 1] - t[i])  # linear between steps: a ~1e-6 T error is immaterial


def check_run(
    run: Trajectory,
    *,
    transient_periods: float = 5.0,
    phase_before: float = 0.05,
    phase_after: float = 0.25,
    gamma: float = 0.1,
) -> CriteriaResult:
    """Eqs. (1)-(5) on a Complex Model run, over the periods after ``transient_periods``; the
    result says which run it judged (``start``). ``atpid.check_height`` judges a height in the
    decision's own run, from the common start, as ``criteria_at_h_opt`` does.

    Parameters
    ----------
    run : Trajectory
        A Complex Model run (``atpid.simulate``).
    transient_periods : float
        Periods at the start of the run left unjudged.
    phase_before, phase_after, gamma : float
        The criteria's tolerances (``pca.phase_before``, ``pca.phase_after``, ``pca.gamma``).
    """
    require_instance("run", run, Trajectory)
    raw = run.impact_records  # the impact table's columns, without building it
    result = _check(
        raw[:, K.I_T],
        raw[:, K.I_WALL] == 0,
        wall_velocity(raw),
        raw[:, K.I_VG],
        raw[:, K.I_DUR],
        beam_zero_crossings(run),
        run.period,
        run.t0 + transient_periods * run.period,
        run.t_end,
        phase_before,
        phase_after,
        gamma,
    )
    return dataclasses.replace(result, start=_start_of(run))


def _start_of(run) -> str:
    rest = run.plant.rest_state()
    state = np.array([run.x_s[0], run.v_s[0], run.x_g[0], run.v_g[0]])
    if np.allclose(state, rest, rtol=0, atol=1e-12):
        return f"the run from rest at t0 = {run.t0:g} s (to {run.t_end:g} s)"
    return f"the run from its own state at t0 = {run.t0:.4g} s (to {run.t_end:g} s)"
