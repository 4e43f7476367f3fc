"""Labels for the height predictor: the optimal height by dense scans, the held-out points, and
a predictor judged on them. Above the decision (it runs ``optimise_height`` and the objective)
and above the predictor, which depends on the plant and numpy/scipy alone.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from joblib import Parallel, delayed

from atpid.decision.optimise import DecisionSettings, optimise_height, tuning_objective
from atpid.decision.search import brute_force_scan
from atpid.learned.predictor import AXES, HeightPredictor, HeldOut
from atpid.model.plant import Plant

# --- held-out labels: dense scans -------------------------------------------------------------
DENSE_HEIGHTS = 120  # the dense scan's heights, geometric over 0.4-2.5 h_PCA (reports/benchmark.md)
REFINE_HEIGHTS = 11  # then evenly between the best height's two neighbours


def dense_label(plant: Plant, amplitude: float, settings: DecisionSettings = DecisionSettings()) -> dict[str, float]:
    """The optimal height at one point by a dense scan: ``DENSE_HEIGHTS`` heights geometric
    from 0.4 to 2.5 times the default decision's h_PCA (within [2r, max_height]), then
    ``REFINE_HEIGHTS`` between the best one's neighbours; each judged by the robust measure
    from the common start (``settings``: the decision's, the integrator's among them). Returns
    the point, h_dense and x_dense (its response)."""
    h_pca = optimise_height(plant, amplitude, settings).h_start  # the default start: the PCA loop's
    objective = tuning_objective(plant, amplitude, settings)
    lo, hi = max(0.4 * h_pca, plant.closed_height), min(2.5 * h_pca, plant.max_height)
    heights = np.geomspace(lo, hi, DENSE_HEIGHTS)
    coarse = brute_force_scan(objective, heights)
    k = int(np.searchsorted(heights, coarse.height))
    fine = np.linspace(heights[max(k - 1, 0)], heights[min(k + 1, len(heights) - 1)], REFINE_HEIGHTS + 2)[1:-1]
    refined = brute_force_scan(objective, fine)
    best = refined if refined.response_amplitude < coarse.response_amplitude else coarse
    return {
        "amplitude": float(amplitude),
        "grain_mass": plant.grain_mass,
        "gravity": plant.gravity,
        "h_dense": best.height,
        "x_dense": best.response_amplitude,
        "h_pca": h_pca,
    }


def heldout_points(domain: dict[str, tuple[float, float]], count: int, seed: int) -> pd.DataFrame:
    """``count`` points drawn at random in the domain: A log-uniform, mu and g uniform (so
    gravities fall between a map's levels), from ``seed``."""
    rng = np.random.default_rng(seed)
    (a_lo, a_hi), (m_lo, m_hi), (g_lo, g_hi) = (domain[k] for k in AXES)
    return pd.DataFrame(
        {
            "amplitude": np.exp(rng.uniform(math.log(a_lo), math.log(a_hi), count)),
            "grain_mass": rng.uniform(m_lo, m_hi, count),
            "gravity": rng.uniform(g_lo, g_hi, count),
        }
    )


def response_at(plant: Plant, amplitude: float, height: float) -> float:
    """The robust response (m) at ``height``, judged as the dense scan judges its heights."""
    return tuning_objective(plant, amplitude)(height)


def evaluate(predictor: HeightPredictor, labels: pd.DataFrame, plant: Plant, n_jobs: int = 1) -> HeldOut:
    """The predictor on dense-scan labels (``dense_label`` rows): its heights and the robust
    response at each; ``plant`` gives the dynamics and max_height (its mu and g are replaced)."""
    h = predictor.predict(labels.amplitude, labels.grain_mass, labels.gravity)
    plants = [plant.replace(grain_mass=m, gravity=g) for m, g in zip(labels.grain_mass, labels.gravity, strict=True)]
    heights = np.clip(h, plant.closed_height, plant.max_height)
    jobs = (delayed(response_at)(p, a, x) for p, a, x in zip(plants, labels.amplitude, heights, strict=True))
    x = Parallel(n_jobs=n_jobs, prefer="threads")(jobs)
    kept = [c for c in ("amplitude", "grain_mass", "gravity", "h_dense", "x_dense", "h_pca") if c in labels]
    frame = labels[kept].reset_index(drop=True).copy()
    frame["h_predicted"], frame["x_predicted"] = heights, np.asarray(x, float)
    return HeldOut(frame)
