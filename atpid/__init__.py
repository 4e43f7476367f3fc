"""atpid: simulation and predictive control of the Adaptive Tuned Particle Impact Damper."""

from .closed_loop import (
    ClosedLoopRun,
    ControlSettings,
    SensorSettings,
    make_controller,
    run_closed_loop,
)
from .complex_model import HeightSchedule, SolverSettings, Status, Trajectory, simulate
from .criteria import CriteriaResult, check_impacts, check_run
from .plant import PAPER_DEFAULTS, Plant
from .predictive_control import OptimisationResult, PCASettings, first_cycle, general_height, optimise_height
from .simplified_model import (
    clamp_height,
    closed_amplitude,
    predict_height,
    simplified_amplitude,
    simplified_phase,
)
from .tuning import SearchResult, TuningSettings, bounded_minimum, brute_force_scan, precise_tuning

__all__ = [
    "PAPER_DEFAULTS",
    "ClosedLoopRun",
    "ControlSettings",
    "CriteriaResult",
    "SensorSettings",
    "make_controller",
    "run_closed_loop",
    "OptimisationResult",
    "PCASettings",
    "SearchResult",
    "TuningSettings",
    "bounded_minimum",
    "brute_force_scan",
    "check_impacts",
    "check_run",
    "first_cycle",
    "general_height",
    "optimise_height",
    "precise_tuning",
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
