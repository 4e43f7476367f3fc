"""The response measures on runs whose answer is known: the closed damper's linear steady state
(a pure sinusoid at the excitation frequency) and refusals of periods that do not fit."""

import numpy as np
import pytest

import atpid
from atpid.decision.objective import amplitude_envelope, mean_amplitude, steady_amplitude


@pytest.fixture(scope="module")
def closed_run():
    plant = atpid.Plant(grain_mass=0.1)
    return plant, atpid.simulate(plant, 0.02, plant.closed_height, 40.0)


def test_the_closed_dampers_steady_state_is_its_linear_amplitude(closed_run):
    plant, run = closed_run
    linear = atpid.closed_amplitude(plant, 0.02)
    assert steady_amplitude(run) == pytest.approx(linear, rel=1e-3)
    mean, error = mean_amplitude(run, 10)
    assert mean == pytest.approx(linear, rel=1e-3) and error < 1e-3 * mean  # periodic: no spread


def test_the_envelope_grows_towards_the_steady_amplitude(closed_run):
    plant, run = closed_run
    env = amplitude_envelope(run)
    assert env.response_amplitude.iloc[0] < env.response_amplitude.iloc[-1]
    assert env.response_amplitude.iloc[-1] == pytest.approx(atpid.closed_amplitude(plant, 0.02), rel=2e-3)


@pytest.mark.parametrize(("mu", "amplitude", "height"), [(0.1, 0.02, 0.39), (0.3, 0.09, 0.25), (0.05, 0.005, 0.1)])
def test_the_envelope_is_each_periods_spread_of_turning_points(mu, amplitude, height):
    """Per whole period from the run's start: half the spread of the turning points inside
    it, at the period's end; periods with fewer than two turning points left out."""
    run = atpid.simulate(atpid.Plant(grain_mass=mu), amplitude, height, 4.0)
    env = amplitude_envelope(run)
    tr, xr = run.beam_extrema()
    expected = []
    for k in range(int((run.t_end - run.t0) / run.period + 1e-9)):
        start = run.t0 + k * run.period
        inside = xr[(tr >= start) & (tr < start + run.period)]
        if len(inside) >= 2:
            expected.append((start + run.period, 0.5 * (inside.max() - inside.min())))
    np.testing.assert_allclose(env[["t", "response_amplitude"]].to_numpy(), expected, rtol=0, atol=1e-15)
    # a run shorter than a period has no envelope, but its columns are still numbers
    short = amplitude_envelope(atpid.simulate(atpid.Plant(grain_mass=mu), amplitude, height, 0.1))
    assert short.empty and all(dtype == np.float64 for dtype in short.dtypes)


@pytest.mark.parametrize("periods", [0, -1, 1e6])
def test_periods_that_do_not_fit_the_run_are_refused(closed_run, periods):
    with pytest.raises(ValueError, match="periods="):
        steady_amplitude(closed_run[1], periods)


@pytest.mark.parametrize(("mu", "amplitude", "height"), [(0.1, 0.02, 0.158), (0.3, 0.09, 0.25), (0.05, 0.005, 0.1)])
def test_each_periods_amplitude_is_half_the_spread_of_its_turning_points_and_edges(mu, amplitude, height):
    """mean_amplitude's per-period value, from its definition: the beam's turning points
    inside the period (found on the whole run) and x_s at the period's two edges."""
    import numpy as np

    run = atpid.simulate(atpid.Plant(grain_mass=mu), amplitude, height, 6.0)
    periods = 20
    edges = run.t_end - run.period * np.arange(periods, -1, -1)
    tr, xr = run.beam_extrema()  # every turning point of the run
    ends = run.at(edges)[:, 0]
    window = []
    for k in range(periods):
        inside = xr[(tr >= edges[k]) & (tr < edges[k + 1])]
        values = np.r_[inside, ends[k], ends[k + 1]]
        window.append(0.5 * (values.max() - values.min()))
    mean, error = mean_amplitude(run, periods)
    assert mean == pytest.approx(np.mean(window), rel=1e-12)
    assert error == pytest.approx(np.std(window, ddof=1) / np.sqrt(periods), rel=1e-9, abs=1e-15)


def test_the_turning_points_of_a_window_are_the_runs_within_it():
    import numpy as np

    run = atpid.simulate(atpid.Plant(grain_mass=0.1), 0.02, 0.158, 4.0)
    t_all, x_all = run.beam_extrema()
    t_from, t_to = 1.234, 3.21
    t, x = run.beam_extrema(t_from, t_to)
    # a root is searched between knots that both lie in the window: the ones near its ends may be left out
    keep = (t_all >= t_from) & (t_all <= t_to)
    assert set(t) <= set(t_all[keep]) and len(t) >= keep.sum() - 2 and len(t) > 10
    np.testing.assert_array_equal(x, x_all[np.isin(t_all, t)])
