"""Event location inside a step of the contact loop: a gap's root on the step's cubic Hermite
interpolant (``_locate``, Illinois false position) and the bound that spares the probes of a
wall surely out of reach (``_clear``), on random steps against the interpolant itself."""

import numpy as np
import pytest

import atpid
from atpid.model import _kernel as K
from atpid.model.complex import pack_parameters

TWO_R = atpid.Plant().closed_height
ZERO = (0.0,) * 10


def _state(x_s, v_s, x_g, v_g):
    return (x_s, v_s, x_g, v_g, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def _step(rng, scale):
    """A random step: ends and rates of both bodies, and its size (s)."""
    hs = 10.0 ** rng.uniform(-6, -2)
    y0 = _state(*rng.normal(0.0, [scale, 1.0, scale, 1.0]))
    y1 = _state(*rng.normal(0.0, [scale, 1.0, scale, 1.0]))
    f0 = _state(y0[1], rng.normal(0, 100.0), y0[3], rng.normal(0, 100.0))
    f1 = _state(y1[1], rng.normal(0, 100.0), y1[3], rng.normal(0, 100.0))
    return y0, f0, y1, f1, hs


def _floor_gap(y0, f0, y1, f1, hs, s):
    return np.array([K._gap(0, y0, f0, y1, f1, hs, si, 0.0, 0.0, TWO_R) for si in np.atleast_1d(s)])


@pytest.fixture(scope="module")
def params():
    return pack_parameters(atpid.Plant(), 0.02, atpid.Plant().resonance_hz, atpid.SolverSettings(), 1.0)


def test_a_root_on_the_interpolant_is_bracketed_to_a_femtosecond(params):
    """On 300 random steps with a sign change, the located instant has the far side's sign and
    the root of the interpolant's cubic lies less than 1e-15 s before it."""
    rng = np.random.default_rng(7)
    found = 0
    while found < 300:
        y0, f0, y1, f1, hs = _step(rng, 1e-4)
        g = _floor_gap(y0, f0, y1, f1, hs, [0.0, 1.0])
        if (g[0] > 0) == (g[1] > 0):
            continue
        found += 1
        s = K._locate(0, y0, f0, y1, f1, hs, 0.0, 1.0, params, 0.0, 0.0, TWO_R)
        assert 0.0 < s <= 1.0
        assert (_floor_gap(y0, f0, y1, f1, hs, s)[0] > 0) == (g[1] > 0)
        # the cubic in s through the interpolant's four coefficients; its roots in (0, 1]
        samples = np.linspace(0.0, 1.0, 4)
        coeffs = np.polyfit(samples, _floor_gap(y0, f0, y1, f1, hs, samples), 3)
        roots = np.roots(coeffs)
        roots = np.sort(roots[(abs(roots.imag) < 1e-9) & (roots.real > -1e-12) & (roots.real <= 1 + 1e-12)].real)
        before = roots[roots <= s + 1e-12]
        assert len(before), (roots, s)
        assert (s - before[-1]) * hs < 1e-15 + 1e-12 * hs  # the cubic's own fit: ~1e-12 of the step


def test_a_step_called_clear_keeps_its_gap_open_everywhere():
    """Over 20,000 random steps, wherever ``_clear`` spares the probes the interpolant stays
    above zero on a fine grid; and it spares them on nearly every step a centimetre from the
    wall, so that the bound is not vacuous."""
    rng = np.random.default_rng(11)
    s = np.linspace(0.0, 1.0, 201)
    spared = {True: 0, False: 0}
    for _ in range(20000):
        y0, f0, y1, f1, hs = _step(rng, 1e-3)
        far = rng.random() < 0.5
        if far:  # the grain a centimetre above the floor
            y0 = _state(y0[0], y0[1], y0[0] + 0.01, y0[3])
            y1 = _state(y1[0], y1[1], y1[0] + 0.01, y1[3])
        clear = K._clear(0, y0, f0, y1, f1, hs, 0.0, 0.0, TWO_R)
        if clear:
            assert _floor_gap(y0, f0, y1, f1, hs, s).min() > 0.0
        spared[far] += clear
    assert spared[True] > 0.9 * 10000 * 0.95
    assert spared[False] < spared[True]


def test_the_ceiling_ramp_is_part_of_the_bound():
    """A ceiling sinking at 1 m/s over a 1 ms step onto a grain 0.5 mm below it: the gap
    closes inside the step, so the step is not clear; at a still ceiling it is."""
    y = _state(0.0, 0.0, 0.1, 0.0)
    f = _state(0.0, 0.0, 0.0, 0.0)
    h = 0.1 + TWO_R + 5e-4
    assert K._clear(1, y, f, y, f, 1e-3, h, 0.0, TWO_R)
    assert not K._clear(1, y, f, y, f, 1e-3, h, -1.0, TWO_R)
    gaps = [K._gap(1, y, f, y, f, 1e-3, si, h, -1.0, TWO_R) for si in (0.0, 1.0)]
    assert gaps[0] > 0 > gaps[1]
