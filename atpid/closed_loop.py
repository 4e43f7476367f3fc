"""Closed-loop control: the Complex Model plays the test stand, a controller sees the sensor.

``run_closed_loop`` advances the CM in ticks of half a vibration period, chaining states
exactly; after each tick the controller gets the new laser samples of the beam tip and of
the excitation (never the grain, nor the model unless it carries its own) and may command a
new ceiling height, which the actuator reaches by the psi ramp of Eqs. (36)-(38).
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .complex_model import HeightSchedule, SolverSettings, Trajectory, simulate, step_values
from .plant import Plant
from .predictive_control import ObjectiveSettings, PCASettings, optimise_height
from .settings import require_positive
from .simplified_model import clamp_height, excitation_frequency, predict_height
from .tuning import TuningSettings


@dataclass(frozen=True)
class ControlSettings:
    """The controllers and the actuator (the ``control`` config group).

    duration : length of a closed-loop run, s.
    schedule : excitation amplitude by time, ``[[t, A], ...]`` (s, m); empty: ``amplitude``
        throughout. Decision: a change takes effect at the next zero crossing of the excitation.
    actuator_time : duration of a ceiling move, s (paper: 0.3 s).
    max_speed : optional ceiling speed limit, m/s (a longer move when it binds).
    measure_periods : periods per measurement of the measured-response controller (paper: 3).
    deadband : the measured-response controller skips a move smaller than this fraction of the
        current height (0: move on every measurement, as the paper's stand did).
    detection_threshold : relative change of the measured excitation amplitude that counts as
        a new excitation (model-based controller).
    search_step : first step of the search controller, m.
    search_wait_periods : periods the search controller waits after a move before measuring.
    settle_band : the amplitude has settled once it stays within this fraction of its final value.
    model_stiffness_error : the model-based controller's model has k_s (1 + this) (robustness).
    compute_delay : delay of a model-based decision in simulated time, s (paper's stand:
        0.7 s, Sec. 3.7). A fixed number, so that a run never depends on the machine's load.
    measured_delay : opt-in: delay each model-based decision by its measured wall-clock
        compute time instead (the run then differs from one machine, and one load, to another).
    """

    duration: float = 15.0
    schedule: list = field(default_factory=list)
    actuator_time: float = 0.3
    max_speed: float | None = None
    measure_periods: int = 3
    deadband: float = 0.1
    detection_threshold: float = 0.05
    search_step: float = 0.25
    search_wait_periods: int = 10
    settle_band: float = 0.05
    model_stiffness_error: float = 0.0
    compute_delay: float = 0.7
    measured_delay: bool = False

    def __post_init__(self) -> None:
        require_positive("control.compute_delay", self.compute_delay, allow_zero=True)
        if not isinstance(self.measured_delay, bool):
            raise ValueError(f"control.measured_delay={self.measured_delay!r}: must be true or false")
        if not (isinstance(self.model_stiffness_error, numbers.Real) and -1 < self.model_stiffness_error < 1):
            raise ValueError(f"control.model_stiffness_error={self.model_stiffness_error!r}: must lie in (-1, 1)")
        for name in ("duration", "actuator_time", "detection_threshold", "search_step", "settle_band"):
            require_positive(f"control.{name}", getattr(self, name))
        for name in ("measure_periods", "search_wait_periods"):
            require_positive(f"control.{name}", getattr(self, name), integer=True)
        if self.max_speed is not None:
            require_positive("control.max_speed", self.max_speed)
        require_positive("control.deadband", self.deadband, allow_zero=True)
        if self.deadband >= 1:
            raise ValueError(f"control.deadband={self.deadband!r}: a fraction of the height, must be < 1")
        last = -math.inf
        for entry in self.schedule:
            if isinstance(entry, str) or not hasattr(entry, "__len__") or len(entry) != 2:
                raise ValueError(f"control.schedule entry {entry!r}: must be [time_s, amplitude_m]")
            t, a = entry
            if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in (t, a)):
                raise ValueError(f"control.schedule entry {list(entry)!r}: time (s) and amplitude (m) must be numbers")
            if not (math.isfinite(t) and t >= 0 and t > last):
                raise ValueError(f"control.schedule time {t!r}: times must be >= 0 and increasing")
            if not (math.isfinite(a) and a > 0):
                raise ValueError(f"control.schedule amplitude {a!r} at t={t!r}: must be a finite number > 0 (m)")
            last = t


@dataclass(frozen=True)
class SensorSettings:
    """The laser sensor on the beam tip (the ``sensor`` config group).

    rate : sampling rate, Hz. noise_std : Gaussian noise, m. seed : noise generator seed.
    """

    rate: float = 1000.0
    noise_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        require_positive("sensor.rate", self.rate)
        require_positive("sensor.noise_std", self.noise_std, allow_zero=True)
        require_positive("sensor.seed", self.seed, integer=True, allow_zero=True)  # numpy's seeds are >= 0


# --- excitation, sensor, commands ------------------------------------------------------------


@dataclass(frozen=True)
class Excitation:
    """Base excitation amplitude by time. Decision: each change takes effect at the next zero
    crossing of sin(2 pi f t), so the base never jumps."""

    times: tuple[float, ...]
    amplitudes: tuple[float, ...]

    @classmethod
    def build(cls, amplitude: float, schedule: list, frequency: float) -> Excitation:
        if not schedule:
            return cls((0.0,), (float(require_positive("amplitude", amplitude, unit="m")),))
        ControlSettings(schedule=[list(e) for e in schedule])  # validates the entries
        half = 1 / (2 * frequency)
        times = [math.ceil(t / half - 1e-9) * half for t, _ in schedule]
        if times[0] > 0:  # before the first entry: the first amplitude
            times[0] = 0.0
        return cls(tuple(times), tuple(float(a) for _, a in schedule))

    def at(self, t: float) -> float:
        return float(self.at_many(t))

    def at_many(self, t: np.ndarray) -> np.ndarray:
        return step_values(self.times, self.amplitudes, t)

    def changes(self) -> list[float]:
        return list(self.times[1:])


class Sensor:
    """The laser on the beam tip: samples of x_s at ``rate`` with Gaussian noise."""

    def __init__(self, settings: SensorSettings):
        self.rate = settings.rate
        self.noise_std = settings.noise_std
        self.rng = np.random.default_rng(settings.seed)

    def sample(self, run: Trajectory, times: np.ndarray) -> np.ndarray:
        values = run.at(times)[:, 0]
        if self.noise_std > 0:
            values = values + self.rng.normal(0.0, self.noise_std, len(values))
        return values


@dataclass(frozen=True)
class Command:
    """A height command: target (m), why, the computing time it took (s), and the delay (s)
    before the actuator starts (the computation, where it is not negligible)."""

    height: float
    reason: str
    compute_s: float = 0.0
    delay_s: float = 0.0


@dataclass
class Observations:
    """What a controller has seen so far: sampled beam tip and excitation signals."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    frequency: float  # the drive frequency set on the shaker (Hz)

    def window(self, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples of the last ``duration`` seconds (views)."""
        i = int(np.searchsorted(self.t, self.t[-1] - duration - 1e-12, side="right"))
        return self.t[i:], self.x[i:], self.u[i:]


def measured_amplitude(x: np.ndarray) -> float:
    """Half the peak-to-peak of a sampled signal (m)."""
    return 0.5 * float(np.max(x) - np.min(x))


def measured_frequency(t: np.ndarray, x: np.ndarray) -> float:
    """Frequency (Hz) from the spacing of the signal's crossings of its mean (linear between samples)."""
    y = x - 0.5 * (np.max(x) + np.min(x))
    i = np.nonzero(np.sign(y[:-1]) != np.sign(y[1:]))[0]
    if len(i) < 3:
        return math.nan
    tc = t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])
    return 1.0 / (2.0 * float(np.mean(np.diff(tc))))


