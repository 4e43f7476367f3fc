"""The paper's Figs. 16-23: the motion of beam, container walls and grain in the worked example.

    python -m pipelines.studies.motion_figures --out reports/paper

These figures show single runs, not sweep results, so they are computed here with the library
(deterministic, seconds in all): the Simplified Model against the Complex Model without ceiling
impacts (Fig. 16), the beam at h_pred (Fig. 17), the analytic first cycle (Fig. 18), CM_1 at
h_pred and CM_2 at h_PCA of the model-based loop (Figs. 19-20), and the motion from the common
start at the chosen height for case 1 and for Sec. 2.2's cases 2 and 3 (Figs. 21-23).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import atpid  # noqa: E402
from atpid.decision.objective import steady_amplitude
from atpid.decision.optimise import tuning_objective
from atpid.decision.pca import first_cycle

CASE_1 = (0.02, 0.1)  # (A, mu): the worked example of Secs. 3.3-3.6
SEC2_CASES = {
    "case 1": (0.02, 0.1),
    "case 2 (Sec. 2.2: μ = 0.1)": (0.01, 0.1),
    "case 3 (Sec. 2.2: μ = 0.2)": (0.02, 0.2),
}


def _save(fig, out: Path, name: str) -> Path:
    fig.tight_layout()
    path = out / f"{name}.png"
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def walls_and_grain(ax, run: atpid.Trajectory, t_from: float, t_to: float) -> None:
    """Floor (the beam tip), ceiling and the grain's bottom and top against time."""
    t = np.linspace(t_from, t_to, int(2000 * (t_to - t_from)) + 2)
    state = run.at(t)
    h = run.schedule.at(t)
    r = run.plant.grain_radius
    ax.plot(t, state[:, 0], color="C0", lw=1.2, label="floor (beam tip)")
    ax.plot(t, state[:, 0] + h, color="C3", lw=1.2, label="ceiling")
    ax.fill_between(t, state[:, 2], state[:, 2] + 2 * r, color="C2", alpha=0.8, label="grain")
    impacts = run.impacts[(run.impacts.t >= t_from) & (run.impacts.t <= t_to)]
    ax.plot(impacts.t, run.at(impacts.t.to_numpy())[:, 2], "|", color="k", ms=8, label="impact")
    ax.set(xlabel="time (s)", ylabel="position (m)")
    ax.grid(True, alpha=0.3)


def figure_16(out: Path) -> Path:
    """SM response against the CM with the ceiling out of reach (5 m): the grain rides the floor."""
    amplitude, mu = CASE_1
    plant = atpid.Plant(grain_mass=mu)
    run = atpid.simulate(plant, amplitude, plant.max_height, 10.0)
    f = plant.resonance_hz
    t = np.linspace(0, 10.0, 4000)
    a_pred = atpid.simplified_amplitude(plant, amplitude)
    sm = plant.beam_equilibrium + a_pred * np.sin(2 * math.pi * f * t - atpid.simplified_phase(plant))
    fig, ax = plt.subplots(figsize=(8.4, 3.8))
    ax.plot(
        t, run.at(t)[:, 0], color="k", lw=0.8, label=f"Complex Model, h = {plant.max_height:g} m (no ceiling impact)"
    )
    ax.plot(t, sm, color="C3", lw=0.8, ls="--", label=f"Simplified Model, A_pred = {a_pred:.4f} m")
    ax.set(xlabel="time (s)", ylabel="beam tip x_s (m)")
    ax.set_title(
        f"Beam response, A = {amplitude} m, μ = {mu} (Fig. 16); CM steady amplitude {steady_amplitude(run):.4f} m"
    )
    ax.grid(True, alpha=0.3)
    ax.set_ylim(top=ax.get_ylim()[1] + 0.35 * (ax.get_ylim()[1] - ax.get_ylim()[0]))  # room for the legend
    ax.legend(fontsize=8, loc="upper right", ncol=2)
    return _save(fig, out, "fig16_simplified_against_complex_model")


def figure_17(out: Path, result: atpid.OptimisationResult, plant: atpid.Plant) -> Path:
    run = atpid.simulate(plant, result.amplitude, result.h_pred, 5.0)
    t = np.linspace(0, 5.0, 3000)
    fig, ax = plt.subplots(figsize=(8.4, 3.6))
    ax.plot(t, run.at(t)[:, 0], color="k", lw=0.8)
    ax.set(xlabel="time (s)", ylabel="beam tip x_s (m)")
    ax.set_title(f"Beam response at h_pred = {result.h_pred:.4f} m from rest, A = {result.amplitude} m (Fig. 17)")
    ax.grid(True, alpha=0.3)
    return _save(fig, out, "fig17_beam_at_h_pred")


