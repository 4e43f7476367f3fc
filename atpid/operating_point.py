"""One operating point of a study (amplitude, grain mass, gravity, control mode) and its run.

This is what a sweep job does, without Hydra: ``OperatingPoint.validate()`` checks every
setting before any work, ``run_point`` runs the mode and returns a ``PointResult`` whose
``row`` is the job's line in the results table and whose ``traces`` are its detail tables.
"""

from __future__ import annotations

import enum
import functools
import logging
import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from urllib.parse import urlparse

import numpy as np
import pandas as pd

from atpid.control.closed_loop import (
    SensorSettings,
    check_closed_loop,
    closed_damper_run,
    closed_loop_metrics,
    run_closed_loop,
)
from atpid.control.controllers import (
    ControlSettings,
    ModelBasedController,
    controller_model,
    make_controller,
)
from atpid.decision.criteria import check_run
from atpid.decision.objective import STEADY_PERIODS, ObjectiveSettings, steady_amplitude
from atpid.decision.optimise import DecisionSettings, check_decision_runs, optimise_height
from atpid.decision.pca import PCASettings
from atpid.decision.search import TuningSettings
from atpid.learned.predictor import load_predictor
from atpid.model.complex import (
    SolverSettings,
    check_base_motion,
    check_contacts,
    check_run_memory,
    check_samples,
    check_steps,
    compile_kernels,
    simulate,
)
from atpid.model.plant import Plant
from atpid.model.simplified import (
    closed_amplitude,
    excitation_frequency,
    predict_height,
    response_bound,
    simplified_amplitude,
)
from atpid.model.trajectory import Status, Trajectory
from atpid.ranges import check, check_fields
from atpid.settings import require_bool, require_instance


class ControlMode(enum.Enum):
    CLOSED = "closed"  # h = 2r throughout
    FIXED = "fixed"  # a given height throughout
    MEASURED = "measured"  # closed loop, unknown system (Sec. 2.2)
    MODEL = "model"  # model-based PCA (Sec. 3), then the closed loop under its controller
    DECISION = "decision"  # the model-based decision alone: SM, loop, search, efficiency; no closed loop
    SEARCH = "search"  # closed loop, model-free hill climbing (baseline)

    @property
    def decides(self) -> bool:
        """Its points make the model-based decision (their rows hold h_opt, the efficiency and
        the loop's outcome): the one place that says which modes do."""
        return self in (ControlMode.MODEL, ControlMode.DECISION)

    @property
    def controlled(self) -> bool:
        """Its points run a closed loop under a controller (the laser, the controller's moves)."""
        return self in (ControlMode.MEASURED, ControlMode.SEARCH, ControlMode.MODEL)


log = logging.getLogger(__name__)

# Settings that ``OperatingPoint.validate`` reads in no check of its own (section -> keys):
# each value is checked alone when its settings are built (the dataclass's field checks), so a
# sweep over them is validated once for the rest, not once per point (tested: validate raises
# nothing it reads from them).
CHECKED_ALONE = {"sensor": ("seed",)}

RESONANCE_BAND = 0.02  # within 2 % of the closed-damper resonance counts as at resonance
FREQUENCY_BAND = (0.1, 10.0)  # allowed excitation frequencies, in closed-damper resonances
NOISE_WARNING = 0.2  # noise above this fraction of the closed-damper amplitude drowns the damped response


@dataclass(frozen=True)
class RunSettings:
    """Open-loop runs (``closed`` and ``fixed``): length and trace sampling.

    duration : simulated time from rest, s.
    trace_rate : sampling rate of the stored trajectory trace, Hz.
    """

    duration: float = 10.0
    trace_rate: float = 200.0

    def __post_init__(self) -> None:
        check_fields(self, "sim")


