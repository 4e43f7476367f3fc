"""The model-based Predictive Control Algorithm (Sec. 3) and ``optimise_height``.

1. Simplified Model -> A_pred -> Eq. (15) -> h_1.
2. The analytic first cycle (Sec. 3.4): the grain leaves the floor with the beam's peak
   velocity, flies to the moving ceiling, takes the beam's velocity there and falls back; the
   floor state it reaches starts CM_1.
3. CM_i at h_i, chained from the current state; if the optimality criteria hold, stop;
   otherwise Eqs. (39)-(40) from the state at the end of the last floor impact of the run's
   first cycle give h_{i+1}.
4. Precise tuning around h_PCA (``atpid.tuning``).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from .complex_model import SolverSettings, Trajectory, check_run_memory, check_steps, compile_kernels, simulate
from .criteria import CriteriaResult, check_run
from .objective import Objective, ObjectiveSettings, steady_amplitude
from .plant import Plant
from .predictor import HeightPredictor, load_predictor
from .ranges import check_fields, warn_ignored
from .settings import require_instance
from .simplified_model import (
    clamp_height,
    closed_amplitude,
    excitation_frequency,
    predict_height,
    simplified_amplitude,
    simplified_phase,
)
from .tuning import SearchResult, TuningSettings, cliff_search, precise_tuning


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
        (the height predictor trained on design maps, ``atpid.predictor``; no loop runs).
    learned_step, learned_runs : the learned start's search: it brackets the prediction at
        ``1 +- learned_step`` and closes in by golden sections, ``learned_runs`` CM runs at most
        (the prediction itself is one of them, so the decision is never worse than it).
    predictor : the predictor file a learned start reads (``python -m pipelines.train_predictor``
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
            warn_ignored(self, "pca", "pca.start=pca", ("learned_step", "learned_runs"))
        else:
            warn_ignored(self, "pca", "pca.start=learned", LOOP_KEYS)


STARTS = ("pca", "learned")
# the keys only the loop reads (a learned start runs no loop)
LOOP_KEYS = ("cm_duration", "max_iterations", "fixed_point_tolerance")


@dataclass(frozen=True)
class DecisionSettings:
    """Everything a height decision reads besides the plant and the excitation: the loop
    (``pca``), the search after it (``tuning``), the measure that judges a height
    (``objective``) and the integrator (``solver``). ``DecisionSettings.paper()`` is the
    paper's precise tuning judged by its two-period measure.

    Parameters
    ----------
    pca : PCASettings
        The loop (and the learned start).
    tuning : TuningSettings
        The search after the loop.
    objective : ObjectiveSettings
        The measure that judges a height.
    solver : SolverSettings, optional
        The integrator's tolerances and limits (its defaults when None).
    """

    pca: PCASettings = PCASettings()
    tuning: TuningSettings = TuningSettings()
    objective: ObjectiveSettings = ObjectiveSettings()
    solver: SolverSettings | None = None

    def __post_init__(self) -> None:
        for key, cls in (("pca", PCASettings), ("tuning", TuningSettings), ("objective", ObjectiveSettings)):
            require_instance(key, getattr(self, key), cls)
        require_instance("solver", self.solver, SolverSettings, optional=True)

    @classmethod
    def paper(cls, **kw) -> DecisionSettings:
        """The paper's Sec. 3.6: precise tuning, judged by the half peak-to-peak of two periods."""
        return cls(**{"tuning": TuningSettings.paper(), "objective": ObjectiveSettings(measure="paper"), **kw})

    def replace(self, **kw) -> DecisionSettings:
        return dataclasses.replace(self, **kw)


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

    def beam(t):
        return a_pred * math.sin(w * t)

    def first_root(fun, t_lo, t_hi, n=400):
        ts = np.linspace(t_lo, t_hi, n)
        vals = np.array([fun(t) for t in ts])
        k = np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
        return brentq(fun, ts[k[0]], ts[k[0] + 1], xtol=1e-14) if len(k) else math.nan

    period = 1 / f
    eps = 1e-9 * period

    def ceiling_gap(t):  # grain's top below the ceiling
        return beam(t) + height - two_r - (v0 * t - 0.5 * g * t * t)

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

    def floor_gap(t):
        tau = t - t_c
        return x_c + v_c * tau - 0.5 * g * tau * tau - beam(t)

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


