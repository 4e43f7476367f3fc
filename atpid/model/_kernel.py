"""The event-driven integrator of the Complex Model (private, jitted).

Contacts are discrete modes. Between contacts (free flight, and the locked closed damper) the
motion is linear and is propagated in closed form (``_fly``): the beam is a damped oscillator
under harmonic base motion (its forced response plus the homogeneous solution's propagator),
the grain a parabola, the ceiling a ramp; the work and loss quadratures are Gauss-Legendre sums
of that exact solution. The next contact is found by safe advance on a bound of the gap's
second derivative (and of its third, for a gap that opens from rest), so that a gap touching
zero for however short a time is never stepped over. In contact, with step-size control: a
step is taken with the contact forces of the walls in contact at its start; a wall's gap
changing sign inside a step is located on the step's cubic Hermite interpolant and the step is
re-taken up to that instant. From a contact's onset (one wall, a still ceiling) the steps are
DOP853's, in the contact clock sigma (t = t_on + sigma^4), of one size set by the Hertz contact
time, until the force falls to zero; after that, and under a moving ceiling, Dormand-Prince 5(4)
steps in time. With ``P_REST`` set, a grain resting on the floor or pressed against a still
ceiling, whose overlap's fast motion has died out, moves with the container in the locked
damper's closed form, its overlap slaved to the quasi-static one (``_rest``). ``P_METHOD = DP5`` steps through free
flight with Dormand-Prince too (the integrator before the closed form). The public wrapper is
``atpid.simulate``.

The state is a 10-tuple (tuples stay in registers; small arrays cost ten times more here):
x_s, v_s, x_g, v_g; four quadratures integrated with the same steps for the energy balance
(base work, beam damping loss, contact loss, motor work); and sin, cos of the excitation
phase, carried as an oscillator so that the stages need no trigonometry (reset to the exact
values after every step). No float ``**`` appears in the hot path: numba emits pow() for it.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba.np.unsafe.ndarray import to_fixed_tuple
from scipy.integrate._ivp import dop853_coefficients as _dop853

# Mode bits.
FLOOR = 1
CEILING = 2
LOCKED = 4
# Not a mode: a contact stepper's flag that the force may pull. The contact clock integrates the
# force's smooth continuation past its zero, where the clamped force would have a kink inside the
# step; the zero is located on the step and the step re-taken up to it, so no pull is kept.
PULL = 8
# With FLOOR or CEILING: a grain resting on that wall (on the floor, or pressed against a still
# ceiling), its overlap slaved to the quasi-static one (``_slaved``); the two bodies share one
# acceleration through each step.
REST = 16
# A rest begins where the state is within this fraction of the slaved overlap and its rate
# (the overlap's fast motion, which the rest leaves out, has died out to that).
REST_SCALE = 0.02
# How slow a rest must be: the contact force's relative rate, and the square root of its
# relative second derivative, at most this fraction of the contact's own frequency. The slaved
# overlap, to second order in it, is then the true one to its cube, ~1e-3 of a um-sized overlap;
# past it the full contact model takes the release (measured on seven resting cases at rtol
# 1e-9: 0.2 moved impacts by up to 9e-8 s for at most 3 % fewer knots at rtol 1e-5, 0.1 by 3e-8 s;
# tests/model/test_rest.py).
REST_SLOW = 0.1
# A rest's knots: at most the locked damper's spacing, and close enough that the force changes
# by about a tenth of itself from one to the next (the overlap, linear between them, then errs
# by ~1e-3 of itself, and is set back at each). Spaced as the locked damper's alone, the last
# step before a release overshot the overlap's zero at rtol 1e-5; at 0.2, a sixth to a fifth fewer knots
# at rtol 1e-5 cost up to 1.8 times the impact-time error of 0.1.
REST_STEP = 0.1

# Kernel status codes (see atpid.model.trajectory.Status).
OK = 0
STEP_LIMIT = 1
NON_FINITE = 2
STEP_TOO_SMALL = 3
FULL = 4  # the knot buffers are full: ``integrate`` runs again with larger ones (never returned)

# Parameter vector layout.
(
    P_MS,
    P_MG,
    P_KS,
    P_CS,
    P_G,
    P_2R,
    P_KC,
    P_CC,
    P_A,
    P_W,
    P_RTOL,
    P_ATOL,
    P_CONTACT_FRAC,
    P_HMAX,
    P_EEFF,
    P_R,
    P_ESCALE,
    P_INV_MS,
    P_INV_MG,
    P_XREF,
    P_VREF,
    P_METHOD,
    P_REST,
) = range(23)
N_PARAMS = 23

# Integration methods (P_METHOD): free flight and the locked damper in closed form between the
# contacts, or Dormand-Prince everywhere (the integrator before; kept to compare the two).
FLIGHT = 0
DP5 = 1

# Impact record layout.
I_T, I_WALL, I_VIN, I_VS, I_VG, I_DUR, I_VOUT = range(7)
N_IMPACT = 7

# Dormand-Prince 5(4) tableau.
_C2, _C3, _C4, _C5 = 0.2, 0.3, 0.8, 8.0 / 9.0
_A21 = 0.2
_A31, _A32 = 3.0 / 40.0, 9.0 / 40.0
_A41, _A42, _A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_A51, _A52, _A53, _A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
_A61, _A62, _A63, _A64, _A65 = (
    9017.0 / 3168.0,
    -355.0 / 33.0,
    46732.0 / 5247.0,
    49.0 / 176.0,
    -5103.0 / 18656.0,
)
_B1, _B3, _B4, _B5, _B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
_E1, _E3, _E4, _E5, _E6, _E7 = (
    71.0 / 57600.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
)


# DOP853's tableau (Hairer, Norsett and Wanner; scipy's copy of its coefficients): the contact
# clock's stepper, 12 stages, the 13th evaluation at the step's end, errors of order 5 and 3.
_D8_A = np.ascontiguousarray(_dop853.A[:12, :12])
_D8_B = np.ascontiguousarray(_dop853.B)
_D8_C = np.ascontiguousarray(_dop853.C[:12])
_D8_E3 = np.ascontiguousarray(_dop853.E3)
_D8_E5 = np.ascontiguousarray(_dop853.E5)
# Steps of the contact clock from the onset to the end of the Hertz contact time at rtol 1e-5,
# and more as rtol^(-1/8) at a tighter one (the error of a step of one size goes as its 8th power)
CLOCK_STEPS = 6.0


@nb.njit(cache=True, inline="always")
def _madd(a, c, b):
    """a + c * b for 10-tuples."""
    return (
        a[0] + c * b[0],
        a[1] + c * b[1],
        a[2] + c * b[2],
        a[3] + c * b[3],
        a[4] + c * b[4],
        a[5] + c * b[5],
        a[6] + c * b[6],
        a[7] + c * b[7],
        a[8] + c * b[8],
        a[9] + c * b[9],
    )


@nb.njit(cache=True, inline="always")
def _force(xi, rate, kc, cc, pull):
    """Hertz contact force with nonlinear damping, Eqs. (28)-(29); returns (F, elastic part).
    Decision: a contact never pulls (F >= 0), but for the continuation of ``PULL``."""
    root = math.sqrt(xi)
    elastic = kc * xi * root
    force = elastic + cc * rate * math.sqrt(root)
    return (force if pull else max(force, 0.0)), elastic


@nb.njit(cache=True, inline="always")
def _rhs(t, y, mode, p, h0, hdot, t0):
    """Right-hand side, Eqs. (24)-(35), with the contact forces of the active walls only."""
    g, cs, w = p[P_G], p[P_CS], p[P_W]
    sin_wt, cos_wt = y[8], y[9]
    u = p[P_A] * sin_wt
    ud = p[P_A] * w * cos_wt
    slip = y[1] - ud
    f_sd = p[P_KS] * (u - y[0]) - cs * slip
    base_power = f_sd * ud
    beam_loss = cs * slip * slip
    if mode & LOCKED:
        a = (f_sd - (p[P_MS] + p[P_MG]) * g) / (p[P_MS] + p[P_MG])
        return (y[1], a, y[1], a, base_power, beam_loss, 0.0, 0.0, w * cos_wt, -w * sin_wt)
    if mode & REST:  # a rest's knot (``_rest``): one acceleration, the overlap's rate held
        a = f_sd / (p[P_MS] + p[P_MG]) - g
        return (y[1], a, y[3], a, base_power, beam_loss, 0.0, 0.0, w * cos_wt, -w * sin_wt)
    f1 = 0.0
    f2 = 0.0
    loss = 0.0
    motor = 0.0
    # max(): the branches may be evaluated speculatively; keep sqrt away from negatives.
    if mode & FLOOR:
        xi = max(y[0] - y[2], 0.0)
        if xi > 0.0:
            rate = y[1] - y[3]
            f1, elastic = _force(xi, rate, p[P_KC], p[P_CC], mode & PULL)
            loss += (f1 - elastic) * rate
    if mode & CEILING:
        xi = max(y[2] + p[P_2R] - y[0] - h0 - hdot * (t - t0), 0.0)
        if xi > 0.0:
            rate = y[3] - y[1] - hdot  # Eq. (35): the moving ceiling enters the overlap rate.
            f2, elastic = _force(xi, rate, p[P_KC], p[P_CC], mode & PULL)
            loss += (f2 - elastic) * rate
            motor = -f2 * hdot
    return (
        y[1],
        (f_sd - f1 + f2) * p[P_INV_MS] - g,
        y[3],
        (f1 - f2) * p[P_INV_MG] - g,
        base_power,
        beam_loss,
        loss,
        motor,
        w * cos_wt,
        -w * sin_wt,
    )


@nb.njit(cache=True, inline="always")
def _hertz_energy(kc, xi):
    """Elastic potential of a Hertz contact at the overlap xi > 0, the integral of k_c xi^(3/2) (J)."""
    return 0.4 * kc * xi * xi * math.sqrt(xi)


@nb.njit(cache=True)
def _energy(t, y, mode, p, h):
    """Mechanical energy: kinetic, spring, gravity and elastic contact potential (J)."""
    ms, mg, g, kc = p[P_MS], p[P_MG], p[P_G], p[P_KC]
    stretch = y[0] - p[P_A] * math.sin(p[P_W] * t)
    e = 0.5 * (ms * y[1] * y[1] + mg * y[3] * y[3] + p[P_KS] * stretch * stretch) + g * (ms * y[0] + mg * y[2])
    if not (mode & LOCKED):
        xi1 = y[0] - y[2]
        if mode & FLOOR and xi1 > 0.0:
            e += _hertz_energy(kc, xi1)
        xi2 = y[2] + p[P_2R] - y[0] - h
        if mode & CEILING and xi2 > 0.0:
            e += _hertz_energy(kc, xi2)
    return e


_ZERO = (0.0,) * 10


@nb.njit(cache=True, inline="always")
def _clock_t(t_on, x):
    """The time at contact clock x: t = t_on + x^4."""
    return t_on + x * x * x * x


@nb.njit(cache=True, inline="always")
def _clock_x(t_on, t):
    """The contact clock at time t: x = (t - t_on)^(1/4)."""
    return math.sqrt(math.sqrt(t - t_on))


@nb.njit(cache=True, inline="always")
def _dt_dx(x):
    """dt/dx = 4 x^3 of the contact clock: a derivative in t times it is one in x."""
    return 4.0 * x * x * x


@nb.njit(cache=True, inline="always")
def _drv(x, y, mode, p, h0, hdot, t0, t_on, clock):
    """The derivative in a step's clock: time x = t (``clock`` False), or the contact clock
    sigma, t = t_on + sigma^4, from a contact's onset: there the Hertz damping's overlap^(1/4),
    which grows like (t - t_on)^(1/4), is smooth, and the steps need not shrink onto the onset."""
    f = _rhs(_clock_t(t_on, x) if clock else x, y, mode, p, h0, hdot, t0)
    return _madd(_ZERO, _dt_dx(x), f) if clock else f


@nb.njit(cache=True)
def _step(t, y, f0, hs, mode, p, h0, hdot, t0, t_on, clock):
    """One Dormand-Prince step of size hs in the clock t (``clock`` False) or sigma (``_drv``):
    (y_new, f_new, scaled error norm; <= 1 accepts)."""
    k2 = _drv(t + _C2 * hs, _madd(y, hs * _A21, f0), mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(_madd(y, hs * _A31, f0), hs * _A32, k2)
    k3 = _drv(t + _C3 * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(_madd(_madd(y, hs * _A41, f0), hs * _A42, k2), hs * _A43, k3)
    k4 = _drv(t + _C4 * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(_madd(_madd(_madd(y, hs * _A51, f0), hs * _A52, k2), hs * _A53, k3), hs * _A54, k4)
    k5 = _drv(t + _C5 * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(
        _madd(_madd(_madd(_madd(y, hs * _A61, f0), hs * _A62, k2), hs * _A63, k3), hs * _A64, k4),
        hs * _A65,
        k5,
    )
    k6 = _drv(t + hs, s, mode, p, h0, hdot, t0, t_on, clock)
    y1 = _madd(_madd(_madd(_madd(_madd(y, hs * _B1, f0), hs * _B3, k3), hs * _B4, k4), hs * _B5, k5), hs * _B6, k6)
    f1 = _drv(t + hs, y1, mode, p, h0, hdot, t0, t_on, clock)
    e = _madd(_madd(_madd((0.0,) * 10, hs * _E1, f0), hs * _E3, k3), hs * _E4, k4)
    e = _madd(_madd(_madd(e, hs * _E5, k5), hs * _E6, k6), hs * _E7, f1)
    return y1, f1, _error(y, y1, e, mode, p)


@nb.njit(cache=True, inline="always")
def _error(y, y1, e, mode, p):
    """The scaled norm of a step's error estimate ``e`` (from y to y1; <= 1 accepts)."""
    rtol, atol = p[P_RTOL], p[P_ATOL]
    in_contact = mode & (FLOOR | CEILING)
    if in_contact:  # overlaps are small differences of positions: resolve them
        x_ref = 0.0
        v_ref = 0.0
    else:  # an oscillation's own size, so that its zero crossings do not shrink the step
        x_ref = p[P_XREF]
        v_ref = p[P_VREF]
    err = max(
        abs(e[0]) / (atol + rtol * max(abs(y[0]), abs(y1[0]), x_ref)),
        abs(e[1]) / (atol + rtol * max(abs(y[1]), abs(y1[1]), v_ref)),
        abs(e[2]) / (atol + rtol * max(abs(y[2]), abs(y1[2]), x_ref)),
        abs(e[3]) / (atol + rtol * max(abs(y[3]), abs(y1[3]), v_ref)),
    )
    if in_contact:
        # The energy quadratures steer contact steps too: after a contact's force has vanished
        # the motion is free, but the elastic energy it released still has to be resolved.
        e_tol = rtol * p[P_ESCALE]
        err = max(err, abs(e[4]) / e_tol, abs(e[5]) / e_tol, abs(e[6]) / e_tol, abs(e[7]) / e_tol)
        if p[P_METHOD] == FLIGHT:
            # the overlap and its rate to rtol of their own size (a resting grain's overlap is
            # ~1 um, below rtol of the positions): the same error in both bodies cancels
            xi0, xi1 = y[0] - y[2], y1[0] - y1[2]
            rate0, rate1 = y[1] - y[3], y1[1] - y1[3]
            err = max(
                err,
                abs(e[0] - e[2]) / (atol + rtol * max(abs(xi0), abs(xi1))),
                abs(e[1] - e[3]) / (atol + rtol * max(abs(rate0), abs(rate1))),
            )
    return err


