"""The closed-form free flight (``sim.method=flight``) against a tight Dormand-Prince reference
(``sim.method=dp5`` at rtol 1e-11), against analytic motions, and on gaps that touch zero for
far less than a knot spacing."""

import math
import warnings

import numpy as np
import pytest

import atpid
from atpid.control.closed_loop import concatenate
from atpid.decision.objective import steady_amplitude
from atpid.model import reference

CASE_1 = dict(amplitude=0.02, height=0.3922)
REFERENCE = atpid.SolverSettings(method="dp5", rtol=1e-11, atol=1e-14)
TIGHT = atpid.SolverSettings(method="flight", rtol=1e-9, atol=1e-12)


def _agreement(run, ref, t_end):
    """Largest position difference (m) on a fine grid, and of the impact times (s)."""
    t = np.linspace(run.t0, t_end, 20001)
    dx = np.abs(run.at(t)[:, [0, 2]] - ref.at(t)[:, [0, 2]]).max()
    ref_times = ref.impact_times[ref.impact_times <= run.t_end]
    assert len(run.impact_times) == len(ref_times)
    dt = np.abs(run.impact_times - ref_times).max() if len(ref_times) else 0.0
    return dx, dt


@pytest.fixture(scope="module")
def case_1():
    plant = atpid.Plant(grain_mass=0.1)
    return plant, atpid.simulate(plant, **CASE_1, t_end=5.0, solver=REFERENCE)


def test_case_1_follows_the_tight_reference(case_1):
    plant, ref = case_1
    run = atpid.simulate(plant, **CASE_1, t_end=5.0, solver=TIGHT)
    assert len(run.impact_times) == len(ref.impact_times) == 51
    dx, dt = _agreement(run, ref, 5.0)
    assert dx < 1e-6 and dt < 1e-7, (dx, dt)
    assert steady_amplitude(run) == pytest.approx(steady_amplitude(ref), rel=5e-4)


def test_at_the_default_tolerance_flight_is_closer_to_the_reference_than_dp5(case_1):
    """At rtol 1e-5 the contacts set the error: stepped in the contact clock, with the overlap
    resolved to rtol of itself, they put the run within 3 um and 1 us of the reference over
    5 s, where Dormand-Prince through the onset's singularity is 2e-5 m and 1.3e-5 s off."""
    plant, ref = case_1
    errors = {}
    for method in ("flight", "dp5"):
        run = atpid.simulate(plant, **CASE_1, t_end=5.0, solver=atpid.SolverSettings(method=method))
        assert len(run.impact_times) == 51
        errors[method] = _agreement(run, ref, 5.0)
        assert steady_amplitude(run) == pytest.approx(steady_amplitude(ref), rel=5e-4)
    dx, dt = errors["flight"]
    assert dx < 3e-6 and dt < 1e-6, errors
    assert 5 * dx < errors["dp5"][0] and 5 * dt < errors["dp5"][1], errors


def test_a_single_impact_in_the_contact_clock_is_resolved_to_the_tolerance():
    """A grain dropped on the floor of the still beam: its separation speed and contact time
    against the rtol-1e-11 reference, at the default rtol 1e-5."""
    plant = atpid.Plant(grain_mass=0.1)
    x_s = plant.beam_equilibrium
    for speed in (0.3, 3.0):
        state = [x_s, 0.0, x_s + 1e-4, -speed]
        ref = atpid.simulate(plant, 0.0, 1.0, 0.004, state=state, solver=REFERENCE)
        run = atpid.simulate(plant, 0.0, 1.0, 0.004, state=state)
        (impact,), (exact,) = run.impacts.itertuples(), ref.impacts.itertuples()
        assert impact.separation_speed == pytest.approx(exact.separation_speed, rel=1e-5)
        assert impact.duration == pytest.approx(exact.duration, rel=1e-5)
        assert abs(run.energy_residual) < 1e-4


def test_an_undamped_beam_driven_at_its_resonance_is_stepped_by_dormand_prince():
    """No periodic forced response exists (the motion grows like t sin): that mode falls back
    to Dormand-Prince (the locked damper here: the same knots as sim.method=dp5)."""
    plant = atpid.Plant(damping=0.0)
    run = atpid.simulate(plant, 0.01, plant.closed_height, 2.0)
    ref = atpid.simulate(plant, 0.01, plant.closed_height, 2.0, solver=atpid.SolverSettings(method="dp5"))
    np.testing.assert_array_equal(run.knots_y, ref.knots_y)


