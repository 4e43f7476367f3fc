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

import enum
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from .complex_model import SolverSettings, Trajectory, check_run_memory, compile_kernels, simulate
from .criteria import check_run
from .plant import Plant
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

    cm_duration : length of each Complex Model run, s (paper: 5 s).
    max_iterations : CM_i runs of the loop at most (paper: 2-3 needed).
    transient_periods : periods of each run left out of the criteria check.
    phase_before, phase_after : Eq. (3) window around a zero crossing of the beam, in periods.
    gamma : Eq. (5), the longest allowed contact in periods (paper: 0.1).
    amplitude_periods : periods at the run's end over which the steady amplitude is taken.
    fixed_point_tolerance : the loop stops when Eq. (39) returns a height within this fraction
        of the one it was given (a fixed point: another run would change nothing).
    """

    cm_duration: float = 5.0
    max_iterations: int = 5
    transient_periods: float = 5.0
    phase_before: float = 0.05
    phase_after: float = 0.25
    gamma: float = 0.1
    amplitude_periods: float = 2.0
    fixed_point_tolerance: float = 0.01

    def __post_init__(self) -> None:
        check_fields(self, "pca")


MEASURES = ("robust", "paper")


@dataclass(frozen=True)
class ObjectiveSettings:
    """How a height is judged: the steady response of a CM run from the common start (the
    ``objective`` config group).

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
    h_pca : float
        The height the PCA loop hands to the search (its last Eq. (39) height).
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
        no_cycle_end, clamped_closed, run_failed).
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

    def to_row(self) -> dict[str, object]:
        row = {k: v for k, v in asdict(self).items() if k not in ("iterations", "candidates")}
        row.update(efficiency_pct=self.efficiency_pct, error_pct=self.error_pct, error_pred_pct=self.error_pred_pct)
        return row

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame([self.to_row()])


class _Objective:
    """Steady response of a CM run from one fixed start, by height (m -> m); counts its runs
    and keeps the best one (``best``), so that the chosen height's run can be checked."""

    def __init__(self, plant, amplitude, frequency, state, t0, pca: PCASettings, measure: ObjectiveSettings, solver):
        self.state, self.t0 = state, t0  # the common start of every run
        self.args = (plant, amplitude)
        self.kw = dict(frequency=frequency, state=state, t0=t0, solver=solver)
        self.settings = measure
        if measure.measure == "paper":
            self.duration, self.periods = pca.cm_duration, pca.amplitude_periods
        else:
            self.periods = measure.window_periods
            self.duration = (measure.transient_periods + measure.window_periods + 1e-9) / frequency
        self.t_end = t0 + self.duration
        self.runs, self.simulated_s = 0, 0.0  # every CM run of the decision, the loop's included
        self.best: tuple[float, float, float, Trajectory] | None = None  # height, value, its error, run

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
        return self.count(simulate(*self.args, height, t_end, **self.kw))

    def count(self, run: Trajectory) -> Trajectory:
        """Book a CM run of this decision (one of the loop's, or of the search's)."""
        self.runs += 1
        self.simulated_s += run.t_end - run.t0
        return run

    def judge(self, height: float) -> tuple[float, float, Trajectory]:
        """The measure at ``height``, its standard error (NaN for the paper's) and the run."""
        run = self.run(height)
        if not run.ok:
            value, error = math.inf, math.nan
        elif self.settings.measure == "paper":
            value, error = run.steady_amplitude(self.periods), math.nan
        else:
            value, error = run.mean_amplitude(self.periods)
        if self.best is None or value < self.best[1]:
            self.best = (height, value, error, run)
        return value, error, run

    def __call__(self, height: float) -> float:
        return self.judge(height)[0]


def tuning_objective(
    plant: Plant,
    amplitude: float,
    *,
    frequency: float | None = None,
    pca: PCASettings = PCASettings(),
    objective: ObjectiveSettings = ObjectiveSettings(),
    solver: SolverSettings | None = None,
) -> _Objective:
    """The objective every search uses: the steady response (``objective.measure``) of a CM
    run from the analytic first-cycle state (the start of CM_1), as a function of the height."""
    f = excitation_frequency(plant, frequency)
    a_pred = simplified_amplitude(plant, amplitude, f)
    cycle = first_cycle(plant, a_pred, starting_height(plant, a_pred, f), f)
    return _Objective(plant, amplitude, f, cycle.state, cycle.t0, pca, objective, solver)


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


