"""The motion after a contact's force has fallen to zero (``_free``): certified against the exact
free motion, and the releases it gives against the tight reference."""

import math

import numba as nb
import numpy as np
import pytest

import atpid
from atpid.model import _kernel as K
from atpid.model.complex import excitation_frequency, pack_parameters

REFERENCE = atpid.SolverSettings(method="dp5", rtol=1e-11, atol=1e-14)
TIGHT = atpid.SolverSettings(rtol=1e-9, atol=1e-12)


def _packed(plant, amplitude):
    p = pack_parameters(plant, amplitude, excitation_frequency(plant, None), atpid.SolverSettings(), 1.0)
    return p, K._linear(p)


@nb.njit(cache=False)
def _overlap_and_grip(p, lin, t, y, wall, h, tau):
    """The overlap and the force's sign (``_grip``'s B) of the exact free motion tau after the knot y."""
    w = p[K.P_W]
    s, c = math.sin(w * t), math.cos(w * t)
    xh, vh = K._homogeneous(lin, 0, w, s, c, y[0], y[1])
    sign, offset = K._wall_frame(wall, p, h)
    xi, grip = np.empty(len(tau)), np.empty(len(tau))
    for j, d in enumerate(tau):
        at = K._free_at(lin, t, xh, vh, y[2], y[3], d)
        xi[j] = K._overlap(sign, offset, at[0], at[3])
        grip[j] = p[K.P_KC] * max(xi[j], 0.0) ** 1.25 + p[K.P_CC] * sign * (at[1] - at[4])
    return xi, grip


def _at_the_force_zero(p, plant, rng, wall, h):
    """A knot at a contact force's zero: overlap 1e-8..1e-5 m, its rate where k_c xi^(5/4) + c_c xi'
    vanishes, the beam anywhere near its resonant motion (so the relative acceleration that
    may close the bodies again takes either sign and any size)."""
    xi = 10.0 ** rng.uniform(-8, -5)
    rate = -p[K.P_KC] * xi**1.25 / p[K.P_CC]
    x_s = plant.beam_equilibrium + rng.normal(0, 0.03)
    v_s = rng.normal(0, 1.0)
    sign, offset = K._wall_frame(wall, p, h)
    t = rng.uniform(0, 1)
    w = p[K.P_W]
    x_g, v_g = x_s - sign * (xi - offset), v_s - sign * rate
    return t, (x_s, v_s, x_g, v_g, 0.0, 0.0, 0.0, 0.0, math.sin(w * t), math.cos(w * t))


@pytest.mark.parametrize("wall", [0, 1])
def test_a_release_is_given_only_where_the_force_surely_stays_off(wall):
    """On 300 random knots at the force's zero, the exact free motion sampled 20,000 times up to
    the phase's end: where ``_free`` reports a release, the force stays off until the overlap
    closes, and the release is at the overlap's zero; wherever the force pushes again first,
    the phase is handed back. Both outcomes occur."""
    rng = np.random.default_rng(wall)
    plant = atpid.Plant(grain_mass=0.2)
    p, lin = _packed(plant, 0.03)
    h = 0.2
    outcomes = {0: 0, 1: 0}
    for _ in range(300):
        t, y = _at_the_force_zero(p, plant, rng, wall, h)
        outcome, t_end, y_end, _ = K._free(p, lin, t, y, t + 1.0, h, wall, 0)
        assert outcome in (0, 1)
        outcomes[outcome] += 1
        span = t_end - t
        tau = np.linspace(0.0, max(span, 1e-9) * (1.2 if outcome == 1 else 1.0), 20001)[1:]
        xi, grip = _overlap_and_grip(p, lin, t, y, wall, h, tau)
        closes = np.flatnonzero(xi <= 0.0)
        pushes = np.flatnonzero((grip > 0.0) & (xi > 0.0))
        if outcome == 0:
            inside = tau < span * (1 - 1e-9)
            assert np.all(grip[inside] < 0.0) and np.all(xi[inside] > 0.0)
            sign, offset = K._wall_frame(wall, p, h)
            assert abs(K._overlap(sign, offset, y_end[0], y_end[2])) < 1e-15
        elif len(pushes) and (not len(closes) or pushes[0] < closes[0]):
            assert tau[pushes[0]] > span  # handed back before it pushes
    assert outcomes[0] > 30 and outcomes[1] > 30, outcomes