# --- controllers ----------------------------------------------------------------------------


class Controller:
    """Decides, after each tick, whether to move the ceiling. Subclasses set ``mode``."""

    mode = "closed"

    def reset(self, plant: Plant, frequency: float) -> None:
        self.plant, self.frequency = plant, frequency

    def initial_height(self) -> float:
        return self.plant.closed_height

    def decide(self, t: float, obs: Observations) -> Command | None:
        return None


class ClosedController(Controller):
    """The closed damper throughout (h = 2r)."""


class FixedController(Controller):
    """One height throughout."""

    mode = "fixed"

    def __init__(self, height: float):
        self.height = height

    def initial_height(self) -> float:
        return self.height


class MeasuredResponseController(Controller):
    """The unknown-system PCA (Sec. 2.2): every ``measure_periods`` periods, amplitude and
    frequency from the sampled response, Eqs. (15)-(16) on them, command; repeat."""

    mode = "measured"

    def __init__(self, settings: ControlSettings):
        self.periods = settings.measure_periods
        self.deadband = settings.deadband
        self.next_t = 0.0

    def reset(self, plant, frequency):
        super().reset(plant, frequency)
        self.next_t = self.periods / frequency
        self.target = plant.closed_height

    def decide(self, t, obs):
        if t < self.next_t - 1e-9:
            return None
        start = time.perf_counter()
        self.next_t = t + self.periods / self.frequency
        ts, xs, _ = obs.window(self.periods / self.frequency)
        f = measured_frequency(ts, xs)
        if not math.isfinite(f):
            return None
        amplitude = measured_amplitude(xs)
        h = predict_height(self.plant, amplitude, f)
        if abs(h - self.target) <= self.deadband * self.target:
            return None
        self.target = h
        return Command(h, f"Eq. 15 on A = {amplitude:.4f} m, f = {f:.3f} Hz", time.perf_counter() - start)


