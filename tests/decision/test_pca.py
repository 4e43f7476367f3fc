import math
import re
from pathlib import Path

import numpy as np
import pytest

import atpid
from atpid.decision.objective import ObjectiveSettings, amplitude_between, mean_amplitude, steady_amplitude
from atpid.decision.optimise import tuning_objective
from atpid.decision.pca import LoopOutcome, PCASettings, cycle_end_state, first_cycle, general_height
from atpid.decision.search import TuningSettings, brute_force_scan, precise_tuning

# The paper's precise tuning judged by the paper's two-period measure: its numbers, reproduced.
PAPER = atpid.DecisionSettings.paper()
PAPER_MEASURE = ObjectiveSettings(measure="paper")


@pytest.fixture(scope="module")
def case_1():
    return atpid.optimise_height(atpid.Plant(grain_mass=0.1), 0.02)


@pytest.fixture(scope="module")
def case_1_paper():
    return atpid.optimise_height(atpid.Plant(grain_mass=0.1), 0.02, PAPER)


@pytest.fixture(scope="module")
def case_2_sec2():
    """The paper's case 2 with the grain mass that its Sec. 2.2 gives it (conf/case/case_2_sec2.yaml)."""
    return atpid.optimise_height(atpid.Plant(grain_mass=0.1), 0.01, PAPER)


@pytest.fixture(scope="module")
def heavy():
    return atpid.optimise_height(atpid.Plant(grain_mass=0.3), 0.09)


def test_analytic_first_cycle_matches_the_paper(paper_plant):
    a_pred = atpid.simplified_amplitude(paper_plant, 0.02)
    cycle = first_cycle(paper_plant, a_pred, atpid.predict_height(paper_plant, a_pred))
    # Sec. 3.4: X_beam = -0.0382 m, V_beam = 6.136 m/s, X_grain = -0.0297 m, V_grain = -6.972 m/s
    assert cycle.x_beam == pytest.approx(-0.0382, rel=0.03)
    assert cycle.v_beam == pytest.approx(6.136, rel=0.03)
    assert cycle.x_grain == pytest.approx(-0.0297, rel=0.03)
    assert cycle.v_grain == pytest.approx(-6.972, rel=0.03)
    # Eq. (15) is built so that the grain meets the ceiling half a period after leaving
    assert cycle.t_ceiling == pytest.approx(1 / (2 * paper_plant.resonance_hz), rel=1e-9)
    # CM_1 starts with the grain on the floor, approaching it
    x_s, v_s, x_g, v_g = cycle.state
    assert x_g == x_s and v_s - v_g > 0


def test_eq_39_with_the_papers_cm1_state(paper_plant):
    """The paper's CM_1 state gives its 0.3922 m through Eq. (39) when the gravity term is left
    out; as written (with gravity) the same state gives 4 cm less."""
    a_pred = atpid.simplified_amplitude(paper_plant, 0.02)
    state = dict(x_beam=-0.0029, v_beam=2.689, v_grain=4.114)
    no_gravity = paper_plant.replace(gravity=0.0)
    assert general_height(no_gravity, a_pred, **state, frequency=paper_plant.resonance_hz) == pytest.approx(
        0.3922, rel=0.005
    )
    with_gravity = general_height(paper_plant, a_pred, **state)
    f = paper_plant.resonance_hz
    dt = 1 / (2 * f) - math.asin(-0.0029 / a_pred) / (2 * math.pi * f)
    assert with_gravity == pytest.approx(0.017 - 0.0029 + 4.114 * dt - 9.81 * dt**2 / 2, rel=1e-9)


