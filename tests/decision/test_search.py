"""The searches on landscapes whose answer is known: a falling branch up to a cliff (the shape
the cliff search is built for), a plateau that beats the edge, and a smooth bowl for the
classical searches."""

import math

import numpy as np
import pytest

from atpid.decision.search import TuningSettings, bounded_minimum, brute_force_scan, cliff_search

EDGE = 0.40  # m


def cliff(h: float) -> float:
    """The response falls with the height up to the edge, then jumps to a plateau 50 % higher."""
    return 0.1 * (1.0 - 0.5 * h / EDGE) if h <= EDGE else 0.075


def test_the_cliff_search_closes_on_the_edge_from_the_falling_branch():
    """From h_PCA below the edge (where the PCA puts it: 10-14 % low), wherever it starts."""
    settings = TuningSettings()
    for start in (0.2, 0.3, 0.38):
        result = cliff_search(cliff, start, settings=settings)
        assert result.height <= EDGE and result.height == pytest.approx(EDGE, rel=2 * settings.height_tolerance)
        assert result.response_amplitude == pytest.approx(cliff(result.height))
        assert result.candidates.kept.sum() >= 1


def test_a_plateau_that_beats_the_edge_by_more_than_the_tolerance_is_taken():
    def low_plateau(h):
        return cliff(h) if h <= EDGE else (0.03 if 0.55 < h < 0.75 else 0.075)

    result = cliff_search(low_plateau, 0.35, settings=TuningSettings())
    assert 0.55 < result.height < 0.75 and result.response_amplitude == 0.03


# a learned start's narrow search (pca.start=learned: learned_step, learned_runs, no probes)
NARROW = TuningSettings(step_fraction=0.03, probes=0, max_iterations=6)


def two_branches(h: float) -> float:
    """The prediction 0.38 m lies 5 % below a cliff edge at 0.40 m (the response there 0.05), where
    one value at 0.38 (0.0525) loses to a node's height on another branch (0.051 at 0.70 m,
    rising 0.05 a metre around it)."""
    return cliff(h) if h <= 0.55 else 0.051 + 0.05 * abs(h - 0.70)


def test_a_candidate_that_beats_the_start_gets_its_bracket_and_the_start_keeps_its_own():
    """On a cliff, one value at the start is not its bracket's best: both brackets are searched,
    each within its own budget, the candidates judged beyond them, and the edge is found; a
    candidate that loses to the start costs its one value alone."""
    result = cliff_search(two_branches, 0.38, settings=NARROW, climb_margin=0.01, candidates=(0.70,))
    assert result.height <= EDGE and result.response_amplitude < 0.0505
    assert two_branches(0.70) < two_branches(0.38)
    heights = result.candidates.height
    assert heights.between(0.65, 0.75).sum() > 1  # the candidate's bracket was searched too
    assert result.evaluations <= 1 + 2 * NARROW.max_iterations - 1
    # a candidate that loses to the start: judged once, the start's bracket alone
    lost = cliff_search(two_branches, 0.38, settings=NARROW, climb_margin=0.01, candidates=(1.5,))
    assert lost.candidates.height.between(1.4, 1.6).sum() == 1
    assert lost.evaluations <= 1 + NARROW.max_iterations and lost.height == result.height


def test_the_search_respects_its_bounds_and_refuses_a_bad_start():
    result = cliff_search(cliff, 0.3, settings=TuningSettings(), bounds=(0.1, 0.35))
    assert result.candidates.height.between(0.1, 0.35).all() and result.height == pytest.approx(0.35)
    with pytest.raises(ValueError, match="h_start=-1"):
        cliff_search(cliff, -1.0)


def test_the_classical_searches_find_a_bowls_minimum():
    def bowl(h):
        return (h - 0.37) ** 2 + 0.01

    scan = brute_force_scan(bowl, np.linspace(0.1, 1.0, 91))
    assert scan.height == pytest.approx(0.37, abs=0.005) and scan.evaluations == 91
    brent = bounded_minimum(bowl, (0.1, 1.0), xatol=1e-6)
    assert brent.height == pytest.approx(0.37, abs=1e-5) and math.isclose(brent.response_amplitude, 0.01, rel_tol=1e-9)
