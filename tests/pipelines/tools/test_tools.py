"""The tools keep the sweep's error contract: bad input is one line and exit 2, a fault of the
environment one line naming the file and exit 3, and nothing written is lost. In this process,
on a synthetic design map (``train_predictor`` with ``--heldout 0`` runs no simulation)."""

import errno
import json
import zipfile

import numpy as np
import pandas as pd
import pytest
import yaml

import atpid
import atpid.files
from atpid.learned.predictor import HeightPredictor
from pipelines import report
from pipelines.engine.store import write_table
from pipelines.studies import train_predictor
from pipelines.tools import collect

PLANT = atpid.Plant(max_height=60.0)


def write_map(folder, law=lambda a, m, g: 5 * a + 0.02, repeat=1, **changes):
    """A one-plant design map's folder: its table (decision rows on a 3 x 2 x 2 grid, each node
    ``repeat`` times) and its config."""
    a, m, g = (x.ravel() for x in np.meshgrid([0.01, 0.02, 0.04], [0.1, 0.2], [0.0, 9.81]))
    rows = pd.DataFrame(dict(amplitude=a, grain_mass=m, gravity=g, h_opt=law(a, m, g), status="ok"))
    rows = pd.concat([rows] * repeat, ignore_index=True)
    rows["control_mode"], rows["source_hash"] = "decision", "abc"
    rows["overrides"] = [
        [
            f"amplitude={x}",
            f"grain_mass={y}",
            f"gravity={z}",
            *([f"objective.measure={'paper' if i else 'robust'}"] if repeat > 1 else []),
        ]
        for i, (x, y, z) in zip(np.repeat(range(repeat), len(a)), zip(rows.amplitude, rows.grain_mass, rows.gravity))
    ]
    for key, value in changes.items():
        rows[key] = value
    write_table(rows, folder / "results.parquet")
    (folder / ".hydra").mkdir(parents=True, exist_ok=True)
    config = {"plant": {k: v for k, v in PLANT.to_dict().items() if k not in ("grain_mass", "gravity")}}
    (folder / ".hydra" / "config.yaml").write_text(yaml.safe_dump({**config, "frequency": None}))
    return folder


def refused(capsys, main, *argv) -> tuple[int, str]:
    with pytest.raises(SystemExit) as info:
        main([*map(str, argv)])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: "), err  # one line
    return info.value.code, err


# --- train_predictor -------------------------------------------------------------------------


def test_a_synthetic_map_trains(tmp_path):
    train_predictor.main([str(write_map(tmp_path / "map")), "--heldout", "0"])
    predictor = HeightPredictor.load(tmp_path / "map" / "predictor.npz")
    assert predictor.predict(0.02, 0.1, 0.0) == pytest.approx(5 * 0.02 + 0.02)


@pytest.mark.parametrize(
    "argv, code, named",
    [
        (["--heldout", "1000000000"], 2, "--heldout=1000000000: must be in [0, 20,000]"),
        (["--heldout", "-1"], 2, "--heldout=-1"),
        (["--out", "{tmp}"], 2, "a folder; give the predictor file's path"),
        (["--out", "/dev/full"], 2, "--out='/dev/full': not a regular file"),
        (["--out", "{tmp}/map/results.parquet/p.npz"], 2, "is a file, not a folder"),
    ],
)
def test_train_predictor_refuses_bad_arguments_before_any_work(tmp_path, capsys, argv, code, named):
    folder = write_map(tmp_path / "map")
    argv = [a.format(tmp=tmp_path) for a in argv] + ([] if "--heldout" in argv else ["--heldout", "0"])
    got, err = refused(capsys, train_predictor.main, folder, *argv)
    assert got == code and named in err, err
    assert not (folder / "predictor.npz").exists()


def test_train_predictor_names_a_corrupt_table_or_config_exit_3(tmp_path, capsys):
    folder = write_map(tmp_path / "map")
    (folder / ".hydra" / "config.yaml").write_text("plant: [unclosed\n  - {")
    code, err = refused(capsys, train_predictor.main, folder, "--heldout", "0")
    assert code == 3 and "config.yaml: not the sweep's config" in err
    write_map(folder)
    (folder / "results.parquet").write_bytes(b"PAR1 garbage")
    code, err = refused(capsys, train_predictor.main, folder, "--heldout", "0")
    assert code == 3 and "results.parquet" in err


