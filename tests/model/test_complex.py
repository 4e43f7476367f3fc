import math

import numpy as np
import pytest

import atpid
from atpid.decision.objective import steady_amplitude
from atpid.model import _kernel as K
from atpid.model import reference

CASE_1 = dict(amplitude=0.02, height=0.3922)


def fixed_floor_plant(**kw):
    """A grain of the paper's mass on a (practically) immovable floor, no gravity."""
    beam_mass = 1e5
    grain_kg = 0.0362
    return atpid.Plant(
        beam_mass=beam_mass,
        grain_mass=grain_kg / (beam_mass + grain_kg),
        stiffness=1e9,
        damping=0.0,
        gravity=0.0,
        **kw,
    )


def single_impact(plant, speed, solver=None):
    state = [0.0, 0.0, 1e-4, -speed]  # grain 0.1 mm above the floor, falling
    tr = atpid.simulate(plant, 0.0, 1.0, 1e-4 / speed + 5e-3, state=state, solver=solver)
    assert len(tr.impacts) == 1
    return tr.impacts.iloc[0]


def test_closed_damper_is_the_linear_resonance_of_both_masses(paper_plant):
    tr = atpid.simulate(paper_plant, 0.02, paper_plant.closed_height, 14.0)
    k, c, w = paper_plant.stiffness, paper_plant.damping, 2 * math.pi * paper_plant.resonance_hz
    mass = paper_plant.beam_mass + paper_plant.grain_kg
    analytic = 0.02 * abs(complex(k, c * w) / complex(k - mass * w * w, c * w))
    assert steady_amplitude(tr) == pytest.approx(analytic, rel=0.01)
    assert steady_amplitude(tr) == pytest.approx(0.44, abs=0.01)
    assert len(tr.impacts) == 0  # the grain is locked
    np.testing.assert_allclose(tr.x_g, tr.x_s)


def test_grain_out_of_reach_leaves_the_beam_alone():
    plant = atpid.Plant(gravity=0.0)
    tr = atpid.simulate(plant, 0.02, 4.0, 12.0, state=[0.0, 0.0, 2.0, 0.0])
    assert len(tr.impacts) == 0
    assert steady_amplitude(tr) == pytest.approx(atpid.simplified_amplitude(plant, 0.02), rel=0.005)
    np.testing.assert_allclose(tr.x_g, 2.0)


def test_restitution_does_not_depend_on_speed():
    plant = fixed_floor_plant()
    e = [single_impact(plant, v).restitution for v in (0.3, 1.0, 3.0)]
    assert max(e) / min(e) - 1 < 0.01
    assert e[0] == pytest.approx(0.16, abs=0.01)  # strongly inelastic with the paper's damping


def test_lightly_damped_contact_and_undamped_hertz_time():
    plant = fixed_floor_plant(contact_damping_factor=0.0)
    speed = 1.0
    impact = single_impact(plant, speed, atpid.SolverSettings(rtol=1e-9, atol=1e-14))
    m_red = plant.beam_mass * plant.grain_kg / (plant.beam_mass + plant.grain_kg)
    hertz = 2.868 * (m_red**2 / (plant.grain_radius * plant.effective_youngs**2 * speed)) ** 0.2
    assert impact.duration == pytest.approx(hertz, rel=0.02)
    assert impact.restitution == pytest.approx(1.0, abs=1e-4)  # no damping, no loss
    lightly = single_impact(fixed_floor_plant(contact_damping_factor=0.3), speed).restitution
    assert 0.6 < lightly < 0.8


def test_energy_balance_closes_and_converges(paper_plant):
    residuals = []
    for rtol in (1e-6, 1e-8):
        tr = atpid.simulate(paper_plant, **CASE_1, t_end=5.0, solver=atpid.SolverSettings(rtol=rtol, atol=rtol * 1e-3))
        e = tr.energy
        assert e["contact_loss"] > 0.5 * e["base_work"]  # the impacts do most of the damping
        residuals.append(abs(tr.energy_residual))
    assert residuals[1] < 1e-6
    assert residuals[1] < residuals[0] / 10  # it is integration error, not a missing term


def test_agrees_with_scipy_dop853_with_located_contacts(paper_plant, tight):
    t_ref, y_ref, onsets = reference.solve_scipy(
        paper_plant, 0.02, 0.3922, 1.0, method="DOP853", rtol=1e-10, atol=1e-12, events=True
    )
    tr = atpid.simulate(paper_plant, **CASE_1, t_end=1.0, solver=tight)
    assert len(onsets) == len(tr.impacts) >= 5
    np.testing.assert_allclose(tr.impact_times, onsets, atol=1e-5)
    y = tr.at(t_ref)
    np.testing.assert_allclose(y[:, 0], y_ref[:, 0], atol=1e-5, err_msg="beam position")
    np.testing.assert_allclose(y[:, 2], y_ref[:, 2], atol=1e-5, err_msg="grain position")


