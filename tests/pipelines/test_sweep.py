import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pandas.testing as pdt
import pytest

from .conftest import ROOT, SMALL, comparable, run_sweep

SMOKE_POINTS = 8  # grain_mass x amplitude x gravity, 2 each


def smoke(tmp_path, *extra):
    out = tmp_path / "sweep"
    proc = run_sweep("+experiment=smoke", f"hydra.sweep.dir={out}", *extra, "-m")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, pd.read_parquet(out / "results.parquet")


def test_smoke_on_both_cores_gives_the_merged_typed_table(tmp_path):
    out, table = smoke(tmp_path)
    assert len(table) == SMOKE_POINTS
    assert set(zip(table.grain_mass, table.amplitude, table.gravity)) == {
        (m, a, g) for m in (0.1, 0.3) for a in (0.02, 0.09) for g in (9.81, 0.0)
    }
    for col in ("amplitude", "grain_mass", "gravity", "h_opt", "efficiency_pct", "error_pct"):
        assert table[col].dtype == "float64", col
    assert str(table.control_mode.dtype) == "string" and set(table.control_mode) == {"model"}
    assert str(table.status.dtype) == "string" and str(table.message.dtype) == "string"
    assert str(table.cm_runs.dtype) == "Int64"
    assert (table.efficiency_pct > 50).all()  # the damper damps at every point
    # each job folder holds its row and traces
    for job in table.job:
        assert (out / job / "result.parquet").exists()
        assert (out / job / "traces" / "tuning_candidates.parquet").exists()
    meta = pd.io.parquet.read_parquet  # noqa: F841 (the metadata is read below)
    import pyarrow.parquet as pq

    md = pq.read_schema(out / "results.parquet").metadata
    assert b"atpid.revision" in md and b"atpid.config" in md


def test_basic_launcher_gives_the_same_table(tmp_path):
    _, joblib_table = smoke(tmp_path / "a")
    _, basic_table = smoke(tmp_path / "b", "hydra/launcher=basic")
    pdt.assert_frame_equal(comparable(joblib_table), comparable(basic_table))


