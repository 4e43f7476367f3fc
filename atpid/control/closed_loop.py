"""The closed-loop simulator: the Complex Model plays the test stand, a controller sees the sensor.

``run_closed_loop`` advances the CM in ticks of half a vibration period, chaining states
exactly; after each tick the controller gets the new laser samples of the beam tip and of
the excitation (never the grain, nor the model unless it carries its own) and may command a
new ceiling height, which the actuator reaches by the psi ramp of Eqs. (36)-(38).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from atpid.control.controllers import Command, Controller, ControlSettings, Observations
from atpid.decision.objective import amplitude_between, amplitude_envelope
from atpid.model.complex import (
    Chain,
    SolverSettings,
    check_base_motion,
    check_contacts,
    check_run_memory,
    check_samples,
    simulate,
)
from atpid.model.plant import Plant
from atpid.model.schedule import HeightSchedule
from atpid.model.simplified import clamp_height, excitation_frequency
from atpid.model.trajectory import Trajectory, step_values
from atpid.ranges import check, check_fields
from atpid.settings import require_instance


@dataclass(frozen=True)
class SensorSettings:
    """The laser sensor on the beam tip (the ``sensor`` config group).

    Parameters
    ----------
    rate : sampling rate, Hz. noise_std : Gaussian noise, m. seed : noise generator seed.
    """

    rate: float = 1000.0
    noise_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        check_fields(self, "sensor")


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
            return cls((0.0,), (float(check("amplitude", amplitude)),))
        ControlSettings(schedule=[list(e) for e in schedule])  # validates the entries
        half = 1 / (2 * frequency)
        times = [math.ceil(t / half - 1e-9) * half for t, _ in schedule]
        if times[0] > 0:  # before the first entry: the first amplitude
            times[0] = 0.0
        return cls(tuple(times), tuple(float(a) for _, a in schedule))

    def at(self, t: float) -> float:
        if len(self.amplitudes) == 1:
            return self.amplitudes[0]
        return float(self.at_many(t))

    def at_many(self, t: np.ndarray) -> np.ndarray:
        if len(self.amplitudes) == 1:  # one amplitude throughout: step_values' answer, without its cost
            return np.full(np.shape(t), self.amplitudes[0])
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


# --- the closed-loop simulator -------------------------------------------------------------


# A command's decision time, when its move starts (decision + delay), target, why, measured
# compute time (s, wall clock: reported, never simulated unless asked), delay, move end.
COMMAND_COLUMNS = ["t", "t_apply", "height", "reason", "compute_s", "delay_s", "t_reached"]


@dataclass
class ClosedLoopRun:
    """A closed-loop run: the true trajectory, what was commanded, and the metrics."""

    mode: str
    trajectory: Trajectory
    excitation: Excitation
    commands: pd.DataFrame  # COMMAND_COLUMNS
    sensor_t: np.ndarray = field(repr=False)
    sensor_x: np.ndarray = field(repr=False)

    def __repr__(self) -> str:
        run = self.trajectory
        return (
            f"ClosedLoopRun({self.mode}: {run.t_end - run.t0:g} s, {len(self.commands)} moves, "
            f"{len(self.segment_bounds())} segments, final amplitude {self.segment_amplitudes()[-1]:.4g} m)"
        )

    def summary(self, band: float = ControlSettings().settle_band) -> str:
        """The run in a few lines: per excitation segment its amplitude, the response's steady
        amplitude, when it settled (within ``band``) and the moves."""
        run = self.trajectory
        lines = [f"closed loop under the {self.mode} controller: {run.t_end - run.t0:g} s, {len(self.commands)} moves"]
        amps, settle = self.segment_amplitudes(), self.settle_times(band)
        for (a, b), x, s in zip(self.segment_bounds(), amps, settle, strict=True):
            settled = f"settled after {s:.2f} s" if math.isfinite(s) else "did not settle"
            lines.append(
                f"  {a:.3g}-{b:.3g} s: A = {self.excitation.at(a + 1e-9):g} m, response {x:.4g} m, {settled} "
                f"(within {100 * band:g} %)"
            )
        if len(self.commands):
            last = self.commands.iloc[-1]
            lines.append(f"  last move: to h = {last.height:.4g} m at t = {last.t_apply:.3g} s ({last.reason})")
        return "\n".join(lines)

    def segment_bounds(self) -> list[tuple[float, float]]:
        edges = [*self.excitation.times, self.trajectory.t_end]
        return [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]

    def segment_amplitudes(self, periods: float = 2.0) -> list[float]:
        """Steady amplitude at the end of each excitation segment (m)."""
        run = self.trajectory
        return [amplitude_between(run, max(a, b - periods * run.period), b) for a, b in self.segment_bounds()]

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

    def settle_times(self, band: float = ControlSettings().settle_band, smooth_periods: int = 3) -> list[float]:
        """Per segment: time from its start until the amplitude stays within ``band`` of its
        final value (s). The per-period amplitude is averaged over ``smooth_periods`` periods
        first: with an irregular grain it fluctuates by a few percent around its mean."""
        env = amplitude_envelope(self.trajectory)
        env["response_amplitude"] = env.response_amplitude.rolling(smooth_periods, min_periods=1).mean()
        out = []
        for a, b in self.segment_bounds():
            seg = env[(env.t > a) & (env.t <= b)]
            final = float(seg.response_amplitude.iloc[-1]) if len(seg) else math.nan
            outside = np.abs(seg.response_amplitude.to_numpy() - final) > band * final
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


def _largest(values) -> float:
    """The largest finite value, NaN where there is none (no change detected, never settled)."""
    finite = [v for v in values if math.isfinite(v)]
    return max(finite) if finite else math.nan


def _move_duration(settings: ControlSettings, dh: float) -> float:
    duration = settings.actuator_time
    if settings.max_speed is not None:
        duration = max(duration, abs(dh) / settings.max_speed)
    return duration


def check_closed_loop(control: ControlSettings, sensor, frequency: float) -> None:
    """A closed loop's checks before any work, the API's run and a sweep's point alike: the
    memory of the run and of its closed-damper twin, and the laser's samples and rate (for the
    laser's settings; a sensor object of one's own is the caller's to size)."""
    check_run_memory("control.duration", control.duration, control.duration, frequency, copies=2)
    if not isinstance(sensor, SensorSettings):
        return
    check_samples("sensor.rate", sensor.rate, control.duration, "control.duration")
    if sensor.rate < 2 * frequency:
        raise ValueError(
            f"sensor.rate={sensor.rate!r}: below twice the vibration frequency ({2 * frequency:.3g} Hz), the laser "
            "cannot see the vibration at all"
        )