def test_train_predictor_names_an_unwritable_out_folder_exit_3(tmp_path, capsys, monkeypatch):
    folder = write_map(tmp_path / "map")
    monkeypatch.setattr(train_predictor.os, "access", lambda path, mode: False)  # a read-only folder
    code, err = refused(capsys, train_predictor.main, folder, "--heldout", "0", "--out", tmp_path / "p.npz")
    assert code == 3 and f"{tmp_path}: cannot be written" in err


def test_a_full_disk_at_the_predictor_file_keeps_the_old_one(tmp_path, capsys, monkeypatch):
    folder = write_map(tmp_path / "map")
    train_predictor.main([str(folder), "--heldout", "0"])
    before = (folder / "predictor.npz").read_bytes()

    def full(path, mode="r", *args, **kwargs):  # the predictor file is written through atpid.files
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(atpid.files, "open", full, raising=False)
    code, err = refused(capsys, train_predictor.main, folder, "--heldout", "0")
    assert code == 3 and "No space left on device" in err
    assert (folder / "predictor.npz").read_bytes() == before and not list(folder.glob(".*.tmp"))


def test_a_map_with_two_decisions_per_node_or_a_non_positive_height_is_refused(tmp_path, capsys):
    code, err = refused(capsys, train_predictor.main, write_map(tmp_path / "two", repeat=2), "--heldout", "0")
    assert code == 2 and "2 decisions at amplitude=0.01" in err and "objective.measure" in err
    flat = write_map(tmp_path / "zero", law=lambda a, m, g: np.where(a == 0.02, 0.0, 5 * a))
    code, err = refused(capsys, train_predictor.main, flat, "--heldout", "0")
    assert code == 2 and "h_opt=0.0" in err and "must be > 0 m" in err


# --- report ------------------------------------------------------------------------------------


@pytest.mark.parametrize("dpi", ["1", "5000", "100000"])
def test_report_bounds_its_dpi(tmp_path, capsys, dpi):
    code, err = refused(capsys, report.main, write_map(tmp_path / "map"), "--dpi", dpi, "--out", tmp_path / "r")
    assert code == 2 and f"--dpi={dpi}: must be in [30, 1200]" in err
    assert not (tmp_path / "r").exists()


def test_report_names_a_read_only_output_exit_3(tmp_path, capsys, monkeypatch):
    def read_only(self, *a, **k):
        raise OSError(errno.EROFS, "Read-only file system", str(self))

    folder = write_map(tmp_path / "map")
    monkeypatch.setattr(type(tmp_path), "mkdir", read_only)
    code, err = refused(capsys, report.main, folder, "--out", tmp_path / "r")
    assert code == 3 and f"{tmp_path / 'r'}: Read-only file system" in err


def test_report_on_a_missing_folder_says_so_exit_2(tmp_path, capsys):
    code, err = refused(capsys, report.main, tmp_path / "nothing")
    assert code == 2 and "no such folder" in err and "collect" not in err


# --- collect --migrate -------------------------------------------------------------------------


def old_layout(folder, rows: dict[str, dict]):
    for job, row in rows.items():
        write_table(pd.DataFrame([row]), folder / job / "result.parquet")
        write_table(pd.DataFrame({"t": [0.0, 1.0]}), folder / job / "traces" / "time_series.parquet")
    return folder


def test_migrate_moves_what_it_cannot_read_to_corrupt_and_deletes_nothing(tmp_path, caplog):
    folder = old_layout(
        tmp_path / "old",
        {
            "a": {"config_hash": "ka", "status": "ok", "h_opt": 0.3},
            "b": {"status": "ok", "h_opt": 0.4},  # no key: cannot be resumed
            "c": {"config_hash": "kc", "status": "ok", "h_opt": 0.5},
        },
    )
    (folder / "c" / "traces" / "time_series.parquet").write_bytes(b"garbage")
    (folder / "c" / "recording.rrd").write_bytes(b"RRF2 kept")
    with pytest.raises(SystemExit) as info:
        collect.main(["--migrate", str(folder)])
    assert info.value.code == 3
    err = caplog.text
    assert "b: " in err and "without its config_hash" in err and "c: " in err
    table = pd.read_parquet(folder / "results.parquet")
    assert list(table.point) == ["ka"]
    # the unreadable points are moved aside whole, their readable row and recording included
    assert (folder / "corrupt" / "b" / "result.parquet").is_file()
    assert (folder / "corrupt" / "c" / "result.parquet").is_file()
    assert (folder / "corrupt" / "c" / "recording.rrd").read_bytes() == b"RRF2 kept"


