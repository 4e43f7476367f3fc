"""Every number's physical range, declared once: the settings' checks, the command line's
``--help`` and the API all read ``RANGES``.

A value outside its range is refused with a ``ValueError`` that names the key and the value;
one inside it but outside the ``usual`` span (legitimate, but seldom what is meant) is
accepted with a warning, once per key and value. Checks that combine keys (a schedule within
the run, a frequency near the resonance, memory against a run's length) stay with the
objects that know both keys.
"""

from __future__ import annotations

import functools
import logging
import math
import numbers
from dataclasses import dataclass, fields

log = logging.getLogger("atpid")


@dataclass(frozen=True)
class Range:
    """A key's range.

    unit : SI unit ("" for none). low, high : bounds (None: none); ``low_open`` and
    ``high_open`` exclude them. integer : whole numbers only. usual : (low, high) outside of
    which a value is warned about. why : said with a refusal (what breaks beyond the range).
    meaning : one line for ``--help``.
    """

    meaning: str
    unit: str = ""
    low: float | None = 0.0
    high: float | None = None
    low_open: bool = True
    high_open: bool = False
    integer: bool = False
    usual: tuple[float, float] | None = None
    why: str = ""

    def describe(self) -> str:
        """The range as ``--help`` and the error messages state it: ``in (0, 0.99]``, ``> 0``."""
        kind = "an integer " if self.integer else ""
        if self.low is not None and self.high is not None:
            left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
            text = f"in {left}{self.low:g}, {self.high:g}{right}"
        elif self.low is not None:
            text = f"{'>' if self.low_open else '>='} {self.low:g}"
        elif self.high is not None:
            text = f"{'<' if self.high_open else '<='} {self.high:g}"
        else:
            text = "any finite number"
        return kind + text + (f" {self.unit}" if self.unit else "")

    def inside(self, value: float) -> bool:
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return not (self.high is not None and (value >= self.high if self.high_open else value > self.high))

    def check(self, key: str, value):
        """``value`` if it is a number of the right kind inside the range (warned about where
        unusual); ``ValueError("key=value: must be ...")`` otherwise. Bools and strings are
        not numbers here, whatever Python thinks of ``True``."""
        kinds = numbers.Integral if self.integer else numbers.Real  # numpy scalars are numbers too
        plain = type(value) is int or (type(value) is float and not self.integer)  # no ABC to ask
        if not plain and (not isinstance(value, kinds) or isinstance(value, bool)):
            kind = "an integer" if self.integer else "a number"
            raise ValueError(f"{key}={value!r}: must be {kind} ({self.describe()})")
        try:
            finite = math.isfinite(value)
        except OverflowError:  # an int too large for a float
            finite = False
        if not finite or not self.inside(value):
            why = f"; {self.why}" if self.why else ""
            raise ValueError(f"{key}={value!r}: must be {self.describe()}{why}")
        if self.usual is not None and not self.usual[0] <= value <= self.usual[1]:
            _warn_unusual(key, value, self.usual, self.unit)
        return value


@functools.cache
def _warn_unusual(key: str, value, usual: tuple[float, float], unit: str) -> None:
    units = f" {unit}" if unit else ""
    log.warning(f"{key}={value!r}: accepted, but unusual (usually in [{usual[0]:g}, {usual[1]:g}]{units})")


LOOSER = "looser tolerances break the energy balance (residual 0.8 % at rtol 1e-3, 44 % at 1e-2)"