class ModelBasedController(Controller):
    """The well-known-system PCA (Sec. 3.7): on start and whenever the measured excitation
    amplitude changes, run the model-based PCA with tuning on the controller's own model and
    command its height, after ``control.compute_delay`` s of simulated time (or, with
    ``control.measured_delay``, after its measured compute time)."""

    mode = "model"

    def __init__(
        self,
        model: Plant,
        settings: ControlSettings,
        pca: PCASettings,
        tuning: TuningSettings,
        solver: SolverSettings | None = None,
        objective: ObjectiveSettings = ObjectiveSettings(),
    ):
        self.model = model
        self.threshold = settings.detection_threshold
        self.compute_delay = settings.compute_delay
        self.measured_delay = settings.measured_delay
        self.pca, self.tuning, self.solver, self.objective = pca, tuning, solver, objective
        self.current: float | None = None
        self.results: list = []

    def decide(self, t, obs):
        _, _, us = obs.window(0.5 / self.frequency)  # the last half period of the excitation
        a = float(np.max(np.abs(us)))
        if self.current is not None and abs(a - self.current) <= self.threshold * self.current:
            return None
        start = time.perf_counter()
        result = optimise_height(
            self.model,
            a,
            frequency=obs.frequency,
            pca=self.pca,
            tuning=self.tuning,
            objective=self.objective,
            solver=self.solver,
        )
        self.current = a
        self.results.append(result)
        reason = "start" if len(self.results) == 1 else "excitation changed"
        compute = time.perf_counter() - start
        delay = compute if self.measured_delay else self.compute_delay
        return Command(result.h_opt, f"{reason}: A = {a:.4f} m -> h_opt", compute, delay)


