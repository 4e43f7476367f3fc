"""The model-based Predictive Control Algorithm's loop (Sec. 3): from the Simplified Model's
height to h_PCA.

1. Simplified Model -> A_pred -> Eq. (15) -> h_1.
2. The analytic first cycle (Sec. 3.4): the grain leaves the floor with the beam's peak
   velocity, flies to the moving ceiling, takes the beam's velocity there and falls back; the
   floor state it reaches starts CM_1.
3. CM_i at h_i, chained from the current state; if the optimality criteria hold, stop;
   otherwise Eqs. (39)-(40) from the state at the end of the last floor impact of the run's
   first cycle give h_{i+1}.

The learned start (``pca.start=learned``) takes the predictor's height in place of the loop.
"""

from __future__ import annotations

import enum
import math
import os
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from atpid.decision.criteria import check_run
from atpid.decision.objective import Objective, steady_amplitude
from atpid.learned.predictor import HeightPredictor, load_predictor
from atpid.model.complex import SolverSettings, simulate
from atpid.model.plant import Plant
from atpid.model.simplified import (
    clamp_height,
    excitation_frequency,
    predict_height,
    simplified_phase,
)
from atpid.model.trajectory import Trajectory
from atpid.ranges import check_fields, warn_ignored
from atpid.settings import require_instance


@dataclass(frozen=True)
class PCASettings:
    """The model-based loop (the ``pca`` config group).

    Parameters
    ----------
    cm_duration : length of each Complex Model run, s (paper: 5 s).
    max_iterations : CM_i runs of the loop at most (paper: 2-3 needed).
    transient_periods : periods of each run left out of the criteria check.
    phase_before, phase_after : Eq. (3) window around a zero crossing of the beam, in periods.
    gamma : Eq. (5), the longest allowed contact in periods (paper: 0.1).
    amplitude_periods : periods at the run's end over which the steady amplitude is taken.
    fixed_point_tolerance : the loop stops when Eq. (39) returns a height within this fraction
        of the one it was given (a fixed point: another run would change nothing).
    start : where the search starts: ``pca`` (the loop above, the paper's) or ``learned``
        (the height predictor trained on design maps, ``atpid.learned.predictor``; no loop runs).
    learned_step, learned_runs : the learned start's search: it brackets the prediction at
        ``1 +- learned_step`` and closes in by golden sections, ``learned_runs`` CM runs at most
        (the prediction itself is one of them, so the decision is never worse than it).
    learned_unsure : where the map's nodes around the point, carried to its amplitude, differ
        from the prediction by more than this fraction (the optimum jumps between branches
        there), the search first judges each of them, one CM run apiece beyond
        ``learned_runs``, and brackets the prediction and, where one of them beats it, the best
        of them too, each within ``learned_runs`` (``HeightPredictor.alternatives``); 0: never.
    predictor : the predictor file a learned start reads (``python -m pipelines.studies.train_predictor``
        writes one); None: the one shipped for the paper's plant. Only with ``start="learned"``.
    """

    cm_duration: float = 5.0
    max_iterations: int = 5
    transient_periods: float = 5.0
    phase_before: float = 0.05
    phase_after: float = 0.25
    gamma: float = 0.1
    amplitude_periods: float = 2.0
    fixed_point_tolerance: float = 0.01
    start: str = "pca"
    learned_step: float = 0.03
    learned_runs: int = 6
    learned_unsure: float = 0.05
    predictor: str | None = None

    def __post_init__(self) -> None:
        if self.start not in STARTS:
            raise ValueError(f"pca.start={self.start!r}: must be one of {', '.join(STARTS)}")
        check_fields(self, "pca")
        if self.predictor is not None:
            if not isinstance(self.predictor, (str, os.PathLike)) or not str(self.predictor):
                raise ValueError(f"pca.predictor={self.predictor!r}: must be a predictor file's path")
            if self.start != "learned":
                raise ValueError(
                    f"pca.predictor={str(self.predictor)!r}: read only by a learned start; set pca.start=learned too"
                )
            object.__setattr__(self, "predictor", str(self.predictor))
        if self.start == "pca":
            warn_ignored(self, "pca", "pca.start=pca", ("learned_step", "learned_runs", "learned_unsure"))
        else:
            warn_ignored(self, "pca", "pca.start=learned", LOOP_KEYS)


