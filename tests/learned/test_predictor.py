"""The height predictor: it refuses what it does not know, reproduces what it was fitted on,
survives its file, and its shipped record is what a recomputation gives."""

import math

import numpy as np
import pandas as pd
import pytest

import atpid
from atpid.learned.labels import dense_label
from atpid.learned.predictor import KINDS, HeightPredictor, shipped_predictor

PAPER = atpid.Plant(grain_mass=0.1, max_height=60.0)


def synthetic_map(law) -> pd.DataFrame:
    """A design map's table on a regular grid whose h_opt is ``law(A, mu, g)``."""
    a, m, g = np.meshgrid(np.geomspace(0.0025, 0.9, 12), np.linspace(0.05, 0.45, 6), [0.0, 1.62, 3.71, 9.81])
    a, m, g = a.ravel(), m.ravel(), g.ravel()
    return pd.DataFrame(dict(amplitude=a, grain_mass=m, gravity=g, h_opt=law(a, m, g), status="ok"))


def linear_law(a, m, g):
    """The paper's form h = a(mu, g) A + b(mu, g), linear in mu and g at each A."""
    return (3.0 + 4.0 * m - 0.05 * g) * a + 0.02 + 0.01 * m + 0.002 * g


@pytest.mark.parametrize("kind", KINDS)
def test_a_fitted_predictor_reproduces_its_training_points(kind):
    table = synthetic_map(linear_law)
    predictor = HeightPredictor.fit(table, PAPER, kind=kind)
    h = predictor.predict(table.amplitude, table.grain_mass, table.gravity)
    error = np.abs(h - table.h_opt) / table.h_opt
    # the linear law holds exactly, the interpolations reproduce their nodes, the network its fit
    assert error.max() < {"linear_law": 1e-9, "pchip": 1e-12, "interpolation": 1e-12, "network": 0.03}[kind]


def test_the_pchip_kind_is_scipys_monotone_cubic_per_axis_from_a_local_stencil():
    """On a rough grid (flats, sign changes, uneven nodes) the 4 x 4 x 4 stencil around each
    point gives scipy's RegularGridInterpolator(method="pchip") on the whole grid, in arrays and
    one point at a time alike; on 2 or 3 nodes an axis is linear or the 3-node cubic."""
    from scipy.interpolate import PchipInterpolator, RegularGridInterpolator

    from atpid.learned.predictor import _pchip, _pchip_one

    rng = np.random.default_rng(7)
    nodes = tuple(np.sort(rng.uniform(0.0, 3.0, n)) for n in (9, 6, 4))
    values = np.minimum(rng.normal(size=(9, 6, 4)), 0.6)  # flat tops
    at = tuple(rng.uniform(axis[0], axis[-1], 400) for axis in nodes)
    full = RegularGridInterpolator(nodes, values, method="pchip")(np.column_stack(at))
    assert np.abs(_pchip(values, nodes, at) - full).max() < 1e-12
    lists = values.tolist(), tuple(axis.tolist() for axis in nodes)
    one = [_pchip_one(*lists, tuple(float(x[i]) for x in at)) for i in range(40)]
    assert one == pytest.approx(full[:40], abs=1e-12)
    # an axis of 3 nodes: scipy's 1-D pchip along it, the others of one cell
    x = np.array([0.0, 0.7, 2.0])
    y = np.array([0.3, -0.2, 0.9])
    grid = np.broadcast_to(y[:, None, None], (3, 2, 2)).copy()
    t = np.linspace(0.0, 2.0, 50)
    line = _pchip(grid, (x, np.array([0.0, 1.0]), np.array([0.0, 1.0])), (t, np.full(50, 0.4), np.full(50, 0.6)))
    assert np.abs(line - PchipInterpolator(x, y)(t)).max() < 1e-12


def test_where_the_map_jumps_the_pchip_kind_neither_overshoots_nor_leaves_its_cell():
    """A monotone cubic per axis: across a jump between two branches (h = 3 A, then 6 A) the
    prediction rises with A and stays within each cell's two node values; where a cell's
    stencil lies on one branch it is that branch (pchip is exact on data linear in log A)."""
    table = synthetic_map(lambda a, m, g: np.where(a < 0.05, 3.0, 6.0) * a)
    predictor = HeightPredictor.fit(table, PAPER)
    a = np.geomspace(0.0025, 0.9, 2000)
    h = predictor.predict(a, 0.2, 3.71)  # mu and g on nodes: the amplitude's cubic alone
    assert np.all(np.diff(h) > 0)
    nodes = np.unique(table.amplitude)
    at_nodes = predictor.predict(nodes, 0.2, 3.71)
    cell = np.clip(np.searchsorted(nodes, a, side="right") - 1, 0, len(nodes) - 2)
    assert np.all(h >= at_nodes[cell] * (1 - 1e-12)) and np.all(h <= at_nodes[cell + 1] * (1 + 1e-12))
    assert np.allclose(h[a < 0.02] / a[a < 0.02], 3.0, rtol=1e-12)
    assert np.allclose(h[a > 0.11] / a[a > 0.11], 6.0, rtol=1e-12)


