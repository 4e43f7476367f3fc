"""Nothing lost, whatever fails: corrupt files, failing recordings and writers, killed workers,
a terminated sweep, two sweeps into one name. Each case checks the table afterwards."""

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pandas.testing as pdt
import psutil
import pytest

from pipelines.collect import INCOMPLETE

from .conftest import ROOT, SMALL, comparable, run_sweep

POINTS = ["amplitude=0.01,0.02,0.03"]


def sweep_into(out, *extra, launcher=("hydra/launcher=basic",)):
    proc = run_sweep(*POINTS, *SMALL, *launcher, *extra, f"hydra.sweep.dir={out}", "-m")
    return proc, (pd.read_parquet(out / "results.parquet") if (out / "results.parquet").exists() else None)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The table of an undisturbed sweep, to compare the others with."""
    out = tmp_path_factory.mktemp("ref") / "sweep"
    proc, table = sweep_into(out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return table


def job_dirs(out):
    return sorted(p.parent for p in out.glob("*/result.parquet"))


@pytest.mark.parametrize("victim", ["result.parquet", "traces/tuning_candidates.parquet"])
def test_a_corrupt_job_file_is_named_moved_aside_and_recomputed(tmp_path, reference, victim):
    out = tmp_path / "sweep"
    assert sweep_into(out)[0].returncode == 0
    bad = job_dirs(out)[1] / victim
    bad.write_bytes(b"garbage, not Parquet")
    # collect names the file, sets the row aside, and says the table is incomplete
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.collect", str(out)], cwd=ROOT, capture_output=True, text=True
    )
    assert proc.returncode == INCOMPLETE and str(bad) in proc.stderr and "Traceback" not in proc.stderr
    assert len(pd.read_parquet(out / "results.parquet")) == 2
    # the next run of the sweep recomputes that point: the table is whole again
    proc, table = sweep_into(out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    pdt.assert_frame_equal(comparable(table), comparable(reference))


def test_a_truncated_trace_is_detected_on_resume(tmp_path, reference):
    out = tmp_path / "sweep"
    assert sweep_into(out)[0].returncode == 0
    trace = job_dirs(out)[0] / "traces" / "time_series.parquet"
    trace.write_bytes(trace.read_bytes()[: trace.stat().st_size // 2])
    proc, table = sweep_into(out)
    assert proc.returncode == 0 and "corrupt job file moved aside" in proc.stderr + proc.stdout
    assert (proc.stderr + proc.stdout).count("done already, skipped") == 2
    pdt.assert_frame_equal(comparable(table), comparable(reference))


def test_a_recording_that_cannot_be_written_keeps_the_result(tmp_path):
    out = tmp_path / "sweep"
    args = ["control_mode=measured", "grain_mass=0.2", "record=rerun", *SMALL, f"hydra.sweep.dir={out}"]
    assert run_sweep("amplitude=0.01,0.02", *args, "-m").returncode == 0
    job = next(d for d in job_dirs(out) if d.name.startswith("amplitude=0.01,"))
    (job / "result.parquet").unlink()  # to be computed again, and this time its file is a folder
    (job / "recording.rrd").unlink()
    (job / "recording.rrd").mkdir()
    proc = run_sweep("amplitude=0.01,0.02", *args, "-m")
    assert proc.returncode == 0, proc.stderr[-3000:]
    table = pd.read_parquet(out / "results.parquet").set_index("amplitude")
    assert (table.status == "ok").all() and (table.reduction_pct > 50).all()  # both results kept
    assert "recording file" in table.recording_error[0.01] and pd.isna(table.recording_error[0.02])
    assert pd.isna(table.recording[0.01]) and table.recording[0.02].endswith("recording.rrd")


def test_a_live_viewer_that_drops_out_costs_only_the_stream(tmp_path, monkeypatch):
    """A viewer that fails mid-run: streaming stops, the run goes on, the file is written whole."""
    import atpid
    from atpid.controllers import ControlSettings
    from atpid.operating_point import OperatingPoint, RecordSettings, run_point
    from pipelines.sweep import Recording

    record = RecordSettings(rerun=True, mode="live", connect_url="rerun+http://127.0.0.1:9/proxy")
    point = OperatingPoint(
        amplitude=0.01,
        grain_mass=0.2,
        control_mode="measured",
        control=ControlSettings(duration=3.0),
        sensor=atpid.SensorSettings(),
        record=record,
    )
    recording = Recording(point, tmp_path)
    ticks = []

    def dropped(t, segment, commands):
        ticks.append(t)
        if len(ticks) > 5:
            raise ConnectionError("viewer went away")

    monkeypatch.setattr(recording.live, "on_tick", dropped)
    result = run_point(point)
    recording.finish(result)
    assert result.status == "ok" and result.row["reduction_pct"] > 50
    assert "viewer went away" in result.row["recording_error"]
    assert (tmp_path / "recording.rrd").stat().st_size > 10_000  # written whole at the end


def test_a_full_disk_for_a_trace_still_leaves_the_row(tmp_path, monkeypatch):
    import atpid
    from atpid.operating_point import OperatingPoint, run_point
    from pipelines import sweep as sweep_module
    from pipelines.results import check_job

    written = sweep_module.write_table

    def full_disk(frame, path, *args, **kw):
        if "traces" in path.parts and path.stem == "time_series":
            raise OSError(28, "No space left on device", str(path))
        return written(frame, path, *args, **kw)

    monkeypatch.setattr(sweep_module, "write_table", full_disk)
    result = run_point(OperatingPoint(control_mode="fixed", height=0.39, run=atpid.operating_point.RunSettings(2.0)))
    result.traces["time_series"] = result.traces["trajectory"]
    from omegaconf import OmegaConf

    sweep_module.write_job(tmp_path, result, "k", OmegaConf.create({}))
    row = check_job(tmp_path).iloc[0]  # the row and the traces it lists read back
    assert "No space left" in row.trace_error and row.status == "ok"
    assert (tmp_path / "traces" / "trajectory.parquet").exists()


def children_of(pid):
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def start_sweep(out, *extra):
    return subprocess.Popen(
        [sys.executable, "-m", "pipelines.sweep", *POINTS, *SMALL, *extra, f"hydra.sweep.dir={out}", "-m"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def jobs_running(out) -> bool:
    """Jobs have started (Hydra made their folders) and none has finished."""
    return bool(list(out.glob("*/.hydra"))) and not list(out.glob("*/result.parquet"))


def wait_for(condition, timeout=120):
    deadline = time.time() + timeout
    while not condition() and time.time() < deadline:
        time.sleep(0.05)
    return condition()


def killed_sweep(out, kills: int):
    """A sweep whose loky workers get SIGKILLed (the OOM killer) ``kills`` times, once per attempt."""
    proc = start_sweep(out, "control.duration=1200")  # jobs of several seconds, to kill them mid-way
    for k in range(kills):
        assert wait_for(lambda: jobs_running(out) if k == 0 else busy_workers(proc.pid))
        victims = busy_workers(proc.pid)
        assert victims
        victims[0].kill()
        time.sleep(0.5)
    output, _ = proc.communicate(timeout=300)
    return proc, output


def busy_workers(pid):
    return [
        p
        for p in children_of(pid)
        if "loky" in " ".join(p.cmdline()) and "resource_tracker" not in " ".join(p.cmdline())
    ]


def test_a_worker_killed_once_costs_a_rerun_not_the_sweep(tmp_path):
    """joblib stops every job in flight when a worker dies; the sweep runs the points without a
    row once more and the table is whole."""
    out = tmp_path / "sweep"
    proc, output = killed_sweep(out, kills=1)
    assert proc.returncode == 0, output[-3000:]
    assert "the sweep did not finish" in output and "once more" in output and "Traceback" not in output
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == 3 and (table.status == "ok").all()


def test_a_worker_killed_every_time_leaves_failed_rows_naming_the_cause(tmp_path):
    """Killed again on the second attempt: every row already computed is kept, the lost points
    are failed rows naming the cause, the exit code says the table is incomplete, and the next
    run of the sweep computes them."""
    out = tmp_path / "sweep"
    proc, output = killed_sweep(out, kills=2)
    assert proc.returncode == INCOMPLETE, output[-3000:]
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == 3
    lost = table[table.status == "failed"]
    assert len(lost) >= 1 and lost.message.str.contains("TerminatedWorkerError").all()
    assert set(lost.amplitude) <= {0.01, 0.02, 0.03} and not lost.stale.any()
    again = run_sweep(*POINTS, *SMALL, "control.duration=1200", f"hydra.sweep.dir={out}", "-m", timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert (pd.read_parquet(out / "results.parquet").status == "ok").all()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_workers_die_with_a_terminated_sweep(tmp_path, sig):
    """SIGTERM (or SIGKILL) of the sweep's main process: its workers notice and exit; no job goes
    on writing into the folder."""
    out = tmp_path / "sweep"
    proc = start_sweep(out, "control.duration=1800")
    assert wait_for(lambda: jobs_running(out))
    workers = children_of(proc.pid)
    os.kill(proc.pid, sig)
    proc.wait(timeout=30)
    gone = wait_for(lambda: not any(w.is_running() and w.status() != psutil.STATUS_ZOMBIE for w in workers), 30)
    for w in workers:  # whatever is left, so that the suite leaves nothing behind
        if w.is_running():
            w.kill()
    assert gone, "workers outlived the sweep"


def test_two_sweeps_into_one_name_compute_each_point_once(tmp_path, reference):
    out = tmp_path / "sweep"
    first, second = start_sweep(out, "hydra/launcher=basic"), start_sweep(out, "hydra/launcher=basic")
    logs = [p.communicate(timeout=300)[0] for p in (first, second)]
    computed = sum(line.count(": ok ") + line.count(": failed ") for log in logs for line in log.splitlines())
    assert computed == 3, logs  # each point once, by one of the two
    assert {first.returncode, second.returncode} <= {0, INCOMPLETE}  # the one that finished first may lack rows
    final = subprocess.run([sys.executable, "-m", "pipelines.collect", str(out)], cwd=ROOT, capture_output=True)
    assert final.returncode == 0
    pdt.assert_frame_equal(comparable(pd.read_parquet(out / "results.parquet")), comparable(reference))


def test_stale_temporary_files_are_removed(tmp_path):
    out = tmp_path / "sweep"
    assert sweep_into(out)[0].returncode == 0
    stale = job_dirs(out)[0] / ".result.parquet.999999999.tmp"  # its writer is long gone
    stale.write_bytes(b"x" * 1000)
    assert sweep_into(out)[0].returncode == 0
    assert not stale.exists()


def test_report_names_an_unreadable_table(tmp_path):
    (tmp_path / "results.parquet").write_bytes(b"not parquet")
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.report", str(tmp_path), "--out", str(tmp_path / "r")],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and str(tmp_path / "results.parquet") in proc.stderr
