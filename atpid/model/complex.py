"""The Complex Model (CM): beam and grain with soft Hertz contacts, Eqs. (24)-(38).

``simulate`` is the one entry point: it validates, packs the parameters for the jitted
integrator (``atpid.model._kernel``) and wraps what comes back in a ``Trajectory``
(``atpid.model.trajectory``).

Coordinates (Decision): absolute, with ``x_s`` the beam tip (the container floor) and
``x_g`` the grain's lowest point; the ceiling sits at ``x_s + h``. Gravity's static deflection
is part of ``x_s``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from atpid.model import _kernel as K
from atpid.model.plant import Plant
from atpid.model.schedule import HeightSchedule
from atpid.model.simplified import closed_amplitude, excitation_frequency, response_bound
from atpid.model.trajectory import Status, Trajectory
from atpid.ranges import check_fields
from atpid.settings import is_number, require_instance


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
    max_steps : attempted steps before the run stops with ``Status.STEP_LIMIT`` (in free
        flight: knots and contact searches).
    method : ``flight`` (default): free flight and the locked damper in closed form between
        the contacts, Dormand-Prince in contact; ``dp5``: Dormand-Prince everywhere, the
        integrator before (kept for one release, to compare the two).
    rest : with ``flight``, True (default): a grain resting on the floor, or pressed against a
        still ceiling, moves with the container in the locked damper's closed form, its overlap
        slaved to the quasi-static one (to second order) while the contact force changes slowly
        against the contact's own frequency, so that a rest takes the beam's knots, not the
        overlap's steps (see docs/explanation/integrator.md). False: the overlap is integrated
        throughout. ``dp5`` has no rests.
    """

    rtol: float = 1e-5
    atol: float = 1e-8
    max_step: float = 0.01
    contact_step_fraction: float = 0.02
    max_steps: int = 5_000_000
    method: str = "flight"
    rest: bool = True

    def __post_init__(self) -> None:
        check_fields(self, "sim")  # looser tolerances break the physics: see atpid.ranges
        if self.method not in METHODS:
            raise ValueError(f"sim.method={self.method!r}: must be one of {', '.join(METHODS)}")
        if not isinstance(self.rest, bool):
            raise ValueError(f"sim.rest={self.rest!r}: must be true or false")


METHODS = {"flight": K.FLIGHT, "dp5": K.DP5}


def _as_state(plant: Plant, state) -> np.ndarray:
    if state is None:
        return plant.rest_state()
    y = np.asarray(state, dtype=float)
    if y.shape != (4,):
        raise ValueError(f"state={state!r}: must be (x_s, v_s, x_g, v_g)")
    if not np.isfinite(y).all():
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
    p[K.P_INV_MS] = 1.0 / plant.beam_mass
    p[K.P_INV_MG] = 1.0 / plant.grain_kg
    p[K.P_METHOD] = METHODS[solver.method]
    p[K.P_REST] = 1.0 if solver.rest else 0.0
    return _scaled(p, plant.grain_kg, frequency, speed_scale)


def _scaled(p: np.ndarray, grain_kg: float, frequency: float, speed_scale: float) -> np.ndarray:
    """``p`` with the error scales of ``speed_scale`` (m/s) set: the energy's, the speed's and
    the position's."""
    p[K.P_ESCALE] = 0.5 * grain_kg * speed_scale**2
    p[K.P_VREF] = speed_scale
    p[K.P_XREF] = speed_scale / (2 * math.pi * frequency)
    return p


# Memory a run may take: what one Complex Model period keeps at most (knots, impacts, and in a
# closed loop the chained runs and sensor samples: a 30 min loop holds 0.5 GB), and a job's share
# of the 24 GiB machine (two workers and the main process).
BYTES_PER_PERIOD = 50e3
JOB_MEMORY = 8 * 2**30
MAX_SAMPLES = 2e7  # samples of a trace, the laser or a recording in one run


