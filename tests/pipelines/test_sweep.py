import io
import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pandas.testing as pdt
import pyarrow.parquet as pq
import pytest

from pipelines.engine import progress as progress_module
from pipelines.engine.executors import Pool
from pipelines.engine.launchers import CoresLauncher, dispatcher
from pipelines.engine.progress import Progress
from pipelines.engine.store import ROWS, TRACES
from tests.pipelines.conftest import SMALL, comparable, run_sweep

SMOKE_POINTS = 8  # grain_mass x amplitude x gravity, 2 each


def files_under(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.is_file()]


def test_smoke_on_both_cores_gives_the_merged_typed_table(here):
    assert here("+experiment=smoke") == 0
    out, table = here.dir("smoke"), here.table("smoke")
    assert len(table) == SMOKE_POINTS
    assert set(zip(table.grain_mass, table.amplitude, table.gravity)) == {
        (m, a, g) for m in (0.1, 0.3) for a in (0.02, 0.09) for g in (9.81, 0.0)
    }
    for col in ("amplitude", "grain_mass", "gravity", "h_opt", "efficiency_pct", "error_pct"):
        assert table[col].dtype == "float64", col
    assert table.control_mode.dtype == "string" and set(table.control_mode) == {"model"}
    assert table.status.dtype == "string" and table.message.dtype == "string"
    assert table.cm_runs.dtype == "Int64" and table.criteria_met.dtype == "boolean"
    assert (table.efficiency_pct > 50).all()  # the damper damps at every point
    md = pq.read_schema(out / "results.parquet").metadata
    assert b"atpid.revision" in md and b"atpid.config" in md


def test_a_sweep_writes_batches_not_a_file_per_point(here):
    """Rows and traces are Parquet datasets keyed by the point; one .hydra/ for the sweep. The
    chunks are fixed at 12 points (left to the sweep, their number follows how long the first
    point took on this machine's load, and so does the count of files)."""
    amplitudes = ",".join(f"{a:.3f}" for a in np.linspace(0.01, 0.03, 12))
    chunks = "hydra.launcher.points_per_chunk=12"
    assert here(f"amplitude={amplitudes}", "grain_mass=0.1,0.2", *SMALL, chunks, "name=many") == 0
    out, table = here.dir("many"), here.table("many")
    assert len(table) == 24 and table.point.is_unique
    assert len(files_under(out)) < 24  # fewer files than points
    assert [p.name for p in out.rglob(".hydra")] == [".hydra"] and (out / ".hydra" / "config.yaml").exists()
    kinds = {p.name for p in (out / TRACES).iterdir()}
    assert {"pca_iterations", "tuning_candidates", "commands", "segments", "time_series"} <= kinds
    row = table.iloc[5]
    series = pd.read_parquet(out / TRACES / "time_series", filters=[("point", "==", row.point)])
    assert len(series) > 100 and set(series.point) == {row.point}
    assert series.h.iloc[-1] == pytest.approx(row.final_height)
    candidates = pd.read_parquet(out / TRACES / "tuning_candidates", filters=[("point", "==", row.point)])
    assert candidates.kept.sum() == 1 and candidates[candidates.kept].height.iloc[0] == pytest.approx(row.h_opt)


def test_the_basic_launcher_and_submitits_local_executor_give_the_same_table(here):
    """Three ways to run the chunks, one table, bit-identical but for the timing columns."""
    args = ["amplitude=0.01,0.02,0.03", "grain_mass=0.1,0.3", *SMALL]
    assert here(*args, "name=joblib", "hydra.launcher.points_per_chunk=1", "hydra.launcher.fan_out=always") == 0
    assert here(*args, "name=basic", "hydra/launcher=basic") == 0
    assert here(*args, "name=submitit", "hydra/launcher=local", "hydra.launcher.points_per_task=2") == 0
    assert "submitted 3 tasks" in here.log
    reference = comparable(here.table("joblib"))
    assert len(reference) == 6 and (reference.status == "ok").all()
    for name in ("basic", "submitit"):
        pdt.assert_frame_equal(reference, comparable(here.table(name)), check_exact=True, obj=name)


