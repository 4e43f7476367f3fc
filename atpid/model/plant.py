"""The plant: a cantilever beam reduced to one degree of freedom, with the ATPID at its tip.

All quantities are SI (kg, m, s, N, Pa). Defaults are the paper's test stand.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from atpid.ranges import check

# The paper's "plant: paper" configuration.
PAPER_DEFAULTS: dict[str, float] = {
    "beam_mass": 0.3258,
    "stiffness": 427.6,
    "damping": 0.56,
    "grain_radius": 0.0085,
    "max_height": 5.0,
    "grain_youngs": 3.5e9,
    "grain_poisson": 0.36,
    "wall_youngs": 3.5e9,  # Decision: printed PLA walls.
    "wall_poisson": 0.36,
    "contact_damping_factor": 2.0,
}


@dataclass(frozen=True)
class Plant:
    """Beam, grain and container of the ATPID test stand.

    Parameters
    ----------
    grain_mass : float
        Grain mass as a fraction mu of the whole mass M = m_s + m_g, in (0, 1);
        the grain weighs ``mu / (1 - mu) * beam_mass`` kg.
    gravity : float
        Gravitational acceleration g in m/s^2; 0 switches gravity off.
    beam_mass : float
        Reduced beam mass m_s in kg.
    stiffness, damping : float
        Beam stiffness k_s (N/m) and viscous damping c_s (N s/m).
    grain_radius : float
        Radius r of the spherical grain in m; the closed damper height is 2r.
    max_height : float
        Ceiling travel limit in m; commanded heights are clamped to [2r, max_height].
    grain_youngs, grain_poisson, wall_youngs, wall_poisson : float
        Elastic constants of grain and walls (Pa, -), for the Hertz contact stiffness.
    contact_damping_factor : float
        c_c = factor * sqrt(k_c m_g); the paper uses 2.0.
    """

    grain_mass: float = 0.1
    gravity: float = 9.81
    beam_mass: float = PAPER_DEFAULTS["beam_mass"]
    stiffness: float = PAPER_DEFAULTS["stiffness"]
    damping: float = PAPER_DEFAULTS["damping"]
    grain_radius: float = PAPER_DEFAULTS["grain_radius"]
    max_height: float = PAPER_DEFAULTS["max_height"]
    grain_youngs: float = PAPER_DEFAULTS["grain_youngs"]
    grain_poisson: float = PAPER_DEFAULTS["grain_poisson"]
    wall_youngs: float = PAPER_DEFAULTS["wall_youngs"]
    wall_poisson: float = PAPER_DEFAULTS["wall_poisson"]
    contact_damping_factor: float = PAPER_DEFAULTS["contact_damping_factor"]

    def __post_init__(self) -> None:
        self._check()
        for f in fields(self):  # numpy scalars in, plain floats kept
            object.__setattr__(self, f.name, float(getattr(self, f.name)))

    def _check(self) -> None:
        for f in fields(self):  # grain_mass and gravity are the operating point's, the rest plant.*
            key = f.name if f.name in ("grain_mass", "gravity") else f"plant.{f.name}"
            check(key, getattr(self, f.name))
        if not self.max_height > self.closed_height:
            raise ValueError(
                f"max_height={self.max_height!r}: must exceed the closed height 2r = {self.closed_height:g} m"
            )

    # --- derived quantities -------------------------------------------------------------
    @property
    def grain_kg(self) -> float:
        """Grain mass m_g in kg: mu is the fraction of M = m_s + m_g."""
        return self.grain_mass / (1.0 - self.grain_mass) * self.beam_mass

    @property
    def total_mass(self) -> float:
        return self.beam_mass + self.grain_kg

    @property
    def resonance_hz(self) -> float:
        """Resonance of the closed damper, Eq. (19): sqrt(k_s / (m_s + m_g)) / 2 pi."""
        return math.sqrt(self.stiffness / self.total_mass) / (2 * math.pi)

    @property
    def natural_hz(self) -> float:
        """Natural frequency of the beam alone, Eq. (20): sqrt(k_s / m_s) / 2 pi."""
        return math.sqrt(self.stiffness / self.beam_mass) / (2 * math.pi)

    @property
    def closed_height(self) -> float:
        """Container height with the grain locked, h = 2r (m)."""
        return 2.0 * self.grain_radius

    @property
    def effective_youngs(self) -> float:
        """E_eff from 1/E_eff = (1 - nu_w^2)/E_w + (1 - nu_g^2)/E_g (Pa)."""
        inv = (1 - self.wall_poisson**2) / self.wall_youngs + (1 - self.grain_poisson**2) / self.grain_youngs
        return 1.0 / inv

    @property
    def contact_stiffness(self) -> float:
        """Hertz contact stiffness k_c = (4/3) E_eff sqrt(r), in N/m^1.5 (Eqs. 28-29)."""
        return 4.0 / 3.0 * self.effective_youngs * math.sqrt(self.grain_radius)

    @property
    def contact_damping(self) -> float:
        """Contact damping c_c = factor * sqrt(k_c m_g), in N s/m^1.25 (paper: factor 2)."""
        return self.contact_damping_factor * math.sqrt(self.contact_stiffness * self.grain_kg)

    @property
    def beam_equilibrium(self) -> float:
        """Static deflection of the beam alone, -m_s g / k_s (m): the SM's origin."""
        return -self.beam_mass * self.gravity / self.stiffness

    @property
    def static_overlap(self) -> float:
        """Overlap of the grain resting on the floor under its weight (m)."""
        return (self.grain_kg * self.gravity / self.contact_stiffness) ** (2.0 / 3.0)

    def rest_state(self) -> np.ndarray:
        """Both bodies at rest at static equilibrium, grain on the floor.

        Returns ``(x_s, v_s, x_g, v_g)`` in atpid's absolute coordinates: the beam carries the
        weight of both bodies, the grain's lowest point sits its static overlap below the floor.
        """
        x_s = -self.total_mass * self.gravity / self.stiffness
        return np.array([x_s, 0.0, x_s - self.static_overlap, 0.0])

    def replace(self, **changes: float) -> Plant:
        """A copy with some fields changed (validated again)."""
        return Plant(**{**asdict(self), **changes})

    def to_dict(self) -> dict[str, float]:
        return asdict(self)