RANGES: dict[str, Range] = {
    # the operating point
    "amplitude": Range("base excitation amplitude A", "m", high=10.0, usual=(1e-4, 1.0)),
    "grain_mass": Range(
        "grain mass as a fraction mu of the whole mass",
        high=0.99,
        why="above, the beam is a small appendix of the grain and the first cycle degenerates (mu = 0.999 "
        "leaves it without a floor return)",
    ),
    "gravity": Range("gravitational acceleration g (0: none; Jupiter's is 24.8)", "m/s^2", low_open=False, high=100.0),
    "height": Range("container height for control_mode=fixed, in [2r, plant.max_height]", "m"),
    "frequency": Range("excitation frequency (null: the closed-damper resonance, Eq. 19)", "Hz", high=1e4),
    # the plant (the group plant)
    "plant.beam_mass": Range("beam's modal mass", "kg", high=1e8, usual=(1e-3, 1e4)),
    "plant.stiffness": Range("beam's stiffness k_s", "N/m", high=1e10),
    "plant.damping": Range("beam's damping c_s (0: undamped)", "N s/m", low_open=False, high=1e6),
    "plant.grain_radius": Range("grain radius r", "m", high=1.0),
    "plant.max_height": Range("largest container height (the ceiling's travel), > 2r", "m", high=100.0),
    "plant.grain_youngs": Range("grain's Young's modulus", "Pa", high=1e13, usual=(1e6, 1e12)),
    "plant.grain_poisson": Range("grain's Poisson ratio", low=-1.0, high=0.5, high_open=True),
    "plant.wall_youngs": Range("walls' Young's modulus", "Pa", high=1e13, usual=(1e6, 1e12)),
    "plant.wall_poisson": Range("walls' Poisson ratio", low=-1.0, high=0.5, high_open=True),
    "plant.contact_damping_factor": Range("c_c = factor sqrt(k_c m_g) (paper: 2)", low_open=False, high=100.0),
    # the integrator (the group sim)
    "sim.rtol": Range("relative error per step", low=1e-13, low_open=False, high=1e-3, usual=(1e-10, 1e-4), why=LOOSER),
    "sim.atol": Range("absolute error per step", "m, m/s", low=1e-18, low_open=False, high=1e-5, why=LOOSER),
    "sim.max_step": Range("largest step", "s", high=1.0, usual=(1e-5, 1.0)),
    "sim.contact_step_fraction": Range("first step in a contact, of the Hertz contact time", high=1.0),
    "sim.max_steps": Range("attempted steps before a run stops", low=1, low_open=False, high=1e10, integer=True),
    "sim.duration": Range("length of a closed or fixed run", "s", usual=(0.5, 600.0)),
    "sim.trace_rate": Range("samples per second of the stored traces", "Hz", high=1e6, usual=(20.0, 1e5)),
    # the model-based loop (the group pca)
    "pca.cm_duration": Range("length of each Complex Model run of the loop", "s", usual=(1.0, 120.0)),
    "pca.max_iterations": Range("CM runs of the loop at most", low=1, low_open=False, high=1000, integer=True),
    "pca.transient_periods": Range("periods left out of the criteria check", low_open=False, high=1e4),
    "pca.phase_before": Range("Eq. (3) window before a zero crossing", "periods", high=1.0),
    "pca.phase_after": Range("Eq. (3) window after it", "periods", high=1.0),
    "pca.gamma": Range("Eq. (5), the longest allowed contact", "periods", high=1.0),
    "pca.amplitude_periods": Range("periods of the loop run's steady amplitude", "periods", high=1e4),
    "pca.fixed_point_tolerance": Range("Eq. (39) fixed point, as a fraction of the height", high=1.0, high_open=True),
    "pca.learned_step": Range("learned start: the search brackets the prediction at 1 +- this", high=0.5),
    "pca.learned_runs": Range(
        "learned start: CM runs of the search at most", low=1, low_open=False, high=1000, integer=True
    ),
    "pca.learned_unsure": Range(
        "learned start: where the map's nodes differ from the prediction by more than this, judge them too",
        low_open=False,
        high=1.0,
    ),
    # the measure that judges a height (the group objective)
    "objective.transient_periods": Range(
        "periods left out before the robust measure (the run's length is checked against memory)",
        low_open=False,
        integer=True,
    ),
    "objective.window_periods": Range(
        "periods of the robust measure, >= 2 for a standard error (the run's length is checked against memory)",
        low=2,
        low_open=False,
        integer=True,
    ),
    # the search after the loop (the group tuning)
    "tuning.step_fraction": Range("first step, of h_PCA (paper's tuning; the cliff's bracket ratio - 1)", high=1.0),
    "tuning.turn_divisor": Range("paper's tuning: step after the n-th turn is step / (divisor n)", high=100.0),
    "tuning.tolerance": Range("paper: stop below this change; cliff: a plateau must beat the edge by it", high=1.0),
    "tuning.height_tolerance": Range(
        "cliff: the edge located to this fraction of the height", high=1.0, high_open=True
    ),
    "tuning.probes": Range("cliff: heights probed above the edge", low_open=False, high=100, integer=True),
    "tuning.probe_ratio": Range("cliff: probes reach up to this times the edge", low=1.0, high=10.0),
    "tuning.max_iterations": Range(
        "candidate heights at most (a CM run each)", low=1, low_open=False, high=1e4, integer=True
    ),
    # the closed loop (the group control)
    "control.duration": Range("length of a closed-loop run", "s", usual=(1.0, 600.0)),
    "control.actuator_time": Range(
        "duration of a ceiling move (paper: 0.3)",
        "s",
        low=1e-3,
        low_open=False,
        high=60.0,
        usual=(0.01, 10.0),
        why="no motor moves the ceiling in less than a millisecond",
    ),
    "control.max_speed": Range("ceiling speed limit (null: none)", "m/s", high=100.0),
    "control.measure_periods": Range(
        "periods per measurement (paper: 3)", low=1, low_open=False, high=1000, integer=True
    ),
    "control.deadband": Range(
        "skip a move smaller than this fraction of the height", low_open=False, high=1.0, high_open=True
    ),
    "control.detection_threshold": Range("relative change of the excitation that counts as one", high=1.0),
    "control.search_step": Range("search controller's first step", "m", high=10.0),
    "control.search_wait_periods": Range("periods waited after a move", low=1, low_open=False, high=1000, integer=True),
    "control.settle_band": Range("settled within this fraction of the final amplitude", high=1.0, high_open=True),
    "control.model_stiffness_error": Range(
        "the model's k_s is off by this fraction", low=-1.0, high=1.0, high_open=True
    ),
    "control.compute_delay": Range(
        "a model-based decision's delay in simulated time (< control.duration)", "s", low_open=False, high=3600.0
    ),
    # the laser (the group sensor)
    "sensor.rate": Range("samples per second (>= twice the vibration's)", "Hz", high=1e6),
    "sensor.noise_std": Range("Gaussian noise", "m", low_open=False, high=1.0),
    "sensor.seed": Range("noise generator seed", low_open=False, integer=True, high=2**32 - 1),
    # recordings (the group record)
    "record.rate": Range(
        "recorded samples per second",
        "Hz",
        low=1.0,
        low_open=False,
        high=1e5,
        usual=(20.0, 1e4),
        why="a recording sees nothing of a 5.5 Hz vibration below a sample per second",
    ),
    "record.live_batch": Range("simulated time per live send", "s", high=60.0),
}