def test_the_users_command(tmp_path):
    """The real command line: Hydra, the sweeper plugin, the table where the README says."""
    proc = run_sweep("grain_mass=0.1,0.2,0.3", *SMALL, "name=user", "-m", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    table = pd.read_parquet(tmp_path / "data" / "sweeps" / "user" / "results.parquet")
    assert sorted(table.grain_mass) == [0.1, 0.2, 0.3]
    assert (table.amplitude == 0.02).all() and (table.control_mode == "model").all()
    assert "results: data/sweeps/user/results.parquet" in proc.stderr + proc.stdout


@pytest.mark.parametrize(
    "override, shown",
    [
        ("grain_mass=0.1,1.5", "grain_mass=1.5"),  # out of range, on the second point
        ("grain_mass=0.1,abc", "grain_mass=abc"),  # wrong type
        ("control_mode=model,foo", "control_mode='foo'"),  # not a mode
        ("sim.rtol=1e-5,0", "sim.rtol=0"),  # a group's value
        ("hydra.launcher.n_jobs=0", "hydra.launcher.n_jobs=0"),
        ("hydra.launcher.points_per_chunk=0", "hydra.launcher.points_per_chunk=0"),
        ("hydra/launcher=slurm", "no SLURM on this machine"),
        ("name=../elsewhere", "name='../elsewhere'"),
        ("name=.", "name='.'"),
    ],
)
def test_a_bad_point_stops_the_sweep_before_anything_is_written(here, capsys, monkeypatch, override, shown):
    monkeypatch.setattr("pipelines.engine.launchers.shutil.which", lambda name: None)  # a machine without SLURM
    code = here(override, "amplitude=0.01,0.02", *SMALL)
    err = capsys.readouterr().err
    assert code == 2 and shown in err
    assert [line for line in err.splitlines() if line.startswith("error:")] == [err.strip()]
    assert not (here.root / "data").exists()  # nothing created, not even the sweep's folder


@pytest.mark.parametrize(
    "line", ["grain_mass=0.1,1.5", "hydra.launcher.n_jobs=0", "grain_mass=0.1,,0.2", "amplitude=0.01,0.02"]
)
def test_the_command_line_says_it_in_one_line_with_exit_2(tmp_path, line):
    """As a single run does: one line naming the key and value, no traceback, nothing written
    (the last is a sweep without -m: Hydra's own grammar error, kept in one line)."""
    multirun = [] if line == "amplitude=0.01,0.02" else ["-m"]
    proc = run_sweep(line, "amplitude=0.01,0.02" if multirun else "name=x", *SMALL, *multirun, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    assert [line for line in proc.stderr.splitlines() if line.startswith("error:")] == [proc.stderr.strip()]
    assert not (tmp_path / "data").exists()


def test_a_failing_point_leaves_a_failed_row_and_the_others_and_the_sweep_says_so(here):
    """300 steps could cover a 2 s run, but its impacts need more: a failed row at run time; the
    table is whole, and the exit code (5) and one line say that a row failed, and why."""
    assert here("sim.max_steps=300,5000000", "control_mode=fixed", "height=0.39", *SMALL, "name=fail") == 5
    table = here.table("fail").set_index("sim.max_steps")
    assert len(table) == 2 and list(here.table("fail").job) == ["sim.max_steps=300", "sim.max_steps=5000000"]
    assert table.loc[300].status == "failed" and "step limit" in table.loc[300].message
    assert table.loc[5000000].status == "ok"
    assert "1 of 2 rows failed (status 'failed', the cause in 'message'): 1 x step limit reached" in here.log


def test_a_step_limit_that_cannot_cover_the_run_is_refused_up_front(here, capsys):
    assert here("sim.max_steps=30,5000000", *SMALL, "name=fail") == 2
    assert (
        "sim.max_steps=30 with sim.max_step=0.01 s: a 2 s run" in capsys.readouterr().err
        and not here.dir("fail").exists()
    )


def test_resume_skips_what_is_done_and_gives_the_same_table(here):
    args = ["amplitude=0.01,0.02,0.03", "grain_mass=0.1,0.2", *SMALL, "name=again"]
    assert here(*args) == 0
    first = here.table("again")
    assert here(*args) == 0
    assert "6 done already" in here.log and "0 to compute" in here.log
    pdt.assert_frame_equal(first, here.table("again"), check_exact=True)
    # a wider sweep into the same folder computes only the new points
    assert here("amplitude=0.01,0.02,0.03,0.04", *args[1:]) == 0
    assert "6 done already (resume=same_code), 2 to compute" in here.log
    assert len(here.table("again")) == 8


def test_recomputed_points_leave_their_traces_once(here):
    """resume=never recomputes every point; the merge drops the replaced batches, so that each
    point's traces are there once."""
    args = ["amplitude=0.01,0.02", *SMALL, "name=twice"]
    assert here(*args) == 0
    assert here(*args, "resume=never") == 0
    out, table = here.dir("twice"), here.table("twice")
    series = pd.read_parquet(out / TRACES / "time_series")
    assert set(series.point) == set(table.point)
    for key, one in series.groupby("point"):
        assert one.t.is_unique, key
    assert len(list((out / ROWS).glob("*.parquet"))) == len(list((out / TRACES / "time_series").glob("*.parquet")))


def test_collect_merges_by_hand(here):
    from pipelines.tools import collect

    assert here("+experiment=smoke") == 0
    out, table = here.dir("smoke"), here.table("smoke")
    (out / "results.parquet").unlink()
    collect.main([str(out)])  # complete: returns (exit 0)
    pdt.assert_frame_equal(comparable(table), comparable(pd.read_parquet(out / "results.parquet")))


def test_a_folder_of_the_old_layout_is_refused_then_migrated(here, capsys):
    """A sweep folder from before batches (a folder per point) is not mixed with the new
    layout: the sweep refuses it in one line; collect --migrate converts it, keeping the
    points' keys, so that a re-run skips them."""
    from pipelines.engine.store import write_table
    from pipelines.tools import collect

    args = ["amplitude=0.01,0.02", *SMALL, "name=old"]
    assert here(*args) == 0
    out, table = here.dir("old"), here.table("old")
    traces = pd.read_parquet(out / TRACES / "time_series")
    for f in [*out.glob(f"{ROWS}/*"), *out.glob(f"{TRACES}/*/*"), out / "results.parquet"]:
        f.unlink()
    for _, row in table.iterrows():  # the old layout: <job>/result.parquet, <job>/traces/<kind>.parquet
        old = row.drop(["point", "stale", "traces"]).to_dict() | {"config_hash": row.point}
        write_table(pd.DataFrame([old]), out / row.job / "result.parquet")
        write_table(
            traces[traces.point == row.point].drop(columns="point"), out / row.job / "traces" / "time_series.parquet"
        )
    assert here(*args) == 2 and "old layout" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        collect.main([str(out)])
    assert info.value.code == 2
    collect.main(["--migrate", str(out)])  # complete: returns (exit 0)
    assert not list(out.glob("*/result.parquet"))
    assert here(*args) == 0 and "2 done already" in here.log
    migrated = here.table("old")
    pdt.assert_series_equal(migrated.h_opt, table.h_opt)
    one = pd.read_parquet(out / TRACES / "time_series", filters=[("point", "==", table.point[0])])
    assert len(one) == (traces.point == table.point[0]).sum()


def report_of(tmp_path, *sweeps):
    from pipelines import report

    out = tmp_path / "report"
    report.main([*map(str, sweeps), "--out", str(out)])
    return out, {p.stem for p in out.glob("*.png")}, (out / "summary.md").read_text()


def test_report_writes_every_figure(here):
    """The smoke sweep's model rows give the sensitivity figures and Fig. 24 (it has case 1's
    point); every figure is named after its paper counterpart in summary.md."""
    assert here("+experiment=smoke") == 0
    report, names, text = report_of(here.root, here.dir("smoke"))
    assert {
        "fig24_tuning_candidates",
        "fig27-29a_optimal_height_vs_amplitude",
        "fig27-29b_pca_error_vs_amplitude",
        "fig30_optimal_height_vs_grain_mass",
        "fig31_efficiency_vs_grain_mass",
    } <= names
    assert "| quantity | paper | atpid |" in text and "0.3922 m" in text
    for name in (n for n in names if not n.startswith("closed_loop_responses")):
        assert f"**{name}** (Fig" in text, name  # its counterpart, beside it
    assert "**closed_loop_responses_p2** (no counterpart" in text  # 8 closed loops: a second page


def test_a_sweep_declares_the_figures_it_feeds(here):
    """Its config's ``figures`` (an experiment's YAML tag), not its name, chooses its figures:
    the smoke sweep tagged for Fig. 24 alone gets Fig. 24 alone, and all its tables."""
    assert here("+experiment=smoke", "figures=[tuning]", "name=only_tuning") == 0
    _, names, text = report_of(here.root, here.dir("only_tuning"))
    assert names == {"fig24_tuning_candidates"}
    assert "## All points" in text and "0.3922 m" in text


def test_a_recorded_point_leaves_its_file_and_path(here):
    assert here("control_mode=measured", "amplitude=0.01", "grain_mass=0.2", *SMALL, "record=rerun", "name=rec") == 0
    row = here.table("rec").iloc[0]
    path = here.dir("rec") / "recordings" / f"{row.job}_{row.point[:8]}.rrd"
    assert path.stat().st_size > 10_000 and os.path.samefile(row.recording, path)


def test_tables_carry_units_and_the_dtypes_a_pandas_user_expects(here):
    """Every column of the merged table and of every trace has its unit and meaning in the file's
    metadata; timestamps, lists and nulls have their own dtypes; the frequency used is there."""
    import json

    assert here("control_mode=model,measured,closed", *SMALL, "name=tables") == 0
    out = here.dir("tables")
    files = [out / "results.parquet", *sorted(out.glob(f"{TRACES}/*/*.parquet"))]
    assert len(files) > 5
    for path in files:
        meta = pq.read_schema(path).metadata
        columns = json.loads(meta[b"atpid.columns"])
        assert set(columns) == set(pq.read_schema(path).names), path
        undocumented = [c for c, v in columns.items() if v["description"] == "not documented"]
        assert not undocumented, (path, undocumented)
        schema = pq.read_schema(path)
        for name in schema.names:  # on each Arrow field too
            field = schema.field(name).metadata
            assert field[b"description"].decode() == columns[name]["description"], (path, name)
            assert field[b"unit"].decode() == columns[name]["unit"], (path, name)
        if TRACES in path.parts:
            assert meta[b"atpid.trace"].decode() == path.parent.name and b"atpid.source_hash" in meta
    table = here.table("tables")
    assert str(table.finished.dtype).startswith("datetime64") and str(table.finished.dt.tz) == "UTC"
    model = table[table.control_mode == "model"].iloc[0]
    assert isinstance(model.failed_criteria, (list, np.ndarray)) and pd.isna(model.message)
    assert np.allclose(table.frequency, 5.469966853598278)  # the closed-damper resonance at mu = 0.1
    closed = table[table.control_mode == "closed"].iloc[0]
    assert closed.reduction_pct == 0.0  # the closed damper against itself
    assert list(table.columns[:3]) == ["job", "point", "amplitude"]  # a stable order
    assert pq.read_schema(out / "results.parquet").field("h_opt").metadata[b"unit"] == b"m"


def test_progress_off_a_terminal_is_a_line_every_few_seconds():
    stream = io.StringIO()
    with Progress(40, every=0.05, stream=stream) as progress:
        for _ in range(10):
            progress.advance(2)
            time.sleep(0.02)
        progress.tick(12.0, None, [])
        time.sleep(0.12)
    lines = stream.getvalue().splitlines()
    assert len(lines) >= 2 and all("/40 points" in line and "ETA" in line for line in lines)
    assert lines[-1].startswith("20/40 points") and "12 s simulated" in lines[-1]


def test_a_log_line_on_a_terminal_goes_above_the_bar(monkeypatch):
    """A warning while the bar runs is a line of its own, not written through the bar."""

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    monkeypatch.setattr(progress_module, "_columns", lambda stream: 80)  # a terminal of known width
    console = logging.StreamHandler(sys.stderr)
    logging.getLogger().addHandler(console)
    try:
        with Progress(4, stream=terminal) as progress:
            progress.advance(1)
            logging.getLogger("pipelines.engine.worker").warning("a point failed")
            progress.advance(1)
    finally:
        logging.getLogger().removeHandler(console)
    lines = [line.strip() for line in terminal.getvalue().replace("\r", "\n").splitlines()]
    assert "a point failed" in lines
    assert any(line.startswith("sweep:") and "2/4" in line for line in lines)


def test_the_suite_reaches_no_real_scheduler(here, capsys):
    """With or without SLURM on the machine, a test that asks for it meets the suite's shadow
    commands: one line, and the sweep's points are failed rows, not jobs on a real cluster."""
    import shutil

    if os.environ.get("ATPID_REAL_SLURM") == "1":
        pytest.skip("the real-scheduler tier (make slurm-check) lets the suite reach SLURM")
    shadow = "the test suite reaches no real scheduler"
    assert shadow in Path(shutil.which("sbatch")).read_text()
    assert here("hydra/launcher=slurm", "amplitude=0.01,0.02", *SMALL, "name=guarded") == 3
    table = here.table("guarded")
    assert (table.status == "failed").all() and table.message.str.contains(shadow).all()


def test_workers_are_bounded_by_the_machine(caplog):
    from omegaconf import OmegaConf

    launcher = dispatcher(OmegaConf.merge(OmegaConf.structured(CoresLauncher), {"n_jobs": 1000}))
    assert isinstance(launcher, Pool) and launcher.n_jobs == os.cpu_count()
    assert "n_jobs=1000" in caplog.text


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
    from atpid.ranges import RANGES

    # one declaration: each number's line states the range its check enforces
    lines = {line.split("=", 1)[0].strip(): line for line in proc.stdout.splitlines() if "=" in line}
    for key, declared in RANGES.items():
        assert declared.describe() in lines[key], (key, lines.get(key))


def test_a_single_run_says_where_its_output_went(tmp_path):
    proc = run_sweep("control_mode=fixed", "height=0.39", "sim.duration=2.0", "name=single", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = Path("data") / "runs" / "single"
    assert f"output: {out}" in proc.stdout + proc.stderr
    table = pd.read_parquet(tmp_path / out / "results.parquet")
    assert len(table) == 1 and table.status[0] == "ok" and table.control_mode[0] == "fixed"


def test_the_single_run_figures_are_the_papers(tmp_path):
    """pipelines.studies.motion_figures draws Figs. 16-23 of the worked example, each under a name the
    report knows with its paper counterpart."""
    from pipelines.report import PAPER_FIGURE
    from pipelines.studies import motion_figures

    motion_figures.main(["--out", str(tmp_path)])
    names = {p.stem for p in tmp_path.glob("*.png")}
    assert names == {n for n in PAPER_FIGURE if n.startswith(("fig16", "fig17", "fig18", "fig19", "fig20", "fig21"))}


def test_the_paper_studies_run_in_one_process(here):
    """make paper's batch: every study through the same sweeper, in this process."""
    from pipelines.studies import paper

    studies = [("smoke", ["+experiment=smoke"]), ("smoke_paper_mode", ["+experiment=smoke", "tuning=paper"])]
    assert paper.run_studies(studies) == 0
    assert len(here.table("smoke")) == SMOKE_POINTS and len(here.table("smoke_paper_mode")) == SMOKE_POINTS
    assert set(here.table("smoke_paper_mode").search) == {"paper"}


def test_each_closed_loop_panel_names_its_own_controller_and_vector_output_keeps_text(here):
    """A sweep over three controllers at one point: every panel of the closed-loop figure names
    its own row's controller, amplitude and mu, the controllers are compared in a table (three
    dots a panel read better so), and pdf/svg output is vector with text kept as text."""
    import re

    from pipelines import report

    assert here("control_mode=measured,model,search", "amplitude=0.01", "grain_mass=0.2", *SMALL, "name=ctl") == 0
    out = here.root / "figures"
    report.main([str(here.dir("ctl")), "--out", str(out), "--format", "svg"])
    svg = (out / "closed_loop_responses.svg").read_text()
    titles = re.findall(r"(measured|model|search) controller, A = (0\.0[12]) m, μ = 0\.2", svg)
    assert sorted(titles) == [("measured", "0.01"), ("model", "0.01"), ("search", "0.01")]
    assert not [p for p in out.iterdir() if p.name.startswith("controller_comparison")]
    summary = (out / "summary.md").read_text()
    assert "## The controllers side by side" in summary
    for mode in ("measured", "model", "search"):
        assert re.search(rf"\| A = 0\.01 m, μ = 0\.2 \| {mode} \| \d+\.\d \|", summary), mode
    report.main([str(here.dir("ctl")), "--out", str(out), "--format", "pdf"])
    pdf = (out / "closed_loop_responses.pdf").read_bytes()
    assert pdf.startswith(b"%PDF") and b"/Font" in pdf and b"/Subtype /Image" not in pdf  # text, no raster
    report.main([str(here.dir("ctl")), "--out", str(out), "--dpi", "300"])
    from PIL import Image

    with Image.open(out / "closed_loop_responses.png") as image:
        assert image.info["dpi"][0] == pytest.approx(300, abs=1)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def view_entries(path: Path) -> dict[str, list]:
    """{entity: [(points sequence, position)]} of a sweep view's temporal rows."""
    import rerun.chunk as rrc

    out: dict[str, list] = {}
    for chunk in rrc.RrdReader(path).stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        positions = batch.column("Points2D:positions").to_pylist() if "Points2D:positions" in names else None
        for i, seq in enumerate(batch.column("points").to_pylist()):
            out.setdefault(chunk.entity_path, []).append((seq, positions[i][0] if positions else None))
    return out


def test_a_live_sweep_view_without_a_viewer_still_writes_sweep_rrd(here):
    """record.mode=live on a sweep with no viewer to reach: it says so, and sweep.rrd holds one
    entry per point and measure, at the point's swept values; the view changes no point's key,
    and a re-run with the view starts it from the points done."""
    grid = ["grain_mass=0.1,0.2", "amplitude=0.01,0.02", *SMALL]
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"  # nobody listens there
    assert here(*grid, "record.mode=live", f"record.connect_url={url}", "name=view") == 0
    assert "no rerun viewer" in here.log
    table = here.table("view").set_index("job")
    entries = view_entries(here.dir("view") / "sweep.rrd")
    assert len(entries["/sweep/log"]) == 4
    for measure in ("h_opt", "efficiency_pct", "reduction_pct"):
        (entity,) = [e for e in entries if e.startswith(f"/sweep/{measure}/")]
        rows = entries[entity]
        assert sorted(seq for seq, _ in rows) == [1, 2, 3, 4]  # one entry per point, in landing order
        # in the panel's unit square: amplitude across, grain mass up (drawn as 1 - y)
        shown = [((a - 0.01) / 0.01, 1 - (mu - 0.1) / 0.1) for a, mu in zip(table.amplitude, table.grain_mass)]
        assert sorted(map(tuple, (np.round(pos, 6) for _, pos in rows))) == sorted(map(tuple, np.round(shown, 6)))
    assert here(*grid, "record.sweep_view=true", "name=view") == 0
    assert "4 done already" in here.log  # the same points: the view is no part of their key
    assert len(view_entries(here.dir("view") / "sweep.rrd")["/sweep/log"]) == 4  # the map as it stood


def test_a_sweep_view_has_a_panel_only_for_the_measures_that_land(here):
    """Closed dampers decide nothing: their view has the reduction panel and no empty h_opt or
    efficiency panel; a log-spaced axis is drawn with its decades."""
    from pipelines.engine.live_view import Axis

    assert here("amplitude=0.001,0.01,0.1", "control_mode=closed", "record.sweep_view=true", *SMALL, "name=v") == 0
    entries = view_entries(here.dir("v") / "sweep.rrd")
    assert {e.split("/")[2] for e in entries} == {"log", "reduction_pct"}
    axis = Axis.of("amplitude", [0.001, 0.01, 0.1])
    assert axis.log and [label for _, label in axis.ticks()] == ["0.001", "0.01", "0.1"]
    assert sorted(round(pos[0], 9) for _, pos in entries["/sweep/reduction_pct/all"]) == [0.0, 0.5, 1.0]
