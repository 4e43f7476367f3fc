import numpy as np
import pandas as pd
import pytest

from atpid.decision.criteria import CRITERIA, check_impacts

T = 0.2


def impacts(rows):
    return pd.DataFrame(rows, columns=["t", "wall", "wall_velocity", "grain_velocity", "duration"])


def optimal_sequence(n=10):
    """The paper's Fig. 4: a floor impact just after each upward zero crossing (beam rising,
    grain falling) and a ceiling impact just after each downward one."""
    rows = []
    for k in range(n):
        rows.append((k * T + 0.01, "floor", 1.0, -1.0, 3e-4))
        rows.append((k * T + T / 2 + 0.01, "ceiling", -1.0, 1.0, 3e-4))
    return impacts(rows), np.arange(2 * n + 1) * T / 2


def test_optimal_motion_meets_every_criterion():
    table, zc = optimal_sequence()
    result = check_impacts(table, zc, T, 0.0, 10 * T)
    assert result.met and result.failed == [] and result.summary().endswith(": met")
    assert len(result.periods) == 10
    assert (result.periods.impacts == 2).all()


@pytest.mark.parametrize(
    "row, column, value, criterion",
    [
        (4, "grain_velocity", 0.5, "opposite_directions"),  # floor impact, grain rising too
        (5, "wall_velocity", 0.3, "opposite_directions"),  # ceiling impact, ceiling rising
        (6, "t", 3 * T + 0.01 + 0.3 * T, "impact_phase"),  # far from the beam's peak velocity
        (7, "duration", 0.15 * T, "no_sticking"),  # a contact longer than gamma T
    ],
)
def test_each_criterion_fails_on_its_own(row, column, value, criterion):
    table, zc = optimal_sequence()
    table.loc[row, column] = value
    result = check_impacts(table, zc, T, 0.0, 10 * T)
    assert not result.met
    assert result.failed == [criterion]
    assert (~result.periods[criterion]).sum() == 1


def test_a_period_without_impacts_fails_eq_4():
    table, zc = optimal_sequence()
    table = table.drop(index=[8, 9]).reset_index(drop=True)
    result = check_impacts(table, zc, T, 0.0, 10 * T)
    assert result.failed == ["impact_every_period"]
    assert result.periods.impacts.tolist()[4] == 0


def test_impact_just_before_a_zero_crossing_is_in_phase():
    table, zc = optimal_sequence()
    table.loc[2, "t"] = 1 * T - 0.04 * T  # within 0.05 T before the crossing
    assert check_impacts(table, zc, T, 0.0, 10 * T).met
    table.loc[2, "t"] = 1 * T - 0.06 * T
    assert check_impacts(table, zc, T, 0.0, 10 * T).failed == ["impact_phase"]


def test_a_contact_still_open_at_the_end_counts_as_sticking():
    table, zc = optimal_sequence()
    table.loc[len(table) - 1, "duration"] = np.nan  # onset at 9.5 T + 0.01, touching until 10 T
    assert check_impacts(table, zc, T, 0.0, 10 * T).failed == ["no_sticking"]


def test_criteria_names_are_the_paper_equations():
    assert list(CRITERIA) == ["opposite_directions", "impact_phase", "impact_every_period", "no_sticking"]


@pytest.mark.parametrize("key", ["gamma", "phase_before", "phase_after"])
def test_bad_windows(key):
    table, zc = optimal_sequence()
    with pytest.raises(ValueError, match=key):
        check_impacts(table, zc, T, 0.0, T, **{key: -0.1})
