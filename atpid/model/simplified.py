"""The Simplified Model (SM) and the PCA height prediction of the unknown-system form.

The SM is the beam alone (mass m_s, grain ignored) under kinematic excitation, Eqs. (17)-(23).
Its steady response amplitude feeds Eq. (15)-(16), the first predicted ceiling height.
"""

from __future__ import annotations

import math

from atpid.model.plant import Plant
from atpid.settings import is_number, require_positive


def excitation_frequency(plant: Plant, frequency: float | None) -> float:
    """The excitation frequency in Hz: the given one, or the closed-damper resonance Eq. (19)."""
    if frequency is None:
        return plant.resonance_hz
    return float(require_positive("frequency", frequency, unit="Hz"))


def simplified_amplitude(plant: Plant, amplitude: float, frequency: float | None = None) -> float:
    """Steady amplitude A_pred (m) of the beam alone under u_s = A sin(2 pi f t), Eq. (23).

    Parameters
    ----------
    plant : Plant
    amplitude : float
        Base excitation amplitude A in m.
    frequency : float, optional
        Excitation frequency f in Hz; default the closed-damper resonance, Eq. (19).
    """
    amplitude = float(require_positive("amplitude", amplitude, unit="m"))
    f = excitation_frequency(plant, frequency)
    omega = 2 * math.pi * f
    m, k, c = plant.beam_mass, plant.stiffness, plant.damping
    d_red = amplitude * math.hypot(k, c * omega)  # Eq. (21)
    beta = c / (2 * m)
    omega0_sq = k / m
    return d_red / (m * math.sqrt(4 * beta**2 * omega**2 + (omega**2 - omega0_sq) ** 2))  # Eq. (23)


def simplified_phase(plant: Plant, frequency: float | None = None) -> float:
    """Phase lag (rad) of the SM response behind the base motion u_s = A sin(2 pi f t).

    Eq. (22) writes the response as A_pred sin(2 pi f t) and drops this lag; the model-based
    loop needs it to start the Complex Model at the excitation phase matching the SM state.
    """
    omega = 2 * math.pi * excitation_frequency(plant, frequency)
    m, k, c = plant.beam_mass, plant.stiffness, plant.damping
    # x/u = (k + i c w) / (k - m w^2 + i c w)
    return math.atan2(c * omega, k - m * omega**2) - math.atan2(c * omega, k)


def closed_amplitude(plant: Plant, amplitude: float, frequency: float | None = None) -> float:
    """Steady amplitude X_ud (m) of the closed damper: one body of mass m_s + m_g, linear.

    Parameters
    ----------
    plant : Plant
    amplitude : float
        Base excitation amplitude A (m).
    frequency : float, optional
        Excitation frequency (Hz); the closed damper's resonance by default.
    """
    amplitude = float(require_positive("amplitude", amplitude, unit="m"))
    omega = 2 * math.pi * excitation_frequency(plant, frequency)
    k, c, mass = plant.stiffness, plant.damping, plant.total_mass
    return amplitude * math.hypot(k, c * omega) / math.hypot(k - mass * omega**2, c * omega)


def response_bound(plant: Plant, amplitude: float, frequency: float | None = None) -> float:
    """The largest steady amplitude (m) that base motion of ``amplitude`` can drive the beam to.

    Over a steady period the beam's spring and inertia do no net work, and the grain (at a fixed
    ceiling) only takes energy out, so the base's power through spring and damper pays at least
    the beam's own damping loss: ``c <v^2> <= rms(k u + c u') rms(v)``. For a response at the
    excitation's frequency that is ``X <= A hypot(k, c w) / (c w)``, which the closed damper
    reaches at its resonance and no damper exceeds.
    """
    amplitude = float(require_positive("amplitude", amplitude, unit="m"))
    omega = 2 * math.pi * excitation_frequency(plant, frequency)
    return amplitude * math.hypot(plant.stiffness, plant.damping * omega) / (plant.damping * omega)


def clamp_height(plant: Plant, height: float) -> tuple[float, bool]:
    """Clamp a commanded height to [2r, max_height]; returns (height, clamped?).

    Decision: Eq. (15) goes below 2r at small amplitudes; the ceiling cannot.

    Parameters
    ----------
    plant : Plant
        Its closed height 2r and ``max_height`` bound the travel.
    height : float
        The commanded height (m).
    """
    if not is_number(height):
        raise ValueError(f"height={height!r}: must be a finite number (m)")
    clamped = min(max(height, plant.closed_height), plant.max_height)
    return clamped, clamped != height


def predict_height(
    plant: Plant,
    response_amplitude: float,
    frequency: float | None = None,
    *,
    clamp: bool = True,
) -> float:
    """Predicted container height h_pred (m) from a response amplitude, Eqs. (15)-(16).

    The grain leaves the floor with the beam's peak velocity V = 2 pi f A_pred (Eq. 16) when the
    beam passes its equilibrium, and must reach the ceiling half a period later (Eq. 15):
    ``h_pred = 2r + V / (2f) - g (1 / 2f)^2 / 2``.

    Parameters
    ----------
    plant : Plant
    response_amplitude : float
        Beam response amplitude A_pred in m (the SM's, or a measured one).
    frequency : float, optional
        Vibration frequency in Hz; default the closed-damper resonance, Eq. (19).
    clamp : bool
        Clamp to [2r, max_height] ; ``clamp_height`` tells whether it bit.
    """
    a_pred = float(require_positive("response_amplitude", response_amplitude, unit="m"))
    f = excitation_frequency(plant, frequency)
    velocity = 2 * math.pi * f * a_pred  # Eq. (16)
    half_period = 1.0 / (2.0 * f)
    try:
        height = plant.closed_height + velocity * half_period - plant.gravity * half_period**2 / 2  # Eq. (15)
    except OverflowError:
        height = math.nan
    if not math.isfinite(height):
        raise ValueError(
            f"frequency={f!r}: a half period of {half_period:.3g} s, too long for Eq. (15) to give a height"
        )
    return clamp_height(plant, height)[0] if clamp else height