@dataclass(frozen=True)
class RecordSettings:
    """What to record (the ``record`` config group; see ``atpid.recording``).

    rerun : write a rerun recording of the job (``recording.rrd`` in its folder).
    mode : ``file`` (save) or ``live`` (stream to a viewer, spawned or connected, and save).
    rate : samples per second of the recorded time series (decimation of the dense output).
    connect_url : viewer to connect to in live mode; empty spawns a local viewer.
    live_batch : live mode sends the samples in batches of this much simulated time, s (one
        chunk per series and batch; a chunk per half-period tick made files 40x larger).
    sweep_view : a sweep's own view, ``sweep.rrd`` beside its table: each point as it lands,
        its swept axes against h_opt, efficiency and reduction (``mode=live`` on a sweep
        streams it to the viewer too). It changes no result.
    """

    rerun: bool = False
    mode: str = "file"
    rate: float = 200.0
    connect_url: str = ""
    live_batch: float = 1.0
    sweep_view: bool = False

    def __post_init__(self) -> None:
        if self.mode not in ("file", "live"):
            raise ValueError(f"record.mode={self.mode!r}: must be 'file' or 'live'")
        if self.connect_url:
            url = urlparse(self.connect_url)
            try:
                port = url.port
            except ValueError:
                port = None
            if url.scheme not in ("rerun+http", "rerun+https", "rerun") or not url.hostname or port is None:
                raise ValueError(
                    f"record.connect_url={self.connect_url!r}: must look like rerun+http://HOST:PORT/proxy"
                )
        require_bool("record.rerun", self.rerun)
        require_bool("record.sweep_view", self.sweep_view)
        check_fields(self, "record")