def check_run_memory(
    key: str, value, duration: float, frequency: float, copies: int = 1, advice: str | None = None
) -> None:
    """Refuse, before any work, a run whose solver output would not fit a job's memory (the
    error names the key that made it long, and its value; ``advice``: what to do instead)."""
    needed = BYTES_PER_PERIOD * duration * frequency * copies
    if needed > JOB_MEMORY:
        raise ValueError(
            f"{key}={value!r}: a run that long needs about {needed / 2**30:.0f} GiB of solver output "
            f"(~{BYTES_PER_PERIOD / 1e3:.0f} kB per period), more than a job may take ({JOB_MEMORY / 2**30:.0f} GiB)"
            + (f"; {advice}" if advice else "")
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


def check_contacts(plant: Plant, amplitude: float, frequency: float, solver: SolverSettings, key: str) -> None:
    """Refuse contacts too short to resolve: the first step of a contact at the fastest impact
    the base motion can give (the beam's bound response, ``response_bound``) must exceed
    ``MIN_CONTACT_STEP``; the step is a fraction of the Hertz contact time."""
    speed = 2 * math.pi * frequency * response_bound(plant, amplitude, frequency)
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

    Call it before timing anything: the first call in a process takes ~30 s of CPU on a fresh
    install (a compile) or ~0.3 s (a cache load); later calls return at once. Returns whether this
    call did the work. A tiny real run, so that the signatures are exactly those used later.
    """
    global _compiled
    if _compiled:
        return False
    plant = Plant()
    run = simulate(plant, 0.02, 0.3, 2.0 / plant.resonance_hz)
    run.beam_extrema(run.t_end - run.period, run.t_end)  # the response measures' kernels
    run.period_amplitudes(np.array([run.t0, run.t_end]))
    run.at(run.knots_t)  # the dense output's
    _compiled = True
    return True


def _checked_setup(
    plant: Plant, frequency: float | None, solver: SolverSettings | None
) -> tuple[float, SolverSettings]:
    """What every run of a plant shares, checked before any work: the plant, the drive
    frequency and the solver's settings; returns the drive (Hz) and the settings it runs with."""
    require_instance("plant", plant, Plant)
    require_instance("solver", solver, SolverSettings, optional=True)
    return excitation_frequency(plant, frequency), solver or SolverSettings()


def check_amplitude(plant: Plant, amplitude: float) -> None:
    """Refuse a base amplitude that is not a number >= 0 or exceeds the ceiling's travel."""
    if not (is_number(amplitude) and amplitude >= 0):
        raise ValueError(f"amplitude={amplitude!r}: must be a finite number >= 0 (m)")
    check_base_motion("amplitude", amplitude, plant)


def _checked_times(f: float, solver: SolverSettings, t0: float, t_end: float, sample_rate: float | None = None) -> None:
    """A run's start and end, its sampling, and the memory and steps its length takes."""
    if not is_number(t0):
        raise ValueError(f"t0={t0!r}: must be a finite number (s)")
    if not (is_number(t_end) and t_end > t0):
        raise ValueError(f"t_end={t_end!r}: must be a finite number > t0 = {t0!r} (s)")
    if sample_rate is not None:
        if not (is_number(sample_rate) and sample_rate > 0):
            raise ValueError(f"sample_rate={sample_rate!r}: must be a finite number > 0 (Hz)")
        check_samples("sample_rate", sample_rate, t_end - t0, "t_end - t0")
    check_run_memory(
        "t_end", t_end, t_end - t0, f, advice="chain shorter runs with state=run.final_state, t0=run.t_end"
    )
    check_steps(solver, t_end - t0, "t_end - t0")


def _checked_height(plant: Plant, height: float | HeightSchedule) -> HeightSchedule:
    """A run's ceiling as a schedule, checked against the plant."""
    if not (isinstance(height, HeightSchedule) or is_number(height)):
        raise ValueError(f"height={height!r}: must be a number (m) or an atpid.HeightSchedule")
    schedule = height if isinstance(height, HeightSchedule) else HeightSchedule.constant(height)
    schedule.validate(plant)
    return schedule


def energy_balance(y_end: np.ndarray, energy_change: float) -> dict[str, float]:
    """A run's energy balance (J) from the work and losses its integrator carried (``y[4:8]``)
    and the change of its mechanical energy: base work + motor work = beam loss + contact loss
    + change, up to ``residual`` (relative to the larger of the base work and the change)."""
    work, beam_loss, contact_loss, motor = y_end[4:8].tolist()
    residual = work + motor - beam_loss - contact_loss - energy_change
    scale = max(abs(work), abs(energy_change), 1e-300)
    return {
        "base_work": work,
        "beam_loss": beam_loss,
        "contact_loss": contact_loss,
        "motor_work": motor,
        "energy_change": energy_change,
        "residual_abs": residual,
        "residual": residual / scale,
    }


# Knots a second of simulated time that a run is given room for at rtol 1e-5. The most stored,
# in the first 3 s of runs at the paper's plant, was 3,400 (flight without rests, sim.rest=false,
# on a grain pressed against a low ceiling: mu 0.1, A 0.09 m, h 0.2 m); with rests 910, dp5 1,790.
# Steps grow with a tighter rtol about as rtol^(-1/5) (Dormand-Prince's order): at 1e-9 the same
# run stored 18,700 a second, within the room given (31,500).
KNOTS_PER_S = 5000


class KernelArguments(NamedTuple):
    """``K.integrate``'s arguments, in its order (``K.integrate(*args)``)."""

    p: np.ndarray  # the packed parameters (``pack_parameters``)
    y: np.ndarray  # the 8-state: positions, velocities and the four energy quadratures at zero
    mode: int  # the contact mode at t0
    t0: float
    t_end: float
    h_init: float  # the first step (s)
    bt: np.ndarray  # the schedule's breakpoints: times
    bh: np.ndarray  # and heights
    max_steps: int
    capacity: int  # the knot buffers' first size


_FIRST_KNOT = np.zeros(1, np.int64)  # a run's one closed-form table holds from its first knot on


class Drive(NamedTuple):
    """What a run's drive gives every run at it: the beam's speed amplitude with the damper
    closed (m/s, the error scales' floor), the kernel's parameters at that scale, and the
    table of its linear motions' closed forms that the dense output reads in flight."""

    speed: float
    packed: np.ndarray
    linear: np.ndarray


def drive(plant: Plant, amplitude: float, frequency: float, solver: SolverSettings) -> Drive:
    """A checked drive's ``Drive``."""
    speed = 2 * math.pi * frequency * closed_amplitude(plant, amplitude, frequency) if amplitude > 0 else 0.0
    packed = pack_parameters(plant, amplitude, frequency, solver, max(speed, 1e-3))
    return Drive(speed, packed, K._linear(packed))


def kernel_arguments(
    plant: Plant,
    amplitude: float,
    frequency: float,
    schedule: HeightSchedule,
    solver: SolverSettings,
    y0: np.ndarray,
    t0: float,
    t_end: float,
    at: Drive,
) -> KernelArguments:
    """The arguments of ``K.integrate`` for a checked run at the drive ``at`` (``drive``)."""
    v_s, v_g = abs(float(y0[1])), abs(float(y0[3]))
    speed_scale = max(v_s, v_g, at.speed, 1e-3)
    p = at.packed.copy()
    if speed_scale != p[K.P_VREF]:  # a start faster than the drive sets the scales
        _scaled(p, plant.grain_kg, frequency, speed_scale)
    bt, bh = schedule.breakpoints()
    mode = contact_mode(plant, y0, float(schedule.at(t0)), float(schedule.rate(t0)))
    y = np.zeros(8)
    y[:4] = y0
    h_init = min(solver.max_step, 1e-4)
    # knots: room for what a run stores, never above a million at first (80 MB). A buffer is
    # allocated, not written, beyond what the run stores; a run that fills it runs again in
    # buffers four times the size, at the cost of the part run
    rate = KNOTS_PER_S * max(1.0, (1e-5 / solver.rtol) ** 0.2) + 1.0 / solver.max_step
    capacity = int(min(max(256, (t_end - t0) * rate), 1_000_000))
    return KernelArguments(p, y, mode, float(t0), float(t_end), h_init, bt, bh, solver.max_steps, capacity)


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
    f, solver = _checked_setup(plant, frequency, solver)
    check_amplitude(plant, amplitude)
    _checked_times(f, solver, t0, t_end, sample_rate)
    schedule = _checked_height(plant, height)
    traj = _run(plant, amplitude, f, schedule, solver, _as_state(plant, state), t0, t_end)
    return traj.resample(sample_rate) if sample_rate is not None else traj


def _run(
    plant: Plant,
    amplitude: float,
    f: float,
    schedule: HeightSchedule,
    solver: SolverSettings,
    y0: np.ndarray,
    t0: float,
    t_end: float,
    at: Drive | None = None,
) -> Trajectory:
    """A checked run: the kernel's integration, its energy balance, the trajectory."""
    at = at or drive(plant, amplitude, f, solver)
    args = kernel_arguments(plant, amplitude, f, schedule, solver, y0, t0, t_end, at)
    h_start = float(schedule.at(t0))
    code, t, y_end, mode_end, _, kt, ky, kf, km, imp, attempts = K.integrate(*args)
    e0 = K._energy(args.t0, args.y, args.mode, args.p, h_start)
    e1 = K._energy(t, y_end, mode_end, args.p, float(schedule.at(t)))
    energy = energy_balance(y_end, e1 - e0)
    return Trajectory(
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
        closed_forms=(_FIRST_KNOT, at.linear[None]),
    )


class Chain:
    """Runs of one plant under one drive frequency and solver, each from a state and time of
    its own (a closed loop's ticks, a height search's candidates): ``simulate``'s checks of
    what they share done once, and of each amplitude once, so that a run of a few
    milliseconds does not cost as much again in checks. Each run is ``simulate``'s, to the bit.

    Parameters
    ----------
    plant : Plant
    frequency : float, optional
        Excitation frequency in Hz; default the closed-damper resonance.
    solver : SolverSettings, optional
    """

    def __init__(self, plant: Plant, frequency: float | None = None, solver: SolverSettings | None = None):
        self.plant = plant
        self.frequency, self.solver = _checked_setup(plant, frequency, solver)
        self._drives: dict[float, Drive] = {}  # each amplitude checked: its drive
        self._schedule: HeightSchedule | None = None  # the last schedule checked

    def run(
        self, amplitude: float, height: float | HeightSchedule, state: np.ndarray, t0: float, t_end: float
    ) -> Trajectory:
        """``simulate(plant, amplitude, height, t_end, frequency=, state=, t0=, solver=)``."""
        at = self._drives.get(amplitude)
        if at is None:  # the drive's checks, once an amplitude
            check_amplitude(self.plant, amplitude)
            at = self._drives[amplitude] = drive(self.plant, amplitude, self.frequency, self.solver)
        _checked_times(self.frequency, self.solver, t0, t_end)
        # a tick's schedule again (a frozen one, checked already) is not checked again
        schedule = self._schedule = height if height is self._schedule else _checked_height(self.plant, height)
        y0 = _as_state(self.plant, state)
        return _run(self.plant, amplitude, self.frequency, schedule, self.solver, y0, t0, t_end, at)