@dataclass
class OptimisationResult:
    """Everything ``optimise_height`` found for one operating point.

    Heights and amplitudes in m, percentages in %, times in s.

    Attributes
    ----------
    amplitude, grain_mass, gravity, frequency : float
        The operating point: base amplitude A (m), grain fraction mu, g (m/s^2), drive (Hz).
    a_pred : float
        Simplified Model response amplitude, Eq. (23).
    h_pred, h_pred_clamped : float, bool
        Eq. (15) height, clamped to [2r, max_height], and whether the clamp bit.
    start : str
        Where the search started (``pca.start``): ``pca`` or ``learned``.
    h_pca : float
        The height the search starts from: the PCA loop's last Eq. (39) height, or with
        ``start="learned"`` the height predictor's (no loop runs; ``error_pct`` is then the
        predictor's error against h_opt).
    h_opt : float
        The height the search chose.
    x_ud, x_od, x_od_error : float
        Closed-damper amplitude; the response at h_opt by ``measure``, and its standard error
        (robust measure; NaN for the paper's).
    x_pca : float
        Two-period amplitude of the loop's last run.
    measure, search : str
        The response measure that judged every height, and the search (``tuning.method``).
    loop_outcome : str
        How the loop ended (``LoopOutcome``: criteria_met, fixed_point, iteration_limit,
        no_cycle_end, clamped_closed, run_failed; ``learned`` when none ran).
    criteria_met, failed_criteria : bool, list of str
        Whether Eqs. (1)-(5) held in the loop's last run, and which failed.
    criteria_at_h_opt, failed_at_h_opt : bool, list of str
        The same in h_opt's own run from the common start.
    pca_iterations, tuning_iterations, cm_runs : int
        Loop runs, search steps, all Complex Model runs of the decision.
    simulated_s, compute_s : float
        Simulated time of those runs, and the decision's wall-clock time (measured).
    status, message : str, str or None
        ``ok`` when a height with a finite response was found, else ``failed``; why.
    iterations, candidates : DataFrame
        The loop's runs, and the search's candidates (the paper's Fig. 24 red points).
    """

    amplitude: float
    grain_mass: float
    gravity: float
    frequency: float
    a_pred: float
    h_pred: float
    h_pred_clamped: bool
    start: str
    h_pca: float
    h_opt: float
    x_ud: float
    x_od: float
    x_od_error: float  # standard error of x_od (robust measure; NaN for the paper's)
    x_pca: float
    measure: str  # which measure x_od and every candidate's amplitude use
    search: str  # tuning.method
    loop_outcome: str  # LoopOutcome
    criteria_met: bool  # the loop met the criteria (loop_outcome == "criteria_met")
    failed_criteria: list[str]  # in the loop's last run
    criteria_at_h_opt: bool  # Eqs. (1)-(5) in h_opt's own run from the common start
    failed_at_h_opt: list[str]
    pca_iterations: int
    tuning_iterations: int
    cm_runs: int
    simulated_s: float  # simulated time of all those CM runs, s
    compute_s: float
    status: str
    message: str | None
    iterations: pd.DataFrame = field(repr=False)
    candidates: pd.DataFrame = field(repr=False)

    @property
    def efficiency_pct(self) -> float:
        """d = (X_ud - X_od) / X_ud 100 % (Sec. 4)."""
        return 100 * (self.x_ud - self.x_od) / self.x_ud

    @property
    def error_pct(self) -> float:
        """PCA error |h_PCA - h_opt| / h_opt 100 % (Figs. 27b-29b)."""
        return 100 * abs(self.h_pca - self.h_opt) / self.h_opt

    @property
    def error_pred_pct(self) -> float:
        """Error of the bare Eq. (15) height, |h_pred - h_opt| / h_opt 100 %."""
        return 100 * abs(self.h_pred - self.h_opt) / self.h_opt

    def __repr__(self) -> str:
        return (
            f"OptimisationResult({self.status}: h_opt = {self.h_opt:.4g} m, d = {self.efficiency_pct:.1f} % "
            f"at A = {self.amplitude:g} m, mu = {self.grain_mass:g}, g = {self.gravity:g} m/s^2; "
            f"{self.cm_runs} CM runs)"
        )

    def summary(self) -> str:
        """The decision in a few lines, with units: what predicted, looped and searched gave."""
        start = "the PCA loop" if self.start == "pca" else "the height predictor (no loop)"
        lines = [
            f"height decision at A = {self.amplitude:g} m, mu = {self.grain_mass:g}, g = {self.gravity:g} m/s^2, "
            f"f = {self.frequency:.4g} Hz: {self.status}",
            f"  Simplified Model: A_pred = {self.a_pred:.4g} m, h_pred = {self.h_pred:.4g} m (Eq. 15)"
            + (" (clamped)" if self.h_pred_clamped else ""),
            f"  start, from {start}: h = {self.h_pca:.4g} m ({self.loop_outcome})",
            f"  search ({self.search}): h_opt = {self.h_opt:.4g} m, X_od = {self.x_od:.4g} m "
            f"against X_ud = {self.x_ud:.4g} m: d = {self.efficiency_pct:.1f} %",
            f"  measure: {self.measure}",
            "  criteria (Eqs. 1-5) in h_opt's run from the common start: "
            + ("met" if self.criteria_at_h_opt else "failed: " + ", ".join(self.failed_at_h_opt)),
            f"  cost: {self.cm_runs} CM runs, {self.simulated_s:.3g} s simulated, {1e3 * self.compute_s:.0f} ms",
        ]
        if self.message:
            lines.append(f"  note: {self.message}")
        return "\n".join(lines)

    def to_row(self) -> dict[str, object]:
        row = {k: v for k, v in asdict(self).items() if k not in ("iterations", "candidates")}
        row.update(efficiency_pct=self.efficiency_pct, error_pct=self.error_pct, error_pred_pct=self.error_pred_pct)
        return row

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame([self.to_row()])