def test_the_interpolation_is_continuous_in_gravity_between_and_across_the_maps_levels():
    predictor = HeightPredictor.fit(synthetic_map(linear_law), PAPER)
    g = np.linspace(0.0, 9.81, 400)
    h = predictor.predict(0.05, 0.2, g)
    assert np.all(np.abs(np.diff(h)) < 1e-3 * h[:-1])  # no jump, at the levels or between them
    # between the levels it follows the law (linear in g; the interpolation is linear in log h) to 1 %
    assert h[200] == pytest.approx(linear_law(0.05, 0.2, g[200]), rel=1e-2)


@pytest.mark.parametrize("kind", KINDS)
def test_a_saved_and_loaded_predictor_predicts_identically(kind, tmp_path):
    predictor = HeightPredictor.fit(synthetic_map(linear_law), PAPER, kind=kind, source="abc")
    path = predictor.save(tmp_path / "p.npz")
    loaded = HeightPredictor.load(path)
    a = np.geomspace(0.003, 0.8, 50)
    assert np.array_equal(predictor.predict(a, 0.3, 2.5), loaded.predict(a, 0.3, 2.5))
    assert (loaded.kind, loaded.source, loaded.domain, loaded.plant) == (kind, "abc", predictor.domain, predictor.plant)


def test_predictions_are_vectorised_and_agree_with_one_at_a_time():
    predictor = shipped_predictor()
    a, m, g = np.geomspace(0.003, 0.8, 7), np.linspace(0.06, 0.44, 7), np.linspace(0.0, 9.8, 7)
    together = predictor.predict(a, m, g)
    assert together.shape == (7,)
    assert together == pytest.approx([float(predictor.predict(*p)) for p in zip(a, m, g, strict=True)], rel=1e-12)
    assert predictor.predict(a[:, None], m[None, :], 9.81).shape == (7, 7)


@pytest.mark.parametrize(
    "plant, amplitude, key",
    [
        (PAPER, 0.001, "amplitude=0.001"),
        (PAPER, 1.5, "amplitude=1.5"),
        (PAPER, math.nan, "amplitude=nan"),
        (PAPER.replace(grain_mass=0.5), 0.02, "grain_mass=0.5"),
        (PAPER.replace(gravity=24.8), 0.02, "gravity=24.8"),
        (PAPER.replace(stiffness=500.0), 0.02, "plant.stiffness=500.0"),
        (PAPER.replace(grain_radius=0.01), 0.02, "plant.grain_radius=0.01"),
        (PAPER.replace(contact_damping_factor=1.0), 0.02, "plant.contact_damping_factor=1.0"),
        (PAPER.replace(max_height=0.2), 0.2, "plant.max_height=0.2"),
    ],
)
def test_the_predictor_refuses_what_it_does_not_know(plant, amplitude, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")) as error:
        atpid.predict_optimal_height(plant, amplitude)
    assert "\n" not in str(error.value)


def test_max_height_does_not_make_a_plant_different():
    assert atpid.predict_optimal_height(PAPER, 0.02) == atpid.predict_optimal_height(
        PAPER.replace(max_height=5.0), 0.02
    )


def test_bad_arrays_and_bad_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match="grain_mass=0.6"):
        shipped_predictor().predict([0.01, 0.02], [0.1, 0.6], 9.81)
    bad = tmp_path / "not.npz"
    bad.write_text("hello")
    with pytest.raises(ValueError, match="not a predictor atpid wrote"):
        HeightPredictor.load(bad)
    with pytest.raises(TypeError, match="plant='x'"):
        atpid.predict_optimal_height("x", 0.02)


def test_the_shipped_predictor_is_small_and_records_the_paper_plant_and_its_domain():
    from atpid.learned.predictor import SHIPPED

    assert SHIPPED.stat().st_size < 300_000
    p = shipped_predictor()
    assert p.plant == {k: getattr(atpid.Plant(), k) for k in p.plant}
    assert p.domain["amplitude"] == pytest.approx((0.0025, 0.9)) and p.domain["gravity"] == (0.0, 9.81)
    assert p.source and p.recorded["points"] >= 100


def test_the_shipped_files_recorded_error_matches_a_recomputation():
    """Two of its held-out points, labelled again by dense scans and predicted again: the
    numbers the file records (labelled by the default integrator, closed-form flight)."""
    p = shipped_predictor()
    held = p.heldout.frame
    for i in (0, 1):
        row = held.iloc[i]
        plant = PAPER.replace(grain_mass=row.grain_mass, gravity=row.gravity)
        label = dense_label(plant, row.amplitude)
        assert label["h_dense"] == pytest.approx(row.h_dense, rel=1e-9)
        assert label["x_dense"] == pytest.approx(row.x_dense, rel=1e-9)
        assert float(p.predict(row.amplitude, row.grain_mass, row.gravity)) == pytest.approx(row.h_predicted, rel=1e-12)
    err = p.heldout.height_error_pct
    assert p.recorded["median_error_pct"] == pytest.approx(np.median(err))