def _sample(probe, run: Trajectory, times: np.ndarray, into: np.ndarray, at: slice) -> None:
    """The laser's samples ``times[at]`` of a tick's run, written into ``into``; a non-finite
    sample is refused."""
    times = times[at]
    if not len(times):
        return
    values = probe.sample(run, times)
    if not np.isfinite(values).all():
        raise ValueError(f"sensor returned a non-finite sample at t={times[~np.isfinite(values)][0]:.4f} s")
    into[at] = values


def _start_move(
    plant: Plant, control: ControlSettings, schedule: HeightSchedule, t_apply: float, cmd: Command, t_decided: float
) -> tuple[HeightSchedule, dict]:
    """The ceiling's schedule with a commanded move starting at ``t_apply`` (a move under way
    stops where it is), and the command's row."""
    h_now = float(schedule.at(t_apply))
    target = clamp_height(plant, cmd.height)[0]
    moves = list(schedule.moves)
    if moves and moves[-1][0] + moves[-1][2] > t_apply:
        t1, _, _ = moves.pop()
        if t_apply > t1:
            moves.append((t1, h_now, t_apply - t1))
    duration = _move_duration(control, target - h_now)
    schedule = HeightSchedule(schedule.initial, tuple(moves)).then(t_apply, target, duration)
    command = dict(
        t=t_decided,
        t_apply=t_apply,
        height=target,
        reason=cmd.reason,
        compute_s=cmd.compute_s,
        delay_s=t_apply - t_decided,
        t_reached=t_apply + duration,
    )
    return schedule, command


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
    require_instance("plant", plant, Plant)
    require_instance("controller", controller, Controller)
    require_instance("control", control, ControlSettings)
    f = excitation_frequency(plant, frequency)
    T = 1 / f
    check_closed_loop(control, sensor, f)
    excitation = Excitation.build(amplitude, control.schedule, f)
    for a in excitation.amplitudes:  # the command line's checks, for a caller of the API too
        check_base_motion("amplitude", a, plant)
        check_contacts(
            plant, a, f, solver or SolverSettings(), f"plant.grain_mass={plant.grain_mass!r} at amplitude={a!r}"
        )
    probe = sensor if isinstance(sensor, Sensor) else Sensor(sensor)
    chain = Chain(plant, f, solver)  # the ticks' runs, checked once
    controller.reset(plant, f)
    h0 = clamp_height(plant, controller.initial_height())[0]
    schedule = HeightSchedule(h0)
    state, t = plant.rest_state(), 0.0
    runs: list[Trajectory] = []
    commands: list[dict] = []
    n_samples = int(math.floor(control.duration * probe.rate + 1e-9))
    sample_t = np.arange(1, n_samples + 1) / probe.rate  # the laser's clock
    sample_x = np.empty(n_samples)
    sample_u = excitation.at_many(sample_t) * np.sin(2 * np.pi * f * sample_t)  # the base motion then
    taken = 0
    pending: list[tuple[float, Command, float]] = []  # (apply time, command, decision time)
    ticks = [k * T / 2 for k in range(1, int(control.duration / (T / 2)) + 1)]
    boundaries = sorted({b for b in ticks + excitation.changes() + [control.duration] if 0 < b <= control.duration})
    for t_next in boundaries:
        # commands whose computation ends within this tick start their move then
        while pending and pending[0][0] < t_next:
            t_apply, cmd, t_decided = pending.pop(0)
            schedule, command = _start_move(plant, control, schedule, max(t_apply, t), cmd, t_decided)
            commands.append(command)
        a = excitation.at(t)
        # each tick simulates with only the moves still to come: the kernel scans them every step
        run = chain.run(a, schedule.window(t), state, t, t_next)
        if not run.ok:
            raise RuntimeError(f"closed loop at t={t:.3f} s: {run.status.value}")
        runs.append(run)
        state, t = run.final_state, t_next
        new = taken + int(np.searchsorted(sample_t[taken:], t + 1e-12, side="right"))
        _sample(probe, run, sample_t, sample_x, slice(taken, new))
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


