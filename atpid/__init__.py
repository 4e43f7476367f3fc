"""atpid: simulation and predictive control of the Adaptive Tuned Particle Impact Damper."""

from importlib.metadata import PackageNotFoundError, version

from atpid.control.closed_loop import ClosedLoopRun, SensorSettings, closed_damper_run, run_closed_loop
from atpid.control.controllers import ControlSettings, make_controller
from atpid.decision.criteria import CriteriaResult, check_impacts, check_run
from atpid.decision.objective import Objective, ObjectiveSettings, mean_amplitude, steady_amplitude
from atpid.decision.optimise import DecisionSettings, OptimisationResult, check_height, optimise_height
from atpid.decision.pca import LoopOutcome, PCASettings, first_cycle, general_height
from atpid.decision.search import (
    SearchResult,
    TuningSettings,
    bounded_minimum,
    brute_force_scan,
    cliff_search,
    precise_tuning,
)
from atpid.learned.predictor import HeightPredictor, predict_optimal_height
from atpid.model.complex import Chain, SolverSettings, compile_kernels, simulate
from atpid.model.plant import PAPER_DEFAULTS, Plant
from atpid.model.schedule import HeightSchedule
from atpid.model.simplified import (
    clamp_height,
    closed_amplitude,
    predict_height,
    simplified_amplitude,
    simplified_phase,
)
from atpid.model.trajectory import Status, Trajectory
from atpid.operating_point import ControlMode, OperatingPoint, PointResult, RecordSettings, RunSettings, run_point

try:
    __version__ = version("atpid")
except PackageNotFoundError:  # a checkout on sys.path, not installed
    __version__ = "0.0.0+unknown"

__all__ = [
    "__version__",
    "check_height",
    "PAPER_DEFAULTS",
    "ControlMode",
    "OperatingPoint",
    "PointResult",
    "RecordSettings",
    "RunSettings",
    "run_point",
    "ClosedLoopRun",
    "ControlSettings",
    "CriteriaResult",
    "SensorSettings",
    "make_controller",
    "run_closed_loop",
    "closed_damper_run",
    "Chain",
    "DecisionSettings",
    "HeightPredictor",
    "LoopOutcome",
    "Objective",
    "ObjectiveSettings",
    "mean_amplitude",
    "predict_optimal_height",
    "steady_amplitude",
    "OptimisationResult",
    "PCASettings",
    "SearchResult",
    "TuningSettings",
    "bounded_minimum",
    "brute_force_scan",
    "check_impacts",
    "check_run",
    "cliff_search",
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
    "compile_kernels",
    "closed_amplitude",
    "predict_height",
    "simplified_amplitude",
    "simplified_phase",
    "simulate",
]