class SearchController(Controller):
    """The model-free iterative search that the PCA replaces: step the height, wait for a
    steady state, keep it if the measured amplitude fell, otherwise go back, halve the step and
    turn."""

    mode = "search"

    def __init__(self, settings: ControlSettings):
        self.step = settings.search_step
        self.wait = settings.search_wait_periods
        self.periods = settings.measure_periods

    def reset(self, plant, frequency):
        super().reset(plant, frequency)
        self.best_h, self.best_amp = plant.closed_height, math.inf
        self.h = plant.closed_height
        self.direction = 1.0
        self.next_t = (self.wait + self.periods) / frequency

    def decide(self, t, obs):
        if t < self.next_t - 1e-9:
            return None
        _, xs, _ = obs.window(self.periods / self.frequency)
        amp = measured_amplitude(xs)
        if amp < self.best_amp:
            self.best_h, self.best_amp = self.h, amp
            reason = f"better ({amp:.4f} m): keep going"
        else:
            self.direction = -self.direction
            self.step /= 2
            reason = f"worse ({amp:.4f} m): back, half step, turn"
        self.h = clamp_height(self.plant, self.best_h + self.direction * self.step)[0]
        self.next_t = t + (self.wait + self.periods) / self.frequency
        return Command(self.h, reason)


# --- the closed-loop simulator -------------------------------------------------------------


# A command's decision time, when its move starts (decision + delay), target, why, measured
# compute time (s, wall clock: reported, never simulated unless asked), delay, move end.
COMMAND_COLUMNS = ["t", "t_apply", "height", "reason", "compute_s", "delay_s", "t_reached"]


@dataclass
class ClosedLoopRun:
    """A closed-loop run: the true trajectory, what was commanded, and the metrics (SPEC §8)."""

    mode: str
    trajectory: Trajectory
    excitation: Excitation
    commands: pd.DataFrame  # COMMAND_COLUMNS
    sensor_t: np.ndarray = field(repr=False)
    sensor_x: np.ndarray = field(repr=False)

    def segment_bounds(self) -> list[tuple[float, float]]:
        edges = [*self.excitation.times, self.trajectory.t_end]
        return [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]

    def segment_amplitudes(self, periods: float = 2.0) -> list[float]:
        """Steady amplitude at the end of each excitation segment (m)."""
        run = self.trajectory
        return [run.amplitude_between(max(a, b - periods * run.period), b) for a, b in self.segment_bounds()]

    def delays(self) -> list[tuple[float, float]]:
        """Per excitation change: (detection delay, adaptation delay) in s; the adaptation
        delay runs from the change until the ceiling reaches the height commanded for it."""
        out = []
        for tc in self.excitation.changes():
            after = self.commands[self.commands.t >= tc - 1e-9]
            if after.empty:
                out.append((math.nan, math.nan))
                continue
            first = after.iloc[0]
            out.append((first.t - tc, first.t_reached - tc))
        return out

    def settle_times(self, band: float, smooth_periods: int = 3) -> list[float]:
        """Per segment: time from its start until the amplitude stays within ``band`` of its
        final value (s). The per-period amplitude is averaged over ``smooth_periods`` periods
        first: with an irregular grain it fluctuates by a few percent around its mean."""
        env = self.trajectory.amplitude_envelope()
        env["amplitude"] = env.amplitude.rolling(smooth_periods, min_periods=1).mean()
        out = []
        for a, b in self.segment_bounds():
            seg = env[(env.t > a) & (env.t <= b)]
            final = float(seg.amplitude.iloc[-1]) if len(seg) else math.nan
            outside = np.abs(seg.amplitude.to_numpy() - final) > band * final
            if not len(seg):
                out.append(math.nan)
            elif not outside.any():
                out.append(float(seg.t.iloc[0] - a))
            else:
                last_out = int(np.nonzero(outside)[0][-1])
                out.append(float(seg.t.iloc[last_out] - a) if last_out < len(seg) - 1 else math.nan)
        return out

    def time_series(self, rate: float = 100.0) -> pd.DataFrame:
        """Decimated time series: beam tip, ceiling height, excitation amplitude, per-period envelope."""
        tr = self.trajectory.resample(rate)
        frame = pd.DataFrame({"t": tr.t, "x_s": tr.x_s, "x_g": tr.x_g, "h": tr.h})
        frame["excitation_amplitude"] = self.excitation.at_many(frame.t.to_numpy())
        return frame