def test_converges_to_the_reference_as_the_tolerance_tightens(case_1):
    plant, ref = case_1
    errs = [
        _agreement(
            atpid.simulate(plant, **CASE_1, t_end=2.0, solver=atpid.SolverSettings(rtol=r, atol=r * 1e-3)), ref, 2.0
        )[0]
        for r in (1e-6, 1e-8, 1e-10)
    ]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 5e-8, errs


@pytest.mark.parametrize("seed", range(12))
def test_random_states_gravities_and_heights_follow_the_reference(seed):
    rng = np.random.default_rng(seed)
    plant = atpid.Plant(grain_mass=float(rng.uniform(0.05, 0.4)), gravity=float(rng.uniform(0.0, 20.0)))
    height = float(rng.uniform(plant.closed_height + 0.005, 0.3))
    rest = plant.rest_state()
    state = rest + np.array([rng.normal(0, 0.01), rng.normal(0, 0.2), 0.0, 0.0])
    state[2] = state[0] + rng.uniform(0.0, height - plant.closed_height)  # the grain inside the container
    state[3] = rng.normal(0, 1.0)
    amplitude = float(rng.uniform(0.0, 0.05))
    kw = dict(state=state, t_end=1.0)
    ref = atpid.simulate(plant, amplitude, height, solver=REFERENCE, **kw)
    run = atpid.simulate(plant, amplitude, height, solver=TIGHT, **kw)
    assert run.ok and len(run.impact_times) == len(ref.impact_times)
    np.testing.assert_array_equal(run.impact_walls, ref.impact_walls)
    dx, dt = _agreement(run, ref, 1.0)
    assert dx < 1e-6 and dt < 1e-7, (dx, dt)


def _grazing_state(plant, height, overlap):
    """The beam at rest at its own equilibrium (the grain in flight weighs nothing on it) and the
    grain thrown up so that its apex passes the ceiling by ``overlap`` (m): (state, the time the
    gap closes, the time it would open again)."""
    x_s = plant.beam_equilibrium
    ceiling = x_s + height - plant.closed_height  # the grain's lowest point touches the ceiling here
    g = plant.gravity
    x_g = x_s + 0.5 * (height - plant.closed_height)
    v_g = math.sqrt(2 * g * (ceiling + overlap - x_g))
    t_apex = v_g / g
    half = math.sqrt(2 * max(overlap, 0.0) / g)
    return np.array([x_s, 0.0, x_g, v_g]), t_apex - half, t_apex + half


@pytest.mark.parametrize("overlap", [1e-6, 1e-9, 1e-11])
def test_a_graze_far_shorter_than_a_knot_spacing_is_found(overlap):
    """The apex pierces the ceiling by 1 um to 10 pm: a gap below zero for 0.9 ms to 3 us,
    where flight's knots are ~14 ms apart; the contact is found, at the parabola's analytic
    instant."""
    plant = atpid.Plant()
    height = 0.1
    state, t_on, t_off = _grazing_state(plant, height, overlap)
    run = atpid.simulate(plant, 0.0, height, t_on + 0.05, state=state)
    assert t_off - t_on < 1e-3 < np.diff(run.knots_t[run.knots_t < t_on - 0.01]).max()
    assert list(run.impact_walls) == [1]
    assert run.impact_times[0] == pytest.approx(t_on, abs=1e-9 + 1e-13 / math.sqrt(2 * plant.gravity * overlap))


def test_a_grain_just_short_of_the_ceiling_touches_nothing():
    plant = atpid.Plant()
    state, _, _ = _grazing_state(plant, 0.1, -1e-9)  # the apex 1 nm below the ceiling
    run = atpid.simulate(plant, 0.0, 0.1, 0.1, state=state)
    assert len(run.impact_times) == 0
    apex = state[2] + state[3] ** 2 / (2 * plant.gravity)
    assert apex == pytest.approx(state[0] + 0.1 - plant.closed_height - 1e-9, abs=1e-12)
    np.testing.assert_allclose(run.x_s, state[0], rtol=0, atol=1e-15)  # the beam stays at rest