def test_case_1_reproduces_the_paper(case_1, case_1_paper):
    for result in (case_1, case_1_paper):
        assert result.h_pred == pytest.approx(0.5496, rel=1e-3)
        first = result.iterations.iloc[0]
        assert first.height == pytest.approx(result.h_pred) and not first.criteria_met  # Fig. 19
        assert result.loop_outcome == "criteria_met" and result.criteria_met and result.status == "ok"
        assert result.pca_iterations == 2  # the paper needs two
        assert result.h_opt == pytest.approx(0.3922, rel=0.02)
        assert result.x_ud == pytest.approx(0.4448, rel=1e-3)
        assert result.criteria_at_h_opt
    # with the paper's tuning and measure, the paper-mode figures: the converged height (0.38893
    # under either integrator at rtol 1e-9; Dormand-Prince through free flight gave 0.3887 at
    # the default rtol, the closed-form flight gives 0.38892)
    assert case_1_paper.h_opt == pytest.approx(0.3889, abs=5e-5)
    assert case_1_paper.efficiency_pct == pytest.approx(80.6, abs=0.05)
    assert case_1.efficiency_pct == pytest.approx(80.6, abs=0.5)
    assert "robust" in case_1.measure and "paper" in case_1_paper.measure


def test_heavy_grain_large_amplitude_efficiency(heavy):
    assert heavy.efficiency_pct >= 88  # paper: about 92 %


@pytest.mark.xfail(
    strict=True,
    reason="small amplitude, heavy grain: the loop reaches a fixed point at ~0.10 m; the cliff "
    "search then finds the best of the landscape at ~0.157 m (intermittent impacts), and no "
    "height within 20 % of 0.205 m reaches the ceiling; see the tests below, and the grain "
    "mass at which this model does give 0.205 m",
)
def test_case_2_height_near_the_paper():
    result = atpid.optimise_height(atpid.Plant(grain_mass=0.2), 0.01)
    assert result.h_opt == pytest.approx(0.205, rel=0.20)


def test_case_2_paper_height_lies_where_the_grain_no_longer_reaches_the_ceiling():
    """Case 2 (A = 0.01 m, mu = 0.2): in the 5 s run of every search, no height within 20 % of
    the paper's 0.205 m sees a ceiling impact, so the amplitude there does not depend on the
    height, and it is more than 5 % above the best of the 60-point scan: with this objective
    the paper's case-2 height and the quality target exclude each other."""
    plant = atpid.Plant(grain_mass=0.2)
    objective = tuning_objective(plant, 0.01, atpid.DecisionSettings(objective=PAPER_MEASURE))
    window = np.linspace(0.8, 1.2, 6) * 0.205
    runs = [objective.run(h) for h in window]
    assert all(not np.any(run.impact_walls == 1) for run in runs)
    amplitudes = [steady_amplitude(run) for run in runs]
    assert max(amplitudes) == pytest.approx(min(amplitudes), rel=1e-6)
    h_pred = atpid.predict_height(plant, atpid.simplified_amplitude(plant, 0.01))
    scan = brute_force_scan(objective, np.linspace(0.3, 1.5, 60) * h_pred, n_jobs=2)
    assert min(amplitudes) > 1.05 * scan.response_amplitude


def test_paper_cases_2_and_3_with_the_grain_masses_of_section_2(case_2_sec2, case_1_paper):
    """Sec. 3.5 gives case 2 as A = 0.01 m, mu = 0.2 and case 3 as A = 0.02 m, mu = 0.1, which is
    case 1's point, where it reports 0.3922 m, not case 3's 0.198 m. Its Sec. 2.2 defines the same
    two cases with the masses the other way round (case 2: mu = 0.1, case 3: mu = 0.2). Read so,
    both heights come out within a few per cent (the issue asks 20 % for case 2), and case 2's
    height is about half of case 1's, as the linear law of Fig. 27a has it for half the amplitude."""
    assert case_2_sec2.h_opt == pytest.approx(0.205, rel=0.05)
    case_3 = atpid.optimise_height(atpid.Plant(grain_mass=0.2), 0.02, PAPER)
    assert case_3.h_opt == pytest.approx(0.198, rel=0.05)
    assert case_2_sec2.h_opt / case_1_paper.h_opt == pytest.approx(0.5, rel=0.10)


