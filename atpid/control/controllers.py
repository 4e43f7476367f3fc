"""The controllers of the closed loop and their settings.

A controller sees only what the stand's laser gives (``Observations``: sampled beam tip and
excitation) and, after each tick of ``atpid.run_closed_loop``, may command a ceiling height
(``Command``). ``make_controller`` is the one place a control mode becomes a controller.
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np

from atpid.decision.optimise import DecisionSettings, OptimisationResult, optimise_height
from atpid.model.plant import Plant
from atpid.model.simplified import clamp_height, predict_height
from atpid.ranges import RANGES, check_fields
from atpid.settings import is_number, require_bool


@dataclass(frozen=True)
class ControlSettings:
    """The controllers and the actuator (the ``control`` config group).

    Parameters
    ----------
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
        require_bool("control.measured_delay", self.measured_delay)
        check_fields(self, "control")
        if self.compute_delay >= self.duration:
            raise ValueError(
                f"control.compute_delay={self.compute_delay!r}: must be shorter than the run, control.duration="
                f"{self.duration!r} s (no decision would ever take effect)"
            )
        last = -math.inf
        for entry in self.schedule:
            if isinstance(entry, str) or not hasattr(entry, "__len__") or len(entry) != 2:
                raise ValueError(f"control.schedule entry {entry!r}: must be [time_s, amplitude_m]")
            t, a = entry
            if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in (t, a)):
                raise ValueError(f"control.schedule entry {list(entry)!r}: time (s) and amplitude (m) must be numbers")
            if not (math.isfinite(t) and t >= 0 and t > last):
                raise ValueError(f"control.schedule time {t!r}: times must be >= 0 and increasing")
            if t >= self.duration:
                raise ValueError(
                    f"control.schedule time {t!r}: at or after the run's end control.duration={self.duration!r} s, "
                    "the change would never take effect"
                )
            if not (math.isfinite(a) and RANGES["amplitude"].inside(a)):  # as the top-level amplitude
                raise ValueError(
                    f"control.schedule amplitude {a!r} at t={t!r}: must be {RANGES['amplitude'].describe()}"
                )
            last = t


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
        if not (is_number(height) and height > 0):
            raise ValueError(f"height={height!r}: the fixed controller needs a height in m")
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
    ``control.measured_delay``, after its measured compute time).

    ``known`` is a decision already made on this same model (a sweep row's): it is taken again,
    not recomputed, when the measured excitation amplitude lies within the detection threshold
    of its amplitude, the band within which this controller counts an excitation as unchanged.
    With ``decision.pca.start="learned"`` each decision starts from the height predictor
    instead of the loop (a few CM runs).
    """

    mode = "model"

    def __init__(
        self,
        model: Plant,
        settings: ControlSettings,
        decision: DecisionSettings = DecisionSettings(),
        known: OptimisationResult | None = None,
    ):
        self.model = model
        self.known = known
        self.threshold = settings.detection_threshold
        self.compute_delay = settings.compute_delay
        self.measured_delay = settings.measured_delay
        self.decision = decision
        self.current: float | None = None
        self.results: list = []

    def decide(self, t, obs):
        _, _, us = obs.window(0.5 / self.frequency)  # the last half period of the excitation
        a = float(np.max(np.abs(us)))
        if self.current is not None and abs(a - self.current) <= self.threshold * self.current:
            return None
        start = time.perf_counter()
        reason = "start" if not self.results else "excitation changed"
        known = self.known
        if known is not None and abs(a - known.amplitude) <= self.threshold * known.amplitude:
            result, compute, reason = known, 0.0, f"{reason} (the decision at A = {known.amplitude:.4f} m, reused)"
            delay = known.compute_s if self.measured_delay else self.compute_delay
        else:
            result = optimise_height(self.model, a, self.decision, frequency=obs.frequency)
            compute = time.perf_counter() - start
            delay = compute if self.measured_delay else self.compute_delay
        self.current = a
        self.results.append(result)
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


def controller_model(plant: Plant, control: ControlSettings) -> Plant:
    """The model-based controller's own model of the plant: k_s off by ``control.model_stiffness_error``."""
    return plant.replace(stiffness=plant.stiffness * (1 + control.model_stiffness_error))


def make_controller(
    mode: str,
    plant: Plant,
    control: ControlSettings = ControlSettings(),
    *,
    height: float | None = None,
    decision: DecisionSettings = DecisionSettings(),
    known: OptimisationResult | None = None,
) -> Controller:
    """The controller of a control mode; ``model`` gets a model with the configured k_s error
    (and reuses ``known``, a decision on the true plant, only when that error is zero).

    Parameters
    ----------
    mode : str
        ``closed``, ``fixed``, ``measured``, ``model`` or ``search``.
    plant : Plant
        The plant the controller knows (``model`` applies ``control.model_stiffness_error``).
    control : ControlSettings
        The stand's settings; ``run_closed_loop``'s defaults when not given.
    height : float, optional
        The fixed controller's height (m).
    decision : DecisionSettings
        The model-based controller's decision settings.
    known : OptimisationResult, optional
        A decision already made at the run's first amplitude, taken instead of deciding again.
    """
    match mode:
        case "closed":
            return ClosedController()
        case "fixed":
            return FixedController(height)
        case "measured":
            return MeasuredResponseController(control)
        case "search":
            return SearchController(control)
        case "model":
            known = known if control.model_stiffness_error == 0 else None
            return ModelBasedController(controller_model(plant, control), control, decision, known)
    raise ValueError(f"control_mode={mode!r}: no controller for this mode")