def _move_duration(settings: ControlSettings, dh: float) -> float:
    duration = settings.actuator_time
    if settings.max_speed is not None:
        duration = max(duration, abs(dh) / settings.max_speed)
    return duration


def run_closed_loop(
    plant: Plant,
    controller: Controller,
    *,
    amplitude: float,
    control: ControlSettings = ControlSettings(),
    sensor: SensorSettings | Sensor = SensorSettings(),
    solver: SolverSettings | None = None,
    frequency: float | None = None,
    on_tick=None,
) -> ClosedLoopRun:
    """Run the stand under a controller for ``control.duration`` s from rest.

    Parameters
    ----------
    plant : Plant
        The real system (the controller may carry a different model).
    controller : Controller
    amplitude : float
        Excitation amplitude (m) when ``control.schedule`` is empty.
    sensor : SensorSettings or Sensor
        The laser's settings, or a sensor object of one's own (``sample(run, times)``).
    on_tick : callable, optional
        ``on_tick(t, segment_trajectory, commands)`` after each tick (progress, live recording).
    """
    f = excitation_frequency(plant, frequency)
    T = 1 / f
    excitation = Excitation.build(amplitude, control.schedule, f)
    probe = sensor if isinstance(sensor, Sensor) else Sensor(sensor)
    controller.reset(plant, f)
    h0 = clamp_height(plant, controller.initial_height())[0]
    schedule = HeightSchedule(h0)
    state, t = plant.rest_state(), 0.0
    runs: list[Trajectory] = []
    commands: list[dict] = []
    n_samples = int(math.floor(control.duration * probe.rate + 1e-9))
    sample_t = np.arange(1, n_samples + 1) / probe.rate  # the laser's clock
    sample_x, sample_u = np.empty(n_samples), np.empty(n_samples)
    taken = 0
    pending: list[tuple[float, Command, float]] = []  # (apply time, command, decision time)
    ticks = [k * T / 2 for k in range(1, int(control.duration / (T / 2)) + 1)]
    boundaries = sorted({b for b in ticks + excitation.changes() + [control.duration] if 0 < b <= control.duration})
    for t_next in boundaries:
        # commands whose computation ends within this tick start their move then
        while pending and pending[0][0] < t_next:
            t_apply, cmd, t_decided = pending.pop(0)
            t_apply = max(t_apply, t)
            h_now = float(schedule.at(t_apply))
            target = clamp_height(plant, cmd.height)[0]
            moves = list(schedule.moves)
            if moves and moves[-1][0] + moves[-1][2] > t_apply:  # a move under way stops where it is
                t1, _, _ = moves.pop()
                if t_apply > t1:
                    moves.append((t1, h_now, t_apply - t1))
            duration = _move_duration(control, target - h_now)
            schedule = HeightSchedule(schedule.initial, tuple(moves)).then(t_apply, target, duration)
            commands.append(
                dict(
                    t=t_decided,
                    t_apply=t_apply,
                    height=target,
                    reason=cmd.reason,
                    compute_s=cmd.compute_s,
                    delay_s=t_apply - t_decided,
                    t_reached=t_apply + duration,
                )
            )
        a = excitation.at(t)
        # each tick simulates with only the moves still to come: the kernel scans them every step
        run = simulate(plant, a, schedule.window(t), t_next, frequency=f, state=state, t0=t, solver=solver)
        if not run.ok:
            raise RuntimeError(f"closed loop at t={t:.3f} s: {run.status.value}")
        runs.append(run)
        state, t = run.final_state, t_next
        new = taken + int(np.searchsorted(sample_t[taken:], t + 1e-12, side="right"))
        if new > taken:
            times = sample_t[taken:new]
            values = probe.sample(run, times)
            if not np.all(np.isfinite(values)):
                bad = times[~np.isfinite(values)][0]
                raise ValueError(f"sensor returned a non-finite sample at t={bad:.4f} s")
            sample_x[taken:new] = values
            sample_u[taken:new] = excitation.at_many(times) * np.sin(2 * np.pi * f * times)
            taken = new
        if taken > 2:
            obs = Observations(sample_t[:taken], sample_x[:taken], sample_u[:taken], f)
            cmd = controller.decide(t, obs)
            if cmd is not None:
                pending.append((t + cmd.delay_s, cmd, t))
        if on_tick is not None:
            on_tick(t, run, commands)
    trajectory = concatenate(runs, schedule)
    frame = pd.DataFrame(commands, columns=COMMAND_COLUMNS)
    return ClosedLoopRun(controller.mode, trajectory, excitation, frame, sample_t[:taken], sample_x[:taken])