def test_chained_runs_equal_one_run(paper_plant, tight):
    whole = atpid.simulate(paper_plant, **CASE_1, t_end=5.0, solver=tight)
    first = atpid.simulate(paper_plant, **CASE_1, t_end=2.5, solver=tight)
    second = atpid.simulate(paper_plant, **CASE_1, t_end=5.0, state=first.final_state, t0=2.5, solver=tight)
    chained = np.concatenate([first.impact_times, second.impact_times])
    assert len(chained) == len(whole.impact_times)
    np.testing.assert_allclose(chained, whole.impact_times, atol=1e-6)
    np.testing.assert_allclose(second.final_state[[0, 2]], whole.final_state[[0, 2]], atol=1e-6)


def test_ceiling_ramp_follows_eqs_36_to_38():
    schedule = atpid.HeightSchedule(0.2).then(1.0, 0.5, 0.3)
    t = np.array([0.0, 0.99, 1.0, 1.15, 1.3, 2.0])
    psi = np.clip((t - 1.0) / 0.3, 0, 1)
    np.testing.assert_allclose(schedule.at(t), 0.2 + (0.5 - 0.2) * psi)
    np.testing.assert_allclose(schedule.rate(t), np.where((t >= 1.0) & (t < 1.3), 1.0, 0.0))
    plant = atpid.Plant()
    tr = atpid.simulate(plant, 0.02, schedule, 2.0, sample_rate=1000.0)
    np.testing.assert_allclose(tr.h, schedule.at(tr.t))


def test_moving_ceiling_enters_the_overlap_rate():
    """A ceiling driven down at speed c onto a grain at rest: approach speed c, and the
    grain leaves at (1 + e) c, as from a wall of infinite mass (the beam is immovable)."""
    plant = fixed_floor_plant()
    e = single_impact(plant, 1.0).restitution
    speed, h0 = 0.5, 0.2
    schedule = atpid.HeightSchedule(h0).then(0.0, h0 - 0.1, 0.1 / speed)
    # grain resting mid-way with its top 1 mm below the ceiling
    state = [0.0, 0.0, h0 - plant.closed_height - 1e-3, 0.0]
    tr = atpid.simulate(plant, 0.0, schedule, 0.01, state=state, solver=atpid.SolverSettings(rtol=1e-9))
    impact = tr.impacts.iloc[0]
    assert impact.wall == "ceiling"
    assert impact.t == pytest.approx(1e-3 / speed, rel=1e-6)
    assert impact.approach_speed == pytest.approx(speed, rel=1e-9)
    assert tr.final_state[3] == pytest.approx(-(1 + e) * speed, rel=1e-3)
    # the motor's work is what the grain gained plus what the contact dissipated
    assert tr.energy["motor_work"] > 0
    assert abs(tr.energy_residual) < 1e-6


def test_case_1_damps_the_beam(paper_plant):
    closed = atpid.closed_amplitude(paper_plant, 0.02)
    tr = atpid.simulate(paper_plant, **CASE_1, t_end=5.0)
    assert tr.ok
    assert steady_amplitude(tr) < 0.5 * closed  # the paper: about 80 % less near this height
    impacts = tr.impacts
    assert set(impacts.wall) == {"floor", "ceiling"}
    assert (impacts.approach_speed > 0).all()
    assert (impacts.duration.dropna() < 0.1 / paper_plant.resonance_hz).all()  # short contacts


def test_steady_amplitude_is_taken_on_the_continuous_solution(paper_plant):
    tr = atpid.simulate(paper_plant, **CASE_1, t_end=5.0)
    window = 2 / paper_plant.resonance_hz
    fine = tr.at(np.linspace(5.0 - window, 5.0, 200_001))[:, 0]
    assert steady_amplitude(tr) == pytest.approx((fine.max() - fine.min()) / 2, rel=1e-6)


def test_resampling_and_frame(paper_plant):
    tr = atpid.simulate(paper_plant, **CASE_1, t_end=1.0, sample_rate=500.0)
    assert len(tr.t) == 501
    np.testing.assert_allclose(np.diff(tr.t), 1 / 500.0)
    frame = tr.to_frame()
    assert list(frame.columns[:5]) == ["t", "x_s", "v_s", "x_g", "v_g"]
    np.testing.assert_allclose(frame.ceiling, frame.x_s + 0.3922)