def test_the_phase_books_the_elastic_energy_the_clamped_force_does_not_return():
    """Over a free phase the contact loss grows by the elastic energy at its start (none is left
    at the release), the base work and beam loss are the closed form's quadratures: the
    mechanical energy's change balances them to rounding."""
    rng = np.random.default_rng(7)
    plant = atpid.Plant(grain_mass=0.2)
    p, lin = _packed(plant, 0.03)
    released = 0
    for _ in range(40):
        t, y = _at_the_force_zero(p, plant, rng, 0, 0.2)
        outcome, t_end, y_end, _ = K._free(p, lin, t, y, t + 1.0, 0.2, 0, 0)
        if outcome != 0:
            continue
        released += 1
        xi0 = y[0] - y[2]
        assert y_end[6] == pytest.approx(0.4 * p[K.P_KC] * xi0**2.5, rel=1e-12)
        de = K._energy(t_end, y_end, K.FLOOR, p, 0.2) - K._energy(t, y, K.FLOOR, p, 0.2)
        booked = y_end[4] - y_end[5] - y_end[6]
        assert de == pytest.approx(booked, abs=1e-9 * max(abs(y_end[4]), abs(y_end[5]), abs(de)) + 1e-15)
    assert released > 10


def test_most_contacts_take_no_step_between_the_force_zero_and_the_release():
    """Case 1: the knot at the force's zero is followed by the release's own (no contact steps
    after the force has vanished) in nine contacts of ten."""
    plant = atpid.Plant(grain_mass=0.1)
    run = atpid.simulate(plant, 0.02, 0.3922, 5.0)
    p, _ = _packed(plant, 0.02)
    m, y = run.knots_mode, run.knots_y
    direct = kinked = 0
    for wall, bit in ((0, K.FLOOR), (1, K.CEILING)):
        sign, offset = K._wall_frame(wall, p, 0.3922)
        xi = K._overlap(sign, offset, y[:, 0], y[:, 2])
        elastic = p[K.P_KC] * np.maximum(xi, 0.0) ** 1.25
        grip = elastic + p[K.P_CC] * sign * (y[:, 1] - y[:, 3])
        inside = np.flatnonzero(m == bit)
        for run_of in np.split(inside, np.flatnonzero(np.diff(inside) > 1) + 1):
            off = np.flatnonzero(grip[run_of] < K.KINK_SLACK * elastic[run_of])  # at the force's zero
            if len(off):
                kinked += 1
                direct += len(run_of) - off[0] <= 2  # the zero's knot and the release's
    assert kinked > 40 and direct >= 0.9 * kinked, (direct, kinked)


@pytest.mark.parametrize(
    "grain_mass, amplitude, height",
    [(0.1, 0.02, 0.3922), (0.3, 0.01, 0.05), (0.3, 0.09, 0.2471), (0.1, 0.005, 0.02)],
)
def test_releases_follow_the_tight_reference(grain_mass, amplitude, height):
    """Each contact's duration and separation speed at rtol 1e-9 against rtol-1e-11 dp5 over 1 s,
    on cases that bounce and cases that rest: durations within 1e-7 s."""
    plant = atpid.Plant(grain_mass=grain_mass)
    ref = atpid.simulate(plant, amplitude, height, 1.0, solver=REFERENCE).impacts.dropna()
    run = atpid.simulate(plant, amplitude, height, 1.0, solver=TIGHT).impacts.dropna()
    assert len(run) == len(ref) > 5
    np.testing.assert_allclose(run["duration"], ref["duration"], rtol=0, atol=1e-7)
    np.testing.assert_allclose(run["separation_speed"], ref["separation_speed"], rtol=1e-4, atol=1e-6)