def test_free_flight_is_a_parabola_and_the_free_beam_its_closed_form():
    """No contact: the dense output between the knots is the flight's closed form at the
    default tolerance, the grain's parabola and the beam's motion of the scipy reference to
    its error (the cubic Hermite between these knots errs by 9e-7 m, 3e-5 m/s), and so are the
    beam's turning points."""
    plant = atpid.Plant(gravity=9.81)
    state = np.array([0.0, 0.3, 0.5, 2.0])
    run = atpid.simulate(plant, 0.02, 4.0, 0.4, state=state)
    assert len(run.impact_times) == 0
    t = np.linspace(0.0, 0.4, 1001)
    np.testing.assert_allclose(run.at(t)[:, 2], 0.5 + 2.0 * t - 0.5 * 9.81 * t * t, rtol=0, atol=1e-12)
    t_ref, y_ref, _ = reference.solve_scipy(plant, 0.02, 4.0, 0.4, method="DOP853", rtol=1e-12, atol=1e-14, state=state)
    np.testing.assert_allclose(run.at(t_ref)[:, 0], y_ref[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.at(t_ref)[:, 1], y_ref[:, 1], rtol=0, atol=1e-10)
    ref = atpid.simulate(plant, 0.02, 4.0, 0.4, state=state, solver=REFERENCE)
    (times, values), (ref_times, ref_values) = run.beam_extrema(), ref.beam_extrema()
    assert len(times) == len(ref_times) == 4
    np.testing.assert_allclose(times, ref_times, rtol=0, atol=1e-9)
    np.testing.assert_allclose(values, ref_values, rtol=0, atol=1e-9)  # (the reference's Hermite: 3e-10 m)


def test_the_locked_damper_follows_the_linear_resonance():
    plant = atpid.Plant()
    run = atpid.simulate(plant, 0.02, plant.closed_height, 14.0)
    ref = atpid.simulate(plant, 0.02, plant.closed_height, 14.0, solver=REFERENCE)
    k, c, w = plant.stiffness, plant.damping, 2 * math.pi * plant.resonance_hz
    mass = plant.beam_mass + plant.grain_kg
    analytic = 0.02 * abs(complex(k, c * w) / complex(k - mass * w * w, c * w))
    assert steady_amplitude(run) == pytest.approx(analytic, rel=0.01)
    np.testing.assert_allclose(run.final_state, ref.final_state, rtol=0, atol=1e-9)
    # and between the knots: the locked damper's closed form (Hermite there errs by 4e-6 m)
    t = np.linspace(0.0, 14.0, 20001)
    assert np.all(np.abs(run.at(t) - ref.at(t)) <= [1e-9, 1e-7, 1e-9, 1e-7])
    assert abs(run.energy_residual) < 1e-9  # the closed form and its quadrature are exact to rounding


def test_chained_runs_read_each_run_by_its_own_closed_form():
    """A closed loop's trajectory joins runs under different amplitudes: its dense output in
    each run's span is that run's own, to the bit, and so are the turning points."""
    plant = atpid.Plant(grain_mass=0.2)
    chain = atpid.Chain(plant)
    first = chain.run(0.02, 0.3, plant.rest_state(), 0.0, 1.5)
    second = chain.run(0.05, 0.3, first.final_state, 1.5, 3.0)
    joined = concatenate([first, second], first.schedule)
    for run in (first, second):
        t = np.linspace(run.t0, run.t_end, 4001)[1:-1]
        np.testing.assert_array_equal(joined.at(t), run.at(t))
        ends = np.array([run.t0 + 1e-9, run.t_end - 1e-9])
        np.testing.assert_array_equal(joined.period_amplitudes(ends), run.period_amplitudes(ends))
    assert len(joined.beam_extrema()[0]) == len(first.beam_extrema()[0]) + len(second.beam_extrema()[0])


def test_a_moving_ceiling_follows_the_reference():
    plant = atpid.Plant(grain_mass=0.2)
    schedule = atpid.HeightSchedule.constant(0.3).then(0.5, 0.1, 0.4).then(1.5, 0.2, 0.3)
    ref = atpid.simulate(plant, 0.03, schedule, 3.0, solver=REFERENCE)
    run = atpid.simulate(plant, 0.03, schedule, 3.0, solver=TIGHT)
    assert len(run.impact_times) == len(ref.impact_times) > 10
    dx, dt = _agreement(run, ref, 3.0)
    assert dx < 1e-6 and dt < 1e-7, (dx, dt)
    assert abs(run.energy_residual) < 1e-6 and run.energy["motor_work"] != 0.0


def test_energy_balance_chaining_and_determinism(case_1):
    plant, _ = case_1
    whole = atpid.simulate(plant, **CASE_1, t_end=5.0)
    assert abs(whole.energy_residual) < 1e-5
    again = atpid.simulate(plant, **CASE_1, t_end=5.0)
    np.testing.assert_array_equal(whole.knots_y, again.knots_y)
    first = atpid.simulate(plant, **CASE_1, t_end=2.5)
    second = atpid.simulate(plant, **CASE_1, t_end=5.0, state=first.final_state, t0=first.t_end)
    chained = np.concatenate([first.impact_times, second.impact_times])
    np.testing.assert_allclose(chained, whole.impact_times, atol=1e-6)


def test_the_heavy_chaotic_case_stays_with_the_reference_as_long_as_dp5():
    plant = atpid.Plant(grain_mass=0.3)
    height = atpid.predict_height(plant, atpid.simplified_amplitude(plant, 0.09))
    t_ref, y_ref, _ = reference.solve_scipy(
        plant, 0.09, height, 6.0, method="DOP853", rtol=1e-10, atol=1e-12, events=True
    )

    def within_1mm(method):
        run = atpid.simulate(plant, 0.09, height, 6.0, solver=atpid.SolverSettings(method=method))
        off = np.abs(run.at(t_ref)[:, 0] - y_ref[:, 0]) > 1e-3
        return t_ref[np.argmax(off)] if off.any() else 6.0

    assert within_1mm("flight") >= within_1mm("dp5") - 0.05


def test_an_unknown_method_is_refused():
    with pytest.raises(ValueError, match=r"sim.method='rk4': must be one of flight, dp5"):
        atpid.SolverSettings(method="rk4")


def test_a_touch_at_zero_speed_has_no_restitution():
    """A contact that begins at zero approach speed (a grain settling onto a wall) is a row of
    the impacts with restitution NaN, not a division by zero."""
    from atpid.model import _kernel as K
    from atpid.model.trajectory import _impacts_frame

    raw = np.full((2, K.N_IMPACT), 0.1)
    raw[:, K.I_WALL] = 0
    raw[1, K.I_VIN] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        restitution = _impacts_frame(raw).restitution.to_numpy()
    assert restitution[0] == pytest.approx(1.0) and np.isnan(restitution[1])


@pytest.mark.parametrize("damping", [23.7, 50.0, 1e5])
def test_critically_and_overdamped_beams_follow_the_reference(damping):
    """The propagator holds under any damping: near critical (c = 2 sqrt(k m_s) = 23.6 N s/m),
    overdamped, and so overdamped that cosh would overflow over one knot spacing."""
    plant = atpid.Plant(damping=damping)
    state = np.array([0.01, 0.5, 0.3, 0.0])
    run = atpid.simulate(plant, 0.02, 4.0, 0.5, state=state)
    ref = atpid.simulate(plant, 0.02, 4.0, 0.5, state=state, solver=REFERENCE)
    assert run.ok and len(run.impact_times) == len(ref.impact_times)
    t = np.linspace(0.0, 0.5, 2001)
    # knots follow the fastest decay too, so the dense output between them holds to ~rtol
    np.testing.assert_allclose(run.at(t)[:, [0, 2]], ref.at(t)[:, [0, 2]], rtol=0, atol=1e-6)
    np.testing.assert_allclose(run.impact_times, ref.impact_times, rtol=0, atol=3e-6)
    assert np.all(np.isfinite(run.knots_y))


@pytest.mark.parametrize("method", ["flight", "dp5"])
def test_breaks_of_the_schedule_do_not_move_the_impacts(method):
    """A schedule's breaks cut steps short; a contact event inside a cut step is placed in the
    cut step's own time: 100 still moves (to the same height) leave every impact where it was."""
    plant = atpid.Plant(grain_mass=0.1)
    breaks = atpid.HeightSchedule.constant(0.3922)
    for k in range(100):
        breaks = breaks.then(0.0137 + 0.0493 * k, 0.3922, 0.001)
    solver = atpid.SolverSettings(method=method, rtol=1e-9, atol=1e-12)
    plain = atpid.simulate(plant, 0.02, 0.3922, 5.0, solver=solver)
    cut = atpid.simulate(plant, 0.02, breaks, 5.0, solver=solver)
    assert len(cut.impact_times) == len(plain.impact_times)
    np.testing.assert_allclose(cut.impact_times, plain.impact_times, rtol=0, atol=1e-7)


@pytest.mark.parametrize("grain_mass, amplitude, height", [(0.1, 0.02, 0.3892), (0.3, 0.01, 0.08)])
def test_every_turning_point_of_the_beam_is_found_between_the_spread_knots(grain_mass, amplitude, height):
    """Flight's knots are spaced for its quadratures, not for its turning points: each sign
    change of v_s on a grid 400 times finer than them is one turning point found, at its time
    (also where the grain's chattering turns the beam within a period: case 2)."""
    plant = atpid.Plant(grain_mass=grain_mass)
    run = atpid.simulate(plant, amplitude, height, 50 / plant.resonance_hz)
    t = np.linspace(run.t0, run.t_end, 1_000_001)
    v = run.at(t)[:, 1]
    change = np.flatnonzero(np.sign(v[1:]) != np.sign(v[:-1]))
    times, _ = run.beam_extrema()
    assert len(times) == len(change) > 100
    assert np.all((t[change] <= times) & (times <= t[change + 1]))


def _kernel_arguments(plant, amplitude, height, solver, t_end):
    """``K.integrate``'s arguments of ``simulate``'s run from rest to t_end."""
    from atpid.model import complex as complex_model

    at = complex_model.drive(plant, amplitude, plant.resonance_hz, solver)
    schedule = atpid.HeightSchedule.constant(height)
    return complex_model.kernel_arguments(
        plant, amplitude, plant.resonance_hz, schedule, solver, plant.rest_state(), 0.0, t_end, at
    )


@pytest.mark.parametrize(
    "method, height",
    [("flight", CASE_1["height"]), ("dp5", CASE_1["height"]), ("flight", 0.25)],
    ids=["flight", "dp5", "resting"],
)
def test_a_run_that_fills_its_knot_buffers_runs_again_to_the_same_bits(method, height):
    """The kernel never grows its buffers mid-run: a run that fills them starts again in larger
    ones, and comes out the same as one that had room from the start."""
    from atpid.model._kernel import OK, integrate

    args = _kernel_arguments(
        atpid.Plant(grain_mass=0.1), CASE_1["amplitude"], height, atpid.SolverSettings(method=method), 2.0
    )
    roomy = integrate(*args._replace(capacity=100_000))
    cramped = integrate(*args._replace(capacity=3))
    assert roomy[0] == OK
    assert len(roomy[5]) > 3 * 4**3  # the cramped run filled 3, 12, 48 and 192 knots first
    for a, b in zip(roomy, cramped, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "method, rest, rtol",
    [
        ("flight", True, 1e-5),
        ("flight", False, 1e-5),
        ("dp5", True, 1e-5),
        ("flight", False, 1e-9),
        ("dp5", True, 1e-9),
    ],
)
def test_a_pressed_grains_run_fits_the_buffers_it_is_first_given(method, rest, rtol):
    """The room a run is first given (``KNOTS_PER_S``, grown with a tighter rtol) holds the run
    that stored the most knots a second of those measured, a grain pressed against a low
    ceiling, so that no such run is run twice."""
    from atpid.model._kernel import OK, _integrate

    solver = atpid.SolverSettings(method=method, rest=rest, rtol=rtol, atol=rtol * 1e-3)
    args = _kernel_arguments(atpid.Plant(grain_mass=0.1), 0.09, 0.2, solver, 3.0)
    assert _integrate(*args)[0] == OK