def test_step_limit_is_reported_not_raised(paper_plant):
    """600 steps could cover 5 s at the 0.01 s maximum step, but the impacts need ~1900."""
    tr = atpid.simulate(paper_plant, **CASE_1, t_end=5.0, solver=atpid.SolverSettings(max_steps=600))
    assert tr.status is atpid.Status.STEP_LIMIT
    assert tr.status.value == "step limit reached"
    assert tr.t_end < 5.0


@pytest.mark.parametrize(
    "kwargs, key",
    [
        (
            dict(t_end=5.0, solver=atpid.SolverSettings(max_steps=100)),
            "sim.max_steps=100 with sim.max_step=0.01 s: a 5 s run",
        ),
        (dict(t_end=0.0), "t_end"),
        (dict(t_end=-1.0), "t_end"),
        (dict(height=0.01), "height"),
        (dict(height=float("nan")), "height"),
        (dict(height=6.0), "height"),
        (dict(state=[0.0, float("nan"), 0.0, 0.0]), "state"),
        (dict(state=[0.0, 0.0]), "state"),
        (dict(amplitude=-0.02), "amplitude"),
        (dict(frequency=0.0), "frequency"),
    ],
)
def test_bad_arguments(paper_plant, kwargs, key):
    args = dict(amplitude=0.02, height=0.3, t_end=1.0) | kwargs
    with pytest.raises(ValueError, match=key):
        atpid.simulate(paper_plant, **args)


def test_bad_solver_settings():
    with pytest.raises(ValueError, match="sim.rtol"):
        atpid.SolverSettings(rtol=0.0)
    with pytest.raises(ValueError, match="sim.max_steps"):
        atpid.SolverSettings(max_steps=0)


def test_schedule_window_keeps_h_of_t():
    schedule = atpid.HeightSchedule(0.2).then(1.0, 0.5, 0.3).then(2.0, 0.1, 0.3).then(3.0, 0.4, 0.3)
    t = np.linspace(0, 4, 4001)
    for t0 in (0.5, 1.1, 1.3, 2.15, 3.5):
        window = schedule.window(t0)
        later = t[t >= t0]
        np.testing.assert_allclose(window.at(later), schedule.at(later), atol=1e-12)
        assert all(t1 + d > t0 for t1, _, d in window.moves)  # only moves still to come
    # after the last move: the ceiling held where it ended, one schedule for every later tick
    settled = schedule.window(3.3)
    assert settled.moves == () and settled.initial == 0.4
    assert schedule.window(3.9) is settled


@pytest.mark.parametrize("method", ["flight", "dp5"])
def test_the_dense_output_in_contact_is_the_cubic_hermite_of_the_knots(paper_plant, method):
    """Between knots in contact, and everywhere under dp5, the dense output is the cubic of the
    knots' values and slopes (in flight under method flight it is the closed form:
    tests/model/test_flight.py)."""
    run = atpid.simulate(paper_plant, **CASE_1, t_end=1.0, solver=atpid.SolverSettings(method=method))
    t, y, f, mode = run.knots_t, run.knots_y, run.knots_f, run.knots_mode
    step = np.diff(t) > 0
    linear = (mode[:-1] == 0) | (mode[:-1] == K.LOCKED)
    i = np.flatnonzero(step & ~linear) if method == "flight" else np.flatnonzero(step)
    assert len(i) > 100
    assert len(np.flatnonzero(step)) < len(t) - 1  # and the contacts' switches, knots repeated at one instant
    # at each knot the state stored there; where a knot repeats, the state after the switch (in
    # flight the closed form from the knot, to the rounding of its forced part)
    last = np.r_[t[1:] != t[:-1], True]
    np.testing.assert_allclose(run.at(t[last]), y[last], rtol=1e-13, atol=1e-16)
    # halfway: (y0 + y1) / 2 + dt (f0 - f1) / 8, the cubic with the knots' values and slopes,
    # up to the rounding of the halfway instant (a few ulps of t, times the slope)
    dt = (t[i + 1] - t[i])[:, None]
    half = 0.5 * (y[i] + y[i + 1]) + dt * (f[i] - f[i + 1]) / 8
    rounding = 4 * np.finfo(float).eps * t[i + 1, None] * np.maximum(abs(f[i]), abs(f[i + 1]))
    assert np.all(abs(run.at(0.5 * (t[i] + t[i + 1])) - half) <= 1e-13 * abs(half) + rounding + 1e-18)
    # a 2-d array of times keeps its shape
    assert run.at(t[:6].reshape(2, 3)).shape == (2, 3, 4)


