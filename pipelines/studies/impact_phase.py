"""Why h_PCA lies below the optimum: the impact phase of the steady motion against the height.

    python -m pipelines.studies.impact_phase --out reports/paper

Eq. (39) chooses the height at which the grain reaches the ceiling when the beam passes its
equilibrium moving down (its largest speed: phase 0 below). For each height from 0.7 to 1.4
h_PCA this runs the Complex Model without gravity from the common start, takes the ceiling
impacts of the settled window (the robust measure's periods) and gives their mean phase after
the beam's downward zero crossing, in periods, beside the robust response. The figure shows
where the response is lowest and at what phase the impacts then come.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import atpid  # noqa: E402
from atpid.decision.criteria import beam_zero_crossings
from atpid.decision.optimise import tuning_objective

CASES = [(0.02, 0.1), (0.09, 0.3)]  # (A, mu), g = 0


def ceiling_phase(run: atpid.Trajectory, t_from: float) -> float:
    """Mean phase (periods) of the ceiling impacts after ``t_from``, from the beam's previous
    downward crossing of its equilibrium; NaN without ceiling impacts."""
    crossings = beam_zero_crossings(run)
    down = crossings[run.at(crossings)[:, 1] < 0]
    times = run.impact_times[(run.impact_walls == 1) & (run.impact_times >= t_from)]
    if not len(times) or not len(down):
        return float("nan")
    k = np.searchsorted(down, times) - 1
    phase = (times[k >= 0] - down[k[k >= 0]]) / run.period
    return float(np.mean(np.where(phase > 0.5, phase - 1, phase)))  # in (-0.5, 0.5]


def study(amplitude: float, grain_mass: float, n: int = 57) -> dict[str, np.ndarray]:
    plant = atpid.Plant(grain_mass=grain_mass, gravity=0.0)
    h_pca = atpid.optimise_height(plant, amplitude).h_start
    objective = tuning_objective(plant, amplitude)
    t_from = objective.t0 + objective.settings.transient_periods / plant.resonance_hz
    ratio = np.linspace(0.7, 1.4, n)
    response, phase = [], []
    for r in ratio:
        value, _, run = objective.judge(r * h_pca)
        response.append(value)
        phase.append(ceiling_phase(run, t_from))
    return {"ratio": ratio, "response": np.array(response), "phase": np.array(phase), "h_pca": h_pca}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("reports/paper"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.2, 6.4), sharex=True)
    for (amplitude, mu), colour in zip(CASES, ("C0", "C3"), strict=True):
        d = study(amplitude, mu)
        best = int(np.nanargmin(d["response"]))
        label = f"A = {amplitude:g} m, μ = {mu:g} (h_PCA = {d['h_pca']:.3f} m)"
        top.plot(d["ratio"], d["response"] / d["response"][best], "o-", ms=3, color=colour, label=label)
        bottom.plot(d["ratio"], d["phase"], "o-", ms=3, color=colour)
        star = "the lowest response" if colour == "C0" else None  # one legend entry for both stars
        bottom.plot(d["ratio"][best], d["phase"][best], "*", ms=14, color=colour, ls="none", label=star)
        print(
            f"{label}: best at h/h_PCA = {d['ratio'][best]:.3f}, ceiling impacts at {d['phase'][best]:+.3f} T; "
            f"at h_PCA: {d['phase'][np.argmin(abs(d['ratio'] - 1))]:+.3f} T"
        )
    for ax in (top, bottom):
        ax.axvline(1.0, color="0.5", lw=0.8, ls="--", label="h_PCA" if ax is bottom else None)
        ax.grid(True, alpha=0.3)
    bottom.axhline(0.0, color="0.5", lw=0.8)
    bottom.legend(fontsize=8, loc="lower right")
    top.set(ylabel="robust response / its minimum", title="Impact phase against height, g = 0")
    top.legend(fontsize=8, loc="upper center")
    bottom.set(xlabel="h / h_PCA", ylabel="ceiling impact after the beam's\ndownward zero crossing (T)")
    fig.tight_layout()
    path = args.out / "impact_phase_vs_height.png"
    fig.savefig(path, dpi=130)
    print(f"written {path}")


if __name__ == "__main__":
    main()
