"""Numbers that must refer to the run are checked against it: the API refuses them in one
line instead of returning values the run never held."""

import numpy as np
import pandas as pd
import pytest

import atpid
from atpid.decision.objective import mean_amplitude, steady_amplitude


@pytest.fixture(scope="module")
def run():
    return atpid.simulate(atpid.Plant(grain_mass=0.2), 0.02, 0.39, 2.0)


def test_the_dense_output_answers_inside_the_run_and_refuses_outside(run):
    inside = run.at([run.t0, 0.5 * run.t_end, run.t_end])
    assert np.isfinite(inside).all() and abs(inside[:, 0]).max() < 0.5
    for t in (run.t_end + 1.0, 1e9, run.t0 - 0.1, float("nan")):
        with pytest.raises(ValueError, match="outside the run"):
            run.at([t])
    # asked for: the last interval's motion continued, a cubic or (here, in flight) the grain's
    # parabola through the floor, which is why it is refused
    far = run.at([1e9], extrapolate=True)
    assert np.abs(far).max() > 1e6


@pytest.mark.parametrize("periods", [-1, 0, float("nan"), "2"])
def test_a_response_over_no_periods_is_refused(run, periods):
    with pytest.raises(ValueError, match="periods="):
        steady_amplitude(run, periods=periods)


@pytest.mark.parametrize("periods", [0, -3, 2.5, True])
def test_a_mean_over_no_whole_periods_is_refused(run, periods):
    with pytest.raises(ValueError, match="periods="):
        mean_amplitude(run, periods)


def test_a_sample_rate_is_sized_against_memory_before_any_work():
    with pytest.raises(ValueError, match="sample_rate=1000000000.0: 2e\\+10 samples"):
        atpid.simulate(atpid.Plant(), 0.02, 0.39, 20.0, sample_rate=1e9)
    with pytest.raises(ValueError, match="sample_rate=-5"):
        atpid.simulate(atpid.Plant(), 0.02, 0.39, 1.0, sample_rate=-5)


def test_a_schedule_change_after_the_run_is_refused():
    """A change the run never reaches (its segment amplitudes came out as 1e20 m) is refused
    when the settings are made, for the API and the command line alike."""
    with pytest.raises(ValueError, match="control.schedule time 8.0: at or after the run's end control.duration=5.0 s"):
        atpid.ControlSettings(duration=5.0, schedule=[[0.0, 0.01], [8.0, 0.03]])
    assert atpid.ControlSettings(duration=9.0, schedule=[[0.0, 0.01], [8.0, 0.03]]).schedule[1] == [8.0, 0.03]


def test_a_map_with_a_zero_height_trains_no_predictor():
    grid = [(a, m, g) for a in (0.01, 0.02, 0.04) for m in (0.1, 0.2) for g in (0.0, 9.81)]
    table = pd.DataFrame(grid, columns=["amplitude", "grain_mass", "gravity"]).assign(status="ok")
    table["h_opt"] = 10 * table.amplitude
    table.loc[3, "h_opt"] = 0.0
    with pytest.raises(ValueError, match="h_opt=0.0 at amplitude=.*a container height must be > 0 m"):
        atpid.HeightPredictor.fit(table, atpid.Plant())


@pytest.mark.parametrize("frequency", [1e-300, 1e-160])
def test_a_frequency_too_low_for_the_height_prediction_is_refused(frequency):
    """Eq. (15)'s fall over a half period overflows: one ValueError naming the frequency."""
    with pytest.raises(ValueError, match=f"frequency={frequency!r}: a half period of"):
        atpid.predict_height(atpid.Plant(), 0.02, frequency)
    # a low frequency Eq. (15) can take: the grain falls back first, the height clamps to 2r
    plant = atpid.Plant()
    assert atpid.predict_height(plant, 0.02, 0.1) == plant.closed_height


def test_a_run_of_one_knot_answers_at_its_instant_and_refuses_elsewhere(run):
    import dataclasses

    one = dataclasses.replace(
        run, knots_t=run.knots_t[:1], knots_y=run.knots_y[:1], knots_f=run.knots_f[:1], knots_mode=run.knots_mode[:1]
    )
    np.testing.assert_array_equal(one.at([run.t0]), run.knots_y[:1])
    with pytest.raises(ValueError, match="outside the run"):
        one.at([run.t0 + 1.0])