@dataclass(frozen=True)
class OperatingPoint:
    """Everything one job needs. ``plant`` holds the Plant's fields other than grain_mass and
    gravity; settings are atpid's own dataclasses (``control`` and ``sensor`` for the closed
    loop, ``record`` for the rerun recording a sweep makes of it).

    Parameters
    ----------
    amplitude, grain_mass, gravity : float
        The excitation A (m), the grain's mass fraction mu, gravity (m/s^2).
    control_mode : ControlMode
        What runs (closed, fixed, decision, model, measured, search).
    height : float, optional
        The ceiling height of ``control_mode=fixed`` (m).
    frequency : float, optional
        Excitation frequency (Hz); the closed damper's resonance by default.
    plant : dict
        The plant's other fields (``Plant``), e.g. ``{"stiffness": 500.0}``.
    sim, pca, objective, tuning, run, control, sensor, record
        The settings of the integrator, the loop, the measure, the search, the open-loop
        run, the closed loop, the laser and the recording.
    """

    amplitude: float = 0.02
    grain_mass: float = 0.1
    gravity: float = 9.81
    control_mode: ControlMode = ControlMode.MODEL
    height: float | None = None
    frequency: float | None = None
    plant: dict = field(default_factory=dict)
    sim: SolverSettings = SolverSettings()
    pca: PCASettings = PCASettings()
    objective: ObjectiveSettings = ObjectiveSettings()
    tuning: TuningSettings = TuningSettings()
    run: RunSettings = RunSettings()
    control: ControlSettings = ControlSettings()
    sensor: SensorSettings = SensorSettings()
    record: RecordSettings = RecordSettings()

    def build_plant(self) -> Plant:
        known = {f.name for f in fields(Plant)} - {"grain_mass", "gravity"}
        unknown = sorted(set(self.plant) - known)
        if unknown:
            raise ValueError(f"plant.{unknown[0]}: unknown key (known: {', '.join(sorted(known))})")
        return _plant(self.grain_mass, self.gravity, tuple(sorted(self.plant.items())))

    @property
    def mode(self) -> ControlMode:
        return ControlMode(self.control_mode)

    @property
    def decision(self) -> DecisionSettings:
        """The settings a height decision reads (loop, search, measure, integrator)."""
        return DecisionSettings(self.pca, self.tuning, self.objective, self.sim)

    @property
    def decides(self) -> bool:
        """The point makes the model-based decision itself (its row has h_opt)."""
        return self.mode.decides

    @property
    def runs_closed_loop(self) -> bool:
        """The point runs the closed-loop simulator: a controller's mode, or any under a schedule."""
        return self.mode.controlled or bool(self.control.schedule)

    def validate(self) -> Plant:
        """Check every value before any simulation; the error names the key and the value."""
        for f in fields(self):  # the settings are atpid's own objects, as the command line builds them
            if f.name in SETTINGS:
                require_instance(f.name, getattr(self, f.name), SETTINGS[f.name])
        check("amplitude", self.amplitude)
        for key in ("grain_mass", "gravity", "frequency"):  # height: control_mode=fixed's, below
            if getattr(self, key) is not None:
                check(key, getattr(self, key))
        try:
            mode = ControlMode(self.control_mode)
        except ValueError:
            choices = ", ".join(m.value for m in ControlMode)
            raise ValueError(f"control_mode={self.control_mode!r}: must be one of {choices}") from None
        if mode is ControlMode.DECISION and self.control.schedule:
            raise ValueError(
                "control_mode=decision: one decision at one amplitude, with no closed loop; a control.schedule "
                "needs one (control_mode=model)"
            )
        plant = self.build_plant()
        if self.frequency is not None:
            excitation_frequency(plant, self.frequency)
            low, high = FREQUENCY_BAND[0] * plant.resonance_hz, FREQUENCY_BAND[1] * plant.resonance_hz
            if not low <= self.frequency <= high:
                raise ValueError(
                    f"frequency={self.frequency!r}: must lie within [{low:.3g}, {high:.3g}] Hz, a tenth to ten times "
                    f"the closed-damper resonance {plant.resonance_hz:.3f} Hz (far above it a period shrinks to a "
                    "few contact times and a run takes hours)"
                )
        # the top-level amplitude and every schedule entry's get the same checks
        amplitudes = [("amplitude", self.amplitude)] if not self.control.schedule else []
        for t, a in self.control.schedule:  # each change lies inside the run (ControlSettings checks)
            amplitudes.append((f"control.schedule amplitude at t={t!r}", a))
        for key, a in amplitudes:
            check_base_motion(key, a, plant)
            if self.decides:
                h_raw = predict_height(plant, simplified_amplitude(plant, a, self.frequency), clamp=False)
                if h_raw > plant.max_height:
                    raise ValueError(
                        f"{key}={a!r}: Eq. (15) asks for a {h_raw:.3g} m container, above plant.max_height="
                        f"{plant.max_height:g} m; raise plant.max_height (the sensitivity studies use 40)"
                    )
        self._check_size(plant)
        self._check_resolvable(plant, amplitudes)
        if self.pca.start == "learned" and self.decides:
            predictor = load_predictor(self.pca.predictor)
            model = controller_model(plant, self.control)
            f = excitation_frequency(model, self.frequency)
            for key, a in amplitudes:  # the learned start refuses outside its domain, before any work
                try:
                    predictor.predict_for(model, a, key=key, frequency=f)
                except ValueError as exc:
                    error = self.control.model_stiffness_error
                    if error == 0 or "plant.stiffness" not in str(exc):
                        raise
                    raise ValueError(
                        f"control.model_stiffness_error={error!r}: the controller's model (k_s = "
                        f"{model.stiffness:.4g} N/m) is not the plant the predictor was trained for "
                        f"(k_s = {plant.stiffness:g} N/m); a learned start needs the model's own predictor"
                    ) from None
        if mode is ControlMode.FIXED:
            h = self.height
            if h is None or not (math.isfinite(h) and plant.closed_height <= h <= plant.max_height):
                raise ValueError(
                    f"height={h!r}: control_mode=fixed needs a height in [2r, plant.max_height] = "
                    f"[{plant.closed_height:g}, {plant.max_height:g}] m"
                )
        return plant

    def _check_resolvable(self, plant: Plant, amplitudes: list[tuple[str, float]]) -> None:
        """What the solver cannot resolve, refused before it fails in a run: a response lost in
        its absolute tolerance, contacts too short for a step, a run longer than its step
        limit allows, a run too short for the periods it is measured over."""
        f = excitation_frequency(plant, self.frequency)
        for key, a in amplitudes:
            response = closed_amplitude(plant, a, self.frequency)
            if response < RESOLVABLE * self.sim.atol:
                raise ValueError(
                    f"{key}={a!r}: the beam's response (~{response:.2g} m) is below {RESOLVABLE:g} x sim.atol="
                    f"{self.sim.atol:g} m, where the solver's tolerance swamps it; lower sim.atol to study it"
                )
            check_contacts(plant, a, f, self.sim, f"grain_mass={plant.grain_mass!r} at {key}={a!r}")
        run = (
            ("control.duration", self.control.duration)
            if self.runs_closed_loop
            else ("sim.duration", self.run.duration)
        )
        check_steps(self.sim, run[1], f"{run[0]}={run[1]:g}")
        period = 1 / f
        if self.mode in (ControlMode.CLOSED, ControlMode.FIXED) and not self.control.schedule:
            if self.run.duration <= STEADY_PERIODS * period:
                raise ValueError(
                    f"sim.duration={self.run.duration!r}: the steady amplitude is measured over the run's last "
                    f"{STEADY_PERIODS:g} periods ({STEADY_PERIODS * period:.3g} s); make the run longer"
                )

    def _check_size(self, plant: Plant) -> None:
        """Memory a run needs, from its length and rates, against what a job may take."""
        f = excitation_frequency(plant, self.frequency)
        sensor = self.sensor
        runs = [("sim.duration", self.run.duration)]  # the key that sets a traced run's length (s)
        if self.decides:  # the decision's runs: the loop's, and each judged height's
            check_decision_runs(self.decision, f)
        check_run_memory("sim.duration", self.run.duration, self.run.duration, f)
        if self.runs_closed_loop:  # the closed loop's own checks, as the API's run makes them
            check_closed_loop(self.control, sensor, f)
            runs.append(("control.duration", self.control.duration))
        for key, duration in runs:  # the traces' and the recording's samples
            check_samples("sim.trace_rate", self.run.trace_rate, duration, key)
            if self.record.rerun:
                check_samples("record.rate", self.record.rate, duration, key)
        if self.mode.controlled and sensor.noise_std > 0:
            response = NOISE_WARNING * closed_amplitude(plant, self.amplitude, self.frequency)
            if sensor.noise_std > response:
                log.warning(
                    f"sensor.noise_std={sensor.noise_std!r}: larger than the damped response the controllers "
                    f"must see (~{response:.3g} m); expect them to follow the noise"
                )

    def parameters(self, plant: Plant) -> dict[str, object]:
        """The point's identifying parameters, as flat columns; ``frequency`` is the one used (Hz)."""
        mode = ControlMode(self.control_mode)
        return {
            "amplitude": float(self.amplitude),
            "grain_mass": float(self.grain_mass),
            "gravity": float(self.gravity),
            "control_mode": mode.value,
            # height applies to control_mode=fixed only: left out of the other modes' rows
            "height": float(self.height) if mode is ControlMode.FIXED and self.height is not None else np.nan,
            "frequency": excitation_frequency(plant, self.frequency),
            # the damping efficiency compares with the closed damper at its resonance (Sec. 4)
            "at_resonance": abs(excitation_frequency(plant, self.frequency) / plant.resonance_hz - 1) <= RESONANCE_BAND,
        }


