"""A Complex Model run as it came back from the integrator: its status, its knots with dense
output between them (in free flight and the locked damper their closed form, elsewhere cubic
Hermite on the integrator's own derivatives), its impacts and its energy balance.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from atpid.model import _kernel as K
from atpid.model.plant import Plant
from atpid.model.schedule import HeightSchedule


class Status(enum.Enum):
    """Outcome of a run; the value is the message a user reads."""

    OK = "ok"
    STEP_LIMIT = "step limit reached"
    NON_FINITE = "non-finite state"
    STEP_TOO_SMALL = "step size underflow"

    @classmethod
    def from_code(cls, code: int) -> Status:
        return _STATUS_OF_CODE.get(code, cls.STEP_TOO_SMALL)


_STATUS_OF_CODE = {K.OK: Status.OK, K.STEP_LIMIT: Status.STEP_LIMIT, K.NON_FINITE: Status.NON_FINITE}
_WALLS = np.array(["floor", "ceiling"])
# no closed form anywhere: every knot interval read by Hermite
_HERMITE = (np.zeros(1, np.int64), np.zeros((1, K.N_TABLE)))


def wall_velocity(raw: np.ndarray) -> np.ndarray:
    """The velocity of the wall hit at each impact of a raw impact table (m/s): the floor moves
    with the beam; the ceiling at v_s + dh/dt, so that the approach speed there is
    v_g - v_s - dh/dt."""
    return np.where(raw[:, K.I_WALL] == 0, raw[:, K.I_VS], raw[:, K.I_VG] - raw[:, K.I_VIN])


def _impacts_frame(raw: np.ndarray) -> pd.DataFrame:
    vin = raw[:, K.I_VIN]
    vout = raw[:, K.I_VOUT]
    with np.errstate(divide="ignore", invalid="ignore"):  # a touch at zero speed has no restitution
        restitution = np.where(vin > 0, vout / vin, np.nan)
    return pd.DataFrame(
        {
            "t": raw[:, K.I_T],
            "wall": pd.Categorical.from_codes(raw[:, K.I_WALL].astype(int), categories=list(_WALLS)),
            "approach_speed": vin,
            "beam_velocity": raw[:, K.I_VS],
            "grain_velocity": raw[:, K.I_VG],
            "wall_velocity": wall_velocity(raw),
            "duration": raw[:, K.I_DUR],
            "separation_speed": vout,
            "restitution": restitution,
        }
    )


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
    closed_forms : (starts, tables), optional
        The linear motions' closed forms that the dense output reads in free flight and the
        locked damper: ``tables[k]`` (the kernel's ``_linear``) holds from knot ``starts[k]``
        on, one for each chained run. None: Hermite between all knots.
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
    closed_forms: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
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
    def forms(self) -> tuple[np.ndarray, np.ndarray]:
        """``closed_forms``, or a table that reads every knot interval by Hermite."""
        return _HERMITE if self.closed_forms is None else self.closed_forms

    def _knots(self) -> tuple[np.ndarray, ...]:
        """The dense output's arguments of the kernel's readers: knots, modes, closed forms."""
        return (self.knots_t, self.knots_y, self.knots_f, self.knots_mode, *self.forms())

    def at(self, times: np.ndarray | Sequence[float], extrapolate: bool = False) -> np.ndarray:
        """State ``(x_s, v_s, x_g, v_g)`` at the given times (rows), from the dense output: in
        free flight and with the damper locked the motion's closed form from the knot before,
        in contact the cubic Hermite interpolant of the two knots around.

        A time outside the run ``[t0, t_end]`` raises ``ValueError``: the dense output says
        nothing there (a cubic continued past its knots grows without bound). ``extrapolate=True``
        continues the first or last interval's motion anyway."""
        times = np.asarray(times, dtype=float)
        t0, t_end = self.t0, self.t_end
        slack = 1e-9 * max(1.0, abs(t_end))  # a sample time rounded onto the run's ends
        lo, hi = (-np.inf, np.inf) if extrapolate else (t0 - slack, t_end + slack)
        flat = np.ascontiguousarray(times.ravel())
        if len(self.knots_t) < 2:  # a run stopped at its start: its one state, wherever it holds
            values = np.repeat(self.knots_y[:1], len(flat), axis=0)
            out = np.flatnonzero(~((lo <= flat) & (flat <= hi)))
            outside = int(out[0]) if len(out) else -1
        else:
            values, outside = K.dense(*self._knots(), flat, lo, hi)
        if outside >= 0 and not (extrapolate and np.isnan(flat[outside])):
            raise ValueError(
                f"t={flat[outside]!r}: outside the run [{t0:g}, {t_end:g}] s (extrapolate=True to continue it)"
            )
        return values.reshape(*times.shape, 4)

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
        """Times and values of the beam's turning points (v_s = 0) on the dense output."""
        return K.beam_extrema(*self._knots(), float(t_from), float(t_to))

    def period_amplitudes(self, edges: np.ndarray) -> np.ndarray:
        """Half the peak-to-peak of x_s in each period [edges[k], edges[k + 1]] (m), from the
        dense output's turning points there and its values at the edges."""
        return K.period_amplitudes(*self._knots(), np.ascontiguousarray(edges, dtype=float))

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