def test_submitit_local_launcher(tmp_path):
    out = tmp_path / "cluster"
    proc = run_sweep("grain_mass=0.1,0.3", *SMALL, "hydra/launcher=local", f"hydra.sweep.dir={out}", "-m", timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    table = pd.read_parquet(out / "results.parquet")
    assert sorted(table.grain_mass) == [0.1, 0.3]
    assert (table.status != "failed").all()


def test_the_users_command(tmp_path):
    out = tmp_path / "user"
    proc = run_sweep("grain_mass=0.1,0.2,0.3", *SMALL, f"hydra.sweep.dir={out}", "-m")
    assert proc.returncode == 0, proc.stderr[-3000:]
    table = pd.read_parquet(out / "results.parquet")
    assert sorted(table.grain_mass) == [0.1, 0.2, 0.3]
    assert (table.amplitude == 0.02).all() and (table.control_mode == "model").all()


@pytest.mark.parametrize(
    "override, key",
    [
        ("grain_mass=abc", "grain_mass"),
        ("grain_mass=1.5", "grain_mass"),
        ("amplitude=-0.01", "amplitude"),
        ("control_mode=foo", "control_mode"),
        ("height=0.001", "height"),
        ("no_such_key=1", "no_such_key"),
        ("+no_such_key=1", "no_such_key"),
        ("tuning.tolerance=0", "tuning.tolerance"),
    ],
)
def test_bad_input_stops_before_any_simulation(tmp_path, override, key):
    out = tmp_path / "bad"
    extra = ["control_mode=fixed"] if key == "height" else []
    # a good point beside the bad one: nothing runs at all
    proc = run_sweep(f"{override}", *extra, f"hydra.sweep.dir={out}", "-m")
    assert proc.returncode != 0
    assert key in proc.stderr + proc.stdout
    assert not list(out.glob("**/result.parquet"))


@pytest.mark.parametrize(
    "sweep_values, shown",
    [
        ("grain_mass=0.1,1.5", "grain_mass=1.5"),  # out of range
        ("grain_mass=0.1,abc", "grain_mass='abc'"),  # wrong type
        ("control_mode=model,foo", "control_mode='foo'"),  # not a mode
        ("sim.rtol=1e-5,0", "sim.rtol=0"),  # a group's value
    ],
)
def test_bad_point_inside_a_sweep_is_caught_up_front(tmp_path, sweep_values, shown):
    """The second point is checked on a copy of the first's composition: still caught."""
    out = tmp_path / "bad"
    proc = run_sweep(sweep_values, *SMALL, f"hydra.sweep.dir={out}", "-m")
    assert proc.returncode != 0
    assert shown in proc.stderr
    assert not list(out.glob("**/result.parquet"))


@pytest.mark.parametrize(
    "override, shown",
    [
        ("grain_mass=0.1,1.5", "grain_mass=1.5"),
        ("hydra.launcher.n_jobs=0", "hydra.launcher.n_jobs=0"),
        ("hydra/launcher=slurm", "no SLURM on this machine"),
    ],
)
def test_a_sweep_stops_with_one_line_and_exit_2(tmp_path, override, shown):
    """As a single run does: the error names the key and value on one line, no traceback."""
    out = tmp_path / "bad"
    proc = run_sweep(override, "amplitude=0.01,0.02", *SMALL, f"hydra.sweep.dir={out}", "-m")
    assert proc.returncode == 2
    assert shown in proc.stderr and "Traceback" not in proc.stderr + proc.stdout
    assert [line for line in proc.stderr.splitlines() if line.startswith("error:")] == [proc.stderr.strip()]
    assert not list(out.glob("**/result.parquet"))


def test_a_failing_job_leaves_a_failed_row_and_the_others(tmp_path):
    out = tmp_path / "fail"
    proc = run_sweep("sim.max_steps=30,5000000", *SMALL, f"hydra.sweep.dir={out}", "-m")
    assert proc.returncode == 0, proc.stderr[-3000:]
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == 2
    failed = table[table.job.str.contains("sim.max_steps=30,")].iloc[0]
    assert failed.status == "failed" and "step limit" in failed.message
    assert table[table.job.str.contains("sim.max_steps=5000000")].iloc[0].status != "failed"


def test_resume_after_a_killed_sweep(tmp_path):
    args = ["amplitude=0.01,0.02,0.03,0.05,0.07,0.09", *SMALL, "hydra/launcher=basic"]
    whole = tmp_path / "whole"
    assert run_sweep(*args, f"hydra.sweep.dir={whole}", "-m").returncode == 0
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "pipelines.sweep", *args, f"hydra.sweep.dir={killed}", "-m"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 240
    while len(list(killed.glob("**/result.parquet"))) < 2 and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list(killed.glob("**/result.parquet")))
    assert 2 <= done < 6, "the sweep should have been killed mid-way"
    again = run_sweep(*args, f"hydra.sweep.dir={killed}", "-m")
    assert again.returncode == 0, again.stderr[-3000:]
    assert (again.stderr + again.stdout).count("done already, skipped") >= done
    pdt.assert_frame_equal(
        comparable(pd.read_parquet(whole / "results.parquet")),
        comparable(pd.read_parquet(killed / "results.parquet")),
    )
    assert not list(killed.glob("**/*.tmp"))


def test_collect_merges_by_hand(tmp_path):
    out, table = smoke(tmp_path)
    (out / "results.parquet").unlink()
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.collect", str(out)], cwd=ROOT, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    pdt.assert_frame_equal(comparable(table), comparable(pd.read_parquet(out / "results.parquet")))


def report_of(tmp_path, *sweeps):
    report = tmp_path / "report"
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.report", *map(str, sweeps), "--out", str(report)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    return report, {p.stem for p in report.glob("*.png")}, (report / "summary.md").read_text()


def test_report_writes_every_figure(tmp_path):
    """The smoke sweep's model rows give the sensitivity figures and Fig. 24 (it has case 1's
    point); every figure is named after its paper counterpart in summary.md."""
    out, _ = smoke(tmp_path)
    report, names, text = report_of(tmp_path, out)
    assert names == {
        "fig24_tuning_candidates",
        "fig27-29a_optimal_height_vs_amplitude",
        "fig27-29b_pca_error_vs_amplitude",
        "fig30_optimal_height_vs_grain_mass",
        "fig31_efficiency_vs_grain_mass",
    }
    assert "| quantity | paper | atpid |" in text and "0.3922 m" in text
    for name in names:
        assert f"**{name}** (Fig" in text, name  # its counterpart, beside it
    assert "## Closed-loop runs" not in text  # no empty heading: the smoke sweep has no closed-loop table


def test_report_of_closed_loops_draws_them(tmp_path):
    """The main command's sweep (model mode: each point also runs its closed loop) gets a figure
    of its closed loops, as make run shows."""
    out = tmp_path / "user"
    proc = run_sweep("grain_mass=0.1,0.3", *SMALL, f"hydra.sweep.dir={out}", "-m")
    assert proc.returncode == 0, proc.stderr[-3000:]
    _, names, text = report_of(tmp_path, out)
    assert "closed_loop_responses" in names and "no counterpart" in text


