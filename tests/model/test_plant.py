import math

import numpy as np
import pytest

import atpid


def test_paper_defaults_and_derived_quantities():
    plant = atpid.Plant()
    assert plant.grain_kg == pytest.approx(0.0362, rel=1e-3)  # mu = 0.1 of the whole mass
    assert plant.grain_kg / (plant.beam_mass + plant.grain_kg) == pytest.approx(0.1)
    assert plant.resonance_hz == pytest.approx(5.470, abs=1e-3)  # Eq. (19)
    assert plant.natural_hz == pytest.approx(5.765, abs=1e-3)  # Eq. (20)
    assert plant.closed_height == pytest.approx(0.017)
    e_eff = 1 / (2 * (1 - 0.36**2) / 3.5e9)
    assert plant.contact_stiffness == pytest.approx(4 / 3 * e_eff * math.sqrt(0.0085))
    assert plant.contact_damping == pytest.approx(2 * math.sqrt(plant.contact_stiffness * plant.grain_kg))


def test_rest_state_is_static_equilibrium():
    plant = atpid.Plant(grain_mass=0.2)
    x_s, v_s, x_g, v_g = plant.rest_state()
    assert v_s == v_g == 0
    # the spring carries both weights; the floor carries the grain's through its overlap
    assert plant.stiffness * x_s == pytest.approx(-plant.total_mass * plant.gravity)
    overlap = x_s - x_g
    assert plant.contact_stiffness * overlap**1.5 == pytest.approx(plant.grain_kg * plant.gravity)


def test_gravity_may_be_zero_or_other_bodies():
    assert atpid.Plant(gravity=0.0).beam_equilibrium == 0.0
    assert atpid.Plant(gravity=1.62).gravity == 1.62


@pytest.mark.parametrize(
    "field, value",
    [
        ("beam_mass", 0.0),
        ("beam_mass", -1.0),
        ("stiffness", 0.0),
        ("damping", -0.1),
        ("grain_radius", 0.0),
        ("grain_mass", 0.0),
        ("grain_mass", 1.0),
        ("grain_mass", 1.5),
        ("gravity", -9.81),
        ("gravity", float("nan")),
        ("max_height", 0.017),
        ("grain_youngs", 0.0),
        ("wall_poisson", 0.5),
        ("contact_damping_factor", -1.0),
        ("stiffness", float("inf")),
        ("beam_mass", "heavy"),
    ],
)
def test_invalid_field_names_field_and_value(field, value):
    with pytest.raises(ValueError, match=field) as err:
        atpid.Plant(**{field: value})
    assert repr(value) in str(err.value) or str(value) in str(err.value)


def test_plant_is_frozen():
    plant = atpid.Plant()
    with pytest.raises(AttributeError):
        plant.grain_mass = 0.3
    assert plant.replace(grain_mass=0.3).grain_mass == 0.3
    assert np.isfinite(plant.rest_state()).all()
