import pytest

import atpid


@pytest.fixture(scope="session")
def paper_plant():
    return atpid.Plant(grain_mass=0.1)


@pytest.fixture(scope="session")
def tight():
    """Tolerances for trajectory-level comparisons."""
    return atpid.SolverSettings(rtol=1e-8, atol=1e-11)