STARTS = ("pca", "learned")
# the keys only the loop reads (a learned start runs no loop)
LOOP_KEYS = ("cm_duration", "max_iterations", "fixed_point_tolerance")


@dataclass(frozen=True)
class FirstCycle:
    """The analytic first cycle (Sec. 3.4), relative to the beam's static equilibrium.

    ``x_beam, v_beam, x_grain, v_grain`` at the grain's return to the floor (x_grain is the
    grain's centre, as the paper reports it); ``t_ceiling``, ``t_floor`` on the SM's time axis
    (beam at ``A_pred sin(2 pi f t)``); ``state`` and ``t0`` start CM_1 in absolute
    coordinates and excitation time. ``t_ceiling`` is NaN when the grain cannot reach the
    ceiling; CM_1 then starts with the grain on the floor.
    """

    x_beam: float
    v_beam: float
    x_grain: float
    v_grain: float
    t_ceiling: float
    t_floor: float
    state: np.ndarray
    t0: float


def first_cycle(plant: Plant, a_pred: float, height: float, frequency: float | None = None) -> FirstCycle:
    """The grain's first flight up and down, from the SM response (Sec. 3.4, Fig. 18).

    The grain leaves the floor at t = 0 with V = 2 pi f A_pred (Eq. 16) while the beam follows
    ``A_pred sin(2 pi f t)``; at the ceiling (which moves with the beam) it takes the beam's
    velocity and falls back ballistically to the floor.
    """
    f = excitation_frequency(plant, frequency)
    w = 2 * math.pi * f
    g, two_r = plant.gravity, plant.closed_height
    v0 = w * a_pred

    def beam(t, sin=math.sin):  # sin=np.sin: at an array of times
        return a_pred * sin(w * t)

    def first_root(fun, t_lo, t_hi, n=400):
        ts = np.linspace(t_lo, t_hi, n)
        vals = fun(ts, np.sin)  # the scan at once; the root on the scalar function
        k = np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
        return brentq(fun, ts[k[0]], ts[k[0] + 1], xtol=1e-14) if len(k) else math.nan

    period = 1 / f
    eps = 1e-9 * period

    def ceiling_gap(t, sin=math.sin):  # grain's top below the ceiling
        return beam(t, sin) + height - two_r - (v0 * t - 0.5 * g * t * t)

    t_c = first_root(ceiling_gap, eps, 3 * period)
    if not math.isfinite(t_c) or w * w * a_pred <= g:
        # Decision: the floor never decelerates faster than gravity, or the grain never reaches
        # the ceiling: no flight. CM_1 starts from the SM state at t = 0, grain on the floor.
        x_s = plant.beam_equilibrium
        state = np.array([x_s, v0, x_s, v0])
        t0 = simplified_phase(plant, f) / w
        return FirstCycle(0.0, v0, plant.grain_radius, v0, math.nan, 0.0, state, t0)
    x_c = v0 * t_c - 0.5 * g * t_c * t_c
    v_c = w * a_pred * math.cos(w * t_c)  # the grain takes the beam's velocity at the ceiling

    def floor_gap(t, sin=math.sin):
        tau = t - t_c
        return x_c + v_c * tau - 0.5 * g * tau * tau - beam(t, sin)

    t_f = first_root(floor_gap, t_c + eps, t_c + 3 * period)
    x_beam = beam(t_f)
    v_beam = w * a_pred * math.cos(w * t_f)
    v_grain = v_c - g * (t_f - t_c)
    x_s = plant.beam_equilibrium + x_beam
    state = np.array([x_s, v_beam, x_s, v_grain])
    # The SM response lags the base motion: the SM time axis starts phase/w after t = 0.
    t0 = t_f + simplified_phase(plant, f) / w
    return FirstCycle(x_beam, v_beam, x_beam + plant.grain_radius, v_grain, t_c, t_f, state, t0)


def starting_height(plant: Plant, a_pred: float, frequency: float) -> float:
    """h_1, the height the loop starts from: Eq. (15), clamped.

    Decision: where gravity pulls Eq. (15) down to 2r (small amplitudes: the grain cannot fly
    half a period), the ceiling would lock the grain and the first cycle has no flight; the
    loop then starts from Eq. (15) without its gravity term, as the paper's Sec. 4 suggests
    (a model without gravity serves the algorithm at least as well).
    """
    h = predict_height(plant, a_pred, frequency)
    if h <= plant.closed_height:
        h = clamp_height(plant, plant.closed_height + math.pi * a_pred)[0]
    return h