@nb.njit(cache=True, inline="always")
def _last_stages(start, w, hs, k0, k5, k6, k7, k8, k9, k10, k11):
    """start + hs w[i] k[i] over the stages 0 and 5-11, added in that order: a DOP853 step's
    solution (weights ``_D8_B``) and its two error estimates (``_D8_E5``, ``_D8_E3``)."""
    s = _madd(start, hs * w[0], k0)
    s = _madd(s, hs * w[5], k5)
    s = _madd(s, hs * w[6], k6)
    s = _madd(s, hs * w[7], k7)
    s = _madd(s, hs * w[8], k8)
    s = _madd(s, hs * w[9], k9)
    s = _madd(s, hs * w[10], k10)
    return _madd(s, hs * w[11], k11)


@nb.njit(cache=True)
def _step8(x, y, f0, hs, mode, p, h0, hdot, t0, t_on, clock):
    """One DOP853 step of size hs, the contact clock's stepper: (y_new, f_new, scaled error
    norm; <= 1 accepts), the error of order 5 corrected by that of order 3 as in Hairer's code.
    Unrolled, its stages in registers (zero coefficients left out), as ``_step``."""
    k0 = f0
    s = _madd(y, hs * _D8_A[1, 0], k0)
    k1 = _drv(x + _D8_C[1] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(y, hs * _D8_A[2, 0], k0)
    s = _madd(s, hs * _D8_A[2, 1], k1)
    k2 = _drv(x + _D8_C[2] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(y, hs * _D8_A[3, 0], k0)
    s = _madd(s, hs * _D8_A[3, 2], k2)
    k3 = _drv(x + _D8_C[3] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(y, hs * _D8_A[4, 0], k0)
    s = _madd(s, hs * _D8_A[4, 2], k2)
    s = _madd(s, hs * _D8_A[4, 3], k3)
    k4 = _drv(x + _D8_C[4] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(y, hs * _D8_A[5, 0], k0)
    s = _madd(s, hs * _D8_A[5, 3], k3)
    s = _madd(s, hs * _D8_A[5, 4], k4)
    k5 = _drv(x + _D8_C[5] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(y, hs * _D8_A[6, 0], k0)
    s = _madd(s, hs * _D8_A[6, 3], k3)
    s = _madd(s, hs * _D8_A[6, 4], k4)
    s = _madd(s, hs * _D8_A[6, 5], k5)
    k6 = _drv(x + _D8_C[6] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(y, hs * _D8_A[7, 0], k0)
    s = _madd(s, hs * _D8_A[7, 3], k3)
    s = _madd(s, hs * _D8_A[7, 4], k4)
    s = _madd(s, hs * _D8_A[7, 5], k5)
    s = _madd(s, hs * _D8_A[7, 6], k6)
    k7 = _drv(x + _D8_C[7] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(y, hs * _D8_A[8, 0], k0)
    s = _madd(s, hs * _D8_A[8, 3], k3)
    s = _madd(s, hs * _D8_A[8, 4], k4)
    s = _madd(s, hs * _D8_A[8, 5], k5)
    s = _madd(s, hs * _D8_A[8, 6], k6)
    s = _madd(s, hs * _D8_A[8, 7], k7)
    k8 = _drv(x + _D8_C[8] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(y, hs * _D8_A[9, 0], k0)
    s = _madd(s, hs * _D8_A[9, 3], k3)
    s = _madd(s, hs * _D8_A[9, 4], k4)
    s = _madd(s, hs * _D8_A[9, 5], k5)
    s = _madd(s, hs * _D8_A[9, 6], k6)
    s = _madd(s, hs * _D8_A[9, 7], k7)
    s = _madd(s, hs * _D8_A[9, 8], k8)
    k9 = _drv(x + _D8_C[9] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(y, hs * _D8_A[10, 0], k0)
    s = _madd(s, hs * _D8_A[10, 3], k3)
    s = _madd(s, hs * _D8_A[10, 4], k4)
    s = _madd(s, hs * _D8_A[10, 5], k5)
    s = _madd(s, hs * _D8_A[10, 6], k6)
    s = _madd(s, hs * _D8_A[10, 7], k7)
    s = _madd(s, hs * _D8_A[10, 8], k8)
    s = _madd(s, hs * _D8_A[10, 9], k9)
    k10 = _drv(x + _D8_C[10] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    s = _madd(y, hs * _D8_A[11, 0], k0)
    s = _madd(s, hs * _D8_A[11, 3], k3)
    s = _madd(s, hs * _D8_A[11, 4], k4)
    s = _madd(s, hs * _D8_A[11, 5], k5)
    s = _madd(s, hs * _D8_A[11, 6], k6)
    s = _madd(s, hs * _D8_A[11, 7], k7)
    s = _madd(s, hs * _D8_A[11, 8], k8)
    s = _madd(s, hs * _D8_A[11, 9], k9)
    s = _madd(s, hs * _D8_A[11, 10], k10)
    k11 = _drv(x + _D8_C[11] * hs, s, mode, p, h0, hdot, t0, t_on, clock)
    y1 = _last_stages(y, _D8_B, hs, k0, k5, k6, k7, k8, k9, k10, k11)
    f1 = _drv(x + hs, y1, mode, p, h0, hdot, t0, t_on, clock)
    e5 = _last_stages(_ZERO, _D8_E5, hs, k0, k5, k6, k7, k8, k9, k10, k11)
    e3 = _last_stages(_ZERO, _D8_E3, hs, k0, k5, k6, k7, k8, k9, k10, k11)
    n5 = _error(y, y1, e5, mode, p)
    n3 = _error(y, y1, e3, mode, p)
    if n5 == 0.0 and n3 == 0.0:
        return y1, f1, 0.0
    return y1, f1, n5 * n5 / math.sqrt(n5 * n5 + 0.01 * n3 * n3)


@nb.njit(cache=True, inline="always")
def _step_in(clock, x, y, f0, hs, mode, p, h0, hdot, t0, t_on):
    """A contact's step in its clock (DOP853, the force continued past its zero: ``PULL``), or
    a step in time (Dormand-Prince): (y_new, f_new, scaled error norm)."""
    if clock:
        return _step8(x, y, f0, hs, mode | PULL, p, h0, hdot, t0, t_on, True)
    return _step(x, y, f0, hs, mode, p, h0, hdot, t0, t_on, False)


@nb.njit(cache=True, inline="always")
def _phase(p, t, y):
    """y with its carried sin/cos reset to the exact excitation phase at t."""
    return (y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], math.sin(p[P_W] * t), math.cos(p[P_W] * t))


@nb.njit(cache=True, inline="always")
def _hermite_slope(a, da, b, db, hs, s):
    """d/ds of ``_hermite``: the cubic's slope in the fraction s."""
    s2 = s * s
    return (6 * s2 - 6 * s) * (a - b) + (3 * s2 - 4 * s + 1) * hs * da + (3 * s2 - 2 * s) * hs * db


@nb.njit(cache=True, inline="always")
def _hermite(a, da, b, db, hs, s):
    """Cubic Hermite interpolant on [0, hs] at fraction s."""
    s2 = s * s
    s3 = s2 * s
    return (2 * s3 - 3 * s2 + 1) * a + (s3 - 2 * s2 + s) * hs * da + (-2 * s3 + 3 * s2) * b + (s3 - s2) * hs * db


@nb.njit(cache=True)
def _gap(wall, y0, f0, y1, f1, hs, s, h_start, hdot, two_r):
    """Gap of a wall (> 0 apart) at fraction s of a step, from the Hermite interpolant."""
    xs = _hermite(y0[0], f0[0], y1[0], f1[0], hs, s)
    xg = _hermite(y0[2], f0[2], y1[2], f1[2], hs, s)
    if wall == 0:
        return xg - xs
    return xs + h_start + hdot * hs * s - xg - two_r


@nb.njit(cache=True)
def _probe(grip, wall, y0, f0, y1, f1, hs, s, p, h_start, hdot, two_r):
    """What a bisection follows at fraction s of a step: a wall's contact force sign
    (``grip``, ``_grip``; the ceiling still) or its gap (``_gap``)."""
    if grip:
        return _grip(wall, y0, f0, y1, f1, hs, s, p, h_start, two_r)
    return _gap(wall, y0, f0, y1, f1, hs, s, h_start, hdot, two_r)


@nb.njit(cache=True, inline="always")
def _illinois(lo, g_lo, hi, g_hi, kept, mid, g_mid):
    """A bracket [lo, hi] of a sign change with the probe g_mid at mid: the side of mid's sign
    moves there, and the other end's value is halved if it was kept last time too (Illinois);
    kept is the end the probe moved: -1 lo, 1 hi."""
    if (g_mid > 0.0) == (g_lo > 0.0):
        if kept < 0:
            g_hi *= 0.5
        return mid, g_mid, hi, g_hi, -1
    if kept > 0:
        g_lo *= 0.5
    return lo, g_lo, mid, g_mid, 1


@nb.njit(cache=True)
def _root(grip, wall, y0, f0, y1, f1, hs, lo, hi, p, h_start, hdot, two_r, scale, width):
    """A sign change of ``_probe`` in [lo, hi] (assumed), bracketed down to ``width`` of the
    step's fraction times ``scale``; returns the bracket's far side.

    Illinois false position: the end kept twice in a row has its value halved, so that both
    ends close in. A pair of probes that has not halved the bracket is followed by a bisection,
    so that it never takes more than twice bisection's probes; near a simple root it takes a
    handful instead of bisection's ~45. Ends of one sign (a gap at an exact zero) bisect."""
    g_lo = _probe(grip, wall, y0, f0, y1, f1, hs, lo, p, h_start, hdot, two_r)
    g_hi = _probe(grip, wall, y0, f0, y1, f1, hs, hi, p, h_start, hdot, two_r)
    falsi = (g_hi > 0.0) != (g_lo > 0.0)
    kept = 0  # the end the last probe moved: -1 lo, 1 hi
    before = hi - lo  # the bracket two probes ago
    for k in range(120):
        span = hi - lo
        if span * scale < width:
            break
        mid = 0.5 * (lo + hi)
        if falsi and not (k % 2 == 0 and k > 0 and span > 0.5 * before):
            guess = lo + span * g_lo / (g_lo - g_hi)
            if lo < guess < hi:
                mid = guess
        if k % 2 == 0:
            before = span
        g_mid = _probe(grip, wall, y0, f0, y1, f1, hs, mid, p, h_start, hdot, two_r)
        lo, g_lo, hi, g_hi, kept = _illinois(lo, g_lo, hi, g_hi, kept, mid, g_mid)
    return hi


@nb.njit(cache=True)
def _locate(wall, y0, f0, y1, f1, hs, lo, hi, p, h_start, hdot, two_r):
    """The gap's root in [lo, hi] (sign change assumed) to 1e-15 s; returns the far side."""
    return _root(False, wall, y0, f0, y1, f1, hs, lo, hi, p, h_start, hdot, two_r, hs, 1e-15)


@nb.njit(cache=True, inline="always")
def _clear(wall, y0, f0, y1, f1, hs, h_start, hdot, two_r):
    """Whether a wall's gap surely stays open over a step. The gap's interpolant (``_gap``) is
    the cubic Hermite of its end values and rates (the ceiling's ramp is linear, so it is
    one); its value weights are in [0, 1] and its rate weights at most 4/27 in size, so it
    stays above the smaller end value less 4/27 hs times both rates (and ``TOUCH`` more, for
    the interpolant's own rounding: a gap this near zero is probed)."""
    if wall == 0:
        g0, g1 = y0[2] - y0[0], y1[2] - y1[0]
        d0, d1 = f0[2] - f0[0], f1[2] - f1[0]
    else:
        g0 = y0[0] + h_start - y0[2] - two_r
        g1 = y1[0] + h_start + hdot * hs - y1[2] - two_r
        d0, d1 = f0[0] + hdot - f0[2], f1[0] + hdot - f1[2]
    return min(g0, g1) - 4.0 / 27.0 * hs * (abs(d0) + abs(d1)) > TOUCH


@nb.njit(cache=True)
def _find_event(y, f0, y1, f1, hs, mode, p, h_start, hdot, two_r):
    """Earliest contact onset or release inside a step: (wall or -1, fraction of the step)."""
    event_wall = -1
    event_s = 2.0
    for wall in range(2):
        bit = FLOOR if wall == 0 else CEILING
        if mode & bit:  # release: the gap opens again by the step's end
            if _gap(wall, y, f0, y1, f1, hs, 1.0, h_start, hdot, two_r) > 0.0:
                s = _locate(wall, y, f0, y1, f1, hs, 0.0, 1.0, p, h_start, hdot, two_r)
                if s < event_s:
                    event_wall, event_s = wall, s
        elif not _clear(wall, y, f0, y1, f1, hs, h_start, hdot, two_r):
            # onset: also look inside the step, for a grazing contact
            lo = 0.0
            for j in range(1, 5):
                s_j = 0.25 * j
                if _gap(wall, y, f0, y1, f1, hs, s_j, h_start, hdot, two_r) < 0.0:
                    s = _locate(wall, y, f0, y1, f1, hs, lo, s_j, p, h_start, hdot, two_r)
                    if s < event_s:
                        event_wall, event_s = wall, s
                    break
                lo = s_j
    return event_wall, event_s


@nb.njit(cache=True)
def _grip(wall, y0, f0, y1, f1, hs, s, p, h, two_r):
    """The sign of a wall's contact force at fraction s of a step on a still ceiling at height h:
    kc xi^(5/4) + cc xi' > 0 while it pushes (Eq. 29 over xi^(1/4)); -1 once the gap is open."""
    xs = _hermite(y0[0], f0[0], y1[0], f1[0], hs, s)
    xg = _hermite(y0[2], f0[2], y1[2], f1[2], hs, s)
    vs = _hermite(y0[1], f0[1], y1[1], f1[1], hs, s)
    vg = _hermite(y0[3], f0[3], y1[3], f1[3], hs, s)
    if wall == 0:
        xi, rate = xs - xg, vs - vg
    else:
        xi, rate = xg + two_r - xs - h, vg - vs
    if xi <= 0.0:
        return -1.0
    return p[P_KC] * xi * math.sqrt(math.sqrt(xi)) + p[P_CC] * rate


@nb.njit(cache=True)
def _find_kink(wall, y0, f0, y1, f1, hs, p, h, two_r):
    """Fraction of a step at which a wall's contact force falls to zero with the bodies still
    overlapping (the force may not pull: from there the motion is free), or 2.0."""
    if (
        _grip(wall, y0, f0, y1, f1, hs, 0.0, p, h, two_r) <= 0.0
        or _grip(wall, y0, f0, y1, f1, hs, 1.0, p, h, two_r) >= 0.0
    ):
        return 2.0
    return _root(True, wall, y0, f0, y1, f1, hs, 0.0, 1.0, p, h, 0.0, two_r, 1.0, 1e-13)


@nb.njit(cache=True)
def _height(bt, bh, t):
    """Ceiling height of the piecewise-linear schedule at t and its right-hand slope."""
    n = bt.shape[0]
    if t < bt[0] or n == 1:
        return bh[0], 0.0
    for k in range(n - 1):
        if t < bt[k + 1]:
            slope = (bh[k + 1] - bh[k]) / (bt[k + 1] - bt[k])
            return bh[k] + slope * (t - bt[k]), slope
    return bh[n - 1], 0.0


@nb.njit(cache=True)
def _next_break(bt, t):
    for k in range(bt.shape[0]):
        if bt[k] > t:
            return bt[k]
    return np.inf


@nb.njit(cache=True)
def _contact_step(p, speed):
    """First step of a contact: a fraction of the Hertz contact time at this speed (s)."""
    m_red = p[P_MS] * p[P_MG] / (p[P_MS] + p[P_MG])
    v = max(speed, 1e-3)
    t_c = 2.868 * math.exp(0.2 * math.log(m_red * m_red / (p[P_R] * p[P_EEFF] * p[P_EEFF] * v)))
    return p[P_CONTACT_FRAC] * t_c


@nb.njit(cache=True, inline="always")
def _store(kt, ky, kf, km, n, t, y, f, mode):
    """Write knot n (the buffers have room: ``_budget`` checked it). Inlined, and returning
    nothing: a call that passes and returns the four arrays cost ~190 ns, and a store that
    returns them rebinds all four, counting their references, at every knot."""
    kt[n] = t
    ky[n, 0], ky[n, 1], ky[n, 2], ky[n, 3] = y[0], y[1], y[2], y[3]
    kf[n, 0], kf[n, 1], kf[n, 2], kf[n, 3] = f[0], f[1], f[2], f[3]
    km[n] = mode


# Knots one iteration of any of the kernel's loops may store, with the event's knot that its
# caller stores after it. The buffers are never grown in a run: a buffer that may be rebound in
# a loop has its references counted at every pass (four buffers at every knot were 13 % of
# case 1's kernel call), so a run that fills them stops (FULL) and runs again with larger ones.
ROOM = 2


@nb.njit(cache=True, inline="always")
def _budget(steps, max_steps, n, capacity):
    """The status a loop's next iteration runs under: STEP_LIMIT past ``max_steps`` attempted
    steps, FULL when the knot buffers (of ``capacity``) lack ``ROOM`` past knot n, else OK."""
    if steps > max_steps:
        return STEP_LIMIT
    if n + ROOM > capacity:
        return FULL
    return OK


@nb.njit(cache=True)
def _with(y, x_g, v_s, v_g, contact_loss):
    """y with the grain's position, both velocities and the contact-loss quadrature replaced."""
    return (y[0], v_s, x_g, v_g, y[4], y[5], contact_loss, y[7], y[8], y[9])


# --- a grain resting on a wall --------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _wall_frame(wall, p, h):
    """A still wall's overlap as s (x_s - x_g) + offset and its rate as s (v_s - v_g): (s,
    offset), s = 1 for the floor, -1 for the ceiling (Eqs. 33-35 with the ceiling at rest)."""
    if wall == 0:
        return 1.0, 0.0
    return -1.0, p[P_2R] - h


@nb.njit(cache=True, inline="always")
def _overlap(sign, offset, x_s, x_g):
    """A still wall's overlap from the two positions, in its frame (``_wall_frame``)."""
    return sign * (x_s - x_g) + offset


@nb.njit(cache=True, inline="always")
def _wall_of(mode):
    """The wall of a one-wall contact mode: 0 the floor, 1 the ceiling."""
    return 0 if mode & FLOOR else 1


@nb.njit(cache=True, inline="always")
def _reaches(x, step, x_stop):
    """Whether a step from x reaches x_stop (to rounding: the step is then cut to end there)."""
    return x + step >= x_stop - 1e-12 * max(1.0, abs(x_stop))


@nb.njit(cache=True)
def _slaved(y, p, wall):
    """A grain resting on a wall (0 the floor, 1 a still ceiling) at the knot y: (whether the
    rest is slow enough, the slaved overlap, its rate, the contact's own frequency w_c, the
    force's pace).

    The overlap is fast: linearised, its frequency w_c = (1.5 k_c xi^(1/2) / m_red)^(1/2) is
    ~100 times the drive's on the paper's plant, and its damping ratio is 1/sqrt(1.5) at any
    overlap (c_c = 2 sqrt(k_c m_g)). So it follows the force that the centre of mass's motion asks of
    the contact, F = s (m_g / M) f_sd, f_sd the beam spring and damper's force and s = 1 on the
    floor, -1 on the ceiling (the grain's share of it, pushing the grain up or down). The
    overlap obeys m_red xi'' + c_c xi' xi^(1/4) + k_c xi^(3/2) = F; expanded in powers of F's
    pace against w_c, xi = X0 + X1 + X2: X0 = (F / k_c)^(2/3); the damping's lag
    X1 = -(2 c_c / 3 k_c) X0' X0^(-1/4); and X2, what the second-order terms of the Hertz and
    damping forces in X1, and the inertia m_red X0'', leave, divided by the stiffness
    1.5 k_c X0^(1/2). The rate is X0' + X1'. Slow enough while F's rate and the square root of
    its second derivative, relative to F (``pace``, 1/s), stay below ``REST_SLOW`` w_c. Returns
    also that pace."""
    ms, mg, w, ks, cs, kc = p[P_MS], p[P_MG], p[P_W], p[P_KS], p[P_CS], p[P_KC]
    m = ms + mg
    u, du = p[P_A] * y[8], p[P_A] * w * y[9]
    ddu, dddu = -w * w * u, -w * w * du
    f_sd = ks * (u - y[0]) - cs * (y[1] - du)
    a = f_sd / m - p[P_G]
    df_sd = ks * (du - y[1]) - cs * (a - ddu)
    ddf_sd = ks * (ddu - a) - cs * (df_sd / m - dddu)
    sign = 1.0 if wall == 0 else -1.0
    f, df, ddf = sign * f_sd, sign * df_sd, sign * ddf_sd
    if f <= 0.0:
        return False, 0.0, 0.0, 0.0, np.inf
    xi = math.exp(2.0 / 3.0 * math.log(mg / m * f / kc))
    rate = 2.0 / 3.0 * xi * df / f
    curv = 2.0 / 3.0 * xi * (ddf / f - df * df / (3.0 * f * f))  # xi''
    root = math.sqrt(xi)
    wc = math.sqrt(1.5 * kc * root * m / (ms * mg))
    pace = max(abs(df), math.sqrt(abs(ddf) * f)) / f
    beta = 2.0 * p[P_CC] / (3.0 * kc)
    quarter = 1.0 / math.sqrt(root)  # xi^(-1/4)
    lag = beta * rate * quarter
    lag_rate = beta * quarter * (curv - 0.25 * rate * rate / xi)
    second = (
        0.375 * kc * lag * lag / root
        - p[P_CC] * (lag_rate * root * quarter + 0.25 * rate * lag * quarter / root)
        + ms * mg / m * curv
    ) / (1.5 * kc * root)
    return pace < REST_SLOW * wc, xi - lag - second, rate - lag_rate, wc, pace


@nb.njit(cache=True)
def _rested(t, y, mode, p, h, xi, rate):
    """y with the resting wall's overlap xi and its rate, the centre of mass kept; the
    mechanical energy the move takes (the fast overlap's, which its damping would have spent)
    booked as contact loss."""
    e_before = _energy(t, y, mode, p, h)
    sign, offset = _wall_frame(_wall_of(mode), p, h)
    m = p[P_MS] + p[P_MG]
    # the relative position x_s - x_g moves by sign d, shared inversely to the masses
    d = sign * (xi - _overlap(sign, offset, y[0], y[2]))
    dr = sign * (rate - sign * (y[1] - y[3]))
    qs, qg = p[P_MG] / m, p[P_MS] / m
    y = (y[0] + qs * d, y[1] + qs * dr, y[2] - qg * d, y[3] - qg * dr, y[4], y[5], y[6], y[7], y[8], y[9])
    return _with(y, y[2], y[1], y[3], y[6] + e_before - _energy(t, y, mode, p, h))


# --- free flight and the locked damper in closed form --------------------------------------

# Gauss-Legendre nodes and weights on [0, 1] (three points: exact for degree 5).
_GL_X = (0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6))
_GL_W = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)

# Layout of a row of the linear-motion table (``_linear``): row 0 free flight (the beam alone),
# row 1 the locked damper (beam and grain as one mass).
(
    L_ALPHA,  # c / 2m (1/s)
    L_W0SQ,  # k / m (1/s^2)
    L_XST,  # static deflection -m g / k (m)
    L_PS,  # forced response x_p = XST + PS sin(wt) + PC cos(wt) (m)
    L_PC,
    L_H,  # knot spacing (s): free flight's (row 0) set by its quadrature, the locked damper's by Hermite's
    L_AF,  # forced acceleration's amplitude w^2 |P| (m/s^2)
    L_JF,  # forced jerk's amplitude w^3 |P| (m/s^3)
    L_AH,  # |a_h| <= L_AH * N and |j_h| <= L_JH * N, N = sqrt(w0^2 x_h^2 + v_h^2) (never grows)
    L_JH,
    L_CLOSED,  # 1: the closed form holds (0: an undamped beam driven at its own resonance)
    L_PHI,  # propagator over L_H: 4 entries; then the nodes' propagators and phase rotations
) = range(12)
L_ROT = L_PHI + 4  # cos, sin of w * L_H
L_NODES = L_ROT + 2  # per node: 4 propagator entries, cos, sin
L_W = L_NODES + 6 * 3  # the drive's angular frequency (rad/s)
L_G = L_W + 1  # gravity (m/s^2)
L_HERMITE = L_G + 1  # a knot spacing that the cubic Hermite reads to rtol (s)
L_READ = L_HERMITE + 1  # 1: the dense output reads this motion in closed form (its knots are the closed form's)
N_LINEAR = L_READ + 1
N_TABLE = 2 * N_LINEAR  # the flat table: row 0 free flight, row 1 (from N_LINEAR) the locked damper


@nb.njit(cache=True, inline="always")
def _entry(lin, row, col):
    """Entry ``col`` of the linear motions' table's row ``row`` (0 free flight, 1 the locked damper)."""
    return lin[row * N_LINEAR + col]


@nb.njit(cache=True, inline="always")
def _propagator(alpha, w0sq, tau):
    """exp(M tau) of x'' + 2 alpha x' + w0^2 x = 0 for (x, v): any damping, under or over."""
    d = w0sq - alpha * alpha
    if d < 0.0:  # overdamped: exp(-alpha tau) cosh and sinh as two decaying exponentials
        b = math.sqrt(-d)
        if b * tau < 1.0:  # cosh and sinh stay small (and sinh / b exact near critical damping)
            e = math.exp(-alpha * tau)
            ec = e * math.cosh(b * tau)
            es = e * math.sinh(b * tau) / b
        else:  # exp((b - alpha) tau) without cancellation, and no cosh to overflow
            slow = math.exp(-w0sq / (alpha + b) * tau)
            fast = math.exp(-(alpha + b) * tau)
            ec = 0.5 * (slow + fast)
            es = 0.5 * (slow - fast) / b
        return ec + alpha * es, es, -w0sq * es, ec - alpha * es
    if d > 0.0:
        b = math.sqrt(d)
        c = math.cos(b * tau)
        s = math.sin(b * tau) / b
    else:
        c = 1.0
        s = tau
    e = math.exp(-alpha * tau)
    return e * (c + alpha * s), e * s, -e * w0sq * s, e * (c - alpha * s)


@nb.njit(cache=True)
def _linear(p):
    """The linear motions' constants (flight, locked): forced response, bounds, propagators."""
    out = np.empty(N_TABLE)
    w, amp, k, cs, g = p[P_W], p[P_A], p[P_KS], p[P_CS], p[P_G]
    for row in range(2):
        o = row * N_LINEAR  # the row's offset in the flat table
        m = p[P_MS] if row == 0 else p[P_MS] + p[P_MG]
        alpha = 0.5 * cs / m
        w0sq = k / m
        # m x'' + c x' + k x = k u + c u' - m g with u = A sin(wt): solve for PS sin + PC cos
        a = k - m * w * w
        b = cs * w
        det = a * a + b * b
        # an undamped beam driven at its own resonance grows without a periodic forced response:
        # Dormand-Prince steps through that mode instead
        closed = amp == 0.0 or det > 1e-12 * k * k
        ps = (a * k * amp + b * b * amp) / det if closed and amp != 0.0 else 0.0
        pc = (a * b * amp - b * k * amp) / det if closed and amp != 0.0 else 0.0
        size = math.sqrt(ps * ps + pc * pc)
        # cubic Hermite between knots errs by ~(omega h)^4 / 384 of the motion: keep it at rtol,
        # omega the fastest of the drive, the beam's own frequency and (overdamped) its fast decay
        omega = max(w, math.sqrt(w0sq), alpha + math.sqrt(max(alpha * alpha - w0sq, 0.0)))
        hermite = min(p[P_HMAX], math.sqrt(math.sqrt(384.0 * p[P_RTOL])) / omega)
        # free flight is read between its knots in closed form: its spacing is the quadratures',
        # whose three-point Gauss-Legendre sum errs by 3.2e-5 (omega h)^6 of an interval's
        # integral (products of two motions at omega): kept at 5 % of rtol, and within a radian
        # (a turning point of the beam is bracketed between two knots). The locked damper's
        # knots are Hermite's: rests take its table and are read by Hermite.
        h = hermite if row == 1 else min(math.exp(math.log(1500.0 * p[P_RTOL]) / 6.0), 1.0) / omega
        out[o + L_ALPHA] = alpha
        out[o + L_W0SQ] = w0sq
        out[o + L_XST] = -m * g / k
        out[o + L_PS] = ps
        out[o + L_PC] = pc
        out[o + L_H] = h
        out[o + L_HERMITE] = hermite
        out[o + L_AF] = w * w * size
        out[o + L_JF] = w * w * w * size
        out[o + L_AH] = math.sqrt(w0sq + 4.0 * alpha * alpha)
        out[o + L_CLOSED] = 1.0 if closed else 0.0
        # a run of DP5 steps through flight: its knots are Dormand-Prince's, read by Hermite
        out[o + L_READ] = 1.0 if closed and p[P_METHOD] == FLIGHT else 0.0
        out[o + L_W] = w
        out[o + L_G] = g
        out[o + L_JH] = math.sqrt(
            4.0 * alpha * alpha * w0sq + (4.0 * alpha * alpha - w0sq) * (4.0 * alpha * alpha - w0sq)
        )
        p11, p12, p21, p22 = _propagator(alpha, w0sq, h)
        out[o + L_PHI], out[o + L_PHI + 1], out[o + L_PHI + 2], out[o + L_PHI + 3] = p11, p12, p21, p22
        out[o + L_ROT], out[o + L_ROT + 1] = math.cos(w * h), math.sin(w * h)
        for j in range(3):
            q = L_NODES + 6 * j
            p11, p12, p21, p22 = _propagator(alpha, w0sq, _GL_X[j] * h)
            out[o + q], out[o + q + 1], out[o + q + 2], out[o + q + 3] = p11, p12, p21, p22
            out[o + q + 4], out[o + q + 5] = math.cos(w * _GL_X[j] * h), math.sin(w * _GL_X[j] * h)
    return out


@nb.njit(cache=True, inline="always")
def _tabled(lin, row, q):
    """The propagator (p11, p12, p21, p22) tabled in a row from entry q on."""
    return _entry(lin, row, q), _entry(lin, row, q + 1), _entry(lin, row, q + 2), _entry(lin, row, q + 3)


@nb.njit(cache=True, inline="always")
def _beam(lin, row, w, s, c, xh, vh):
    """Beam position, velocity and acceleration from the forced response at phase (s, c) =
    (sin wt, cos wt) and the homogeneous part (xh, vh)."""
    ps, pc = _entry(lin, row, L_PS), _entry(lin, row, L_PC)
    x = _entry(lin, row, L_XST) + ps * s + pc * c + xh
    v = w * (ps * c - pc * s) + vh
    a = -w * w * (ps * s + pc * c) - _entry(lin, row, L_W0SQ) * xh - 2.0 * _entry(lin, row, L_ALPHA) * vh
    return x, v, a


@nb.njit(cache=True, inline="always")
def _homogeneous(lin, row, w, s, c, x, v):
    """The beam's homogeneous part (xh, vh) of its state (x, v) at phase (s, c) = (sin wt,
    cos wt): the state less the forced response (``_beam``'s inverse)."""
    ps, pc = _entry(lin, row, L_PS), _entry(lin, row, L_PC)
    return x - (_entry(lin, row, L_XST) + ps * s + pc * c), v - w * (ps * c - pc * s)


@nb.njit(cache=True, inline="always")
def _jerk_bound(lin, row, norm):
    """A bound of the beam's jerk along a linear motion whose homogeneous part has the energy
    norm ``norm`` = sqrt(w0^2 x_h^2 + v_h^2) (which never grows), with a margin for rounding."""
    return (_entry(lin, row, L_JF) + _entry(lin, row, L_JH) * norm) * (1.0 + 1e-9) + 1e-300


@nb.njit(cache=True, inline="always")
def _advance(p, lin, row, s0, c0, xh, vh, dt, full):
    """The homogeneous part dt later (``full``: dt is the knot spacing, whose propagators are
    tabled), and the base work and beam loss over the interval (three-point Gauss-Legendre on
    the closed-form motion: the integrands are the same as ``_rhs``'s), and the beam spring
    and damper's impulse."""
    w, amp, k, cs = p[P_W], p[P_A], p[P_KS], p[P_CS]
    alpha, w0sq = _entry(lin, row, L_ALPHA), _entry(lin, row, L_W0SQ)
    work = 0.0
    loss = 0.0
    push = 0.0
    for j in range(3):
        if full:
            q = L_NODES + 6 * j
            p11, p12, p21, p22 = _tabled(lin, row, q)
            cr, sr = _entry(lin, row, q + 4), _entry(lin, row, q + 5)
        else:
            p11, p12, p21, p22 = _propagator(alpha, w0sq, _GL_X[j] * dt)
            cr, sr = math.cos(w * _GL_X[j] * dt), math.sin(w * _GL_X[j] * dt)
        s = s0 * cr + c0 * sr
        c = c0 * cr - s0 * sr
        x, v, _ = _beam(lin, row, w, s, c, p11 * xh + p12 * vh, p21 * xh + p22 * vh)
        ud = amp * w * c
        slip = v - ud
        f_sd = k * (amp * s - x) - cs * slip
        work += _GL_W[j] * f_sd * ud
        loss += _GL_W[j] * cs * slip * slip
        push += _GL_W[j] * f_sd
    if full:
        p11, p12, p21, p22 = _tabled(lin, row, L_PHI)
    else:
        p11, p12, p21, p22 = _propagator(alpha, w0sq, dt)
    return p11 * xh + p12 * vh, p21 * xh + p22 * vh, work * dt, loss * dt, push * dt


@nb.njit(cache=True, inline="always")
def _knot_homogeneous(lin, row, t0, y0):
    """The beam's homogeneous part (xh, vh) at the knot (t0, y0) of a linear motion."""
    w = _entry(lin, row, L_W)
    return _homogeneous(lin, row, w, math.sin(w * t0), math.cos(w * t0), y0[0], y0[1])


@nb.njit(cache=True, inline="always")
def _beam_after(lin, row, t, tau, xh, vh):
    """The beam of a linear motion at t, its homogeneous part (xh, vh) tau before t, in closed
    form: (x, v, a, the homogeneous part at t, sin wt, cos wt)."""
    w = _entry(lin, row, L_W)
    p11, p12, p21, p22 = _propagator(_entry(lin, row, L_ALPHA), _entry(lin, row, L_W0SQ), tau)
    xh1, vh1 = p11 * xh + p12 * vh, p21 * xh + p22 * vh
    s1, c1 = math.sin(w * t), math.cos(w * t)
    x, v, a = _beam(lin, row, w, s1, c1, xh1, vh1)
    return x, v, a, xh1, vh1, s1, c1


@nb.njit(cache=True, inline="always")
def _flown(lin, row, t0, y0, xh, vh, t):
    """The state (x_s, v_s, x_g, v_g) and the beam's acceleration at t of the linear motion
    (row 0 free flight, 1 the locked damper) through the knot (t0, y0), whose beam has the
    homogeneous part (xh, vh) there (``_knot_homogeneous``), in closed form."""
    tau = t - t0
    x, v, a, _, _, _, _ = _beam_after(lin, row, t, tau, xh, vh)
    if row == 1:  # the grain moves with the beam
        return x, v, y0[2] + (x - y0[0]), v, a
    g = _entry(lin, row, L_G)
    return x, v, y0[2] + y0[3] * tau - 0.5 * g * tau * tau, y0[3] - g * tau, a


TOUCH = 1e-13  # m: a gap this small while closing is a contact's onset


@nb.njit(cache=True, inline="always")
def _cubic(c0, c1, c2, c3, s):
    return c0 + s * (c1 + s * (c2 - s * c3))


@nb.njit(cache=True)
def _safe(gap, rate, curv, bound_a, bound_j, span):
    """How far ahead a gap surely stays positive, up to ``span``: the larger of the first roots
    of two lower bounds, gap + rate s - bound_a s^2 / 2 (|gap''| <= bound_a) and
    gap + rate s + curv s^2 / 2 - bound_j s^3 / 6 (|gap'''| <= bound_j). A gap at zero that
    opens (rate > 0, or rate = 0 and curv > 0) is safe for a while by the same bounds."""
    gap = max(gap, 0.0)  # a negative gap here is the rounding of a release's snap to zero
    safe = (rate + math.sqrt(max(rate * rate + 2.0 * bound_a * gap, 0.0))) / bound_a
    if safe >= span:
        return span
    c0, c1, c2, c3 = gap, rate, 0.5 * curv, bound_j / 6.0
    # the cubic's turning points split [0, span] into monotone pieces: the first root is in the
    # first piece that ends at or below zero
    lo = 0.0
    ends = (span, span, span)
    disc = c2 * c2 + 3.0 * c3 * c1  # turning points: 3 c3 s^2 - 2 c2 s - c1 = 0
    if disc > 0.0:
        q = c2 + math.copysign(math.sqrt(disc), c2)  # no cancellation when c3 is tiny
        if q != 0.0:
            s1, s2 = q / (3.0 * c3), -c1 / q
            ends = (min(s1, s2), max(s1, s2), span)
    for hi in ends:
        if hi <= lo or hi > span:
            continue
        if _cubic(c0, c1, c2, c3, hi) > 0.0:
            lo = hi
            continue
        c_lo, c_hi = _cubic(c0, c1, c2, c3, lo), _cubic(c0, c1, c2, c3, hi)
        for _ in range(8):  # false position on the monotone piece, keeping the positive side
            mid = lo + (hi - lo) * c_lo / (c_lo - c_hi)
            if not lo < mid < hi:
                mid = 0.5 * (lo + hi)
            c_mid = _cubic(c0, c1, c2, c3, mid)
            if c_mid > 0.0:
                lo, c_lo = mid, c_mid
            else:
                hi, c_hi = mid, c_mid
            if hi - lo <= 1e-12 * hi:
                break
        return max(safe, lo)
    return span


@nb.njit(cache=True)
def _touch(p, lin, t, s, c, xh, vh, xg, vg, dt, bound_a, bound_j, h_at_t, hdot):
    """The first instant in [0, dt] after t at which a wall's gap closes to ``TOUCH`` (free
    flight from the beam's homogeneous part (xh, vh), phase (s, c) = (sin wt, cos wt), and the
    grain at (xg, vg)): (wall, tau, evaluations); wall -1 when neither touches.

    Safe advance (``_safe``): each step goes only as far as a lower bound of every gap stays
    positive, so no step passes a zero of a gap, and a graze however short is found."""
    w, g, two_r = p[P_W], p[P_G], p[P_2R]
    alpha, w0sq = lin[L_ALPHA], lin[L_W0SQ]
    tau = 0.0
    xs_h, vs_h = xh, vh
    evals = 0
    while True:
        x, v, a = _beam(lin, 0, w, s, c, xs_h, vs_h)
        x_g = xg + vg * tau - 0.5 * g * tau * tau
        v_g = vg - g * tau
        step = np.inf
        nearest = -1
        smallest = np.inf
        for wall in range(2):
            if wall == 0:
                gap, rate, curv = x_g - x, v_g - v, -g - a
            else:
                gap, rate, curv = x + h_at_t + hdot * tau - x_g - two_r, v + hdot - v_g, a + g
            if gap < smallest:
                nearest, smallest = wall, gap
            if gap < TOUCH and rate <= 0.0:
                return wall, tau, evals
            step = min(step, _safe(gap, rate, curv, bound_a, bound_j, dt - tau))
        if tau + step >= dt:
            return -1, dt, evals
        if t + (tau + step) == t + tau:  # no progress in floating point: the gap is at zero
            return nearest, tau, evals
        tau += step
        evals += 1
        p11, p12, p21, p22 = _propagator(alpha, w0sq, tau)
        xs_h, vs_h = p11 * xh + p12 * vh, p21 * xh + p22 * vh
        s = math.sin(w * (t + tau))
        c = math.cos(w * (t + tau))


@nb.njit(cache=True)
def _fly(p, lin, t, y, mode, t_stop, h_at_t, hdot, kt, ky, kf, km, n, steps, max_steps):
    """Free flight (mode 0) or the locked damper (mode LOCKED) in closed form from t until the
    first contact onset or t_stop, storing a knot every ``L_H`` (the exact state there).

    Returns (status, t, y, f, wall, n, steps): wall >= 0 is the wall whose gap closed at t (not
    yet snapped to zero, its knot not yet stored); -1 at t_stop."""
    locked = (mode & LOCKED) != 0
    row = 1 if locked else 0
    w, g = p[P_W], p[P_G]
    s0 = math.sin(w * t)
    c0 = math.cos(w * t)
    xh, vh = _homogeneous(lin, row, w, s0, c0, y[0], y[1])
    norm = math.sqrt(_entry(lin, row, L_W0SQ) * xh * xh + vh * vh)  # never grows along the flight
    bound_a = (abs(g) + _entry(lin, row, L_AF) + _entry(lin, row, L_AH) * norm) * (1.0 + 1e-9) + 1e-300
    bound_j = _jerk_bound(lin, row, norm)
    x, v, xg, vg = y[0], y[1], y[2], y[3]
    work, loss = y[4], y[5]
    a = 0.0
    f = (v, a, vg, a if locked else -g, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the derivative at each step end
    status = OK
    wall = -1
    h = _entry(lin, row, L_H)
    t_ramp = t  # the ceiling is at h_at_t + hdot (t - t_ramp)
    while True:
        steps += 1
        status = _budget(steps, max_steps, n, kt.shape[0])
        if status != OK:
            break
        dt = h
        last = _reaches(t, dt, t_stop)
        if last:
            dt = t_stop - t
        full = not last
        if not locked:
            wall, tau, evals = _touch(
                p, lin, t, s0, c0, xh, vh, xg, vg, dt, bound_a, bound_j, h_at_t + hdot * (t - t_ramp), hdot
            )
            steps += evals
            if wall >= 0:
                dt, full, last = tau, False, False
        if dt > 0.0:
            xh, vh, dw, dl, _ = _advance(p, lin, row, s0, c0, xh, vh, dt, full)
            work += dw
            loss += dl
        t = t_stop if last else t + dt
        if full:  # a knot spacing on: the phase turns by the tabled angle
            cr, sr = _entry(lin, row, L_ROT), _entry(lin, row, L_ROT + 1)
            s0, c0 = s0 * cr + c0 * sr, c0 * cr - s0 * sr
        else:
            s0 = math.sin(w * t)
            c0 = math.cos(w * t)
        x_before = x
        x, v, a = _beam(lin, row, w, s0, c0, xh, vh)
        if not (math.isfinite(x) and math.isfinite(v)):
            status = NON_FINITE
            break
        if locked:
            xg += x - x_before
            vg = v
        else:
            xg += vg * dt - 0.5 * g * dt * dt
            vg -= g * dt
        y = (x, v, xg, vg, work, loss, y[6], y[7], s0, c0)
        f = (v, a, vg, a if locked else -g, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if wall >= 0 or last:
            break
        _store(kt, ky, kf, km, n, t, y, f, mode)
        n += 1
    return status, t, y, f, wall, n, steps


# --- after a contact's force has fallen to zero --------------------------------------------

FREE_TRIES = 4  # halvings of a free phase's step before it is handed back to the contact steps
FREE_STEPS = 24  # certified steps of one free phase before it is handed back
# The contact steps re-take a step up to the force's located zero (``_find_kink``), and land
# within their own error of it: k_c xi^(5/4) + c_c xi' there was up to 2.7e-3 of its elastic
# part at rtol 1e-5 on four cases. Within this slack it is taken as the zero: the force left
# out is at most the slack's share of the elastic force, and acts only until its true zero
# (tests/model/test_free.py holds the impacts to the reference).
KINK_SLACK = 1e-2


@nb.njit(cache=True, inline="always")
def _free_at(lin, t, xh, vh, xg, vg, tau):
    """Free flight tau after t from the beam's homogeneous part (xh, vh) and the grain at
    (xg, vg) at t: (x_s, v_s, a_s, x_g, v_g, xh, vh, sin, cos) at t + tau (``_flown``'s
    motion, with the homogeneous part and the phase it reaches)."""
    x, v, a, xh1, vh1, s1, c1 = _beam_after(lin, 0, t + tau, tau, xh, vh)
    g = lin[L_G]
    return x, v, a, xg + vg * tau - 0.5 * g * tau * tau, vg - g * tau, xh1, vh1, s1, c1


@nb.njit(cache=True)
def _free(p, lin, t, y, t_stop, h, wall, steps):
    """The motion after a contact's force has fallen to zero with the bodies still overlapping
    (one wall, a still ceiling at h), in closed form: the clamped force is zero, so the beam and
    the grain fly free until the overlap closes (the release) or the force might push again.

    The force's sign is that of B = k_c xi^(5/4) + c_c xi' (``_grip``). A step of d is taken
    only where B < 0 is certain over it: while B < 0 the overlap's rate is negative, so
    B' = 1.25 k_c xi^(1/4) xi' + c_c xi'' is at most 1.25 k_c xi_lo^(1/4) rate_hi +
    c_c xi''_hi, from bounds of the overlap xi_lo, its rate rate_hi and its acceleration
    xi''_hi over the step (the beam's jerk bounded as in ``_fly``; the grain's is zero). The
    overlap falls monotonically over a certified step, so its zero there (the release) is
    bracketed and located on the closed form. A step that halving cannot certify (a force that
    may push again), or a phase of ``FREE_STEPS`` steps or ``L_HERMITE`` (the phase is read by
    Hermite between its two knots), hands the motion back to the contact steps.

    Returns (outcome, t, y, steps): 0 the release (y at the overlap's zero, its far side), 1
    handed back, 2 at t_stop; the quadratures advanced over the phase (base work and beam loss
    by ``_advance``, contact loss the elastic energy the clamped force did not return)."""
    sign, offset = _wall_frame(wall, p, h)
    w, kc, cc = p[P_W], p[P_KC], p[P_CC]
    s0, c0 = y[8], y[9]  # exact at a knot
    xh, vh = _homogeneous(lin, 0, w, s0, c0, y[0], y[1])
    norm = math.sqrt(lin[L_W0SQ] * xh * xh + vh * vh)  # never grows in free flight
    jerk = _jerk_bound(lin, 0, norm)
    x, v, xg, vg = y[0], y[1], y[2], y[3]
    a = _beam(lin, 0, w, s0, c0, xh, vh)[2]
    work, loss = y[4], y[5]
    xi_start = _overlap(sign, offset, x, xg)
    limit = min(t_stop, t + lin[L_HERMITE])  # the phase's end at most: a span Hermite reads
    outcome = 1
    for k in range(FREE_STEPS):
        xi, rate, curv = _overlap(sign, offset, x, xg), sign * (v - vg), sign * (a + p[P_G])
        elastic = kc * max(xi, 0.0) * math.sqrt(math.sqrt(max(xi, 0.0)))
        grip = elastic + cc * rate
        if k == 0 and grip <= KINK_SLACK * elastic:
            grip = min(grip, 0.0)  # the force's located zero, re-stepped by the contact steps
        if grip > 0.0 or rate >= 0.0:
            break
        # the step: past the release that a parabola of the overlap predicts, within the limit
        disc = rate * rate - 2.0 * curv * xi
        span = limit - t
        if span <= 0.0:  # L_HERMITE passed without the release (a span Hermite reads)
            break
        d = span if disc < 0.0 else min(span, 3.0 * xi / (-rate + math.sqrt(disc)))
        sure = False
        for _ in range(FREE_TRIES):
            rate_hi = rate + max(0.0, curv * d + 0.5 * jerk * d * d)
            xi_lo = xi + rate * d + 0.5 * min(curv, 0.0) * d * d - jerk * d * d * d / 6.0
            slope = 1.25 * kc * math.sqrt(math.sqrt(max(xi_lo, 0.0))) * min(rate_hi, 0.0) + cc * (curv + jerk * d)
            if slope < 0.0 or grip + d * slope < 0.0:  # B(tau + s) <= B + s slope < 0 on (0, d]
                sure = True
                break
            d *= 0.5
        steps += 1
        if not sure:
            break
        at = _free_at(lin, t, xh, vh, xg, vg, d)
        g_hi = _overlap(sign, offset, at[0], at[3])
        if g_hi <= 0.0:  # the release is in the step: locate it
            lo, hi = 0.0, d
            g_lo = xi
            kept = 0
            for _ in range(100):
                if hi - lo <= 1e-15 * max(1.0, abs(t)):
                    break
                mid = lo + (hi - lo) * g_lo / (g_lo - g_hi)
                if not lo < mid < hi:
                    mid = 0.5 * (lo + hi)
                steps += 1
                probe = _free_at(lin, t, xh, vh, xg, vg, mid)
                lo, g_lo, hi, g_hi, kept = _illinois(
                    lo, g_lo, hi, g_hi, kept, mid, _overlap(sign, offset, probe[0], probe[3])
                )
            d = hi
            at = _free_at(lin, t, xh, vh, xg, vg, d)
            outcome = 0
        _, _, dw, dl, _ = _advance(p, lin, 0, s0, c0, xh, vh, d, False)
        work += dw
        loss += dl
        reached = outcome == 1 and d == span and limit == t_stop
        t = limit if outcome == 1 and d == span else t + d  # (limit is t_stop where reached)
        x, v, a, xg, vg, xh, vh, s0, c0 = at
        if reached:
            outcome = 2
        if outcome != 1:
            break
    xi_end = max(_overlap(sign, offset, x, xg), 0.0)
    contact_loss = y[6] + _hertz_energy(kc, max(xi_start, 0.0)) - _hertz_energy(kc, xi_end)
    return outcome, t, (x, v, xg, vg, work, loss, contact_loss, y[7], s0, c0), steps


@nb.njit(cache=True)
def _rest(p, lin, t, y, t_stop, h, wall, kt, ky, kf, km, n, steps, max_steps):
    """A rest on a wall (0 the floor, 1 a still ceiling at h; mode FLOOR | REST or
    CEILING | REST) in closed form from the knot y at t, until t_stop or a knot where the rest
    is no longer slow (``_slaved``; that knot stored: ``ended``).

    While the overlap changes linearly, the beam's position follows the locked damper's motion
    exactly (the centre of mass's equation, the overlap's share of the position having no
    acceleration). So the beam moves in the locked damper's closed form and the grain an
    overlap past the wall, and the overlap is set back onto its slaved value at every knot
    (``_rested``). Knots are the locked damper's spacing apart, or closer where the force
    changes fast (``REST_STEP``). The contact loss is the work, on the overlap's rate, of the damping's part
    of the contact force: the grain's share of the beam spring and damper's force (its impulse
    from ``_advance``) less the elastic part.

    Returns (status, t, y, ended, n, steps)."""
    mode = (FLOOR if wall == 0 else CEILING) | REST
    sign, offset = _wall_frame(wall, p, h)
    w, kc = p[P_W], p[P_KC]
    share = sign * p[P_MG] / (p[P_MS] + p[P_MG])  # the contact force per unit f_sd
    status = OK
    ended = False
    # the first knot's pace from its own state: at a rest's onset that is the state set onto
    # the slaved overlap, whose pace the onset's test (on the state before) did not measure
    pace = _slaved(y, p, wall)[4]
    while True:
        steps += 1
        status = _budget(steps, max_steps, n, kt.shape[0])
        if status != OK:
            break
        dt = min(_entry(lin, 1, L_H), REST_STEP / pace)
        last = _reaches(t, dt, t_stop)
        if last:
            dt = t_stop - t
        s0, c0 = y[8], y[9]  # exact at a knot
        xh, vh = _homogeneous(lin, 1, w, s0, c0, y[0], y[1])
        xi0, rate = _overlap(sign, offset, y[0], y[2]), sign * (y[1] - y[3])
        xh, vh, dw, dl, push = _advance(p, lin, 1, s0, c0, xh, vh, dt, not last and dt == _entry(lin, 1, L_H))
        t = t_stop if last else t + dt
        s0, c0 = math.sin(w * t), math.cos(w * t)
        x, v, _ = _beam(lin, 1, w, s0, c0, xh, vh)
        if not (math.isfinite(x) and math.isfinite(v)):
            status = NON_FINITE
            break
        xi1 = xi0 + rate * dt
        elastic = _hertz_energy(kc, xi1) - _hertz_energy(kc, xi0)
        x_g = x - sign * (xi1 - offset)
        y = (x, v, x_g, v - sign * rate, y[4] + dw, y[5] + dl, y[6] + rate * share * push - elastic, y[7], s0, c0)
        slow, xi, rate, _, pace = _slaved(y, p, wall)
        if slow:
            y = _rested(t, y, mode, p, h, xi, rate)
        ended = not slow
        if last:  # (the caller stores t_stop's knot)
            break
        f = _rhs(t, y, mode, p, h, 0.0, t)
        _store(kt, ky, kf, km, n, t, y, f, mode)
        n += 1
        if ended:
            break
    return status, t, y, ended, n, steps


@nb.njit(cache=True, nogil=True)
def integrate(p_in, y_init, mode_init, t_start, t_end, h_init, bt, bh, max_steps, capacity):
    """Integrate from t_start to t_end, in knot buffers of ``capacity`` first.

    Returns (status, t, y, mode, h, knots_t, knots_y, knots_f, knots_mode, impacts, attempts):
    knots are the accepted step ends (duplicated where the derivative jumps), with state and
    derivative for Hermite dense output; impacts one row per contact onset. A run that fills
    its buffers runs again from the start in buffers four times the size: the same run, as the
    buffers' size enters no decision of the integration.
    """
    while True:
        out = _integrate(p_in, y_init, mode_init, t_start, t_end, h_init, bt, bh, max_steps, capacity)
        if out[0] != FULL:
            return out
        capacity *= 4


@nb.njit(cache=True, nogil=True)
def _integrate(p_in, y_init, mode_init, t_start, t_end, h_init, bt, bh, max_steps, capacity):
    """``integrate`` in buffers of ``capacity``, stopping with FULL when they are full."""
    # The parameters and the linear motions' table as tuples: an array handed to a helper has its
    # references counted (atomically), and that took 27 % of case 1's kernel time in a profile
    # (perf); a tuple is a value. The same bits.
    p = to_fixed_tuple(p_in, N_PARAMS)
    t = t_start
    y = _phase(
        p,
        t,
        (y_init[0], y_init[1], y_init[2], y_init[3], y_init[4], y_init[5], y_init[6], y_init[7], 0.0, 0.0),
    )
    mode = mode_init
    hs = h_init
    two_r = p[P_2R]
    # The knots' times, states and derivatives in one allocation (views of it), the modes in
    # another: as four, the large ones of a long run were given back to the system when freed
    # and their pages faulted in again at the next call (+11 % on a decision's 50-period run in
    # buffers for 47,000 knots); one is reused.
    room = np.empty(9 * capacity)
    kt = room[:capacity]
    ky = room[capacity : 5 * capacity].reshape((capacity, 4))
    kf = room[5 * capacity :].reshape((capacity, 4))
    km = np.empty(capacity, np.int64)
    imp = np.full((64, N_IMPACT), np.nan)
    n_imp = 0
    open_imp = np.array([-1, -1])
    flight = p[P_METHOD] == FLIGHT
    rests = flight and p[P_REST] > 0.0
    rest_switch = False  # the step loop left a rest, or found one
    lin = to_fixed_tuple(_linear(p), N_TABLE)
    n = 0
    steps = 0
    status = OK

    clock = False  # stepping a contact in sigma, t = t_on + sigma^4 (method FLIGHT, still ceiling)
    t_on = 0.0
    hsg = 0.0  # the sigma step
    tau_max = 0.0  # the contact clock's span: then time again (a grain resting on a wall)
    hsg_max = 0.0  # the clock's step: of one size, shorter only where its error asks
    kinked = False  # this contact's force has fallen to zero once already
    while True:
        h_now, hdot = _height(bt, bh, t)
        # Closed damper: the grain is locked when the ceiling sits at 2r and does not rise.
        want_lock = h_now <= two_r * (1.0 + 1e-12) and hdot <= 0.0
        if want_lock and not (mode & LOCKED):
            e_before = _energy(t, y, mode, p, h_now)
            v = (p[P_MS] * y[1] + p[P_MG] * y[3]) / (p[P_MS] + p[P_MG])  # inelastic capture
            y = _with(y, y[0], v, v, y[6])
            mode = LOCKED
            y = _with(y, y[2], y[1], y[3], y[6] + e_before - _energy(t, y, mode, p, h_now))
            clock = False
        elif (mode & LOCKED) and not want_lock:
            mode = FLOOR  # released resting on the floor
            y = _with(y, y[0], y[1], y[1], y[6])
            hs = min(hs, _contact_step(p, 0.0))
        if mode & REST and (rest_switch or hdot != 0.0):  # a rest ended (a moving ceiling ends one)
            mode &= ~REST
            hs = min(hs, _contact_step(p, 0.0))
        elif rest_switch:  # the step loop found a rest
            mode |= REST
        rest_switch = False
        if n + ROOM > kt.shape[0]:  # (each inner loop checks its own room)
            status = FULL
            break
        t_piece = t  # the height is h_now + hdot (t - t_piece) until the next knot
        f0 = _rhs(t, y, mode, p, h_now, hdot, t_piece)
        _store(kt, ky, kf, km, n, t, y, f0, mode)
        n += 1
        if t >= t_end:
            break
        t_stop = min(t_end, _next_break(bt, t))
        if clock and hdot != 0.0:  # the ceiling starts to move: time again
            clock = False
        if clock:
            x = _clock_x(t_on, t)
            f0 = _madd(_ZERO, _dt_dx(x), f0)
        event_wall = -1
        fly = flight and (mode == 0 or mode & LOCKED) and _entry(lin, 1 if mode & LOCKED else 0, L_CLOSED) > 0.0
        if mode & REST:  # in the closed form (a rest begins only where it holds), to a knot
            status, t, y, rest_switch, n, steps = _rest(
                p, lin, t, y, t_stop, h_now, _wall_of(mode), kt, ky, kf, km, n, steps, max_steps
            )
            fly = True
        elif fly:  # from t_piece = t: the height at t is h_now
            status, t_ev, y1, f1, event_wall, n, steps = _fly(
                p, lin, t, y, mode, t_stop, h_now, hdot, kt, ky, kf, km, n, steps, max_steps
            )
            if event_wall < 0:
                t, y = t_ev, y1
            h_ev = h_now + hdot * (t_ev - t_piece)
        # Step until the next knot that must be stored twice (an event or a break).
        while not fly:
            steps += 1
            status = _budget(steps, max_steps, n, kt.shape[0])
            if status != OK:
                break
            if clock:
                x_stop = _clock_x(t_on, t_stop)
                hx = hsg
            else:
                x, x_stop = t, t_stop
                hs = min(hs, p[P_HMAX])
                hx = hs
            last = _reaches(x, hx, x_stop)
            if last:
                hx = x_stop - x
            y1, f1, err = _step_in(clock, x, y, f0, hx, mode, p, h_now, hdot, t_piece, t_on)
            h_start = h_now + hdot * (t - t_piece)
            finite = math.isfinite(y1[0]) and math.isfinite(y1[1]) and math.isfinite(y1[2]) and math.isfinite(y1[3])
            if not finite or err > 1.0:
                if not finite and hx < 1e-12:
                    status = NON_FINITE
                    break
                hx *= max(0.2, 0.9 * math.exp(-(0.125 if clock else 0.2) * math.log(err))) if finite else 0.1
                if clock:
                    hsg = hx
                else:
                    hs = hx
                    if hs < 1e-14 * max(1.0, abs(t)):
                        status = STEP_TOO_SMALL
                        break
                continue
            event_s = 2.0
            if not (mode & LOCKED):
                event_wall, event_s = _find_event(y, f0, y1, f1, hx, mode, p, h_start, hdot, two_r)
            kink_s = 2.0
            if flight and not kinked and hdot == 0.0 and (mode == FLOOR or mode == CEILING):
                kink_s = _find_kink(_wall_of(mode), y, f0, y1, f1, hx, p, h_start, two_r)
            if event_wall < 0 and kink_s > 1.0:
                x_new = x_stop if last else x + hx
                t = t_stop if last else (_clock_t(t_on, x_new) if clock else x_new)
                y = _phase(p, t, y1)
                f0 = f1
                if clock:  # back towards the step of one size
                    hx = hsg_max if err < 1e-10 else min(hsg_max, hx * max(0.2, 0.9 * math.exp(-0.125 * math.log(err))))
                    hsg = hx
                    if not last:
                        f_t = _madd(_ZERO, 1.0 / _dt_dx(x_new), f1)
                        if t - t_on > tau_max:  # a long contact: time again
                            clock = False
                            f0 = f_t
                            hs = _dt_dx(x_new) * hx
                        x = x_new
                else:
                    hx *= 5.0 if err < 1e-10 else min(5.0, max(0.2, 0.9 * math.exp(-0.2 * math.log(err))))
                    hs = hx
                    f_t = f1
                    one_wall = mode == FLOOR or mode == CEILING
                    if rests and not last and hdot == 0.0 and one_wall and _entry(lin, 1, L_CLOSED) > 0.0:
                        wall = _wall_of(mode)
                        slow, xi, rate, wc, _ = _slaved(y, p, wall)
                        sign, offset = _wall_frame(wall, p, h_now)
                        if (
                            slow
                            and abs(xi - _overlap(sign, offset, y[0], y[2])) <= REST_SCALE * xi
                            and abs(rate - sign * (y[1] - y[3])) <= REST_SCALE * wc * xi
                        ):  # a rest begins: the overlap's fast motion has died out
                            _store(kt, ky, kf, km, n, t, y, f_t, mode)
                            n += 1
                            y = _rested(t, y, mode | REST, p, h_now, xi, rate)
                            rest_switch = True
                            break
                if last:
                    break
                _store(kt, ky, kf, km, n, t, y, f_t, mode)
                n += 1
                continue
            if kink_s < event_s:  # the force has fallen to zero: a knot there, then time again
                y1, f1, _ = _step_in(clock, x, y, f0, hx * kink_s, mode, p, h_now, hdot, t_piece, t_on)
                x_new = x + hx * kink_s
                if clock:
                    t = _clock_t(t_on, x_new)
                    # the motion after the zero starts in time at a tenth of the step's rest: the
                    # whole rest (of a step of one size) passed rtol in position but let the
                    # energy quadratures drift, to a balance of 3e-5 on case 1 (1e-6 now)
                    hs = 0.1 * _dt_dx(x_new) * hx * (1.0 - kink_s)
                    clock = False
                else:
                    t = x_new
                    hs = max(hx * (1.0 - kink_s), 1e-3 * hx)
                y = _phase(p, t, y1)
                f0 = _rhs(t, y, mode, p, h_now, hdot, t_piece)
                kinked = True  # once a contact: the rest is left to the step control
                _store(kt, ky, kf, km, n, t, y, f0, mode)
                n += 1
                if _entry(lin, 0, L_CLOSED) == 0.0:
                    continue
                wall = _wall_of(mode)
                outcome, t_ev, y1, steps = _free(p, lin, t, y, t_stop, h_now, wall, steps)
                y1 = _phase(p, t_ev, y1)
                f1 = _rhs(t_ev, y1, mode, p, h_now, hdot, t_piece)
                if outcome == 0:  # released: the event below
                    event_wall = wall
                    h_ev = h_now
                    break
                t, y, f0 = t_ev, y1, f1
                if outcome == 2:  # at t_stop (the outer loop stores its knot)
                    break
                if t_ev > kt[n - 1]:  # handed back: the contact steps go on from a knot
                    _store(kt, ky, kf, km, n, t, y, f0, mode)
                    n += 1
                continue
            # Re-take the step up to the event.
            y1, f1, _ = _step_in(clock, x, y, f0, hx * event_s, mode, p, h_now, hdot, t_piece, t_on)
            if clock:
                x_new = x + hx * event_s
                t_ev = _clock_t(t_on, x_new)
                f1 = _madd(_ZERO, 1.0 / _dt_dx(x_new), f1)
                hs = _dt_dx(x_new) * hx
                clock = False
            else:
                t_ev = t + hx * event_s  # hx: the step as taken (cut at t_stop)
            y1 = _phase(p, t_ev, y1)
            h_ev = h_start + hdot * (hx * event_s)
            break
        if status != OK:
            break
        if event_wall >= 0:  # switch the wall's contact state at t_ev
            kinked = False
            _store(kt, ky, kf, km, n, t_ev, y1, f1, mode)
            n += 1
            e_before = _energy(t_ev, y1, mode, p, h_ev)
            bit = FLOOR if event_wall == 0 else CEILING
            if event_wall == 0:  # snap the located root to an exact zero gap
                y1 = _with(y1, y1[0], y1[1], y1[3], y1[6])
                rate = y1[1] - y1[3]
            else:
                y1 = _with(y1, y1[0] + h_ev - two_r, y1[1], y1[3], y1[6])
                rate = y1[3] - y1[1] - hdot
            if mode & bit:  # release
                mode &= ~bit
                j = open_imp[event_wall]
                if j >= 0:
                    imp[j, I_DUR] = t_ev - imp[j, I_T]
                    imp[j, I_VOUT] = -rate
                open_imp[event_wall] = -1
            else:  # onset
                mode |= bit
                if n_imp == imp.shape[0]:
                    grown = np.full((2 * n_imp, N_IMPACT), np.nan)
                    grown[:n_imp] = imp[:n_imp]
                    imp = grown
                imp[n_imp, I_T] = t_ev
                imp[n_imp, I_WALL] = event_wall
                imp[n_imp, I_VIN] = rate
                imp[n_imp, I_VS] = y1[1]
                imp[n_imp, I_VG] = y1[3]
                open_imp[event_wall] = n_imp
                n_imp += 1
                first = _contact_step(p, abs(rate))
                hs = min(hs, first)
                if flight and hdot == 0.0 and (mode == FLOOR or mode == CEILING):
                    # one wall in contact under a still ceiling: step the contact in its clock
                    clock = True
                    t_on = t_ev
                    t_c = first / p[P_CONTACT_FRAC]  # the Hertz contact time
                    clock_steps = CLOCK_STEPS * math.exp(0.125 * math.log(1e-5 / p[P_RTOL]))
                    hsg_max = math.sqrt(math.sqrt(t_c)) / max(clock_steps, 2.0)
                    hsg = hsg_max
                    tau_max = 4.0 * t_c  # four Hertz contact times
            # The snap moved the grain by the root's tolerance: book its energy as contact loss.
            y = _with(y1, y1[2], y1[1], y1[3], y1[6] + e_before - _energy(t_ev, y1, mode, p, h_ev))
            t = t_ev
        if status != OK:
            break
    y_out = np.empty(10)
    for i in range(10):
        y_out[i] = y[i]
    # Copies, not views: a view would keep the whole buffer alive, and a closed loop keeps
    # tens of thousands of short runs (a 30 min loop held 1.2 GB of mostly empty buffers).
    return (
        status,
        t,
        y_out,
        mode,
        hs,
        kt[:n].copy(),
        ky[:n].copy(),
        kf[:n].copy(),
        km[:n].copy(),
        imp[:n_imp].copy(),
        steps,
    )


@nb.njit(cache=True, inline="always")
def _span(kt, km, starts, lins, i):
    """Which closed form holds over the knot interval i: (its run's linear-motion table, the
    row), the row -1 where none does (a contact, a rest, a run of method DP5: the Hermite
    cubics). ``lins[k]`` is the table of the run whose knots begin at ``starts[k]``; a table
    whose row is not read in closed form (``L_READ`` 0) reads that run's motions by Hermite
    too. There is a table at least, from knot 0 on (``Trajectory.forms``)."""
    k = np.searchsorted(starts, i, side="right") - 1
    mode = km[i]
    if k < 0 or kt[i + 1] <= kt[i] or not (mode == 0 or mode == LOCKED):
        return 0, -1
    row = 1 if mode == LOCKED else 0
    return k, row if lins[k, row * N_LINEAR + L_READ] > 0.0 else -1


@nb.njit(cache=True, inline="always")
def _beam_in(kt, ky, kf, lin, row, xh, vh, i, s):
    """x_s, v_s and d v_s / ds at the fraction s of the knot interval i: the closed form where
    one holds (row >= 0; (xh, vh) the homogeneous part at the interval's first knot), the
    Hermite cubics of the knots' values and slopes otherwise (x_s's slopes the knots' v_s)."""
    t0 = kt[i]
    hs = kt[i + 1] - t0
    if row >= 0:
        x, v, _, _, a = _flown(lin, row, t0, ky[i], xh, vh, t0 + s * hs)
        return x, v, a * hs
    x = _hermite(ky[i, 0], ky[i, 1], ky[i + 1, 0], ky[i + 1, 1], hs, s)
    v = _hermite(ky[i, 1], kf[i, 1], ky[i + 1, 1], kf[i + 1, 1], hs, s)
    return x, v, _hermite_slope(ky[i, 1], kf[i, 1], ky[i + 1, 1], kf[i + 1, 1], hs, s)


@nb.njit(cache=True, nogil=True)
def dense(kt, ky, kf, km, starts, lins, times, lo, hi):
    """The dense output (x_s, v_s, x_g, v_g) at ``times`` (rows), each time in the knot interval
    that holds it (the first or last one beyond them): in free flight and the locked damper
    the closed form from the interval's first knot (``_span``), elsewhere the cubic Hermite
    interpolant of its two knots. Returns it and the index of the first time not within
    [lo, hi] (NaN included; -1 if none): ``Trajectory.at`` without numpy's temporaries, which
    cost five times the arithmetic on a closed loop's tick of laser samples."""
    n = kt.shape[0]
    out = np.empty((times.shape[0], 4))
    outside = -1
    known = -1  # the last interval read in closed form, whose knot's homogeneous part is (xh, vh)
    xh = vh = 0.0
    for j in range(times.shape[0]):
        t = times[j]
        if outside < 0 and not (lo <= t <= hi):
            outside = j
        i = min(max(np.searchsorted(kt, t, side="right") - 1, 0), n - 2)
        k, row = _span(kt, km, starts, lins, i)
        if row >= 0:
            if i != known:
                xh, vh = _knot_homogeneous(lins[k], row, kt[i], ky[i])
                known = i
            out[j, 0], out[j, 1], out[j, 2], out[j, 3], _ = _flown(lins[k], row, kt[i], ky[i], xh, vh, t)
            continue
        t0 = kt[i]
        dt = kt[i + 1] - t0
        s = (t - t0) / dt if dt > 0 else 0.0
        s2, s3 = s * s, s * s * s
        for c in range(4):
            out[j, c] = (
                (2 * s3 - 3 * s2 + 1) * ky[i, c]
                + (s3 - 2 * s2 + s) * dt * kf[i, c]
                + (-2 * s3 + 3 * s2) * ky[i + 1, c]
                + (s3 - s2) * dt * kf[i + 1, c]
            )
    return out, outside


@nb.njit(cache=True, nogil=True)
def beam_extrema(kt, ky, kf, km, starts, lins, t_from, t_to):
    """Turning points of x_s (v_s = 0) on the dense output (``dense``) within [t_from, t_to].

    Returns (times, values). A root of v_s is bracketed between knots and refined on v_s's
    closed form or cubic (``_beam_in``) by Newton's steps from the chord's root, a bisection
    wherever a step would leave the bracket, to 1e-15 of the interval; x_s there on the same
    (flat at the root: the root's error enters the value squared).
    """
    n = kt.shape[0]
    first = np.searchsorted(kt, t_from)  # the first knot at or after t_from (knots are in order)
    times = np.empty(n - first)
    values = np.empty(n - first)
    m = 0
    for i in range(first, n - 1):
        t0, t1 = kt[i], kt[i + 1]
        if t1 > t_to:
            break  # and every later interval ends past t_to too
        if t1 <= t0:
            continue
        v0, v1 = ky[i, 1], ky[i + 1, 1]
        if (v0 > 0.0) == (v1 > 0.0):
            continue
        k, row = _span(kt, km, starts, lins, i)
        lin = lins[k]
        xh, vh = _knot_homogeneous(lin, row, t0, ky[i]) if row >= 0 else (0.0, 0.0)
        lo, hi = 0.0, 1.0
        s = v0 / (v0 - v1)  # the chord's root, then Newton's steps, kept in the bracket
        for _ in range(60):
            _, vm, slope = _beam_in(kt, ky, kf, lin, row, xh, vh, i, s)
            if vm == 0.0:
                break
            if (vm > 0.0) == (v0 > 0.0):
                lo = s
            else:
                hi = s
            step = s - vm / slope if slope != 0.0 else -1.0
            if not (lo < step < hi):
                step = 0.5 * (lo + hi)  # Newton left the bracket: bisect
            done = abs(step - s) <= 1e-15 or hi - lo <= 1e-15
            s = step
            if done:
                break
        times[m] = t0 + s * (t1 - t0)
        values[m] = _beam_in(kt, ky, kf, lin, row, xh, vh, i, s)[0]
        m += 1
    return times[:m], values[:m]


@nb.njit(cache=True, nogil=True)
def period_amplitudes(kt, ky, kf, km, starts, lins, edges):
    """Half the peak-to-peak of x_s in each period [edges[k], edges[k + 1]]: its turning points
    there (``beam_extrema``) and its values at the two edges (the dense output), in one call.
    ``mean_amplitude``'s per-period values without numpy's temporaries: the same numbers, NaN
    propagating as numpy's maximum and minimum do."""
    periods = edges.shape[0] - 1
    ends, _ = dense(kt, ky, kf, km, starts, lins, edges, -np.inf, np.inf)
    hi = np.empty(periods)
    lo = np.empty(periods)
    for k in range(periods):
        hi[k] = _greater(ends[k, 0], ends[k + 1, 0])
        lo[k] = _lesser(ends[k, 0], ends[k + 1, 0])
    tr, xr = beam_extrema(kt, ky, kf, km, starts, lins, edges[0], edges[periods])
    for j in range(tr.shape[0]):
        k = min(max(np.searchsorted(edges, tr[j], side="right") - 1, 0), periods - 1)
        hi[k] = _greater(hi[k], xr[j])
        lo[k] = _lesser(lo[k], xr[j])
    return 0.5 * (hi - lo)


@nb.njit(cache=True, inline="always")
def _greater(a, b):
    """numpy's maximum of two floats: NaN if either is."""
    if a != a or b != b:
        return np.nan
    return a if a >= b else b


@nb.njit(cache=True, inline="always")
def _lesser(a, b):
    """numpy's minimum of two floats: NaN if either is."""
    if a != a or b != b:
        return np.nan
    return a if a <= b else b