@pytest.mark.parametrize(
    "amplitude, grain_mass, gravity",
    [(0.02, 0.1, 9.81), (0.01, 0.2, 9.81), (0.01, 0.1, 9.81), (0.09, 0.3, 9.81), (0.02, 0.3, 0.0)],
)
def test_search_matches_a_dense_scan_at_a_fifth_of_its_cost(amplitude, grain_mass, gravity):
    """The default search (robust measure, cliff search) against 120 heights from 0.4 to 2.5
    h_PCA judged by the same measure: within 1 % of the scan's best, at most 30 CM runs in all
    (loop and search)."""
    plant = atpid.Plant(grain_mass=grain_mass, gravity=gravity)
    result = atpid.optimise_height(plant, amplitude)
    scan = brute_force_scan(tuning_objective(plant, amplitude), np.geomspace(0.4, 2.5, 120) * result.h_start, n_jobs=2)
    assert result.x_od <= 1.01 * scan.response_amplitude
    assert result.cm_runs <= scan.evaluations / 4


def test_a_longer_objective_run_continues_the_objectives_own(paper_plant):
    """The objective judges a height by its 5 s run; run longer from the same start, the same
    motion goes on, so its first 5 s give the objective's amplitude to rounding."""
    objective = tuning_objective(paper_plant, 0.02, atpid.DecisionSettings(objective=PAPER_MEASURE))
    height, duration = 0.3887, objective.t_end - objective.t0
    long = objective.run(height, duration=3 * duration)
    assert long.t_end == pytest.approx(objective.t0 + 3 * duration)
    window = objective.periods * long.period  # the objective's own measure
    assert amplitude_between(long, objective.t_end - window, objective.t_end) == pytest.approx(
        objective(height), rel=1e-9
    )
    assert objective.runs == 2


def test_result_row_has_the_contract_fields(case_1):
    row = case_1.to_row()
    for key in (
        "h_pred",
        "h_start",
        "h_opt",
        "x_ud",
        "x_od",
        "efficiency_pct",
        "error_pct",
        "error_pred_pct",
        "cm_runs",
        "compute_s",
        "status",
    ):
        assert key in row
    assert row["error_pct"] == pytest.approx(100 * abs(row["h_start"] - row["h_opt"]) / row["h_opt"])
    # every CM run is counted: the loop's, and each tuning candidate (h_PCA re-judged from the common start)
    assert case_1.cm_runs == case_1.pca_iterations + len(case_1.candidates)
    # and their simulated time: 5 s per loop run, the objective's run length per candidate
    run_length = (
        atpid.ObjectiveSettings().transient_periods + atpid.ObjectiveSettings().window_periods
    ) / case_1.frequency
    assert case_1.simulated_s == pytest.approx(
        case_1.pca_iterations * PCASettings().cm_duration + len(case_1.candidates) * run_length, rel=1e-6
    )
    frame = case_1.to_frame()
    assert len(frame) == 1 and frame.h_opt.iloc[0] == case_1.h_opt
    assert set(case_1.candidates.columns) >= {"iteration", "height", "response_amplitude", "kept"}


def test_tuning_follows_the_papers_step_sequence():
    """On |h - 0.8| + 1 from h = 1.0: steps of -0.1 while it improves, then turns with
    0.1 / 1.5, 0.1 / 3, 0.1 / 4.5, ... from the best height so far."""
    calls = []

    def objective(h):
        calls.append(h)
        return abs(h - 0.8) + 1.0

    result = precise_tuning(objective, 1.0, settings=TuningSettings(tolerance=1e-6, max_iterations=6))
    expected = [1.0, 0.9, 0.8, 0.7, 0.8 + 0.1 / 1.5, 0.8 - 0.1 / 3, 0.8 + 0.1 / 4.5]
    np.testing.assert_allclose(calls, expected)
    assert result.height == pytest.approx(0.8)
    assert result.candidates.kept.tolist() == [True, True, True, False, False, False, False]


def test_tuning_stops_on_the_one_percent_rule():
    result = precise_tuning(lambda h: 1.0 + 1e-4 * h, 1.0, settings=TuningSettings(max_iterations=50))
    assert result.evaluations == 2  # the first step changes the amplitude by far less than 1 %


@pytest.mark.parametrize(
    "kwargs, key",
    [
        (dict(step_fraction=-0.1), "tuning.step_fraction"),
        (dict(tolerance=0.0), "tuning.tolerance"),
        (dict(max_iterations=0), "tuning.max_iterations"),
        (dict(turn_divisor=float("nan")), "tuning.turn_divisor"),
    ],
)
def test_bad_tuning_settings(kwargs, key):
    with pytest.raises(ValueError, match=key):
        TuningSettings(**kwargs)