# --- HeightPredictor.load and predict --------------------------------------------------------


@pytest.fixture
def saved(tmp_path):
    folder = write_map(tmp_path / "map")
    train_predictor.main([str(folder), "--heldout", "0"])
    return folder / "predictor.npz"


def rewritten(saved, change_meta=None, change_arrays=None):
    with np.load(saved) as data:
        meta = json.loads(str(data["meta"]))
        arrays = {k: data[k] for k in data.files if k != "meta"}
    meta = change_meta(meta) if change_meta else meta
    arrays = change_arrays(arrays) if change_arrays else arrays
    with open(saved, "wb") as f:
        np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
    return saved


def without(d, key):
    return {k: v for k, v in d.items() if k != key}


@pytest.mark.parametrize(
    "spoil, named",
    [
        (lambda p: p.write_bytes(p.read_bytes()[:200]), "not a predictor atpid wrote"),
        (lambda p: p.write_bytes(b"0123456789"), "not a predictor atpid wrote"),
        (lambda p: rewritten(p, lambda m: without(m, "kind")), "its record has no 'kind'"),
        (lambda p: rewritten(p, lambda m: without(m, "domain")), "its record has no 'domain'"),
        (lambda p: rewritten(p, lambda m: [m]), "its record is a list, not a mapping"),
        (lambda p: rewritten(p, lambda m: {**m, "kind": "spline"}), "kind='spline': must be one of"),
        (
            lambda p: rewritten(p, change_arrays=lambda a: {k: v for k, v in a.items() if not k.startswith("param_")}),
            "no array 'log_amplitude'",
        ),
        (
            lambda p: rewritten(p, change_arrays=lambda a: {**a, "param_log_height": a["param_log_height"][:2]}),
            "array 'log_height' has shape (2, 2, 2)",
        ),
        (
            lambda p: rewritten(
                p, change_arrays=lambda a: {**a, "param_log_height": np.full_like(a["param_log_height"], np.nan)}
            ),
            "array 'log_height' holds values that are not finite",
        ),
        (lambda p: rewritten(p, lambda m: {**m, "plant": without(m["plant"], "stiffness")}), "stiffness missing"),
        (lambda p: rewritten(p, lambda m: {**m, "domain": {**m["domain"], "amplitude": [0.04, 0.01]}}), "low <= high"),
    ],
)
def test_a_predictor_file_is_checked_whole_on_load(saved, spoil, named):
    spoil(saved)
    with pytest.raises(ValueError, match="predictor file") as info:
        HeightPredictor.load(saved)
    assert named in str(info.value) and str(saved) in str(info.value)


def test_a_loaded_predictor_takes_what_predict_optimal_height_takes(saved):
    predictor = HeightPredictor.load(saved)
    for bad in ("0.02", 0.02 + 1j, True, ["a"]):
        with pytest.raises(ValueError, match="must be a real number"):
            predictor.predict(bad, 0.1, 0.0)
    assert predictor.predict(np.array([0.02, 0.04]), 0.1, 0.0) == pytest.approx([0.12, 0.22])


def test_a_truncated_npz_is_a_zip_error_underneath(saved):
    """What the load turns into one line: numpy's own error for a cut file is zipfile's."""
    saved.write_bytes(saved.read_bytes()[:200])
    with pytest.raises((zipfile.BadZipFile, OSError, ValueError, EOFError)):
        np.load(saved)["meta"]


def test_collect_lists_the_sweeps_and_what_they_hold(tmp_path, capsys):
    """'What have I run?': each sweep folder with its points done of all, failed and stale rows,
    the code that computed them, size and last change; read-only."""
    root = tmp_path / "sweeps"
    write_map(root / "map", status=["ok"] * 10 + ["failed"] * 2)
    (root / "empty").mkdir()
    before = sorted(p for p in root.rglob("*"))
    table = collect.listing(root).set_index("sweep")
    assert table.loc["map", "points"] == 12 and table.loc["map", "done"] == 10 and table.loc["map", "failed"] == 2
    assert table.loc["map", "code"] == "abc" and table.loc["map", "size_mb"] > 0
    assert table.loc["empty", "code"].startswith("no merged table")
    collect.main(["--list", str(root)])
    assert "map" in capsys.readouterr().out
    assert sorted(p for p in root.rglob("*")) == before  # nothing written