def figure_18(out: Path, result: atpid.OptimisationResult, plant: atpid.Plant) -> Path:
    """The analytic first cycle on the SM's time axis, relative to the beam's equilibrium."""
    a_pred, f, g = result.a_pred, result.frequency, plant.gravity
    cycle = first_cycle(plant, a_pred, result.h_pred, f)
    w, v0 = 2 * math.pi * f, 2 * math.pi * f * a_pred
    t = np.linspace(0, cycle.t_floor, 800)
    beam = a_pred * np.sin(w * t)
    up = t <= cycle.t_ceiling
    x_c = v0 * cycle.t_ceiling - 0.5 * g * cycle.t_ceiling**2
    v_c = w * a_pred * math.cos(w * cycle.t_ceiling)
    tau = t - cycle.t_ceiling
    grain = np.where(up, v0 * t - 0.5 * g * t * t, x_c + v_c * tau - 0.5 * g * tau * tau)
    fig, ax = plt.subplots(figsize=(7.2, 4.2))
    ax.plot(t, beam, color="C0", label="floor (SM beam)")
    ax.plot(t, beam + result.h_pred - plant.closed_height, color="C3", label="ceiling, less the grain's 2r")
    ax.plot(t, grain, color="C2", lw=2, label="grain (bottom)")
    ax.plot([cycle.t_ceiling], [x_c], "o", color="k", ms=5)
    ax.annotate("ceiling impact at T/2", (cycle.t_ceiling, x_c), textcoords="offset points", xytext=(6, 4), fontsize=8)
    ax.set(xlabel="time on the SM axis (s)", ylabel="position about the equilibrium (m)")
    ax.set_title(
        f"First cycle at h_pred = {result.h_pred:.4f} m (Fig. 18): back on the floor with "
        f"V_grain = {cycle.v_grain:.2f} m/s",
        fontsize=10,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    return _save(fig, out, "fig18_first_cycle")


def figures_19_20(out: Path, result: atpid.OptimisationResult, plant: atpid.Plant) -> list[Path]:
    """CM_1 (at h_pred, irregular) and CM_2 (at h_PCA, meeting the criteria), each from its state."""
    written = []
    period = 1 / result.frequency
    for (_, it), (number, what) in zip(
        result.iterations.head(2).iterrows(), ((19, "CM_1 at h_pred"), (20, "CM_2 at the new height")), strict=False
    ):
        state = it[["x_s", "v_s", "x_g", "v_g"]].to_numpy(float)
        run = atpid.simulate(plant, result.amplitude, it.height, it.t0 + 3 * period, state=state, t0=it.t0)
        fig, ax = plt.subplots(figsize=(8.4, 4.0))
        walls_and_grain(ax, run, it.t0, it.t0 + 3 * period)
        met = "criteria met" if it.criteria_met else "failed: " + it.failed.replace(",", ", ")
        ax.set_title(f"{what}, h = {it.height:.4f} m, first three periods (Fig. {number})\n{met}", fontsize=10)
        ax.legend(fontsize=8, loc="upper right", ncol=4)
        ax.set_ylim(top=ax.get_ylim()[1] + 0.25 * (ax.get_ylim()[1] - ax.get_ylim()[0]))
        name = "fig19_cm1_at_h_pred" if number == 19 else "fig20_cm2_at_h_pca"
        written.append(_save(fig, out, name))
    return written


def figures_21_23(out: Path) -> Path:
    """From the common start at h_opt, the first 1.5 s, for cases 1-3 (Sec. 2.2's masses)."""
    fig, axes = plt.subplots(len(SEC2_CASES), 1, figsize=(8.4, 3.0 * len(SEC2_CASES)))
    starts = []
    for ax, (label, (amplitude, mu)) in zip(axes, SEC2_CASES.items(), strict=True):
        plant = atpid.Plant(grain_mass=mu)
        result = atpid.optimise_height(plant, amplitude)
        objective = tuning_objective(plant, amplitude)
        run = objective.run(result.h_opt, duration=1.5)
        starts.append(run.t0)
        walls_and_grain(ax, run, run.t0, run.t_end)
        ax.set_title(f"{label}: A = {amplitude} m, h_opt = {result.h_opt:.4f} m", fontsize=10)
        ax.set_ylim(top=ax.get_ylim()[1] + 0.3 * (ax.get_ylim()[1] - ax.get_ylim()[0]))
    axes[0].legend(fontsize=8, loc="upper right", ncol=4)
    begin = ", ".join(f"{t:.2f}" for t in starts)
    fig.suptitle(
        "Grain and walls at the chosen height from the calculation's common start, the end of the analytic\n"
        f"first cycle (t = {begin} s), as every height is judged (Figs. 21-23)",
        fontsize=10,
    )
    return _save(fig, out, "fig21-23_motion_at_h_opt")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("reports/paper"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    amplitude, mu = CASE_1
    plant = atpid.Plant(grain_mass=mu)
    result = atpid.optimise_height(plant, amplitude)
    written = [figure_16(args.out), figure_17(args.out, result, plant), figure_18(args.out, result, plant)]
    written += figures_19_20(args.out, result, plant)
    written.append(figures_21_23(args.out))
    for path in written:
        print(f"written {path}")


if __name__ == "__main__":
    main()