def concatenate(runs: list[Trajectory], schedule: HeightSchedule) -> Trajectory:
    """One Trajectory from chained runs (their knots, impacts and energy joined, and the base
    amplitude of each run kept as ``amplitude_steps``)."""
    first, last = runs[0], runs[-1]
    starts, amplitudes = np.array([r.t0 for r in runs]), np.array([r.amplitude for r in runs])
    changed = np.r_[True, amplitudes[1:] != amplitudes[:-1]]
    energy = {k: sum(r.energy[k] for r in runs) for k in first.energy if k != "residual"}
    scale = max(abs(energy["base_work"]), 1e-300)
    energy["residual"] = (
        sum(abs(r.energy["residual"]) * max(abs(r.energy["base_work"]), abs(r.energy["energy_change"])) for r in runs)
        / scale
    )
    return Trajectory(
        plant=first.plant,
        amplitude=last.amplitude,
        frequency=first.frequency,
        schedule=schedule,
        status=last.status,
        knots_t=np.concatenate([r.knots_t for r in runs]),
        knots_y=np.concatenate([r.knots_y for r in runs]),
        knots_f=np.concatenate([r.knots_f for r in runs]),
        knots_mode=np.concatenate([r.knots_mode for r in runs]),
        impact_records=np.concatenate([r.impact_records for r in runs]),
        final_state=last.final_state,
        final_mode=last.final_mode,
        energy=energy,
        n_steps=sum(r.n_steps for r in runs),
        amplitude_steps=(starts[changed], amplitudes[changed]),
    )


# --- as a mode of an operating point ---------------------------------------------------------


def make_controller(
    mode: str,
    plant: Plant,
    control: ControlSettings,
    *,
    height: float | None = None,
    pca: PCASettings = PCASettings(),
    tuning: TuningSettings = TuningSettings(),
    objective: ObjectiveSettings = ObjectiveSettings(),
    solver: SolverSettings | None = None,
) -> Controller:
    """The controller of a control mode; ``model`` gets a model with the configured k_s error."""
    if mode == "closed":
        return ClosedController()
    if mode == "fixed":
        return FixedController(height)
    if mode == "measured":
        return MeasuredResponseController(control)
    if mode == "search":
        return SearchController(control)
    if mode == "model":
        model = plant.replace(stiffness=plant.stiffness * (1 + control.model_stiffness_error))
        return ModelBasedController(model, control, pca, tuning, solver, objective)
    raise ValueError(f"control_mode={mode!r}: no controller for this mode")