@pytest.mark.parametrize(
    "kwargs, key",
    [
        (dict(cm_duration=0.0), "pca.cm_duration"),
        (dict(max_iterations=0), "pca.max_iterations"),
        (dict(gamma=-1.0), "pca.gamma"),
        (dict(transient_periods=-1.0), "pca.transient_periods"),
    ],
)
def test_bad_pca_settings(kwargs, key):
    with pytest.raises(ValueError, match=key):
        PCASettings(**kwargs)


def test_small_amplitude_without_flight_still_optimises():
    """A = 0.0025 m, mu = 0.3: Eq. (15) clamps at 2r and the floor never decelerates faster
    than gravity, so there is no analytic flight; the loop starts with the grain on the floor
    from the gravity-free Eq. (15) height, and tuning still finds a damping height."""
    plant = atpid.Plant(grain_mass=0.3)
    a_pred = atpid.simplified_amplitude(plant, 0.0025)
    assert atpid.predict_height(plant, a_pred) == plant.closed_height
    assert (2 * math.pi * plant.resonance_hz) ** 2 * a_pred < plant.gravity
    cycle = first_cycle(plant, a_pred, plant.closed_height + math.pi * a_pred)
    assert math.isnan(cycle.t_ceiling)
    x_s, v_s, x_g, v_g = cycle.state
    assert x_g == x_s and v_g == v_s  # resting on the floor
    result = atpid.optimise_height(plant, 0.0025)
    assert result.status != "failed"
    assert result.h_opt > plant.closed_height and result.efficiency_pct > 30


def test_the_robust_measure_converges_with_its_window(paper_plant):
    """Case 1, 1e-6 m perturbations of the start state. On the regular branch (0.38 m) every
    window gives the same value; in the intermittent band above the cliff (0.50 m) the paper's
    two periods spread by ~10 %, and the per-period mean's spread falls with the window to the
    default's <= 3 % (relative standard deviation over twelve starts)."""
    objective = tuning_objective(paper_plant, 0.02)
    rng = np.random.default_rng(1)
    starts = [objective.state + rng.normal(0, 1e-6, 4) for _ in range(12)]
    period = objective.t_end - objective.t0  # transient + window, in s
    per = period / (objective.settings.transient_periods + objective.settings.window_periods)

    def spread(height, window):
        values = []
        for state in starts:
            run = atpid.simulate(paper_plant, 0.02, height, objective.t0 + period, state=state, t0=objective.t0)
            values.append(mean_amplitude(run, window)[0] if window > 2 else steady_amplitude(run, 2))
        return np.std(values) / np.mean(values)

    assert spread(0.38, 2) < 1e-4 and spread(0.38, 40) < 1e-4
    paper, short, default = spread(0.50, 2), spread(0.50, 10), spread(0.50, 40)
    assert paper > 0.05  # one lucky window
    assert default <= 0.03 and default < paper / 3
    assert per == pytest.approx(1 / paper_plant.resonance_hz)
    del short


def synthetic_cliff(edge: float, plateau: float, rise: float = 1.0):
    """The model's landscape in outline: a regular branch 1 - h/2 falling up to ``edge``, then
    an intermittent plateau from ``plateau`` rising by ``rise`` per m, with a deterministic
    pseudo-noise of +-2 %."""

    def response(h: float) -> float:
        if h < edge:
            return 1.0 - 0.5 * h
        return plateau * (1 + rise * (h - edge)) * (1 + 0.02 * math.sin(1e4 * h))

    return response


@pytest.mark.parametrize("start", [0.3, 0.65, 0.9, 1.4])
def test_cliff_search_closes_on_a_known_edge(start):
    """From below or above the cliff at 0.7, with a higher plateau: the edge to 0.5 %."""
    result = atpid.cliff_search(synthetic_cliff(0.7, 0.9), start, settings=TuningSettings(), bounds=(0.017, 5.0))
    assert 0.7 * (1 - 0.006) <= result.height < 0.7
    assert result.evaluations <= TuningSettings().max_iterations
    assert set(result.candidates.stage) >= {"bracket", "edge", "plateau"}


