"""The Complex Model (CM): beam and grain with soft Hertz contacts, Eqs. (24)-(38).

``simulate`` is the one entry point: it validates, packs the parameters for the jitted
integrator (``atpid._kernel``) and wraps what comes back in a ``Trajectory``.

Coordinates (Decision): absolute, with ``x_s`` the beam tip (the container floor) and
``x_g`` the grain's lowest point; the ceiling sits at ``x_s + h``. Gravity's static deflection
is part of ``x_s``.
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import _kernel as K
from .plant import Plant
from .ranges import check_fields
from .settings import is_number, require_instance, require_positive
from .simplified_model import closed_amplitude, excitation_frequency


class Status(enum.Enum):
    """Outcome of a run; the value is the message a user reads."""

    OK = "ok"
    STEP_LIMIT = "step limit reached"
    NON_FINITE = "non-finite state"
    STEP_TOO_SMALL = "step size underflow"

    @classmethod
    def from_code(cls, code: int) -> Status:
        return {K.OK: cls.OK, K.STEP_LIMIT: cls.STEP_LIMIT, K.NON_FINITE: cls.NON_FINITE}.get(code, cls.STEP_TOO_SMALL)


@dataclass(frozen=True)
class SolverSettings:
    """Integrator policy (the ``sim`` config group).

    Parameters
    ----------
    rtol, atol : relative and absolute (m, m/s) error tolerance per step. The default keeps
        the steady amplitude within 2e-4 of a 1e-11 reference on the paper's case 1 (see
        reports/benchmark.md); pass tighter values for trajectory-level comparisons.
    max_step : largest step in s (free flight is limited by accuracy, not by this).
    contact_step_fraction : first step after a contact onset, as a fraction of the Hertz
        contact time at the approach speed.
    max_steps : attempted steps before the run stops with ``Status.STEP_LIMIT``.
    """

    rtol: float = 1e-5
    atol: float = 1e-8
    max_step: float = 0.01
    contact_step_fraction: float = 0.02
    max_steps: int = 5_000_000

    def __post_init__(self) -> None:
        check_fields(self, "sim")  # looser tolerances break the physics: see atpid.ranges


@dataclass(frozen=True)
class HeightSchedule:
    """Container height over time: an initial height and ceiling moves, Eqs. (36)-(38).

    Each move ``(t1, h_new, duration)`` ramps the height linearly (psi from 0 at t1 to 1 at
    t1 + duration) from wherever it is at t1 to ``h_new``. Decision: a move takes a
    fixed time, as the paper's motor does, not a fixed speed.

    Parameters
    ----------
    initial : float
        The height at the run's start (m).
    moves : tuple of (t1, h_new, duration)
        The ceiling's moves, in time order (``then`` adds one).
    """

    initial: float
    moves: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        # a height is a number of metres: not a bool (True is not 1 m), not a string
        require_positive("height", self.initial, unit="m")
        for t1, h_new, duration in self.moves:
            require_positive("height move time", t1, allow_zero=True, unit="s")
            require_positive("height move target", h_new, unit="m")
            require_positive("height move duration", duration, allow_zero=True, unit="s")

    @classmethod
    def constant(cls, height: float) -> HeightSchedule:
        return cls(float(height))

    def window(self, t0: float) -> HeightSchedule:
        """The same h(t) from t0 on, without the moves that ended before (a chained run's share)."""
        moves = []
        for t1, h_new, duration in self.moves:
            if t1 + duration <= t0:
                continue
            if t1 < t0:  # under way at t0: the rest of the ramp, at the same speed
                t1, duration = t0, t1 + duration - t0
            moves.append((t1, h_new, duration))
        return HeightSchedule(float(self.at(t0)), tuple(moves))

    def then(self, t1: float, height: float, duration: float) -> HeightSchedule:
        """This schedule with one more move appended (moves must not overlap)."""
        return HeightSchedule(self.initial, self.moves + ((float(t1), float(height), float(duration)),))

    def breakpoints(self) -> tuple[np.ndarray, np.ndarray]:
        """Times and heights of the piecewise-linear h(t)."""
        return self._breakpoints

    @functools.cached_property
    def _breakpoints(self) -> tuple[np.ndarray, np.ndarray]:  # a frozen schedule: computed once
        times = [-np.inf]
        heights = [self.initial]
        for t1, h_new, duration in self.moves:
            if t1 < times[-1]:
                raise ValueError(f"height move at t={t1!r} starts before the previous one ends")
            h_old = heights[-1]
            times += [t1, t1 + duration]
            heights += [h_old, h_new]
        bt = np.array(times[1:] or [0.0])
        bh = np.array(heights[1:] or [self.initial])
        return bt, bh

    def at(self, t: np.ndarray | float) -> np.ndarray:
        """Height h(t) in m."""
        bt, bh = self.breakpoints()
        return np.interp(t, bt, bh)

    def rate(self, t: np.ndarray | float) -> np.ndarray:
        """Ceiling speed relative to the floor, dh/dt in m/s."""
        t = np.asarray(t, dtype=float)
        rate = np.zeros_like(t)
        for t1, h_new, duration in self.moves:
            h_old = float(self.at(t1))
            inside = (t >= t1) & (t < t1 + duration)
            rate = np.where(inside, (h_new - h_old) / duration, rate)
        return rate

    def validate(self, plant: Plant) -> None:
        heights = [self.initial] + [m[1] for m in self.moves]
        for h in heights:
            if not (math.isfinite(h) and plant.closed_height <= h <= plant.max_height):
                raise ValueError(
                    f"height={h!r}: must lie in [2r, max_height] = [{plant.closed_height:g}, {plant.max_height:g}] m"
                )
        for t1, _, duration in self.moves:
            if not (math.isfinite(t1) and math.isfinite(duration) and duration > 0):
                raise ValueError(f"height move at t={t1!r}: duration={duration!r} must be > 0")


_WALLS = np.array(["floor", "ceiling"])


def _impacts_frame(raw: np.ndarray) -> pd.DataFrame:
    vin = raw[:, K.I_VIN]
    vout = raw[:, K.I_VOUT]
    floor = raw[:, K.I_WALL] == 0
    # the ceiling moves at v_s + dh/dt; the approach speed there is v_g - v_s - dh/dt
    wall_velocity = np.where(floor, raw[:, K.I_VS], raw[:, K.I_VG] - vin)
    return pd.DataFrame(
        {
            "t": raw[:, K.I_T],
            "wall": pd.Categorical.from_codes(raw[:, K.I_WALL].astype(int), categories=list(_WALLS)),
            "approach_speed": vin,
            "beam_velocity": raw[:, K.I_VS],
            "grain_velocity": raw[:, K.I_VG],
            "wall_velocity": wall_velocity,
            "duration": raw[:, K.I_DUR],
            "separation_speed": vout,
            "restitution": vout / vin,
        }
    )


def hermite(t0, y0, d0, t1, y1, d1, t):
    """Cubic Hermite interpolation between knots (vectorised)."""
    dt = t1 - t0
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(dt > 0, (t - t0) / dt, 0.0)
    s2, s3 = s * s, s * s * s
    return (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * dt * d0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * dt * d1


def step_values(starts: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """A step function: ``values[k]`` from ``starts[k]`` on (the first value before ``starts[0]``)."""
    i = np.maximum(np.searchsorted(starts, times, side="right") - 1, 0)
    return np.asarray(values)[i]


@dataclass
class Trajectory:
    """A Complex Model run: knots of the adaptive solution with dense output.

    Attributes
    ----------
    t, x_s, v_s, x_g, v_g, h : ndarray
        Time (s), beam tip position (m) and velocity (m/s), grain lowest point and velocity,
        container height (m). These are the solver's step ends, or a uniform sampling when
        ``simulate(..., sample_rate=...)`` asked for one; ``at(times)`` evaluates anywhere.
    impacts : DataFrame
        One row per contact: onset time, wall, approach speed, beam, grain and wall velocity
        at onset, contact duration, separation speed, restitution (built on first access from
        ``impact_records``, the raw array in the kernel's layout).
    final_state : ndarray
        ``(x_s, v_s, x_g, v_g)`` at ``t_end``, to continue with ``simulate(..., state=, t0=)``.
    energy : dict
        Base work, beam damping loss, contact loss, motor work, change of mechanical energy
        (J) and the relative residual of the balance.
    amplitude_steps : (times, amplitudes), optional
        For runs chained across changes of the excitation (a closed loop under a schedule):
        the base amplitude from each time on; ``amplitude`` is then the last one.
    """

    plant: Plant = field(repr=False)
    amplitude: float
    frequency: float
    schedule: HeightSchedule = field(repr=False)
    status: Status
    knots_t: np.ndarray = field(repr=False)
    knots_y: np.ndarray = field(repr=False)
    knots_f: np.ndarray = field(repr=False)
    knots_mode: np.ndarray = field(repr=False)
    impact_records: np.ndarray = field(repr=False)
    final_state: np.ndarray
    final_mode: int = field(repr=False)
    energy: dict[str, float] = field(repr=False)
    n_steps: int  # attempted steps, rejected ones included
    amplitude_steps: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    sample_times: np.ndarray | None = field(default=None, repr=False)
    _sampled: np.ndarray | None = field(default=None, repr=False)
    _impacts: pd.DataFrame | None = field(default=None, repr=False)

    @property
    def impacts(self) -> pd.DataFrame:
        if self._impacts is None:
            self._impacts = _impacts_frame(self.impact_records)
        return self._impacts

    @property
    def impact_times(self) -> np.ndarray:
        return self.impact_records[:, K.I_T]

    @property
    def impact_walls(self) -> np.ndarray:
        """0 for the floor, 1 for the ceiling."""
        return self.impact_records[:, K.I_WALL].astype(int)

    # --- arrays -------------------------------------------------------------------------
    @property
    def t(self) -> np.ndarray:
        return self.knots_t if self.sample_times is None else self.sample_times

    def _column(self, i: int) -> np.ndarray:
        if self.sample_times is None:
            return self.knots_y[:, i]
        if self._sampled is None:
            self._sampled = self.at(self.sample_times)
        return self._sampled[:, i]

    @property
    def x_s(self) -> np.ndarray:
        return self._column(0)

    @property
    def v_s(self) -> np.ndarray:
        return self._column(1)

    @property
    def x_g(self) -> np.ndarray:
        return self._column(2)

    @property
    def v_g(self) -> np.ndarray:
        return self._column(3)

    @property
    def h(self) -> np.ndarray:
        return self.schedule.at(self.t)

    def base_amplitude(self, times: np.ndarray) -> np.ndarray:
        """Excitation amplitude A (m) in force at the given times."""
        times = np.asarray(times, dtype=float)
        if self.amplitude_steps is None:
            return np.full(times.shape, self.amplitude)
        return step_values(*self.amplitude_steps, times)

    def base_motion(self, times: np.ndarray) -> np.ndarray:
        """Base displacement u = A sin(2 pi f t) (m) at the given times."""
        times = np.asarray(times, dtype=float)
        return self.base_amplitude(times) * np.sin(2 * np.pi * self.frequency * times)

    @property
    def t0(self) -> float:
        return float(self.knots_t[0])

    @property
    def t_end(self) -> float:
        return float(self.knots_t[-1])

    @property
    def period(self) -> float:
        return 1.0 / self.frequency

    @property
    def ok(self) -> bool:
        return self.status is Status.OK

    @property
    def energy_residual(self) -> float:
        return self.energy["residual"]

    # --- dense output -------------------------------------------------------------------
    def _intervals(self, times: np.ndarray) -> np.ndarray:
        tk = self.knots_t
        idx = np.searchsorted(tk, times, side="right") - 1
        return np.clip(idx, 0, len(tk) - 2)

    def at(self, times: np.ndarray | Sequence[float], extrapolate: bool = False) -> np.ndarray:
        """State ``(x_s, v_s, x_g, v_g)`` at the given times (rows), from the dense output.

        A time outside the run ``[t0, t_end]`` raises ``ValueError``: the dense output says
        nothing there (a cubic continued past its knots grows without bound). ``extrapolate=True``
        continues the first or last step's cubic anyway."""
        times = np.asarray(times, dtype=float)
        slack = 1e-9 * max(1.0, abs(self.t_end))  # a sample time rounded onto the run's ends
        outside = (times < self.t0 - slack) | (times > self.t_end + slack) | ~np.isfinite(times)
        if not extrapolate and outside.any():
            bad = times[outside].flat[0]
            raise ValueError(
                f"t={bad!r}: outside the run [{self.t0:g}, {self.t_end:g}] s (extrapolate=True to continue it)"
            )
        if len(self.knots_t) < 2:
            return np.repeat(self.knots_y[:1], len(times), axis=0)
        i = self._intervals(times)
        t0, t1 = self.knots_t[i], self.knots_t[i + 1]
        y0, y1 = self.knots_y[i], self.knots_y[i + 1]
        f0, f1 = self.knots_f[i], self.knots_f[i + 1]
        return hermite(t0[:, None], y0, f0, t1[:, None], y1, f1, times[:, None])

    def resample(self, rate: float) -> Trajectory:
        """The same run with uniformly sampled arrays at ``rate`` Hz."""
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"sample_rate={rate!r}: must be a finite number > 0")
        n = int(math.floor((self.t_end - self.t0) * rate + 1e-9)) + 1
        times = self.t0 + np.arange(n) / rate
        return Trajectory(**{**self.__dict__, "sample_times": times, "_sampled": None})

    def releases(self, wall: int) -> np.ndarray:
        """Times at which the grain leaves a wall (0 floor, 1 ceiling), from the contact modes.

        Unlike ``impacts`` this includes the release of a contact already under way at t0.
        """
        bit = K.FLOOR if wall == 0 else K.CEILING
        touching = (self.knots_mode & bit) > 0
        leaving = touching[:-1] & ~touching[1:] & (self.knots_t[1:] == self.knots_t[:-1])
        return self.knots_t[1:][leaving]

    def beam_extrema(self, t_from: float = -np.inf, t_to: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Times and values of the beam's turning points (v_s = 0) on the continuous solution."""
        return K.beam_extrema(self.knots_t, self.knots_y, self.knots_f, float(t_from), float(t_to))

    def to_frame(self) -> pd.DataFrame:
        """The arrays as a pandas DataFrame (one row per sample), with h, floor and ceiling."""
        r = self.plant.grain_radius
        h = self.h
        return pd.DataFrame(
            {
                "t": self.t,
                "x_s": self.x_s,
                "v_s": self.v_s,
                "x_g": self.x_g,
                "v_g": self.v_g,
                "grain_centre": self.x_g + r,
                "ceiling": self.x_s + h,
                "h": h,
                "excitation": self.base_motion(self.t),
            }
        )


def _as_state(plant: Plant, state) -> np.ndarray:
    if state is None:
        return plant.rest_state()
    y = np.asarray(state, dtype=float)
    if y.shape != (4,):
        raise ValueError(f"state={state!r}: must be (x_s, v_s, x_g, v_g)")
    if not np.all(np.isfinite(y)):
        raise ValueError(f"state={tuple(y)!r}: must be finite")
    return y


def contact_mode(plant: Plant, state: np.ndarray, height: float, height_rate: float = 0.0) -> int:
    """Which walls a state touches: overlap, or zero overlap while approaching."""
    x_s, v_s, x_g, v_g = state
    mode = 0
    xi1 = x_s - x_g
    if xi1 > 0 or (xi1 == 0 and v_s - v_g > 0):
        mode |= K.FLOOR
    xi2 = x_g + plant.closed_height - x_s - height
    if xi2 > 0 or (xi2 == 0 and v_g - v_s - height_rate > 0):
        mode |= K.CEILING
    return mode


def pack_parameters(
    plant: Plant, amplitude: float, frequency: float, solver: SolverSettings, speed_scale: float
) -> np.ndarray:
    """Flat parameter vector of the kernel; ``speed_scale`` (m/s) sets the energy error scale."""
    p = np.empty(K.N_PARAMS)
    p[K.P_MS] = plant.beam_mass
    p[K.P_MG] = plant.grain_kg
    p[K.P_KS] = plant.stiffness
    p[K.P_CS] = plant.damping
    p[K.P_G] = plant.gravity
    p[K.P_2R] = plant.closed_height
    p[K.P_KC] = plant.contact_stiffness
    p[K.P_CC] = plant.contact_damping
    p[K.P_A] = amplitude
    p[K.P_W] = 2 * math.pi * frequency
    p[K.P_RTOL] = solver.rtol
    p[K.P_ATOL] = solver.atol
    p[K.P_CONTACT_FRAC] = solver.contact_step_fraction
    p[K.P_HMAX] = solver.max_step
    p[K.P_EEFF] = plant.effective_youngs
    p[K.P_R] = plant.grain_radius
    p[K.P_ESCALE] = 0.5 * plant.grain_kg * speed_scale**2
    p[K.P_INV_MS] = 1.0 / plant.beam_mass
    p[K.P_INV_MG] = 1.0 / plant.grain_kg
    p[K.P_VREF] = speed_scale
    p[K.P_XREF] = speed_scale / (2 * math.pi * frequency)
    return p


# Memory a run may take: what one Complex Model period keeps at most (knots, impacts, and in a
# closed loop the chained runs and sensor samples: a 30 min loop holds 0.5 GB), and a job's share
# of the 24 GiB machine (two workers and the main process).
BYTES_PER_PERIOD = 50e3
JOB_MEMORY = 8 * 2**30
MAX_SAMPLES = 2e7  # samples of a trace, the laser or a recording in one run


def check_run_memory(key: str, value, duration: float, frequency: float, copies: int = 1) -> None:
    """Refuse, before any work, a run whose solver output would not fit a job's memory (the
    error names the key that made it long, and its value)."""
    needed = BYTES_PER_PERIOD * duration * frequency * copies
    if needed > JOB_MEMORY:
        raise ValueError(
            f"{key}={value!r}: a run that long needs about {needed / 2**30:.0f} GiB of solver output "
            f"(~{BYTES_PER_PERIOD / 1e3:.0f} kB per period), more than a job may take ({JOB_MEMORY / 2**30:.0f} GiB)"
        )


def check_base_motion(key: str, amplitude: float, plant: Plant) -> None:
    """Refuse a base motion larger than the ceiling's travel: outside the model (the command
    line, the closed loop and ``simulate`` say it alike)."""
    if amplitude > plant.max_height:
        raise ValueError(
            f"{key}={amplitude!r}: a base motion larger than the ceiling's travel "
            f"plant.max_height={plant.max_height:g} m is outside the model"
        )


def check_steps(solver: SolverSettings, duration: float, key: str) -> None:
    """Refuse a run that cannot end within the step limit: it takes at least
    ``duration / max_step`` steps, whatever happens in it."""
    least = duration / solver.max_step
    if least > solver.max_steps:
        raise ValueError(
            f"sim.max_steps={solver.max_steps} with sim.max_step={solver.max_step:g} s: a {duration:g} s run "
            f"({key}) takes at least {least:.3g} steps; raise sim.max_steps or sim.max_step"
        )


MIN_CONTACT_STEP = 1e-12  # s: a contact's first step below this cannot advance a run's clock


def check_contacts(plant: Plant, speed: float, solver: SolverSettings, key: str) -> None:
    """Refuse contacts too short to resolve: the first step of a contact at ``speed`` (a
    fraction of the Hertz contact time) must exceed ``MIN_CONTACT_STEP``."""
    m_red = plant.beam_mass * plant.grain_kg / (plant.beam_mass + plant.grain_kg)
    v = max(speed, 1e-3)
    t_c = 2.868 * math.exp(0.2 * (2 * math.log(m_red) - math.log(plant.grain_radius * plant.effective_youngs**2 * v)))
    if solver.contact_step_fraction * t_c < MIN_CONTACT_STEP:
        raise ValueError(
            f"{key}: the grain's contacts last {t_c:.2g} s, too short for any step to resolve "
            f"(a first step of {solver.contact_step_fraction * t_c:.2g} s, below {MIN_CONTACT_STEP:g} s)"
        )


def check_samples(key: str, rate: float, duration: float, over: str) -> None:
    """Refuse a sampling rate that would give more than ``MAX_SAMPLES`` over a run."""
    if rate * duration > MAX_SAMPLES:
        raise ValueError(
            f"{key}={rate!r}: {rate * duration:.3g} samples over {over}={duration!r} s, more than "
            f"{MAX_SAMPLES:.0e} (a few GiB); lower the rate"
        )


_compiled = False


def compile_kernels() -> bool:
    """Compile the integrator's jitted kernels, or load them from numba's on-disk cache.

    Call it before timing anything: the first call in a process takes ~15 s on a fresh install
    (a compile) or ~0.3 s (a cache load); later calls return at once. Returns whether this
    call did the work. A tiny real run, so that the signatures are exactly those used later.
    """
    global _compiled
    if _compiled:
        return False
    from .plant import Plant

    plant = Plant()
    run = simulate(plant, 0.02, 0.3, 2.0 / plant.resonance_hz)
    run.beam_extrema(run.t_end - run.period, run.t_end)  # the response measures' kernel
    _compiled = True
    return True


def simulate(
    plant: Plant,
    amplitude: float,
    height: float | HeightSchedule,
    t_end: float,
    *,
    frequency: float | None = None,
    state: Sequence[float] | np.ndarray | None = None,
    t0: float = 0.0,
    solver: SolverSettings | None = None,
    sample_rate: float | None = None,
) -> Trajectory:
    """Run the Complex Model from ``t0`` to ``t_end``.

    Parameters
    ----------
    plant : Plant
    amplitude : float
        Base excitation amplitude A in m, u_s = A sin(2 pi f t) (>= 0).
    height : float or HeightSchedule
        Container height h in m (>= 2r), or a schedule of ceiling moves, Eqs. (36)-(38).
        At h = 2r the grain is locked to the container (the closed damper).
    t_end : float
        End time in s (> t0). Times are absolute: the excitation phase is 2 pi f t.
    frequency : float, optional
        Excitation frequency in Hz; default the closed-damper resonance, Eq. (19).
    state : (x_s, v_s, x_g, v_g), optional
        Start state; default ``plant.rest_state()``.
    t0 : float
        Start time in s; with ``state=previous.final_state`` a run continues another exactly.
    solver : SolverSettings, optional
        Tolerances and limits of the adaptive integrator.
    sample_rate : float, optional
        Sample the returned arrays uniformly at this rate (Hz) instead of at the step ends.
    """
    require_instance("plant", plant, Plant)
    require_instance("solver", solver, SolverSettings, optional=True)
    if not (is_number(amplitude) and amplitude >= 0):
        raise ValueError(f"amplitude={amplitude!r}: must be a finite number >= 0 (m)")
    check_base_motion("amplitude", amplitude, plant)
    if not is_number(t0):
        raise ValueError(f"t0={t0!r}: must be a finite number (s)")
    if not (is_number(t_end) and t_end > t0):
        raise ValueError(f"t_end={t_end!r}: must be a finite number > t0 = {t0!r} (s)")
    f = excitation_frequency(plant, frequency)
    if sample_rate is not None:
        if not (is_number(sample_rate) and sample_rate > 0):
            raise ValueError(f"sample_rate={sample_rate!r}: must be a finite number > 0 (Hz)")
        check_samples("sample_rate", sample_rate, t_end - t0, "t_end - t0")
    needed = BYTES_PER_PERIOD * (t_end - t0) * f
    if needed > JOB_MEMORY:
        raise ValueError(
            f"t_end={t_end!r}: a run of {t_end - t0:.3g} s needs about {needed / 2**30:.0f} GiB of solver output "
            f"(~{BYTES_PER_PERIOD / 1e3:.0f} kB per period), more than {JOB_MEMORY / 2**30:.0f} GiB; chain shorter "
            "runs with state=run.final_state, t0=run.t_end"
        )
    if not (isinstance(height, HeightSchedule) or is_number(height)):
        raise ValueError(f"height={height!r}: must be a number (m) or an atpid.HeightSchedule")
    schedule = height if isinstance(height, HeightSchedule) else HeightSchedule.constant(height)
    schedule.validate(plant)
    solver = solver or SolverSettings()
    check_steps(solver, t_end - t0, "t_end - t0")
    y0 = _as_state(plant, state)
    speed_scale = max(
        abs(y0[1]),
        abs(y0[3]),
        2 * math.pi * f * closed_amplitude(plant, amplitude, f) if amplitude > 0 else 0.0,
        1e-3,
    )
    p = pack_parameters(plant, amplitude, f, solver, speed_scale)
    bt, bh = schedule.breakpoints()
    h_start = float(schedule.at(t0))
    mode = contact_mode(plant, y0, h_start, float(schedule.rate(t0)))
    y = np.zeros(8)
    y[:4] = y0
    h_init = min(solver.max_step, 1e-4)
    # knots: sized from an estimate (~180 a second), never above a million at first (80 MB);
    # the kernel doubles the buffers when a run needs more
    capacity = int(min(max(256, (t_end - t0) * 1000), 1_000_000))
    code, t, y_end, mode_end, _, kt, ky, kf, km, imp, attempts = K.integrate(
        p, y, mode, float(t0), float(t_end), h_init, bt, bh, solver.max_steps, capacity
    )
    e0 = K._energy(float(t0), y, mode, p, h_start)
    e1 = K._energy(t, y_end, mode_end, p, float(schedule.at(t)))
    work, beam_loss, contact_loss, motor = (float(v) for v in y_end[4:8])
    residual = work + motor - beam_loss - contact_loss - (e1 - e0)
    scale = max(abs(work), abs(e1 - e0), 1e-300)
    energy = {
        "base_work": work,
        "beam_loss": beam_loss,
        "contact_loss": contact_loss,
        "motor_work": motor,
        "energy_change": e1 - e0,
        "residual_abs": residual,
        "residual": residual / scale,
    }
    traj = Trajectory(
        plant=plant,
        amplitude=float(amplitude),
        frequency=f,
        schedule=schedule,
        status=Status.from_code(code),
        knots_t=kt,
        knots_y=ky,
        knots_f=kf,
        knots_mode=km,
        impact_records=imp,
        final_state=y_end[:4].copy(),
        final_mode=int(mode_end),
        energy=energy,
        n_steps=int(attempts),
    )
    return traj.resample(sample_rate) if sample_rate is not None else traj