def check(key: str, value):
    """``RANGES[key].check(key, value)``."""
    return RANGES[key].check(key, value)


def check_fields(settings, prefix: str) -> None:
    """Check every field of a settings dataclass that ``RANGES`` declares as ``prefix.field``
    (None passes where the field may be None)."""
    for name, key in _ranged(type(settings), prefix):
        value = getattr(settings, name)
        if value is not None:
            RANGES[key].check(key, value)


@functools.cache
def _ranged(kind: type, prefix: str) -> tuple[tuple[str, str], ...]:
    """The fields of a settings class that ``RANGES`` declares, with their keys."""
    return tuple((f.name, f"{prefix}.{f.name}") for f in fields(kind) if f"{prefix}.{f.name}" in RANGES)


def warn_ignored(settings, prefix: str, chosen: str, ignored: tuple[str, ...]) -> None:
    """Warn about keys set away from their defaults that the chosen method does not read."""
    defaults = {f.name: f.default for f in fields(settings)}
    for name in ignored:
        value = getattr(settings, name)
        if value != defaults[name]:
            _warn_ignored(f"{prefix}.{name}", value, chosen)


@functools.cache
def _warn_ignored(key: str, value, chosen: str) -> None:
    log.warning(f"{key}={value!r}: ignored by {chosen}, which does not use it")