def general_height(
    plant: Plant, a_pred: float, x_beam: float, v_beam: float, v_grain: float, frequency: float | None = None
) -> float:
    """Eqs. (39)-(40): the height that sends a grain leaving the floor to the ceiling on time.

    ``x_beam`` is measured from the beam's static equilibrium (Decision: the Simplified Model's origin). t_c1 solves
    ``A_pred sin(2 pi f t_c1) = x_beam`` on the branch where the beam moves as ``v_beam`` says;
    t_c2 is the next instant of phase pi (the beam passing its equilibrium downwards).
    Unclamped; see ``clamp_height``.
    """
    f = excitation_frequency(plant, frequency)
    w = 2 * math.pi * f
    phase = math.asin(max(-1.0, min(1.0, x_beam / a_pred)))  # Decision: |x_beam| > A_pred clips
    if v_beam < 0:  # falling branch: phase in (pi/2, 3 pi/2)
        phase = math.pi - phase
    t_c1 = phase / w
    t_c2 = 1 / (2 * f) if phase < math.pi else 3 / (2 * f)
    dt = t_c2 - t_c1
    return (
        plant.closed_height
        + x_beam
        + v_grain * dt
        - 0.5 * plant.gravity * dt * dt
        - a_pred * math.sin(w * t_c2)  # Eq. (39); zero by the choice of t_c2, kept as written
    )


def cycle_end_state(run: Trajectory, period: float) -> tuple[float, np.ndarray] | None:
    """State at the end of the last floor impact of the run's first vibration cycle.

    Decision: the first cycle is the grain's first round trip, up to its first ceiling impact
    and back to the floor (the paper's Fig. 19b, whose state gives its 0.3922 m); it ends at
    the last floor release before the next ceiling impact that follows the grain's return to
    the floor (the grain may hit the ceiling more than once before it comes back). Without a
    ceiling impact in the first 1.5 periods it is the first period. None when no floor
    contact ends there.
    """
    t0 = run.t0
    walls, times = run.impact_walls, run.impact_times
    ceiling = times[(walls == 1) & (times > t0)]
    ends = run.releases(0)
    if len(ceiling) and ceiling[0] <= t0 + 1.5 * period:
        lo = ceiling[0]
        back = ends[ends > lo]  # floor releases after the first ceiling impact
        if not len(back):
            return None
        later = ceiling[ceiling > back[0]]
        hi = later[0] if len(later) else back[0] + period
    else:
        lo, hi = t0, t0 + period
    ends = ends[(ends > lo) & (ends <= hi)]
    if not len(ends):
        return None
    t = float(ends[-1])
    return t, run.at([t])[0]


class LoopOutcome(enum.Enum):
    """How the model-based loop ended (Sec. 3.5); the value is what the table says."""

    CRITERIA_MET = "criteria_met"  # Eqs. (1)-(5) hold in CM_i
    FIXED_POINT = "fixed_point"  # Eq. (39) returned h_i within pca.fixed_point_tolerance
    ITERATION_LIMIT = "iteration_limit"  # pca.max_iterations runs without either
    NO_CYCLE_END = "no_cycle_end"  # CM_i has no floor impact ending its first cycle
    CLAMPED_CLOSED = "clamped_closed"  # Eq. (39) asked for h <= 2r: a closed damper
    RUN_FAILED = "run_failed"  # the integrator stopped (a status of atpid.Status)
    LEARNED = "learned"  # no loop: the search started from the height predictor (pca.start=learned)


@dataclass
class LoopResult:
    """The model-based loop's end: the height it hands on, how it ended and why, the last
    run's failed criteria and two-period amplitude (NaN unless the criteria were met), and
    one row per run (``OptimisationResult.iterations``)."""

    height: float
    outcome: LoopOutcome
    failed: list[str]
    message: str
    amplitude: float
    rows: list[dict]
    alternatives: tuple[float, ...] = ()  # a learned start's heights to judge beside its own


def criteria_settings(pca: PCASettings) -> dict[str, float]:
    """The keywords of ``check_run`` that the loop's settings give."""
    return dict(
        transient_periods=pca.transient_periods,
        phase_before=pca.phase_before,
        phase_after=pca.phase_after,
        gamma=pca.gamma,
    )


