"""A grain resting on the floor or pressed against a still ceiling (``sim.rest=true``, the
default): the beam and grain in the locked damper's closed form, the overlap slaved to its
quasi-static value, against the full contact model at a tight tolerance (a Dormand-Prince
reference at rtol 1e-11, which integrates every overlap)."""

import numpy as np
import pytest

import atpid
from atpid.decision.objective import steady_amplitude
from atpid.model import _kernel as K

REFERENCE = atpid.SolverSettings(method="dp5", rtol=1e-11, atol=1e-14)
TIGHT = atpid.SolverSettings(rtol=1e-9, atol=1e-12, rest=True)
# (mu, A, h): the grain rests on the floor for about half of each period in all four, and is
# pressed against the ceiling for much of the rest; the last near the heavy case's h_pred
RESTING = [(0.1, 0.02, 0.03), (0.3, 0.09, 0.05), (0.1, 0.005, 0.02), (0.3, 0.09, 0.25)]
WALLS = {"floor": K.FLOOR, "ceiling": K.CEILING}


def _has(run, bits):
    """Which knots' modes have all of ``bits``."""
    return (run.knots_mode & bits) == bits


def _time_in(run, bits):
    """Simulated time in knots whose mode has ``bits``."""
    return float(np.diff(run.knots_t)[_has(run, bits)[:-1]].sum())


@pytest.fixture(scope="module", params=RESTING, ids=lambda c: "mu={}-A={}-h={}".format(*c))
def resting(request):
    mu, amplitude, height = request.param
    plant = atpid.Plant(grain_mass=mu)
    ref = atpid.simulate(plant, amplitude, height, 2.0, solver=REFERENCE)
    return plant, amplitude, height, ref, atpid.simulate(plant, amplitude, height, 2.0, solver=TIGHT)


def test_a_rest_follows_the_full_contact_model(resting):
    """The issue's fidelity bounds: positions within 1e-6 m, the same impacts within 1e-7 s,
    the steady amplitude within 0.05 %; and the rest is most of the contact, on either wall."""
    plant, amplitude, height, ref, run = resting
    t = np.linspace(0.0, 2.0, 20001)
    assert np.abs(run.at(t)[:, [0, 2]] - ref.at(t)[:, [0, 2]]).max() < 1e-6
    assert len(run.impact_times) == len(ref.impact_times) > 10
    assert np.abs(run.impact_times - ref.impact_times).max() < 1e-7
    assert steady_amplitude(run) == pytest.approx(steady_amplitude(ref), rel=5e-4)
    for bit in WALLS.values():
        assert _time_in(run, bit | K.REST) > 0.5 * _time_in(ref, bit)


def _overlap(y, wall, plant, height):
    """A still wall's overlap and its rate, Eqs. 33-35: (x_s - x_g) on the floor,
    (x_g + 2r - x_s - h) on the ceiling."""
    if wall == "floor":
        return y[:, 0] - y[:, 2], y[:, 1] - y[:, 3]
    return y[:, 2] + plant.closed_height - y[:, 0] - height, y[:, 3] - y[:, 1]


def _hertz(plant, overlap, rate):
    """The contact force, Hertz with damping, Eqs. 28-29 (N)."""
    return plant.contact_stiffness * overlap**1.5 + plant.contact_damping * rate * overlap**0.25


@pytest.mark.parametrize("wall", WALLS)
def test_the_slaved_overlap_and_its_force_are_the_full_models(resting, wall):
    """At each knot of a rest the overlap and the contact force are the reference's: to the 2 %
    a rest begins at (the fast motion it leaves out has died out to that), and at most knots to
    1e-5, the slaved overlap being the quasi-static one to second order in the force's pace
    over the contact's frequency. The force is the grain's share m_g / M of the beam spring and
    damper's force (the two move as one), pushing the grain up on the floor and down from the
    ceiling, less the inertia of the overlap's own motion: 1e-4 of it at most knots."""
    plant, amplitude, height, ref, run = resting
    at_rest = _has(run, WALLS[wall] | K.REST)
    t, y = run.knots_t[at_rest], run.knots_y[at_rest]
    assert len(t) > 20
    overlap, rate = _overlap(y, wall, plant, height)
    overlap_ref, rate_ref = _overlap(ref.at(t), wall, plant, height)
    force, force_ref = _hertz(plant, overlap, rate), _hertz(plant, overlap_ref, rate_ref)
    for error in (overlap / overlap_ref - 1, force / force_ref - 1):
        assert np.abs(error).max() < K.REST_SCALE * 1.25 and np.median(np.abs(error)) < 1e-5
    w = 2 * np.pi * run.frequency
    u, du = amplitude * np.sin(w * t), amplitude * w * np.cos(w * t)
    spring = plant.stiffness * (u - y[:, 0]) - plant.damping * (y[:, 1] - du)
    share = (1 if wall == "floor" else -1) * plant.grain_kg / plant.total_mass * spring
    assert np.median(np.abs(force / share - 1)) < 1e-4
    np.testing.assert_allclose(force, share, rtol=2 * K.REST_SCALE)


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
    assert not _has(run, K.REST)[moving].any()
    assert _has(run, K.REST).any()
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
        assert _has(part, K.REST).any()
        times.append(part.impact_times)
        state, t0 = part.final_state, part.t_end
    np.testing.assert_allclose(np.concatenate(times), whole.impact_times, rtol=0, atol=1e-7)


def test_a_rest_setting_that_is_not_a_bool_is_refused_by_name():
    with pytest.raises(ValueError, match="sim.rest=1: must be true or false"):
        atpid.SolverSettings(rest=1)