@dataclass
class PointResult:
    """A job's outcome: its row (parameters, status, message, measurements) and traces."""

    row: dict[str, object]
    traces: dict[str, pd.DataFrame] = field(default_factory=dict)
    trajectory: Trajectory | None = field(default=None, repr=False)
    events: pd.DataFrame | None = field(default=None, repr=False)  # commands, for recordings

    @property
    def status(self) -> str:
        return str(self.row["status"])

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame([self.row])


@functools.lru_cache(maxsize=1024)
def _plant(grain_mass, gravity, plant: tuple) -> Plant:
    """A Plant, once per distinct set of values (a frozen, checked object: a sweep's points
    share it)."""
    return Plant(grain_mass=grain_mass, gravity=gravity, **dict(plant))


def trajectory_trace(run: Trajectory, rate: float) -> pd.DataFrame:
    """A trajectory sampled at ``rate`` Hz, for the tables (the full run stays in memory)."""
    return run.resample(rate).to_frame()


def _run_open_loop(point: OperatingPoint, plant: Plant) -> PointResult:
    height = plant.closed_height if ControlMode(point.control_mode) is ControlMode.CLOSED else point.height
    start = time.perf_counter()
    run = simulate(plant, point.amplitude, height, point.run.duration, frequency=point.frequency, solver=point.sim)
    compute = time.perf_counter() - start
    amp = steady_amplitude(run) if run.t_end - run.t0 > 2 * run.period else math.nan
    # the closed damper is its own reference: exactly 0 % reduction, not the 0.05 % by which its
    # simulated steady state differs from the linear closed-damper amplitude
    closed = ControlMode(point.control_mode) is ControlMode.CLOSED and math.isfinite(amp)
    x_ud = amp if closed else closed_amplitude(plant, point.amplitude, point.frequency)
    crit = check_run(run, transient_periods=point.pca.transient_periods) if run.ok else None
    if crit is None:
        message = run.status.value
        if run.status is Status.STEP_LIMIT:  # what to change: the limit, against the pace it ran at
            pace = run.n_steps / max(run.t_end - run.t0, 1e-12)
            message += (
                f": sim.max_steps={point.sim.max_steps} steps reached t = {run.t_end:.4g} s of sim.duration="
                f"{point.run.duration:g} s ({pace:.0f} steps/s with its impacts); raise sim.max_steps to about "
                f"{1.2 * pace * point.run.duration:.2g}"
            )
    else:
        message = None if crit.met else f"the optimality criteria fail in the run: {', '.join(crit.failed)}"
    row = {
        "status": "ok" if run.ok else "failed",
        "message": message,
        "x_ud": x_ud,
        "steady_amplitude": amp,
        "reduction_pct": 100 * (1 - amp / x_ud),
        "impacts": len(run.impacts),
        "energy_residual": run.energy_residual,
        "criteria_met": crit is not None and crit.met,
        "failed_criteria": [] if crit is None else crit.failed,
        "compute_s": compute,
    }
    return PointResult(row, {"trajectory": trajectory_trace(run, point.run.trace_rate)}, run)


