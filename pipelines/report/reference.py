"""The paper's numbers and figures, as data: what the report sets beside ours, and what
``tests/pipelines/report/test_report_matches_code.py`` checks against."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperNumber:
    """One number the paper gives, under the name the report's table uses.

    quantity : the table's row.
    paper : the paper's statement, as text ("0.3922 m", "≈ 92 %", "not given").
    value : its number in the row's unit, where the paper gives one.
    tolerance : the relative agreement atpid claims with it (the README's), None where it
        makes no claim (the paper's number is approximate, or atpid differs and says why).
    """

    quantity: str
    paper: str
    value: float | None = None
    tolerance: float | None = None


PAPER_NUMBERS: dict[str, PaperNumber] = {
    "case_1.a_pred": PaperNumber("A_pred (A = 0.02, μ = 0.1)", "0.1826 m", 0.1826, 0.005),
    "case_1.h_pred": PaperNumber("h_pred, Eq. 15 (same)", "0.549 m", 0.549, 0.005),
    "case_1.x_ud": PaperNumber("closed damper amplitude (same)", "not given"),
    "case_1.h_opt": PaperNumber("optimal height, case 1", "0.3922 m", 0.3922, 0.02),
    "case_1.efficiency": PaperNumber("efficiency d, case 1", "not given"),
    "stand.x_ud": PaperNumber("closed damper amplitude (A = 0.01, μ = 0.2, Fig. 10)", "≈ 0.4 m", 0.4),
    "case_2.h_opt": PaperNumber("optimal height, case 2 (A = 0.01, μ = 0.2)", "0.205 m", 0.205),
    "case_2_sec2.h_opt": PaperNumber(
        "optimal height, case 2 with Sec. 2.2's mass (A = 0.01, μ = 0.1)", "0.205 m", 0.205, 0.03
    ),
    "case_3_sec2.h_opt": PaperNumber(
        "optimal height, case 3 with Sec. 2.2's mass (A = 0.02, μ = 0.2)", "0.198 m", 0.198
    ),
    "paper_mode.case_1.h_opt": PaperNumber(
        "optimal height, case 1, the paper's tuning and measure (A = 0.02, μ = 0.1)", "0.3922 m", 0.3922, 0.01
    ),
    "paper_mode.case_2_sec2.h_opt": PaperNumber(
        "optimal height, case 2 with Sec. 2.2's mass, the paper's tuning and measure (A = 0.01, μ = 0.1)",
        "0.205 m",
        0.205,
        0.01,
    ),
    "paper_mode.case_3_sec2.h_opt": PaperNumber(
        "optimal height, case 3 with Sec. 2.2's mass, the paper's tuning and measure (A = 0.02, μ = 0.2)",
        "0.198 m",
        0.198,
        0.02,
    ),
    "heavy.efficiency": PaperNumber("efficiency d, A = 0.09, μ = 0.3", "≈ 92 %", 92.0, 0.02),
    "error.small_amplitude": PaperNumber("PCA error, small A (≤ 0.01 m), μ = 0.1", "10-50 %"),
    "error.large_amplitude": PaperNumber("PCA error, large A (≥ 0.3 m), μ = 0.1", "≈ 4 %", 4.0),
    "error.no_gravity": PaperNumber("PCA error without gravity", "≈ 2 % over the range", 2.0),
    "stand.reduction": PaperNumber("reduction, measured mode (the three stand cases)", "75-80 %"),
    "schedule.worst_reduction": PaperNumber(
        "schedule 0.02 → 0.01 → 0.015 m, model-based: worst segment reduction", "up to ≈ 75 %", 75.0
    ),
    "schedule.delay": PaperNumber(
        "schedule: adaptation delay (change to ceiling in place)", "≈ 1.2 s (0.7 s compute)", 1.2
    ),
}

# The paper's cases (Sec. 3.5) by the name the reference table gives them: (A m, mu).
CASES = {"case_1": (0.02, 0.1), "case_2": (0.01, 0.2), "case_2_sec2": (0.01, 0.1), "case_3_sec2": (0.02, 0.2)}
PAPER_AMPLITUDES = (0.09, 0.03, 0.01, 0.0025)  # the amplitudes A1-A4 of the paper's Figs. 30-31

# Each figure's paper counterpart, by file name (summary.md says it beside the figure).
PAPER_FIGURE = {
    "fig16_simplified_against_complex_model": "Fig. 16: Simplified against Complex Model, ceiling out of reach",
    "fig17_beam_at_h_pred": "Fig. 17: the beam's response at h_pred",
    "fig18_first_cycle": "Fig. 18: the grain's analytic first cycle at h_pred",
    "fig19_cm1_at_h_pred": "Fig. 19: grain and walls in CM_1 at h_pred",
    "fig20_cm2_at_h_pca": "Fig. 20: grain and walls at the loop's new height",
    "fig21-23_motion_at_h_opt": "Figs. 21-23: grain and walls from the common start (the first cycle's end), cases 1-3",
    "fig09-12_stand_responses": "Figs. 9-12: the stand's beam response, PCA (unknown system) against the closed damper",
    "fig24_tuning_candidates": "Fig. 24: the search's candidates around h_PCA (the paper's red points) in the order "
    "searched: the default cliff search, and the paper's precise tuning beside it where a sweep ran it",
    "fig25_schedule_height": "Fig. 25: excitation amplitude and damper height against time under the schedule",
    "fig26_schedule_response": "Fig. 26: the controlled beam against the closed damper under the schedule",
    "fig27-29a_optimal_height_vs_amplitude": "Figs. 27a-29a: optimal height against amplitude (mu, g)",
    "fig27-29b_pca_error_vs_amplitude": "Figs. 27b-29b: PCA error against amplitude",
    "fig30_optimal_height_vs_grain_mass": "Fig. 30: optimal height against grain mass",
    "fig31_efficiency_vs_grain_mass": "Fig. 31: damping efficiency against grain mass",
    "closed_loop_responses": "no counterpart: this sweep's closed loops, beam and height against time",
    "controller_comparison": "no counterpart: the controllers side by side, reduction, settling time and moves",
    "impact_phase_vs_height": (
        "no counterpart: why h_PCA lies below the optimum (python -m pipelines.studies.impact_phase)"
    ),
    "design_map_h_over_a": "beyond the paper, next to Figs. 27a-29a: h_opt / A over (A, mu), one panel per g",
    "design_map_efficiency_pct": "beyond the paper, next to Fig. 31: the damping efficiency over (A, mu) per g",
    "design_map_error_pct": "beyond the paper, next to Figs. 27b-29b: the PCA error over (A, mu) per g",
    "design_map_loop_outcome": "beyond the paper: how the PCA loop ended, over (A, mu) per g",
    "design_map_predictor_error": "beyond the paper, in the style of Figs. 27b-29b: the learned predictor's height "
    "error on held-out points beside the PCA's",
}
