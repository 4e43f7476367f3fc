"""Closed-loop control: the Complex Model plays the test stand, a controller sees the sensor.

Settings first; the simulator and the controllers follow below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


def _positive(group: str, name: str, value, *, integer: bool = False, allow_zero: bool = False) -> None:
    ok = isinstance(value, int) if integer else isinstance(value, (int, float))
    ok = ok and not isinstance(value, bool) and math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        kind = "an integer" if integer else "a finite number"
        raise ValueError(f"{group}.{name}={value!r}: must be {kind} {'>= 0' if allow_zero else '> 0'}")


@dataclass(frozen=True)
class ControlSettings:
    """The controllers and the actuator (the ``control`` config group).

    duration : length of a closed-loop run, s.
    schedule : excitation amplitude by time, ``[[t, A], ...]`` (s, m); empty: ``amplitude``
        throughout. Decision: a change takes effect at the next zero crossing of the excitation.
    actuator_time : duration of a ceiling move, s (paper: 0.3 s).
    max_speed : optional ceiling speed limit, m/s (a longer move when it binds).
    measure_periods : periods per measurement of the measured-response controller (paper: 3).
    detection_threshold : relative change of the measured excitation amplitude that counts as
        a new excitation (model-based controller).
    search_step : first step of the search controller, as a fraction of h_pred.
    search_wait_periods : periods the search controller waits after a move before measuring.
    settle_band : the amplitude has settled once it stays within this fraction of its final value.
    """

    duration: float = 15.0
    schedule: list = field(default_factory=list)
    actuator_time: float = 0.3
    max_speed: float | None = None
    measure_periods: int = 3
    detection_threshold: float = 0.05
    search_step: float = 0.25
    search_wait_periods: int = 10
    settle_band: float = 0.05

    def __post_init__(self) -> None:
        for name in ("duration", "actuator_time", "detection_threshold", "search_step", "settle_band"):
            _positive("control", name, getattr(self, name))
        for name in ("measure_periods", "search_wait_periods"):
            _positive("control", name, getattr(self, name), integer=True)
        if self.max_speed is not None:
            _positive("control", "max_speed", self.max_speed)
        last = -math.inf
        for entry in self.schedule:
            if len(entry) != 2:
                raise ValueError(f"control.schedule entry {entry!r}: must be [time_s, amplitude_m]")
            t, a = entry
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
        _positive("sensor", "rate", self.rate)
        _positive("sensor", "noise_std", self.noise_std, allow_zero=True)
        if not isinstance(self.seed, int):
            raise ValueError(f"sensor.seed={self.seed!r}: must be an integer")