@pytest.mark.parametrize("speed", [0.1, 1.0, 3.0])
def test_a_contact_never_pulls_and_its_rebound_converges(paper_plant, speed):
    """The contact clock steps the force's continuation past its zero (``PULL``) and re-takes
    the step up to the zero: no stored state of the contact feels a pull (the grain's
    acceleration is never below -g), and the rebound converges with the tolerance."""
    x0 = paper_plant.beam_equilibrium
    drop = np.array([x0, 0.0, x0 + 1e-4, -speed])
    t_end = 1e-4 / speed + 5e-3
    runs = [
        atpid.simulate(paper_plant, 0.0, 1.0, t_end, state=drop, solver=atpid.SolverSettings(rtol=r, atol=r * 1e-3))
        for r in (1e-5, 1e-9)
    ]
    for run in runs:
        touching = (run.knots_mode & K.FLOOR) > 0
        assert touching.any()
        assert (run.knots_f[touching, 3] >= -paper_plant.gravity * (1 + 1e-9)).all()
    coarse, fine = (r.impacts.iloc[0] for r in runs)
    assert coarse.separation_speed == pytest.approx(fine.separation_speed, rel=1e-5)
    assert coarse.duration == pytest.approx(fine.duration, rel=1e-5)


def test_a_chains_runs_are_simulates_to_the_bit(paper_plant):
    """``Chain`` checks what its runs share once; each run is still ``simulate``'s, whatever
    the start, the amplitude or the ceiling's schedule."""
    from atpid.model.complex import Chain

    chain = Chain(paper_plant)
    moving = atpid.HeightSchedule(0.3).then(0.2, 0.15, 0.3)
    state = paper_plant.rest_state()
    for t0, t_end, amplitude, height in [(0.0, 0.4, 0.02, moving), (0.4, 0.9, 0.05, 0.15), (0.9, 1.0, 0.02, 0.39)]:
        mine = chain.run(amplitude, height, state, t0, t_end)
        theirs = atpid.simulate(paper_plant, amplitude, height, t_end, state=state, t0=t0)
        for name in ("knots_t", "knots_y", "knots_f", "knots_mode", "impact_records", "final_state"):
            np.testing.assert_array_equal(getattr(mine, name), getattr(theirs, name), err_msg=name)
        assert mine.energy == theirs.energy and mine.status is theirs.status
        state = mine.final_state


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((float("nan"), 0.3, None, 0.0, 1.0), "amplitude=nan"),
        ((0.02, 0.3, None, 0.0, 1.0), None),  # the amplitude checked once: what follows is checked each run
        ((0.02, 0.001, None, 0.0, 1.0), "height=0.001"),
        ((0.02, 0.3, None, 1.0, 1.0), "t_end=1.0"),
        ((0.02, 0.3, (0.0, 0.0, math.nan, 0.0), 0.0, 1.0), "state="),
    ],
)
def test_a_chain_refuses_what_simulate_refuses(paper_plant, args, message):
    """Whatever a chain has checked before, a bad run fails as ``simulate``'s, by the same
    message."""
    from atpid.model.complex import Chain

    chain = Chain(paper_plant)
    chain.run(0.02, 0.3, paper_plant.rest_state(), 0.0, 0.1)  # an amplitude seen before
    amplitude, height, state, t0, t_end = args
    state = paper_plant.rest_state() if state is None else state
    if message is None:
        assert chain.run(amplitude, height, state, t0, t_end).ok
        return
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        chain.run(amplitude, height, state, t0, t_end)
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        atpid.simulate(paper_plant, amplitude, height, t_end, state=state, t0=t0)


def test_a_chain_checks_a_new_schedule_and_says_how_to_chain_a_long_run(paper_plant):
    """A schedule passed again is the one checked before (schedules are frozen); a new one is
    checked; a run too long for memory is refused with ``simulate``'s advice."""
    from atpid.model.complex import Chain

    chain = Chain(paper_plant)
    still = atpid.HeightSchedule(0.3)
    state = chain.run(0.02, still, paper_plant.rest_state(), 0.0, 0.1).final_state
    assert chain.run(0.02, still, state, 0.1, 0.2).ok
    with pytest.raises(ValueError, match="height=0.001"):
        chain.run(0.02, atpid.HeightSchedule(0.3).then(0.2, 0.001, 0.1), state, 0.2, 0.3)
    with pytest.raises(ValueError, match="t_end=1000000.0: .*chain shorter runs with state=run.final_state"):
        chain.run(0.02, still, state, 0.2, 1e6)