def _run_model(point: OperatingPoint, plant: Plant) -> tuple[PointResult, object]:
    """The model-based decision of a point (the sensitivity studies' row) and its result."""
    result = optimise_height(plant, point.amplitude, point.decision, frequency=point.frequency)
    row = result.to_row()
    for key in ("amplitude", "grain_mass", "gravity", "frequency"):
        row.pop(key)
    return PointResult(row, {"pca_iterations": result.iterations, "tuning_candidates": result.candidates}), result


def _run_closed_loop(point: OperatingPoint, plant: Plant, on_tick: Tick | None, decided=None) -> PointResult:
    """The stand under the point's controller, against the closed damper under the same
    excitation; ``decided`` is the point's own model-based decision, which the controller then
    takes again instead of deciding twice at the same amplitude."""
    control = point.control
    start = time.perf_counter()
    controller = make_controller(
        point.mode.value,
        plant,
        control,
        height=point.height,
        decision=point.decision,
        known=decided,
    )
    kw = dict(amplitude=point.amplitude, control=control, solver=point.sim, frequency=point.frequency)
    run = run_closed_loop(plant, controller, sensor=point.sensor, **kw, on_tick=on_tick)
    closed = closed_damper_run(plant, **kw)
    metrics, segments = closed_loop_metrics(run, closed, control.settle_band)
    row = {"status": "ok", "message": None, **metrics}
    row.update(loop_compute_s=time.perf_counter() - start, energy_residual=run.trajectory.energy_residual)
    traces = dict(commands=run.commands, segments=segments, time_series=run.time_series(point.run.trace_rate))
    own = [r for r in getattr(controller, "results", []) if r is not decided]  # not the row's own again
    if isinstance(controller, ModelBasedController) and own:
        traces["decisions"] = pd.DataFrame([r.to_row() for r in own])
    return PointResult(row, traces, run.trajectory, run.commands)


# on_tick(t, segment_trajectory, commands) after each closed-loop tick (progress, live recording)
Tick = Callable[[float, Trajectory, list], None]


def _dispatch(point: OperatingPoint, plant: Plant, on_tick: Tick | None) -> PointResult:
    """The one place a control mode chooses what runs."""
    match point.mode:
        case ControlMode.CLOSED | ControlMode.FIXED if not point.control.schedule:
            return _run_open_loop(point, plant)
        case ControlMode.MODEL if not point.control.schedule:
            # the sensitivity studies' row, then the closed loop that applies that same decision
            offline, decided = _run_model(point, plant)
            loop = _run_closed_loop(point, plant, on_tick, decided if decided.status == "ok" else None)
            loop.row = {**offline.row, **{k: v for k, v in loop.row.items() if k not in ("status", "message")}}
            loop.traces = {**offline.traces, **loop.traces}
            return loop
        case ControlMode.DECISION if not point.control.schedule:
            return _run_model(point, plant)[0]
        case _:  # the controllers' modes, and every mode under an excitation schedule
            return _run_closed_loop(point, plant, on_tick)