def test_cliff_search_takes_a_lower_plateau():
    """Where the plateau above the cliff is lower than the edge (the grain riding the floor at
    small amplitudes), the probes find it."""
    result = atpid.cliff_search(synthetic_cliff(0.7, 0.5, rise=0.0), 0.5, bounds=(0.017, 5.0))
    assert result.height > 0.7 and result.response_amplitude <= 0.5 * 1.02


class _Impacts:
    """A run's impacts and floor releases, as cycle_end_state reads them."""

    def __init__(self, t0, walls_times, releases):
        self.t0 = t0
        self.impact_walls = np.array([w for w, _ in walls_times])
        self.impact_times = np.array([t for _, t in walls_times])
        self._releases = np.array(releases)

    def releases(self, wall):
        return self._releases

    def at(self, times):
        return np.array([[t, 0.0, 0.0, 0.0] for t in times])


def test_the_first_cycle_ends_after_repeated_ceiling_impacts():
    """Two ceiling impacts before the grain comes back to the floor: the cycle ends at the last
    floor release before the ceiling impact that follows the return (it used to end nowhere)."""
    run = _Impacts(0.0, [(1, 0.05), (1, 0.08), (0, 0.15), (0, 0.17), (1, 0.30)], releases=[0.1501, 0.1702])
    t, state = cycle_end_state(run, period=0.18)
    assert t == pytest.approx(0.1702) and state[0] == pytest.approx(0.1702)
    # no return to the floor at all: no cycle end
    assert cycle_end_state(_Impacts(0.0, [(1, 0.05), (1, 0.08)], releases=[]), period=0.18) is None


@pytest.mark.parametrize(
    "amplitude, grain_mass, settings, outcome",
    [
        (0.02, 0.1, {}, LoopOutcome.CRITERIA_MET),
        (0.01, 0.2, {}, LoopOutcome.FIXED_POINT),
        (0.01, 0.1, {}, LoopOutcome.ITERATION_LIMIT),
        (0.0025, 0.3, {}, LoopOutcome.NO_CYCLE_END),
        (0.005, 0.3, {}, LoopOutcome.CLAMPED_CLOSED),
        # enough steps for the runs' length at the maximum step (914), too few for their impacts
        (0.02, 0.1, {"solver": atpid.SolverSettings(max_steps=1200)}, LoopOutcome.RUN_FAILED),
        (0.02, 0.1, {"pca": PCASettings(start="learned")}, LoopOutcome.LEARNED),
    ],
)
def test_every_loop_outcome_is_reached(amplitude, grain_mass, settings, outcome):
    result = atpid.optimise_height(atpid.Plant(grain_mass=grain_mass), amplitude, atpid.DecisionSettings(**settings))
    assert result.loop_outcome == outcome.value
    assert result.criteria_met == (outcome is LoopOutcome.CRITERIA_MET)
    # a loop that met the criteria has nothing to explain; every other says why, in its own words
    if outcome is LoopOutcome.CRITERIA_MET:
        assert result.message is None
    else:
        assert result.message and result.message.strip()
    if outcome in (LoopOutcome.FIXED_POINT, LoopOutcome.ITERATION_LIMIT):
        assert result.failed_criteria and all(c in result.message for c in result.failed_criteria)
    if outcome is LoopOutcome.RUN_FAILED:
        assert result.status == "failed" and "step limit" in result.message
    else:
        assert result.status == "ok"
        assert math.isfinite(result.x_od) and result.efficiency_pct > 30


def test_the_loop_outcomes_are_one_vocabulary():
    """The docs' list and the table's column description are LoopOutcome's values."""
    from pipelines.engine.schema import SCHEMA

    readme = (Path(__file__).resolve().parents[2] / "docs" / "explanation" / "decision.md").read_text()
    listed = readme.split("**Loop outcome** (`loop_outcome`, one definition: `atpid.LoopOutcome`):", 1)[1]
    listed = listed.split("`criteria_at_h_opt`", 1)[0]
    values = {o.value for o in LoopOutcome}
    assert set(re.findall(r"`([a-z_]+)`", listed)) - {"pca.fixed_point_tolerance"} == values
    assert set(re.findall(r"[a-z_]+", SCHEMA["loop_outcome"][1].split(":", 1)[1])) == values