def tuning_objective(
    plant: Plant,
    amplitude: float,
    settings: DecisionSettings = DecisionSettings(),
    *,
    frequency: float | None = None,
) -> Objective:
    """The objective every search uses: the steady response (``settings.objective``) of a CM
    run from the analytic first-cycle state (the start of CM_1), as a function of the height."""
    f = excitation_frequency(plant, frequency)
    a_pred = simplified_amplitude(plant, amplitude, f)
    cycle = first_cycle(plant, a_pred, starting_height(plant, a_pred, f), f)
    pca = settings.pca
    return Objective(
        plant,
        amplitude,
        f,
        cycle.state,
        cycle.t0,
        settings.objective,
        settings.solver,
        paper_duration=pca.cm_duration,
        paper_periods=pca.amplitude_periods,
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


def criteria_settings(pca: PCASettings) -> dict[str, float]:
    """The keywords of ``check_run`` that the loop's settings give."""
    return dict(
        transient_periods=pca.transient_periods,
        phase_before=pca.phase_before,
        phase_after=pca.phase_after,
        gamma=pca.gamma,
    )


def pca_loop(
    plant: Plant, amplitude: float, a_pred: float, measure: Objective, settings: DecisionSettings, frequency: float
) -> LoopResult:
    """CM_i at h_i from the common start, Eq. (39) from each run's first-cycle end, until the
    optimality criteria hold, the height is a fixed point, or the loop cannot go on (Sec. 3.5).
    Every run is booked on ``measure``."""
    pca, solver, f = settings.pca, settings.solver, frequency
    state, t0 = measure.state, measure.t0  # CM_1 starts where every tuning run starts
    criteria = criteria_settings(pca)
    rows: list[dict] = []
    h = starting_height(plant, a_pred, f)
    outcome, failed, message, amplitude_met = LoopOutcome.ITERATION_LIMIT, [], "", math.nan
    for i in range(1, pca.max_iterations + 1):
        run = measure.count(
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


def learned_start(plant: Plant, amplitude: float, frequency: float, predictor=None) -> LoopResult:
    """The search's start from the height predictor (``pca.start=learned``): no loop runs.
    ``predictor`` defaults to the one shipped for the paper's plant; a plant or an amplitude
    outside its domain raises ``ValueError`` naming the parameter."""
    require_instance("predictor", predictor, HeightPredictor, optional=True)
    predictor = predictor if predictor is not None else load_predictor(None)
    h = predictor.predict_for(plant, amplitude, frequency=frequency)
    message = f"the search starts from the height predictor's {h:.4g} m ({predictor.name}); no PCA loop ran"
    return LoopResult(h, LoopOutcome.LEARNED, [], message, math.nan, [])


def search_height(measure: Objective, h_start: float, plant: Plant, settings: DecisionSettings) -> SearchResult:
    """The search from ``h_start`` within [2r, max_height]; every candidate is judged alike, by
    a run from the objective's common start. A learned start brackets the prediction narrowly
    (``pca.learned_step``) within ``pca.learned_runs`` runs, climbs only where the response
    falls by more than ``tuning.tolerance`` (a prediction on the flat plateau just above the
    cliff finds the edge below it) and probes no plateau: the predictor was trained on the
    searches' own choices, plateau or edge."""
    bounds = (plant.closed_height, plant.max_height)
    tuning, pca = settings.tuning, settings.pca
    if pca.start == "learned":
        local = dataclasses.replace(
            tuning, method="cliff", step_fraction=pca.learned_step, probes=0, max_iterations=pca.learned_runs
        )
        return cliff_search(measure, h_start, settings=local, bounds=bounds, climb_margin=tuning.tolerance)
    if tuning.method == "paper":
        return precise_tuning(measure, h_start, settings=tuning, bounds=bounds)
    return cliff_search(measure, h_start, settings=tuning, bounds=bounds)


def check_height(
    plant: Plant,
    amplitude: float,
    height: float,
    settings: DecisionSettings = DecisionSettings(),
    *,
    frequency: float | None = None,
) -> CriteriaResult:
    """Eqs. (1)-(5) at ``height`` in the run that the decision judges it by: from the common
    start (the analytic first-cycle state), as ``criteria_at_h_opt`` is judged; a run from rest
    (``check_run(simulate(...))``) may differ in its first periods.

    Parameters
    ----------
    plant : Plant
    amplitude : float
        Base excitation amplitude A (m).
    height : float
        The container height to judge (m).
    settings : DecisionSettings
        The decision's settings (its measure's run length, the criteria's tolerances).
    frequency : float, optional
        Excitation frequency (Hz); the closed damper's resonance by default.
    """
    require_instance("settings", settings, DecisionSettings)
    measure = tuning_objective(plant, amplitude, settings, frequency=frequency)
    result = check_run(measure.run(height), **criteria_settings(settings.pca))
    start = f"the decision's run at h = {height:.4g} m from the common start (the first-cycle state at t0 = "
    return dataclasses.replace(result, start=f"{start}{measure.t0:.4g} s)")


def check_decision_runs(settings: DecisionSettings, frequency: float) -> None:
    """The decision's runs, sized up front (``optimise_height`` and ``OperatingPoint.validate``
    alike): the loop's CM runs and each judged height's run (transient and window periods)
    against a job's memory and the step limit, and a CM run long enough for the periods it is
    measured over. The error names the key that made the run what it is."""
    pca, objective = settings.pca, settings.objective
    judged = (objective.transient_periods + objective.window_periods) / frequency
    longer = "transient_periods" if objective.transient_periods > objective.window_periods else "window_periods"
    runs = [
        ("pca.cm_duration", pca.cm_duration, pca.cm_duration),
        (f"objective.{longer}", getattr(objective, longer), judged),
    ]
    for key, value, duration in runs:
        check_run_memory(key, value, duration, frequency)
        check_steps(settings.solver or SolverSettings(), duration, f"{key}={value:g}")
    measured = pca.amplitude_periods / frequency
    if pca.cm_duration <= measured:
        raise ValueError(
            f"pca.cm_duration={pca.cm_duration!r}: a CM run is measured over its last pca.amplitude_periods="
            f"{pca.amplitude_periods:g} periods ({measured:.3g} s); make it longer"
        )


def optimise_height(
    plant: Plant,
    amplitude: float,
    settings: DecisionSettings = DecisionSettings(),
    *,
    frequency: float | None = None,
    predictor=None,
) -> OptimisationResult:
    """The model-based PCA and the height search for one operating point (Secs. 3.4-3.6).

    Parameters
    ----------
    plant : Plant
    amplitude : float
        Base excitation amplitude A in m.
    settings : DecisionSettings
        The loop, the search after it (``DecisionSettings.paper()`` for the paper's precise
        tuning and measure), the measure that judges a height, and the integrator.
    frequency : float, optional
        Excitation frequency in Hz; default the closed-damper resonance, Eq. (19).
    predictor : HeightPredictor, optional
        With ``settings.pca.start="learned"`` (and only then: without it, it is refused), the
        predictor to start from; default ``settings.pca.predictor``'s file, else the one
        shipped for the paper's plant.

    Returns
    -------
    OptimisationResult
        Its ``status`` is ``ok`` when a height with a finite response was found, ``failed``
        otherwise; ``loop_outcome`` says how the loop ended and ``criteria_at_h_opt`` whether
        Eqs. (1)-(5) hold in h_opt's own run. ``summary()`` says it in a few lines.
    """
    require_instance("plant", plant, Plant)
    require_instance("settings", settings, DecisionSettings)
    require_instance("predictor", predictor, HeightPredictor, optional=True)
    pca = settings.pca
    if predictor is not None and pca.start != "learned":
        raise ValueError(
            "predictor=: read only by a learned start; pass settings=atpid.DecisionSettings("
            "atpid.PCASettings(start='learned')) too"
        )
    if pca.start == "learned" and predictor is None:
        predictor = load_predictor(pca.predictor)
    f = excitation_frequency(plant, frequency)
    check_decision_runs(settings, f)
    compile_kernels()  # compute_s times the decision, never a one-off compile
    start = time.perf_counter()
    a_pred = simplified_amplitude(plant, amplitude, f)
    measure = tuning_objective(plant, amplitude, settings, frequency=f)
    if pca.start == "learned":
        loop = learned_start(plant, amplitude, f, predictor)
    else:
        loop = pca_loop(plant, amplitude, a_pred, measure, settings, f)
    search = search_height(measure, loop.height, plant, settings)
    compute_s = time.perf_counter() - start
    return decision_result(plant, amplitude, f, a_pred, settings, loop, search, measure, compute_s)


def decision_result(
    plant: Plant,
    amplitude: float,
    frequency: float,
    a_pred: float,
    settings: DecisionSettings,
    loop: LoopResult,
    search: SearchResult,
    measure: Objective,
    compute_s: float,
) -> OptimisationResult:
    """The decision's record: the SM, the loop's end, the search's choice, and h_opt's own run
    checked against the optimality criteria."""
    h_pred, clamped = clamp_height(plant, predict_height(plant, a_pred, frequency, clamp=False))
    status, message, x_od_error, opt_crit = "ok", loop.message, math.nan, None
    # every search returns the lowest value it evaluated: the objective's best run is h_opt's
    if measure.best is not None and measure.best[0] == search.height and math.isfinite(search.response_amplitude):
        _, _, x_od_error, at_opt = measure.best
        opt_crit: CriteriaResult | None = check_run(at_opt, **criteria_settings(settings.pca))
    else:
        status, message = "failed", message or "no candidate height gave a finite response"
    return OptimisationResult(
        amplitude=float(amplitude),
        grain_mass=plant.grain_mass,
        gravity=plant.gravity,
        frequency=frequency,
        a_pred=a_pred,
        h_pred=h_pred,
        h_pred_clamped=clamped,
        start=settings.pca.start,
        h_pca=loop.height,
        h_opt=search.height,
        x_ud=closed_amplitude(plant, amplitude, frequency),
        x_od=search.response_amplitude,
        x_od_error=x_od_error,
        x_pca=loop.amplitude,
        measure=measure.label,
        search=settings.tuning.method if settings.pca.start == "pca" else "cliff (learned start)",
        loop_outcome=loop.outcome.value,
        criteria_met=loop.outcome is LoopOutcome.CRITERIA_MET,
        failed_criteria=loop.failed,
        criteria_at_h_opt=bool(opt_crit is not None and opt_crit.met),
        failed_at_h_opt=[] if opt_crit is None else opt_crit.failed,
        pca_iterations=len(loop.rows),
        tuning_iterations=search.evaluations - 1,
        cm_runs=measure.runs,
        simulated_s=measure.simulated_s,
        compute_s=compute_s,
        status=status,
        message=message or None,
        iterations=pd.DataFrame(loop.rows),
        candidates=search.candidates,
    )