def closed_loop_metrics(run: ClosedLoopRun, closed: ClosedLoopRun, band: float) -> tuple[dict, pd.DataFrame]:
    """The row fields of a closed-loop run against the closed damper under the same schedule,
    and the per-segment table."""
    amps, ref = run.segment_amplitudes(), closed.segment_amplitudes()
    delays = run.delays()
    settle = run.settle_times(band)
    segments = pd.DataFrame(
        {
            "t_start": [a for a, _ in run.segment_bounds()],
            "excitation_amplitude": list(run.excitation.amplitudes),
            "steady_amplitude": amps,
            "closed_amplitude": ref,
            "reduction_pct": [100 * (1 - a / c) for a, c in zip(amps, ref, strict=True)],
            "settle_s": settle,
            "detection_delay_s": [math.nan] + [d for d, _ in delays],
            "adaptation_delay_s": [math.nan] + [d for _, d in delays],
        }
    )
    commands = run.commands
    row = {
        "steady_amplitude": amps[-1],
        "closed_amplitude": ref[-1],
        "reduction_pct": float(segments.reduction_pct.iloc[-1]),
        "min_segment_reduction_pct": float(segments.reduction_pct.min()),
        "max_delay_s": float(np.nanmax([d for _, d in delays])) if delays else math.nan,
        "max_detection_s": float(np.nanmax([d for d, _ in delays])) if delays else math.nan,
        "settle_s": float(np.nanmax(settle)) if np.isfinite(settle).any() else math.nan,
        "moves": len(commands),
        "final_height": float(run.trajectory.schedule.at(run.trajectory.t_end)),
        "max_compute_s": float(commands.compute_s.max()) if len(commands) else 0.0,
        "max_decision_delay_s": float(commands.delay_s.max()) if len(commands) else 0.0,
    }
    return row, segments


def closed_loop_point(point, plant: Plant):
    """Runner of the closed-loop modes for ``atpid.operating_point``."""
    from .operating_point import ControlMode, PointResult, _run_model

    control: ControlSettings = point.extra["control"]
    sensor: SensorSettings = point.extra["sensor"]
    mode = ControlMode(point.control_mode).value
    row, traces = {}, {}
    if mode == "model" and not control.schedule:  # the sensitivity studies' row, then the loop
        offline = _run_model(point, plant)
        row, traces = dict(offline.row), dict(offline.traces)
    start = time.perf_counter()
    controller = make_controller(
        mode,
        plant,
        control,
        height=point.height,
        pca=point.pca,
        tuning=point.tuning,
        objective=point.objective,
        solver=point.sim,
    )
    kw = dict(amplitude=point.amplitude, control=control, solver=point.sim, frequency=point.frequency)
    run = run_closed_loop(plant, controller, sensor=sensor, **kw, on_tick=point.extra.get("on_tick"))
    closed = run_closed_loop(plant, ClosedController(), **kw)
    metrics, segments = closed_loop_metrics(run, closed, control.settle_band)
    row.setdefault("status", "ok")
    row.setdefault("message", None)
    row.update(metrics, loop_compute_s=time.perf_counter() - start, energy_residual=run.trajectory.energy_residual)
    traces.update(commands=run.commands, segments=segments, time_series=run.time_series(point.run.trace_rate))
    if isinstance(controller, ModelBasedController) and controller.results:
        traces["decisions"] = pd.DataFrame([r.to_row() for r in controller.results])
    return PointResult(row, traces, run.trajectory, run.commands)


def _register() -> None:
    from .operating_point import RUNNERS, ControlMode

    for mode in (ControlMode.MEASURED, ControlMode.SEARCH, ControlMode.MODEL):
        RUNNERS[mode] = closed_loop_point
    for mode in (ControlMode.CLOSED, ControlMode.FIXED):  # under a schedule, they run the loop too
        open_loop = RUNNERS[mode]

        def runner(point, plant, open_loop=open_loop):
            return closed_loop_point(point, plant) if point.extra["control"].schedule else open_loop(point, plant)

        RUNNERS[mode] = runner


_register()
