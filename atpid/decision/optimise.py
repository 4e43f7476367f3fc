"""The decision: ``optimise_height``, a start (the PCA loop's h_PCA or the learned predictor's)
and the precise tuning search around it (``atpid.decision.search``), recorded whole in an
``OptimisationResult``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import asdict, dataclass, field

import pandas as pd

from atpid.decision.criteria import CriteriaResult, check_run
from atpid.decision.objective import Objective, ObjectiveSettings
from atpid.decision.pca import (
    LoopOutcome,
    LoopResult,
    PCASettings,
    criteria_settings,
    first_cycle,
    learned_start,
    pca_loop,
    starting_height,
)
from atpid.decision.search import SearchResult, TuningSettings, cliff_search, precise_tuning
from atpid.learned.predictor import HeightPredictor, load_predictor
from atpid.model.complex import SolverSettings, check_run_memory, check_steps, compile_kernels
from atpid.model.plant import Plant
from atpid.model.simplified import (
    clamp_height,
    closed_amplitude,
    excitation_frequency,
    predict_height,
    simplified_amplitude,
)
from atpid.settings import require_instance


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
    h_start : float
        The height the search starts from: the PCA loop's last Eq. (39) height (h_PCA), or
        with ``start="learned"`` the height predictor's (no loop runs; ``error_pct`` is then the
        predictor's error against h_opt). Named ``h_pca`` before; that name still reads it.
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
    h_start: float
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
        """The start's error |h_start - h_opt| / h_opt 100 %: the PCA error of Figs. 27b-29b, or the
        predictor's under a learned start."""
        return 100 * abs(self.h_start - self.h_opt) / self.h_opt

    @property
    def h_pca(self) -> float:
        """The former name of ``h_start`` (kept for one release)."""
        return self.h_start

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
            f"  start, from {start}: h = {self.h_start:.4g} m ({self.loop_outcome})",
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


def search_height(
    objective: Objective,
    h_start: float,
    plant: Plant,
    settings: DecisionSettings,
    alternatives: tuple[float, ...] = (),
) -> SearchResult:
    """The search from ``h_start`` within [2r, max_height]; every candidate is judged alike, by
    a run from the objective's common start. A learned start brackets the prediction narrowly
    (``pca.learned_step``) within ``pca.learned_runs`` runs, climbs only where the response
    falls by more than ``tuning.tolerance`` (a prediction on the flat plateau just above the
    cliff finds the edge below it) and probes no plateau: the predictor was trained on the
    searches' own choices, plateau or edge. Where it is unsure (``alternatives``, from
    ``pca.learned_unsure``) it judges those heights first, one run each beyond its budget,
    and brackets the prediction and, where one of them beats it, the best of them too, each
    within ``pca.learned_runs``."""
    bounds = (plant.closed_height, plant.max_height)
    tuning, pca = settings.tuning, settings.pca
    if pca.start == "learned":
        local = dataclasses.replace(
            tuning, method="cliff", step_fraction=pca.learned_step, probes=0, max_iterations=pca.learned_runs
        )
        return cliff_search(
            objective, h_start, settings=local, bounds=bounds, climb_margin=tuning.tolerance, candidates=alternatives
        )
    if tuning.method == "paper":
        return precise_tuning(objective, h_start, settings=tuning, bounds=bounds)
    return cliff_search(objective, h_start, settings=tuning, bounds=bounds)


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
    objective = tuning_objective(plant, amplitude, settings, frequency=frequency)
    result = check_run(objective.run(height), **criteria_settings(settings.pca))
    start = f"the decision's run at h = {height:.4g} m from the common start (the first-cycle state at t0 = "
    return dataclasses.replace(result, start=f"{start}{objective.t0:.4g} s)")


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
    objective = tuning_objective(plant, amplitude, settings, frequency=f)
    if pca.start == "learned":
        loop = learned_start(plant, amplitude, f, predictor, unsure=pca.learned_unsure)
    else:
        loop = pca_loop(plant, amplitude, a_pred, objective, settings.pca, settings.solver, f)
    search = search_height(objective, loop.height, plant, settings, alternatives=loop.alternatives)
    compute_s = time.perf_counter() - start
    return decision_result(plant, amplitude, f, a_pred, settings, loop, search, objective, compute_s)


def decision_result(
    plant: Plant,
    amplitude: float,
    frequency: float,
    a_pred: float,
    settings: DecisionSettings,
    loop: LoopResult,
    search: SearchResult,
    objective: Objective,
    compute_s: float,
) -> OptimisationResult:
    """The decision's record: the SM, the loop's end, the search's choice, and h_opt's own run
    checked against the optimality criteria."""
    h_pred, clamped = clamp_height(plant, predict_height(plant, a_pred, frequency, clamp=False))
    status, message, x_od_error, opt_crit = "ok", loop.message, math.nan, None
    # every search returns the lowest value it evaluated: the objective's best run is h_opt's
    if objective.best is not None and objective.best[0] == search.height and math.isfinite(search.response_amplitude):
        _, _, x_od_error, at_opt = objective.best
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
        h_start=loop.height,
        h_opt=search.height,
        x_ud=closed_amplitude(plant, amplitude, frequency),
        x_od=search.response_amplitude,
        x_od_error=x_od_error,
        x_pca=loop.amplitude,
        measure=objective.label,
        search=settings.tuning.method if settings.pca.start == "pca" else "cliff (learned start)",
        loop_outcome=loop.outcome.value,
        criteria_met=loop.outcome is LoopOutcome.CRITERIA_MET,
        failed_criteria=loop.failed,
        criteria_at_h_opt=bool(opt_crit is not None and opt_crit.met),
        failed_at_h_opt=[] if opt_crit is None else opt_crit.failed,
        pca_iterations=len(loop.rows),
        tuning_iterations=search.evaluations - 1,
        cm_runs=objective.runs,
        simulated_s=objective.simulated_s,
        compute_s=compute_s,
        status=status,
        message=message or None,
        iterations=pd.DataFrame(loop.rows),
        candidates=search.candidates,
    )