def pca_loop(
    plant: Plant,
    amplitude: float,
    a_pred: float,
    objective: Objective,
    pca: PCASettings,
    solver: SolverSettings | None,
    frequency: float,
) -> LoopResult:
    """CM_i at h_i from the common start, Eq. (39) from each run's first-cycle end, until the
    optimality criteria hold, the height is a fixed point, or the loop cannot go on (Sec. 3.5).
    Every run is booked on ``objective``."""
    f = frequency
    state, t0 = objective.state, objective.t0  # CM_1 starts where every tuning run starts
    criteria = criteria_settings(pca)
    rows: list[dict] = []
    h = starting_height(plant, a_pred, f)
    outcome, failed, message, amplitude_met = LoopOutcome.ITERATION_LIMIT, [], "", math.nan
    for i in range(1, pca.max_iterations + 1):
        run = objective.count(
            simulate(plant, amplitude, h, t0 + pca.cm_duration, frequency=f, state=state, t0=t0, solver=solver)
        )
        if not run.ok:
            outcome, message = LoopOutcome.RUN_FAILED, f"CM_{i} at h={h:.4g} m: {run.status.value}"
            break
        crit = check_run(run, **criteria)
        failed = crit.failed
        amp = steady_amplitude(run, pca.amplitude_periods)
        rows.append(
            dict(
                iteration=i,
                height=h,
                t0=t0,
                x_s=state[0],
                v_s=state[1],
                x_g=state[2],
                v_g=state[3],
                criteria_met=crit.met,
                failed=",".join(failed),
                response_amplitude=amp,
            )
        )
        if crit.met:
            outcome, amplitude_met = LoopOutcome.CRITERIA_MET, amp
            break
        nxt = cycle_end_state(run, 1 / f)
        if nxt is None:
            outcome = LoopOutcome.NO_CYCLE_END
            message = f"CM_{i}: no floor impact ends its first cycle; the loop stops at h={h:.4g} m"
            break
        t0, state = nxt
        h_raw = general_height(plant, a_pred, state[0] - plant.beam_equilibrium, state[1], state[3], f)
        h_next, at_bound = clamp_height(plant, h_raw)
        if at_bound and h_next == plant.closed_height:
            outcome = LoopOutcome.CLAMPED_CLOSED
            message = f"CM_{i}: Eq. (39) gives {h_raw:.4g} m <= 2r; the loop stops at h={h:.4g} m"
            break
        if abs(h_next - h) <= pca.fixed_point_tolerance * h:
            outcome, h = LoopOutcome.FIXED_POINT, h_next
            message = (
                f"CM_{i}: Eq. (39) returns h={h:.4g} m again (within pca.fixed_point_tolerance) with the "
                f"criteria not met ({', '.join(failed)}); the search starts there"
            )
            break
        h = h_next
    if outcome is LoopOutcome.ITERATION_LIMIT:
        message = (
            f"criteria not met within {pca.max_iterations} iterations (the last run fails "
            f"{', '.join(failed)}); the search starts from the last prediction"
        )
    return LoopResult(h, outcome, failed, message, amplitude_met, rows)


def learned_start(plant: Plant, amplitude: float, frequency: float, predictor=None, unsure: float = 0.0) -> LoopResult:
    """The search's start from the height predictor (``pca.start=learned``): no loop runs.
    ``predictor`` defaults to the one shipped for the paper's plant; a plant or an amplitude
    outside its domain raises ``ValueError`` naming the parameter. With ``unsure`` > 0 the
    result carries the heights the search judges beside the prediction where the map's nodes
    around the point disagree with it (``pca.learned_unsure``)."""
    require_instance("predictor", predictor, HeightPredictor, optional=True)
    predictor = predictor if predictor is not None else load_predictor(None)
    h = predictor.predict_for(plant, amplitude, frequency=frequency)
    others = tuple(predictor.alternatives(plant, amplitude, unsure, prediction=h)) if unsure > 0 else ()
    message = f"the search starts from the height predictor's {h:.4g} m ({predictor.name}); no PCA loop ran"
    if others:
        message += f"; unsure there, it judges the map's {', '.join(f'{v:.4g}' for v in others)} m too"
    return LoopResult(h, LoopOutcome.LEARNED, [], message, math.nan, [], others)