def closed_damper_run(
    plant: Plant,
    *,
    amplitude: float,
    control: ControlSettings = ControlSettings(),
    solver: SolverSettings | None = None,
    frequency: float | None = None,
) -> ClosedLoopRun:
    """The closed damper (h = 2r) under a closed loop's excitation for ``control.duration`` s
    from rest: the reference a closed loop's reductions are taken against. It is what
    ``run_closed_loop`` gives with the ``ClosedController``, but nothing is decided, so it runs
    once per excitation segment instead of once a tick, and takes no laser samples."""
    require_instance("plant", plant, Plant)
    f = excitation_frequency(plant, frequency)
    excitation = Excitation.build(amplitude, control.schedule, f)
    schedule = HeightSchedule(plant.closed_height)
    edges = [*excitation.times, control.duration]
    state, runs = plant.rest_state(), []
    for a, (t0, t1) in zip(excitation.amplitudes, zip(edges[:-1], edges[1:], strict=True), strict=True):
        run = simulate(plant, a, schedule, t1, frequency=f, state=state, t0=t0, solver=solver)
        if not run.ok:
            raise RuntimeError(f"closed damper at t={t0:.3f} s: {run.status.value}")
        runs.append(run)
        state = run.final_state
    empty = np.empty(0)
    return ClosedLoopRun(
        "closed", concatenate(runs, schedule), excitation, pd.DataFrame(columns=COMMAND_COLUMNS), empty, empty
    )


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
        closed_forms=_joined_forms(runs),
    )


def _joined_forms(runs: list[Trajectory]) -> tuple[np.ndarray, np.ndarray]:
    """The chained runs' closed-form tables, each from its run's first knot in the joined knots."""
    offsets = np.cumsum([0] + [len(r.knots_t) for r in runs[:-1]])
    forms = [r.forms() for r in runs]
    return (
        np.concatenate([starts + offset for (starts, _), offset in zip(forms, offsets, strict=True)]),
        np.concatenate([tables for _, tables in forms]),
    )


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
        "max_delay_s": _largest([d for _, d in delays]),
        "max_detection_s": _largest([d for d, _ in delays]),
        "settle_s": _largest(settle),
        "moves": len(commands),
        "final_height": float(run.trajectory.schedule.at(run.trajectory.t_end)),
        "max_compute_s": float(commands.compute_s.max()) if len(commands) else 0.0,
        "max_decision_delay_s": float(commands.delay_s.max()) if len(commands) else 0.0,
    }
    return row, segments