def optimise_height(
    plant: Plant,
    amplitude: float,
    *,
    frequency: float | None = None,
    pca: PCASettings = PCASettings(),
    tuning: TuningSettings = TuningSettings(),
    objective: ObjectiveSettings = ObjectiveSettings(),
    solver: SolverSettings | None = None,
) -> OptimisationResult:
    """The model-based PCA and the height search for one operating point (Secs. 3.4-3.6).

    Parameters
    ----------
    plant : Plant
    amplitude : float
        Base excitation amplitude A in m.
    frequency : float, optional
        Excitation frequency in Hz; default the closed-damper resonance, Eq. (19).
    pca, tuning, objective, solver : settings
        The loop, the search after it (``TuningSettings.paper()`` for the paper's precise
        tuning), the measure that judges a height (``ObjectiveSettings(measure="paper")`` for
        the paper's), and the integrator. ``status`` is ``ok`` when a height with a finite
        response was found, ``failed`` otherwise; ``loop_outcome`` says how the loop ended and
        ``criteria_at_h_opt`` whether Eqs. (1)-(5) hold in h_opt's own run.
    """
    require_instance("plant", plant, Plant)
    for key, value, cls in (
        ("pca", pca, PCASettings),
        ("tuning", tuning, TuningSettings),
        ("objective", objective, ObjectiveSettings),
    ):
        require_instance(key, value, cls)
    require_instance("solver", solver, SolverSettings, optional=True)
    f = excitation_frequency(plant, frequency)
    # memory up front: the loop's runs, and each judged height's (the robust measure's window)
    check_run_memory("pca.cm_duration", pca.cm_duration, pca.cm_duration, f)
    judged = (objective.transient_periods + objective.window_periods) / f
    check_run_memory("objective.window_periods", objective.window_periods, judged, f)
    compile_kernels()  # compute_s times the decision, never a one-off compile
    start = time.perf_counter()
    period = 1 / f
    a_pred = simplified_amplitude(plant, amplitude, f)
    h_raw = predict_height(plant, a_pred, f, clamp=False)
    h_pred, clamped = clamp_height(plant, h_raw)
    measure = tuning_objective(plant, amplitude, frequency=f, pca=pca, objective=objective, solver=solver)
    state, t0 = measure.state, measure.t0  # CM_1 starts where every tuning run starts
    criteria = dict(
        transient_periods=pca.transient_periods,
        phase_before=pca.phase_before,
        phase_after=pca.phase_after,
        gamma=pca.gamma,
    )

    rows = []
    h = starting_height(plant, a_pred, f)
    outcome, failed, message = LoopOutcome.ITERATION_LIMIT, [], ""
    pca_amplitude = math.nan
    for i in range(1, pca.max_iterations + 1):
        run = measure.count(
            simulate(plant, amplitude, h, t0 + pca.cm_duration, frequency=f, state=state, t0=t0, solver=solver)
        )
        if not run.ok:
            outcome, message = LoopOutcome.RUN_FAILED, f"CM_{i} at h={h:.4g} m: {run.status.value}"
            break
        crit = check_run(run, **criteria)
        failed = crit.failed
        amp = run.steady_amplitude(pca.amplitude_periods)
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
            outcome, pca_amplitude = LoopOutcome.CRITERIA_MET, amp
            break
        nxt = cycle_end_state(run, period)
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
    h_pca = h
    if outcome is LoopOutcome.ITERATION_LIMIT:
        message = (
            f"criteria not met within {pca.max_iterations} iterations (the last run fails "
            f"{', '.join(failed)}); the search starts from the last prediction"
        )
    bounds = (plant.closed_height, plant.max_height)
    # Every candidate is judged alike: a run from the objective's common start.
    if tuning.method == "paper":
        search: SearchResult = precise_tuning(measure, h_pca, settings=tuning, bounds=bounds)
    else:
        search = cliff_search(measure, h_pca, settings=tuning, bounds=bounds)
    compute_s = time.perf_counter() - start
    x_ud = closed_amplitude(plant, amplitude, f)
    status, x_od_error, opt_crit = "ok", math.nan, None
    # every search returns the lowest value it evaluated: the objective's best run is h_opt's
    if measure.best is not None and measure.best[0] == search.height and math.isfinite(search.response_amplitude):
        _, _, x_od_error, at_opt = measure.best
        opt_crit = check_run(at_opt, **criteria)
    else:
        status, message = "failed", message or "no candidate height gave a finite response"
    return OptimisationResult(
        amplitude=float(amplitude),
        grain_mass=plant.grain_mass,
        gravity=plant.gravity,
        frequency=f,
        a_pred=a_pred,
        h_pred=h_pred,
        h_pred_clamped=clamped,
        h_pca=h_pca,
        h_opt=search.height,
        x_ud=x_ud,
        x_od=search.response_amplitude,
        x_od_error=x_od_error,
        x_pca=pca_amplitude,
        measure=measure.label,
        search=tuning.method,
        loop_outcome=outcome.value,
        criteria_met=outcome is LoopOutcome.CRITERIA_MET,
        failed_criteria=failed,
        criteria_at_h_opt=bool(opt_crit is not None and opt_crit.met),
        failed_at_h_opt=[] if opt_crit is None else opt_crit.failed,
        pca_iterations=len(rows),
        tuning_iterations=search.evaluations - 1,
        cm_runs=measure.runs,
        simulated_s=measure.simulated_s,
        compute_s=compute_s,
        status=status,
        message=message or None,
        iterations=pd.DataFrame(rows),
        candidates=search.candidates,
    )
