"""A grain resting on the floor (``sim.rest=true``, the default): the beam and grain in the locked damper's
closed form, the overlap slaved to its quasi-static value, against the full contact model at a
tight tolerance (a Dormand-Prince reference at rtol 1e-11, which integrates every overlap)."""

import numpy as np
import pytest

import atpid
from atpid.decision.objective import steady_amplitude
from atpid.model import _kernel as K

REFERENCE = atpid.SolverSettings(method="dp5", rtol=1e-11, atol=1e-14)
TIGHT = atpid.SolverSettings(rtol=1e-9, atol=1e-12, rest=True)
# (mu, A, h): the grain rests on the floor for about half of each period in all three
RESTING = [(0.1, 0.02, 0.03), (0.3, 0.09, 0.05), (0.1, 0.005, 0.02)]


def _time_in(run, bits, without=0):
    """Simulated time in knots whose mode has ``bits`` and none of ``without``."""
    mode = run.knots_mode[:-1]
    inside = ((mode & bits) == bits) & ((mode & without) == 0)
    return float(np.diff(run.knots_t)[inside].sum())


@pytest.fixture(scope="module", params=RESTING, ids=lambda c: "mu={}-A={}-h={}".format(*c))
def resting(request):
    mu, amplitude, height = request.param
    plant = atpid.Plant(grain_mass=mu)
    ref = atpid.simulate(plant, amplitude, height, 2.0, solver=REFERENCE)
    return plant, amplitude, height, ref, atpid.simulate(plant, amplitude, height, 2.0, solver=TIGHT)


def test_a_rest_follows_the_full_contact_model(resting):
    """The issue's fidelity bounds: positions within 1e-6 m, the same impacts within 1e-7 s,
    the steady amplitude within 0.05 %; and the rest is most of the floor contact."""
    plant, amplitude, height, ref, run = resting
    t = np.linspace(0.0, 2.0, 20001)
    assert np.abs(run.at(t)[:, [0, 2]] - ref.at(t)[:, [0, 2]]).max() < 1e-6
    assert len(run.impact_times) == len(ref.impact_times) > 10
    assert np.abs(run.impact_times - ref.impact_times).max() < 1e-7
    assert steady_amplitude(run) == pytest.approx(steady_amplitude(ref), rel=5e-4)
    resting_time = _time_in(run, K.FLOOR | K.REST)
    assert resting_time > 0.5 * _time_in(ref, K.FLOOR)


def test_the_slaved_overlap_is_the_full_models_and_carries_the_grains_share(resting):
    """At each knot of a rest the overlap is the reference's: to the 2 % a rest begins at (the
    fast motion it leaves out has died out to that), to 0.1 % at most knots. Its Hertz force
    with damping, Eqs. 28-29, is the grain's share m_g / M of the beam spring and damper's force
    (the two move as one)."""
    plant, amplitude, height, ref, run = resting
    at_rest = (run.knots_mode & K.REST) > 0
    t, y = run.knots_t[at_rest], run.knots_y[at_rest]
    overlap = y[:, 0] - y[:, 2]
    y_ref = ref.at(t)
    error = np.abs(overlap / (y_ref[:, 0] - y_ref[:, 2]) - 1)
    assert error.max() < K.REST_SCALE * 1.25 and np.median(error) < 1e-3
    w = 2 * np.pi * run.frequency
    u, du = amplitude * np.sin(w * t), amplitude * w * np.cos(w * t)
    spring = plant.stiffness * (u - y[:, 0]) - plant.damping * (y[:, 1] - du)
    rate = y[:, 1] - y[:, 3]
    hertz = plant.contact_stiffness * overlap**1.5 + plant.contact_damping * rate * overlap**0.25
    np.testing.assert_allclose(hertz, plant.grain_kg / plant.total_mass * spring, rtol=2e-2)


def test_a_rest_keeps_the_energy_balance_and_takes_fewer_knots():
    """At the default tolerance: the balance as closed as without rests, in fewer knots."""
    plant = atpid.Plant(grain_mass=0.1)
    runs = {
        rest: atpid.simulate(plant, 0.02, 0.03, 3.0, solver=atpid.SolverSettings(rest=rest)) for rest in (False, True)
    }
    assert abs(runs[True].energy_residual) < 1e-6
    assert abs(runs[True].energy_residual) < 2 * abs(runs[False].energy_residual) + 1e-8
    assert len(runs[True].knots_t) < 0.8 * len(runs[False].knots_t)
    assert len(runs[True].impact_times) == len(runs[False].impact_times)


def test_a_moving_ceiling_ends_a_rest():
    """No knot of a ceiling move is a rest's, and the run stays with the reference."""
    plant = atpid.Plant(grain_mass=0.1)
    schedule = atpid.HeightSchedule(0.03, moves=((0.6, 0.05, 0.2),))
    ref = atpid.simulate(plant, 0.02, schedule, 1.2, solver=REFERENCE)
    run = atpid.simulate(plant, 0.02, schedule, 1.2, solver=TIGHT)
    moving = (run.knots_t > 0.6) & (run.knots_t < 0.8)
    assert not ((run.knots_mode[moving] & K.REST) > 0).any()
    assert ((run.knots_mode & K.REST) > 0).any()
    t = np.linspace(0.0, 1.2, 12001)
    assert np.abs(run.at(t)[:, [0, 2]] - ref.at(t)[:, [0, 2]]).max() < 1e-6
    assert abs(run.energy_residual) < 1e-6 and run.energy["motor_work"] != 0.0


def test_chained_runs_with_rests_meet_the_same_impacts():
    """A rest begins again after a chain's cut (a step of the full model first)."""
    plant = atpid.Plant(grain_mass=0.3)
    whole = atpid.simulate(plant, 0.09, 0.05, 2.0, solver=TIGHT)
    state, t0, times = None, 0.0, []
    for t_end in (0.5, 1.0, 1.5, 2.0):
        part = atpid.simulate(plant, 0.09, 0.05, t_end, state=state, t0=t0, solver=TIGHT)
        assert ((part.knots_mode & K.REST) > 0).any()
        times.append(part.impact_times)
        state, t0 = part.final_state, part.t_end
    np.testing.assert_allclose(np.concatenate(times), whole.impact_times, rtol=0, atol=1e-7)


def test_a_rest_setting_that_is_not_a_bool_is_refused_by_name():
    with pytest.raises(ValueError, match="sim.rest=1: must be true or false"):
        atpid.SolverSettings(rest=1)