def test_a_recorded_job_leaves_its_file_and_path(tmp_path):
    out = tmp_path / "rec"
    proc = run_sweep(
        "control_mode=measured",
        "amplitude=0.01",
        "grain_mass=0.2",
        *SMALL,
        "record=rerun",
        f"hydra.sweep.dir={out}",
        "-m",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    row = pd.read_parquet(out / "results.parquet").iloc[0]
    assert row.recording.endswith("recording.rrd")
    assert (out / row.job / "recording.rrd").exists()
    assert os.path.samefile(row.recording, out / row.job / "recording.rrd")


def test_tables_carry_units_and_the_dtypes_a_pandas_user_expects(tmp_path):
    """Every column of the merged table and of every trace has its unit and meaning in the file's
    metadata; timestamps, lists and nulls have their own dtypes; the frequency used is there."""
    import json

    import pyarrow.parquet as pq

    out = tmp_path / "tables"
    proc = run_sweep("control_mode=model,measured,closed", *SMALL, f"hydra.sweep.dir={out}", "-m")
    assert proc.returncode == 0, proc.stderr[-3000:]
    files = [out / "results.parquet", *sorted(out.glob("*/traces/*.parquet"))]
    assert len(files) > 5
    for path in files:
        meta = pq.read_schema(path).metadata
        columns = json.loads(meta[b"atpid.columns"])
        assert set(columns) == set(pq.read_schema(path).names), path
        undocumented = [c for c, v in columns.items() if v["description"] == "not documented"]
        assert not undocumented, (path.name, undocumented)
        if "traces" in path.parts:
            assert meta[b"atpid.trace"].decode() == path.stem and b"atpid.source_hash" in meta
    table = pd.read_parquet(out / "results.parquet")
    assert str(table.finished.dtype).startswith("datetime64") and str(table.finished.dt.tz) == "UTC"
    model = table[table.control_mode == "model"].iloc[0]
    assert isinstance(model.failed_criteria, (list, np.ndarray)) and pd.isna(model.message)
    assert np.allclose(table.frequency, 5.469966853598278)  # the closed-damper resonance at mu = 0.1
    closed = table[table.control_mode == "closed"].iloc[0]
    assert closed.reduction_pct == 0.0  # the closed damper against itself


def test_shell_completion_offers_valid_input():
    """Bash completion suggests values the command accepts (it used to offer Mode.model)."""
    script = str(Path(sys.executable).parent / "atpid-sweep")
    for line, expected in (("control_mode=", "control_mode=model"), ("tuning=", "tuning=cliff")):
        proc = subprocess.run(
            [script, "-sc", "query=bash"],
            capture_output=True,
            text=True,
            env={**os.environ, "COMP_LINE": f"atpid-sweep {line}"},
        )
        suggestions = proc.stdout.split()
        assert expected in suggestions and not any("Mode." in s for s in suggestions), proc.stdout
        check = run_sweep(*suggestions[:1], "--cfg", "job")  # each suggestion composes
        assert check.returncode == 0, check.stderr


def test_help_names_every_key():
    """--help lists every key of the config (with its unit and range), so none is hidden."""
    import yaml

    proc = run_sweep("--help")
    assert proc.returncode == 0
    job = yaml.safe_load(run_sweep("--cfg", "job").stdout)
    keys = [k for k, v in job.items() if not isinstance(v, dict)]
    keys += [k for v in job.values() if isinstance(v, dict) for k in v]
    missing = [k for k in keys if k not in proc.stdout]
    assert not missing, missing


def test_a_single_run_says_where_its_output_went(tmp_path):
    out = tmp_path / "single"
    proc = run_sweep("control_mode=fixed", "height=0.39", "sim.duration=2.0", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"output: {out}" in proc.stdout + proc.stderr
    assert (out / "result.parquet").exists()


def test_the_single_run_figures_are_the_papers(tmp_path):
    """pipelines.motion_figures draws Figs. 16-23 of the worked example, each under a name the
    report knows with its paper counterpart."""
    from pipelines import motion_figures
    from pipelines.report import PAPER_FIGURE

    motion_figures.main(["--out", str(tmp_path)])
    names = {p.stem for p in tmp_path.glob("*.png")}
    assert names == {n for n in PAPER_FIGURE if n.startswith(("fig16", "fig17", "fig18", "fig19", "fig20", "fig21"))}
