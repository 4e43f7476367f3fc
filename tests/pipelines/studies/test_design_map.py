"""The loop a designer runs: a design map (decision-only rows), a predictor trained on it, its
report; at a small size, in this process."""

import numpy as np
import pandas as pd
import pytest

import atpid
from atpid.learned.labels import dense_label
from pipelines import report
from pipelines.engine import store
from pipelines.studies import train_predictor

# a corner of the design map: 4 A x 2 mu x 2 g, each point's decision alone
MAP = [
    "+experiment=design_map",
    "name=corner",
    "amplitude=0.02,0.04,0.08,0.16",
    "grain_mass=0.1,0.2",
    "gravity=0.0,9.81",
]


def test_map_train_use_and_report(here, tmp_path):
    assert here(*MAP) == 0
    table, folder = here.table("corner"), here.dir("corner")
    # each row a decision without a closed loop
    assert len(table) == 16 and set(table.control_mode) == {"decision"} and (table.status == "ok").all()
    assert table.h_opt.notna().all() and table.efficiency_pct.gt(30).all()
    assert "reduction_pct" not in table  # no closed loop ran
    assert not (folder / "traces" / "time_series").exists()
    # the same decision as the API's, at one of its points
    row = table[(table.amplitude == 0.04) & (table.grain_mass == 0.2) & (table.gravity == 9.81)].iloc[0]
    assert row.h_opt == atpid.optimise_height(atpid.Plant(grain_mass=0.2, gravity=9.81, max_height=60.0), 0.04).h_opt

    train_predictor.main([str(folder), "--heldout", "1"])
    predictor = atpid.HeightPredictor.load(folder / "predictor.npz")
    # it reproduces its training points (nodes of its grid), and knows its domain and its map's code
    h = predictor.predict(table.amplitude, table.grain_mass, table.gravity)
    assert h == pytest.approx(table.h_opt.to_numpy(), rel=1e-12)
    assert predictor.domain == {"amplitude": (0.02, 0.16), "grain_mass": (0.1, 0.2), "gravity": (0.0, 9.81)}
    assert predictor.source == table.source_hash.iloc[0] and predictor.recorded["points"] == 1
    # a decision on this plant started from it
    plant = atpid.Plant(grain_mass=0.15, gravity=5.0, max_height=60.0)
    settings = atpid.DecisionSettings(atpid.PCASettings(start="learned"))
    result = atpid.optimise_height(plant, 0.05, settings, predictor=predictor)
    assert result.loop_outcome == "learned" and result.h_start == pytest.approx(predictor.predict(0.05, 0.15, 5.0))
    with pytest.raises(ValueError, match="amplitude=0.01"):
        atpid.optimise_height(plant, 0.01, settings, predictor=predictor)
    report.main([str(folder), "--out", str(tmp_path)])
    drawn = {p.stem for p in tmp_path.glob("*.png")}
    assert {f"design_map_corner_{c}" for c in ("h_over_a", "efficiency_pct", "error_pct", "loop_outcome")} <= drawn
    assert "design_map_corner_predictor_error" in drawn
    assert "Design map `corner`: 16 decisions" in (tmp_path / "summary.md").read_text()


def test_a_map_of_another_plant_trains_that_plants_predictor_and_a_swept_plant_is_refused(here, capsys):
    grid = ["control_mode=decision", "amplitude=0.02,0.04", "grain_mass=0.1,0.2", "gravity=0.0,9.81"]
    assert here(*grid, "plant.stiffness=500", "name=k500") == 0
    train_predictor.main([str(here.dir("k500")), "--heldout", "0"])
    predictor = atpid.HeightPredictor.load(here.dir("k500") / "predictor.npz")
    assert predictor.plant["stiffness"] == 500.0 and predictor.heldout is None
    predictor.check(atpid.Plant(stiffness=500.0, grain_mass=0.15), 0.03)  # its own plant: known
    with pytest.raises(ValueError, match=r"plant\.stiffness=427\.6"):
        predictor.check(atpid.Plant(grain_mass=0.15), 0.03)
    assert here("control_mode=decision", "amplitude=0.02", "plant.stiffness=400,500", "name=swept") == 0
    with pytest.raises(SystemExit) as exit_:
        train_predictor.main([str(here.dir("swept"))])
    assert exit_.value.code == 2 and "plant.stiffness: the map sweeps it (400, 500)" in capsys.readouterr().err


def test_training_on_what_is_not_a_one_plant_map_is_refused(here, capsys):
    assert here("control_mode=closed", "amplitude=0.01,0.02", "sim.duration=1.0", "name=open") == 0
    with pytest.raises(SystemExit) as exit_:
        train_predictor.main([str(here.dir("open"))])
    assert exit_.value.code == 2 and "control_mode" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_predictor.main(["nothing"])
    assert "sweep_dir='nothing': no such folder" in capsys.readouterr().err
    assert np.isfinite(atpid.predict_optimal_height(atpid.Plant(), 0.02))


def test_a_predictor_fitted_on_dense_scans_of_the_nodes(here, caplog):
    """``--labels dense``: each node labelled by a dense scan (cached in the map's folder and
    reused), and the predictor reproduces those labels at the nodes."""
    small = ["+experiment=design_map", "name=dense", "amplitude=0.02,0.04", "grain_mass=0.1,0.2", "gravity=0.0,9.81"]
    assert here(*small) == 0
    folder = here.dir("dense")
    out = folder / "dense.npz"
    train_predictor.main([str(folder), "--labels", "dense", "--heldout", "0", "--out", str(out)])
    labels = pd.read_parquet(folder / train_predictor.MAP_LABELS)
    assert len(labels) == 8 and labels.attrs["source"] == here.table("dense").source_hash.iloc[0]
    predictor = atpid.HeightPredictor.load(out)
    h = predictor.predict(labels.amplitude, labels.grain_mass, labels.gravity)
    assert h == pytest.approx(labels.h_dense.to_numpy(), rel=1e-12)
    node = labels.iloc[0]
    plant = atpid.Plant(grain_mass=node.grain_mass, gravity=node.gravity, max_height=60.0)
    assert node.h_dense == dense_label(plant, node.amplitude)["h_dense"]
    caplog.clear()
    with caplog.at_level("INFO", logger="atpid.train_predictor"):
        train_predictor.main([str(folder), "--labels", "dense", "--heldout", "0", "--out", str(out)])
    assert "labelling" not in caplog.text  # the cached labels, not a second scan


def test_a_map_swept_again_by_new_code_trains_on_this_codes_rows(here, caplog):
    """The same policy as the report's (``store.this_code_rows``): the rows of an earlier code
    beside this code's are left out and counted; a map with none of this code's is refused."""
    assert here("control_mode=decision", "amplitude=0.02,0.04", "name=again") == 0
    folder = here.dir("again")
    table = here.table("again")
    older = table.assign(point=table.point + "-old", source_hash="0123456789abcdef", h_opt=2 * table.h_opt)
    both = pd.concat([older, table], ignore_index=True)
    store.write_table(both, folder / store.MERGED, {})
    with caplog.at_level("INFO", logger="atpid.train_predictor"):
        rows, _ = train_predictor.read_map(folder)
    assert sorted(rows.point) == sorted(table.point) and list(rows.h_opt) == list(table.h_opt)
    assert "2 rows of other code versions left out" in caplog.text
    store.write_table(
        both.assign(source_hash=["0123456789abcdef"] * 2 + ["fedcba9876543210"] * 2), folder / store.MERGED, {}
    )
    with pytest.raises(ValueError, match="2 code versions .* and none of this code's"):
        train_predictor.read_map(folder)
