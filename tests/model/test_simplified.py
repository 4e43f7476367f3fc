import math

import pytest

import atpid


def test_paper_case_1_numbers(paper_plant):
    a_pred = atpid.simplified_amplitude(paper_plant, 0.02)
    assert a_pred == pytest.approx(0.1826, rel=1e-3)  # Sec. 3.2
    velocity = 2 * math.pi * paper_plant.resonance_hz * a_pred  # Eq. (16)
    assert velocity == pytest.approx(6.27, rel=1e-3)
    assert atpid.predict_height(paper_plant, a_pred) == pytest.approx(0.5496, rel=1e-3)  # Eq. (15)


def test_simplified_model_is_the_linear_beam_alone(paper_plant):
    """Eq. (23) equals |X/U| of m x'' + c x' + k x = k u + c u' at any frequency."""
    for f in (2.0, 5.47, 5.765, 9.0):
        w = 2 * math.pi * f
        k, c, m = paper_plant.stiffness, paper_plant.damping, paper_plant.beam_mass
        expected = 0.01 * abs(complex(k, c * w) / complex(k - m * w * w, c * w))
        assert atpid.simplified_amplitude(paper_plant, 0.01, f) == pytest.approx(expected, rel=1e-12)


def test_height_without_gravity_is_half_a_period_of_flight():
    plant = atpid.Plant(gravity=0.0)
    a_pred = 0.1
    f = plant.resonance_hz
    assert atpid.predict_height(plant, a_pred) == pytest.approx(plant.closed_height + math.pi * a_pred)
    assert atpid.predict_height(plant, a_pred, f) == atpid.predict_height(plant, a_pred)


def test_small_amplitudes_clamp_at_the_closed_height(paper_plant):
    raw = atpid.predict_height(paper_plant, 0.005, clamp=False)
    assert raw < paper_plant.closed_height  # Eq. (15) goes below 2r at small amplitudes
    assert atpid.predict_height(paper_plant, 0.005) == paper_plant.closed_height
    assert atpid.clamp_height(paper_plant, raw) == (paper_plant.closed_height, True)
    assert atpid.clamp_height(paper_plant, 10.0) == (paper_plant.max_height, True)
    assert atpid.clamp_height(paper_plant, 0.3) == (0.3, False)


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf")])
def test_bad_amplitude(paper_plant, bad):
    with pytest.raises(ValueError, match="amplitude"):
        atpid.simplified_amplitude(paper_plant, bad)
    with pytest.raises(ValueError, match="response_amplitude"):
        atpid.predict_height(paper_plant, bad)
    with pytest.raises(ValueError, match="frequency"):
        atpid.simplified_amplitude(paper_plant, 0.02, bad)


def test_the_closed_damper_at_resonance_reaches_the_response_bound_and_nothing_passes_it(paper_plant):
    """X <= A hypot(k, c w) / (c w): equality for the closed damper at its own resonance, below it
    off resonance, and the grain's impacts (a loss) keep a run's steady response under it."""
    from atpid.decision.objective import steady_amplitude
    from atpid.model.simplified import response_bound

    a = 0.02
    bound = response_bound(paper_plant, a)
    assert atpid.closed_amplitude(paper_plant, a) == pytest.approx(bound, rel=1e-12)
    off = 1.1 * paper_plant.resonance_hz
    assert atpid.closed_amplitude(paper_plant, a, off) < 0.5 * response_bound(paper_plant, a, off)
    for height in (0.05, 0.2, 0.39, 1.0):
        run = atpid.simulate(paper_plant, a, height, 12.0)
        assert steady_amplitude(run) < bound, height
