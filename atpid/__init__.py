"""atpid: simulation and predictive control of the Adaptive Tuned Particle Impact Damper."""

from .complex_model import HeightSchedule, SolverSettings, Status, Trajectory, simulate
from .plant import PAPER_DEFAULTS, Plant
from .simplified_model import (
    clamp_height,
    closed_amplitude,
    predict_height,
    simplified_amplitude,
    simplified_phase,
)

__all__ = [
    "PAPER_DEFAULTS",
    "HeightSchedule",
    "Plant",
    "SolverSettings",
    "Status",
    "Trajectory",
    "clamp_height",
    "closed_amplitude",
    "predict_height",
    "simplified_amplitude",
    "simplified_phase",
    "simulate",
]
