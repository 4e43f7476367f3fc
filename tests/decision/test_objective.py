"""The response measures on runs whose answer is known: the closed damper's linear steady state
(a pure sinusoid at the excitation frequency) and refusals of periods that do not fit."""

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


@pytest.mark.parametrize("periods", [0, -1, 1e6])
def test_periods_that_do_not_fit_the_run_are_refused(closed_run, periods):
    with pytest.raises(ValueError, match="periods="):
        steady_amplitude(closed_run[1], periods)