# the settings fields of an OperatingPoint and their classes (checked by ``validate``)
SETTINGS = {
    "sim": SolverSettings,
    "pca": PCASettings,
    "objective": ObjectiveSettings,
    "tuning": TuningSettings,
    "run": RunSettings,
    "control": ControlSettings,
    "sensor": SensorSettings,
    "record": RecordSettings,
}


def run_point(point: OperatingPoint, *, plant: Plant | None = None, on_tick: Tick | None = None) -> PointResult:
    """Run one operating point; any failure becomes a row with status 'failed' and the message.

    Invalid settings raise ``ValueError`` (call ``validate`` first to fail before any work).

    Parameters
    ----------
    point : OperatingPoint
    plant : Plant, optional
        The point's plant, where the caller built it already (``point.validate()`` returns it).
    on_tick : callable, optional
        Called after each tick of a closed loop (progress, live recording).
    """
    require_instance("point", point, OperatingPoint)
    plant = plant or point.validate()
    params = point.parameters(plant)
    compile_kernels()  # no timing column includes a one-off compile
    start = time.perf_counter()
    try:
        result = _dispatch(point, plant, on_tick)
    except Exception as exc:  # a failed job must leave a row, and the sweep goes on
        stop = interruption(exc)
        if stop is not None:  # Ctrl-C inside the numba kernel comes out as a SystemError
            raise stop from None
        detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
        result = PointResult({"status": "failed", "message": detail})
    problem = _meaningless(result.row, plant, point) if result.row.get("status") == "ok" else None
    if problem is not None:
        result.row.update(status="failed", message=problem)
    result.row = {**params, **result.row, "wall_s": time.perf_counter() - start}
    return result


def interruption(exc: BaseException) -> BaseException | None:
    """The Ctrl-C (or other ``BaseException`` that is no error, such as a SIGTERM raised as
    one) behind an exception, else None. A signal that lands inside a numba kernel reaches
    Python as a ``SystemError`` whose chain ends in the ``KeyboardInterrupt``: it stops the
    run, it is not the run's failure."""
    seen: set[int] = set()
    link: BaseException | None = exc
    while link is not None and id(link) not in seen:
        if not isinstance(link, Exception):
            return link
        seen.add(id(link))
        link = link.__cause__ or link.__context__
    return None


RESOLVABLE = 100.0  # a response must be this many times the solver's absolute tolerance

# the measurements a row's status vouches for, where the mode gives them
VOUCHED = ("h_opt", "x_ud", "x_od", "efficiency_pct", "steady_amplitude", "closed_amplitude", "reduction_pct")
RESPONSES = ("x_ud", "x_od", "steady_amplitude", "closed_amplitude")
HEIGHTS = ("h_opt", "h_start")
# the energy bound holds for the steady response at the excitation's frequency; the margin
# covers a half peak-to-peak over a few periods of a not quite periodic motion and the motor's
# work on the grain while the ceiling moves
BOUND_MARGIN = 1.5


def _meaningless(row: dict, plant: Plant, point: OperatingPoint) -> str | None:
    """Why an 'ok' row's numbers mean nothing, else None: not finite, a response the base
    motion cannot drive (``response_bound``), or a height outside the ceiling's travel. Such a
    row is failed, naming the column."""
    for key in VOUCHED:
        value = row.get(key)
        if value is not None and not math.isfinite(value):
            return f"{key}={value!r}: not a finite number"
    amplitudes = [a for _, a in point.control.schedule] or [point.amplitude]
    bound = max(response_bound(plant, a, point.frequency) for a in amplitudes)
    for key in RESPONSES:
        value = row.get(key)
        if value is not None and abs(value) > BOUND_MARGIN * bound:
            return (
                f"{key}={value:.4g} m: more than the base motion can drive "
                f"({bound:.4g} m with the beam's own damping alone, x{BOUND_MARGIN:g} margin)"
            )
    lo, hi = plant.closed_height, plant.max_height
    for key in HEIGHTS:
        value = row.get(key)
        if value is not None and math.isfinite(value) and not lo - 1e-12 <= value <= hi + 1e-12:
            return f"{key}={value:.4g} m: outside the ceiling's travel [{lo:g}, {hi:g}] m"
    return None