def test_a_decision_started_from_the_predictor_runs_no_loop_and_few_runs():
    plant = atpid.Plant(grain_mass=0.1)
    settings = atpid.DecisionSettings(atpid.PCASettings(start="learned"))
    learned = atpid.optimise_height(plant, 0.02, settings)
    default = atpid.optimise_height(plant, 0.02)
    assert learned.loop_outcome == "learned" and learned.pca_iterations == 0
    alternatives = shipped_predictor().alternatives(plant, 0.02, settings.pca.learned_unsure)
    assert learned.cm_runs <= settings.pca.learned_runs + len(alternatives)
    assert learned.h_start == pytest.approx(atpid.predict_optimal_height(plant, 0.02))
    # the decision is never worse than the prediction itself, and close to the full search's
    assert learned.x_od <= learned.candidates.response_amplitude.iloc[0]
    assert learned.x_od <= 1.03 * default.x_od


def test_where_the_nodes_jump_between_branches_the_predictor_offers_both():
    """``alternatives``: on a map with h proportional to A every node carried to the point
    agrees with the prediction; across a jump between two branches (h = 3 A below 0.05 m,
    6 A above) the interpolation lies on neither, and both branches are offered."""
    proportional = HeightPredictor.fit(synthetic_map(lambda a, m, g: 3.0 * a), PAPER)
    plant = PAPER.replace(grain_mass=0.2, gravity=5.0)
    assert proportional.alternatives(plant, 0.04, 0.01) == []
    jump = HeightPredictor.fit(synthetic_map(lambda a, m, g: np.where(a < 0.05, 3.0, 6.0) * a), PAPER)
    a = float(np.sqrt(0.0363 * 0.0621))  # inside the cell across the jump (nodes ~0.036 and ~0.062 m)
    h = float(jump.predict(a, 0.2, 5.0))
    assert 3.2 * a < h < 5.8 * a  # between the branches
    assert jump.alternatives(plant, a, 0.05) == pytest.approx([3.0 * a, 6.0 * a], rel=1e-9)
    # a search that starts on one branch is offered the other; the bounds hold for both
    assert jump.alternatives(plant, a, 0.05, prediction=3.0 * a) == pytest.approx([6.0 * a], rel=1e-9)
    low = plant.replace(max_height=4.0 * a)
    assert jump.alternatives(low, a, 0.05, prediction=4.0 * a) == pytest.approx([3.0 * a], rel=1e-9)
    # a spread wider than the jump hides it; kinds that keep no nodes' labels offer nothing
    assert jump.alternatives(plant, a, 1.5) == []
    assert (
        HeightPredictor.fit(synthetic_map(lambda a, m, g: 3.0 * a), PAPER, kind="linear_law").alternatives(
            plant, 0.04, 0.01
        )
        == []
    )


def test_where_the_predictor_is_unsure_the_decision_judges_its_alternatives_first():
    """Below A = 0.03 m the shipped map's nodes disagree: the learned start judges each of
    them (one run apiece beyond ``learned_runs``), searches the prediction's bracket and, where
    a node's height beats it, that one's too (``learned_runs`` each), and the decision is never
    worse than the best of them; ``learned_unsure=0`` keeps the narrow search."""
    plant = atpid.Plant(grain_mass=0.2, gravity=7.0)
    unsure = atpid.DecisionSettings(atpid.PCASettings(start="learned"))
    alternatives = shipped_predictor().alternatives(plant, 0.008, unsure.pca.learned_unsure)
    assert alternatives  # the point is one where the map's nodes disagree
    wide = atpid.optimise_height(plant, 0.008, unsure)
    judged = wide.candidates[wide.candidates.stage == "unsure"]
    assert judged.height.tolist()[1:] == pytest.approx(alternatives, rel=1e-12)
    assert wide.cm_runs <= 2 * unsure.pca.learned_runs - 1 + len(alternatives)
    assert wide.x_od <= judged.response_amplitude.min()
    narrow = atpid.optimise_height(
        plant, 0.008, atpid.DecisionSettings(atpid.PCASettings(start="learned", learned_unsure=0.0))
    )
    assert "unsure" not in set(narrow.candidates.stage) and narrow.cm_runs <= unsure.pca.learned_runs


def test_a_learned_start_for_a_plant_it_does_not_know_is_refused_before_any_work():
    point = atpid.OperatingPoint(pca=atpid.PCASettings(start="learned"), plant={"stiffness": 500.0})
    with pytest.raises(ValueError, match=r"plant\.stiffness=500\.0"):
        point.validate()
    settings = atpid.DecisionSettings(atpid.PCASettings(start="learned"))
    with pytest.raises(ValueError, match="frequency="):
        atpid.optimise_height(atpid.Plant(), 0.02, settings, frequency=6.0)
