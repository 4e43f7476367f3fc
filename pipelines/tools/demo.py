"""A short demonstration of the engine: the closed damper against a tuned height (case 1)."""

from __future__ import annotations

import time

import atpid
from atpid.decision.objective import steady_amplitude


def main() -> None:
    plant = atpid.Plant(grain_mass=0.1)
    amplitude = 0.02
    a_pred = atpid.simplified_amplitude(plant, amplitude)
    h_pred = atpid.predict_height(plant, a_pred)
    print(f"Paper case 1: A = {amplitude} m, grain 10 % of the whole mass, f = {plant.resonance_hz:.3f} Hz")
    print(f"  Simplified Model amplitude A_pred = {a_pred:.4f} m, Eq. (15) height h_pred = {h_pred:.4f} m")
    closed = atpid.simulate(plant, amplitude, plant.closed_height, 12.0)
    print(f"  closed damper (h = 2r), steady amplitude: {steady_amplitude(closed):.4f} m")
    start = time.perf_counter()
    damped = atpid.simulate(plant, amplitude, 0.3922, 5.0)
    elapsed = time.perf_counter() - start
    x_od = steady_amplitude(damped)
    print(
        f"  ceiling at h = 0.3922 m, steady amplitude: {x_od:.4f} m "
        f"({100 * (1 - x_od / steady_amplitude(closed)):.0f} % less), "
        f"{len(damped.impacts)} impacts in 5 s, simulated in {1e3 * elapsed:.1f} ms"
    )


if __name__ == "__main__":
    main()
